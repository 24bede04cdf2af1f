//! Closed-loop execution, event-driven.
//!
//! For each step: run the skill under its budget; read proprioception
//! (ego-state monitoring) and compare with the state the step's delta
//! predicts; ask for a semantic check only when proprioception cannot
//! confirm the outcome or the skill changes the scene. When observed and
//! expected agree, go on. Otherwise flag a deviation and recover from the
//! observed state: a force-limit (FLE) ends the run; otherwise, if the rest
//! of the plan still verifies from the observed state it is kept (retry),
//! else a recovery prefix of action skills for the failure is spliced in
//! and the remainder is replanned from the state after it; every corrective
//! sequence is verified before it runs. Completed steps are kept.

use momastage_ssg as ssg;
use serde::Serialize;

use std::sync::Arc;

use crate::monitor::{self, Observation};
use crate::reload::ReloadEvent;
use crate::scene::Scene;
use crate::skills::{FailureKind, SkillRunner, StepOutcome};
use crate::world::SimWorld;

/// Asks for plans and scene checks (the planner over the adapter).
pub trait Replanner {
    /// A plan from `state` to `goals`, action skills allowed, to run after
    /// node `after` (for the edge check).
    ///
    /// # Errors
    /// A message saying why no plan could be had.
    fn replan(
        &mut self,
        state: &ssg::RobotState,
        goals: &[ssg::Goal],
        after: Option<&ssg::SkillId>,
    ) -> Result<Vec<ssg::PlanStep>, String>;

    /// Plan over `graph` from now on (after a reload).
    fn set_graph(&mut self, graph: std::sync::Arc<ssg::SkillGraph>) {
        let _ = graph;
    }

    /// A new version of an adapter component (after a reload): restart the
    /// adapter this planner uses on it when it is that adapter. Returns
    /// whether it was swapped in (`false`: a different adapter, left
    /// alone).
    ///
    /// # Errors
    /// Why the new version could not start; the old one keeps serving.
    fn set_adapter(&mut self, plugin: &crate::plugin::LoadedPlugin) -> Result<bool, String> {
        let _ = plugin;
        Ok(false)
    }

    /// A semantic check: does the scene show `expected` after `node`?
    /// Returns the verdict and an explanation.
    ///
    /// # Errors
    /// A message when the check could not be made.
    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), String>;
}

/// Where reloaded plugin sets come from (the plugin-folder watcher).
pub trait Reloads {
    /// The next reload outcome, if one is waiting; never blocks.
    fn poll(&mut self) -> Option<ReloadEvent>;
}

impl Reloads for std::sync::mpsc::Receiver<ReloadEvent> {
    fn poll(&mut self) -> Option<ReloadEvent> {
        self.try_recv().ok()
    }
}

/// Where run events go (the run database), each written before the
/// executor acts on it.
pub trait EventSink {
    fn event(&mut self, event: &Event);
}

/// Something that happened during a run.
#[allow(
    clippy::large_enum_variant,
    reason = "events are built once and written at once; boxing buys nothing"
)]
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "event")]
pub enum Event {
    StepStarted {
        /// Steps executed so far, this one included (unique in a run).
        index: usize,
        /// This step's place in the current plan, 1-based.
        position: usize,
        total: usize,
        node: String,
        args: Vec<(String, String)>,
        plugin: Option<String>,
    },
    StepFinished {
        index: usize,
        node: String,
        outcome: StepOutcome,
        observed: ssg::RobotState,
        expected: ssg::RobotState,
        mismatches: Vec<String>,
    },
    SemanticCheck {
        index: usize,
        node: String,
        holds: bool,
        explanation: String,
    },
    Deviation {
        index: usize,
        node: String,
        failure: Option<FailureKind>,
        mismatches: Vec<String>,
    },
    Retry {
        index: usize,
        reason: String,
    },
    Replanned {
        index: usize,
        prefix: Vec<String>,
        plan: Vec<String>,
    },
    /// A reloaded plugin set was swapped in before step `index + 1`.
    Reloaded {
        index: usize,
        files: Vec<String>,
        removed: Vec<String>,
        added_nodes: Vec<String>,
        removed_nodes: Vec<String>,
        /// From the first file event to the swap, milliseconds.
        latency_ms: Option<f64>,
    },
    /// A new version of the adapter the run plans with was swapped in
    /// before step `index + 1`: the next plan or repair request goes to it.
    AdapterReloaded {
        index: usize,
        file: String,
        plugin: String,
        version: String,
        /// From the first file event to the swap, milliseconds.
        latency_ms: Option<f64>,
    },
    /// A changed plugin was refused; the old version keeps serving.
    ReloadRejected {
        index: usize,
        files: Vec<String>,
        reason: String,
    },
    Finished {
        end: RunEnd,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "end", content = "reason")]
pub enum RunEnd {
    /// Every goal holds.
    Succeeded,
    /// A force limit was exceeded: the episode ends, nothing is replanned.
    ForceLimit(String),
    /// Recovery could not restore an executable state.
    Unrecoverable(String),
    /// More deviations than the recovery budget allows.
    GaveUp(String),
    /// Cancelled or e-stopped.
    Cancelled,
    /// A step failed or no longer fitted the state, and the run does not
    /// recover (the open-loop baselines).
    Failed(String),
}

/// The summary of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    pub end: RunEnd,
    /// Steps executed, including failed ones.
    pub executed: Vec<String>,
    /// Steps completed successfully, in order.
    pub completed: Vec<String>,
    pub deviations: usize,
    pub replans: usize,
    pub semantic_checks: usize,
    pub final_state: ssg::RobotState,
}

/// Limits of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExecOptions {
    /// Deviations recovered before giving up.
    pub max_recoveries: usize,
    /// Recover from deviations (replan). Off for the open-loop baselines:
    /// the first deviation, or a step whose precondition does not hold,
    /// ends the run as [`RunEnd::Failed`]. The host never runs a step whose
    /// precondition does not hold in the observed state, either way.
    pub recover: bool,
    /// Ask the adapter for semantic scene checks.
    pub semantic_checks: bool,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            max_recoveries: 6,
            recover: true,
            semantic_checks: true,
        }
    }
}

impl ExecOptions {
    /// Open loop: no recovery and no scene checks.
    #[must_use]
    pub fn open_loop(self) -> ExecOptions {
        ExecOptions {
            recover: false,
            semantic_checks: false,
            ..self
        }
    }
}

/// Runs verified plans through the skill components.
pub struct Executor<'e, 'r> {
    pub runner: &'e mut SkillRunner<'r>,
    pub graph: Arc<ssg::SkillGraph>,
    pub scene: &'e Scene,
    pub robot: &'e dyn crate::caps::Robot,
    pub world: Option<&'e SimWorld>,
    pub options: ExecOptions,
    /// Reloaded plugin sets, applied between steps.
    pub reloads: Option<&'e mut dyn Reloads>,
}

impl std::fmt::Debug for Executor<'_, '_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Executor").finish_non_exhaustive()
    }
}

fn step_text(s: &ssg::PlanStep) -> String {
    s.to_string()
}

/// Whether a node changes the scene beyond what proprioception sees:
/// putting an object down or moving a receptacle's door.
fn changes_scene(node: &ssg::SkillNode, before: &ssg::RobotState) -> bool {
    !node.delta.flags.is_empty()
        || node.delta.grippers.iter().any(|g| match g.change {
            ssg::GripperChange::Sub(_) => true,
            ssg::GripperChange::Clear => before
                .occupancy(&g.gripper)
                .is_some_and(|o| o.held().is_some()),
            ssg::GripperChange::Add(_) => false,
        })
}

impl Executor<'_, '_> {
    /// The action skills that reset what a failed step left behind.
    fn recovery_prefix(
        &self,
        node: &ssg::SkillNode,
        failure: Option<FailureKind>,
        obs: &Observation,
    ) -> Vec<ssg::PlanStep> {
        let mut prefix = Vec::new();
        let push = |prefix: &mut Vec<ssg::PlanStep>, id: String| {
            if self.graph.node(&id).is_some()
                && let Ok(id) = ssg::SkillId::new(id)
            {
                prefix.push(ssg::PlanStep::new(id));
            }
        };
        // A pick that closed on nothing leaves the jaws shut: reopen before
        // the regrasp. A gripper holding something unexpected is released.
        for g in &node.delta.grippers {
            let gname = g.gripper.as_str();
            let sense = obs.grippers.iter().find(|s| s.gripper == gname);
            if matches!(g.change, ssg::GripperChange::Add(_))
                && matches!(failure, Some(FailureKind::GraspMissed))
                && sense.is_some_and(|s| !s.loaded)
            {
                push(&mut prefix, format!("{gname}-arm-open-gripper"));
            }
        }
        for s in &obs.grippers {
            let held = obs
                .state
                .grippers
                .iter()
                .find(|g| g.gripper.as_str() == s.gripper)
                .and_then(|g| g.occupancy.held().cloned());
            if held.as_ref().map(ssg::ObjectId::as_str) == Some(monitor::UNKNOWN_OBJECT) {
                push(&mut prefix, format!("{}-arm-open-gripper", s.gripper));
            }
        }
        prefix
    }

    /// Swap in every waiting reload; true when the node set changed.
    fn take_reloads(
        &mut self,
        index: usize,
        planner: &mut dyn Replanner,
        sink: &mut dyn EventSink,
    ) -> bool {
        let Some(reloads) = self.reloads.as_mut() else {
            return false;
        };
        let names = |v: &[std::path::PathBuf]| -> Vec<String> {
            v.iter().map(|p| p.display().to_string()).collect()
        };
        let mut changed = false;
        while let Some(event) = reloads.poll() {
            match event {
                ReloadEvent::Updated(u) => {
                    if let Err(e) = self.runner.apply(&u) {
                        sink.event(&Event::ReloadRejected {
                            index,
                            files: names(&u.changed),
                            reason: format!("{e:#}"),
                        });
                        continue;
                    }
                    self.graph = u.graph.clone();
                    planner.set_graph(u.graph.clone());
                    sink.event(&Event::Reloaded {
                        index,
                        files: names(&u.changed),
                        removed: names(&u.removed),
                        added_nodes: u.added_nodes.clone(),
                        removed_nodes: u.removed_nodes.clone(),
                        latency_ms: u.since.map(|t| t.elapsed().as_secs_f64() * 1e3),
                    });
                    changed = true;
                    swap_adapters(index, &u.adapters, u.since, planner, sink);
                }
                ReloadEvent::Rejected { files, reason } => sink.event(&Event::ReloadRejected {
                    index,
                    files: names(&files),
                    reason,
                }),
                ReloadEvent::Adapters { plugins } => {
                    swap_adapters(index, &plugins, None, planner, sink);
                }
            }
        }
        changed
    }

    /// Run `plan` (already verified from `initial`) toward `goals`.
    pub fn run(
        &mut self,
        initial: &ssg::RobotState,
        plan: Vec<ssg::PlanStep>,
        goals: &[ssg::Goal],
        planner: &mut dyn Replanner,
        sink: &mut dyn EventSink,
    ) -> RunReport {
        let mut state = initial.clone();
        let mut remaining = plan;
        let mut executed = Vec::new();
        let mut completed: Vec<String> = Vec::new();
        let mut last_done: Option<ssg::SkillId> = None;
        let (mut deviations, mut replans, mut checks) = (0, 0, 0);
        let mut index = 0;
        let finish = |end: RunEnd, sink: &mut dyn EventSink| {
            sink.event(&Event::Finished { end: end.clone() });
            end
        };
        let cancel = self.runner.cancel_flag();
        let end = loop {
            if cancel.load(std::sync::atomic::Ordering::SeqCst) {
                break finish(RunEnd::Cancelled, sink);
            }
            if self.take_reloads(index, planner, sink) {
                // The node set changed: the rest must still verify from
                // here, or it is replanned.
                let opts = ssg::VerifyOptions {
                    after: last_done.clone(),
                    ..ssg::VerifyOptions::default()
                }
                .without_trace();
                if !remaining.is_empty()
                    && let Err(rej) = self.graph.verify_with(&state, &remaining, &opts)
                {
                    if !self.options.recover {
                        break finish(
                            RunEnd::Failed(format!(
                                "after a reload the plan no longer verifies: {rej}"
                            )),
                            sink,
                        );
                    }
                    match planner.replan(&state, goals, last_done.as_ref()) {
                        Ok(p) => {
                            replans += 1;
                            sink.event(&Event::Replanned {
                                index,
                                prefix: Vec::new(),
                                plan: p.iter().map(step_text).collect(),
                            });
                            remaining = p;
                        }
                        Err(e) => {
                            break finish(
                                RunEnd::Unrecoverable(format!(
                                    "after a reload the plan no longer verifies ({rej}) and no new plan was found: {e}"
                                )),
                                sink,
                            );
                        }
                    }
                }
            }
            if remaining.is_empty() {
                if goals.iter().all(|g| g.holds(&state)) {
                    break finish(RunEnd::Succeeded, sink);
                }
                if !self.options.recover {
                    break finish(
                        RunEnd::Failed("the plan ended with goals unmet".to_owned()),
                        sink,
                    );
                }
                // Plan ran out with goals unmet: plan the rest.
                match planner.replan(&state, goals, last_done.as_ref()) {
                    Ok(p) if !p.is_empty() => {
                        replans += 1;
                        sink.event(&Event::Replanned {
                            index,
                            prefix: Vec::new(),
                            plan: p.iter().map(step_text).collect(),
                        });
                        remaining = p;
                        continue;
                    }
                    Ok(_) => break finish(RunEnd::Succeeded, sink),
                    Err(e) => break finish(RunEnd::Unrecoverable(e), sink),
                }
            }
            let step = remaining.remove(0);
            let Some(node) = self.graph.node(step.node.as_str()).cloned() else {
                break finish(
                    RunEnd::Unrecoverable(format!("{} is no longer served", step.node)),
                    sink,
                );
            };
            let expected = match self.graph.verify(&state, std::slice::from_ref(&step)) {
                Ok(v) => v.final_state,
                Err(rej) => {
                    // The plan no longer fits the state (it was verified
                    // against another one): replan.
                    sink.event(&Event::Deviation {
                        index,
                        node: step.node.to_string(),
                        failure: None,
                        mismatches: vec![rej.to_string()],
                    });
                    deviations += 1;
                    if !self.options.recover {
                        let lead = format!("step 1 {}: ", step.node);
                        let why: Vec<&str> = rej
                            .conflicts
                            .iter()
                            .map(|c| c.message.strip_prefix(&lead).unwrap_or(&c.message))
                            .collect();
                        break finish(
                            RunEnd::Failed(format!(
                                "step {} {} refused, its precondition does not hold: {}",
                                index + 1,
                                step.node,
                                why.join("; ")
                            )),
                            sink,
                        );
                    }
                    match planner.replan(&state, goals, last_done.as_ref()) {
                        Ok(p) => {
                            replans += 1;
                            remaining = p;
                            continue;
                        }
                        Err(e) => break finish(RunEnd::Unrecoverable(e), sink),
                    }
                }
            };
            index += 1;
            sink.event(&Event::StepStarted {
                index,
                position: completed.len() + 1,
                total: completed.len() + remaining.len() + 1,
                node: step.node.to_string(),
                args: step
                    .args
                    .iter()
                    .map(|a| (a.name.clone(), a.value.clone()))
                    .collect(),
                plugin: self.runner.plugin_of(step.node.as_str()).map(str::to_owned),
            });
            if let Some(w) = self.world {
                w.begin_step(&node, &step.args);
            }
            let outcome = self.runner.execute(&node, &step.args);
            if let Some(w) = self.world {
                w.end_step(outcome.ok());
            }
            executed.push(step_text(&step));
            let mut obs = monitor::observe(self.robot, self.scene, &state, &expected);
            sink.event(&Event::StepFinished {
                index,
                node: step.node.to_string(),
                outcome: outcome.clone(),
                observed: obs.state.clone(),
                expected: expected.clone(),
                mismatches: obs.mismatches.clone(),
            });
            if outcome.failure == Some(FailureKind::Cancelled) {
                break finish(RunEnd::Cancelled, sink);
            }
            if outcome.failure == Some(FailureKind::ForceLimit) {
                break finish(
                    RunEnd::ForceLimit(format!("step {index} {}: {}", step.node, outcome.message)),
                    sink,
                );
            }
            // Semantic check only where proprioception cannot confirm the
            // outcome or the step changed the scene, and only when the
            // step itself reports success.
            if self.options.semantic_checks
                && outcome.ok()
                && obs.matches()
                && (changes_scene(&node, &state) || !obs.unconfirmed.is_empty())
            {
                checks += 1;
                match planner.check(&node, &expected) {
                    Ok((holds, explanation)) => {
                        sink.event(&Event::SemanticCheck {
                            index,
                            node: step.node.to_string(),
                            holds,
                            explanation: explanation.clone(),
                        });
                        if !holds {
                            // What proprioception confirmed agrees with the
                            // delta, yet the scene does not show it (an
                            // object fell out of reach): the symbolic state
                            // cannot represent this.
                            sink.event(&Event::Deviation {
                                index,
                                node: step.node.to_string(),
                                failure: None,
                                mismatches: vec![format!("semantic check: {explanation}")],
                            });
                            break finish(
                                RunEnd::Unrecoverable(format!(
                                    "step {index} {}: the scene does not show the expected outcome: {explanation}",
                                    step.node
                                )),
                                sink,
                            );
                        }
                    }
                    Err(e) => obs.unconfirmed.push(format!("semantic check failed: {e}")),
                }
            }
            if outcome.ok() && obs.matches() {
                state = obs.state;
                completed.push(step_text(&step));
                last_done = Some(step.node.clone());
                continue;
            }

            // A deviation.
            deviations += 1;
            sink.event(&Event::Deviation {
                index,
                node: step.node.to_string(),
                failure: outcome.failure,
                mismatches: if obs.mismatches.is_empty() {
                    vec![format!(
                        "{} failed ({}): {}",
                        step.node,
                        outcome.failure.map_or("?", FailureKind::as_str),
                        outcome.message
                    )]
                } else {
                    obs.mismatches.clone()
                },
            });
            if !self.options.recover {
                break finish(
                    RunEnd::Failed(format!(
                        "step {index} {} deviated and the method does not recover",
                        step.node
                    )),
                    sink,
                );
            }
            if deviations > self.options.max_recoveries {
                break finish(
                    RunEnd::GaveUp(format!(
                        "{deviations} deviations, more than the {} allowed",
                        self.options.max_recoveries
                    )),
                    sink,
                );
            }
            let observed = obs.state.clone();
            // Keep the rest if it still verifies from what was observed:
            // the outcome did not invalidate it (a retry of this step).
            let prefix = self.recovery_prefix(&node, outcome.failure, &obs);
            let mut rest = vec![step.clone()];
            rest.extend(remaining.iter().cloned());
            let opts = ssg::VerifyOptions {
                after: last_done.clone(),
                ..ssg::VerifyOptions::default()
            }
            .without_trace();
            if prefix.is_empty() && self.graph.verify_with(&observed, &rest, &opts).is_ok() {
                sink.event(&Event::Retry {
                    index,
                    reason: "the remaining plan still verifies from the observed state".into(),
                });
                state = observed;
                remaining = rest;
                continue;
            }
            // Recovery prefix, then replan from the state after it.
            let after_prefix = if prefix.is_empty() {
                Ok(observed.clone())
            } else {
                self.graph
                    .verify_with(&observed, &prefix, &ssg::VerifyOptions::default())
                    .map(|v| v.final_state)
            };
            let Ok(from) = after_prefix else {
                break finish(
                    RunEnd::Unrecoverable(format!(
                        "step {index} {}: no recovery verifies from the observed state",
                        step.node
                    )),
                    sink,
                );
            };
            let after = prefix.last().map(|s| s.node.clone()).or(last_done.clone());
            match planner.replan(&from, goals, after.as_ref()) {
                Ok(p) => {
                    replans += 1;
                    let mut corrective = prefix.clone();
                    corrective.extend(p);
                    if let Err(rej) = self.graph.verify_with(&observed, &corrective, &opts) {
                        break finish(
                            RunEnd::Unrecoverable(format!(
                                "the corrective plan does not verify: {rej}"
                            )),
                            sink,
                        );
                    }
                    sink.event(&Event::Replanned {
                        index,
                        prefix: prefix.iter().map(step_text).collect(),
                        plan: corrective[prefix.len()..].iter().map(step_text).collect(),
                    });
                    state = observed;
                    remaining = corrective;
                }
                Err(e) => {
                    break finish(
                        RunEnd::Unrecoverable(format!(
                            "step {index} {}: no plan from the observed state: {e}",
                            step.node
                        )),
                        sink,
                    );
                }
            }
        };
        RunReport {
            end,
            executed,
            completed,
            deviations,
            replans,
            semantic_checks: checks,
            final_state: state,
        }
    }
}

/// Offer reloaded adapter components to the planner; report the one it
/// swapped in, or why it refused one.
fn swap_adapters(
    index: usize,
    plugins: &[crate::plugin::LoadedPlugin],
    since: Option<std::time::Instant>,
    planner: &mut dyn Replanner,
    sink: &mut dyn EventSink,
) {
    for p in plugins {
        match planner.set_adapter(p) {
            Ok(true) => sink.event(&Event::AdapterReloaded {
                index,
                file: p.file.display().to_string(),
                plugin: p.info.name.clone(),
                version: p.info.version.clone(),
                latency_ms: since.map(|t| t.elapsed().as_secs_f64() * 1e3),
            }),
            Ok(false) => {}
            Err(reason) => sink.event(&Event::ReloadRejected {
                index,
                files: vec![p.file.display().to_string()],
                reason,
            }),
        }
    }
}
