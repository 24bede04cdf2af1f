//! The loop and one step.
//!
//! A run is a sequence of turns. A turn checks for cancellation, takes
//! waiting reloads, and runs the next step of the plan: the step is first
//! checked against the observed state (a step whose precondition does not
//! hold never runs), then executed, observed through proprioception, and
//! either committed or handed to recovery. Each turn goes on or ends the
//! run with its [`RunEnd`]; the run's `Finished` event is sent once, after
//! the last turn, so every way a run ends reports it the same way.

use std::ops::ControlFlow;

use momastage_runtime::skills::{FailureKind, StepOutcome};
use momastage_ssg as ssg;

use super::{AskError, Event, EventSink, Executor, Replanner, RunEnd, RunReport, Unrecorded};
use crate::events::TerminalCause;
use crate::monitor::{self, Observation};
use crate::telemetry::{self, SamplePoint};

/// What a turn (or part of one) decided: go on, or end the run.
pub(super) type Turn = ControlFlow<RunEnd>;

/// One run in progress: the executor, who it asks and tells, and what it
/// has done so far.
pub(super) struct Running<'a, 'e> {
    pub(super) ex: &'a mut Executor<'e>,
    pub(super) planner: &'a mut dyn Replanner,
    pub(super) sink: &'a mut dyn EventSink,
    pub(super) goals: &'a [ssg::Goal],
    /// The observed state after the last committed step.
    pub(super) state: ssg::RobotState,
    pub(super) remaining: Vec<ssg::PlanStep>,
    pub(super) executed: Vec<String>,
    pub(super) completed: Vec<String>,
    /// The node of the last completed step (for edge checks of what
    /// follows it).
    pub(super) last_done: Option<ssg::SkillId>,
    pub(super) deviations: usize,
    pub(super) replans: usize,
    pub(super) checks: usize,
    /// Semantic checks that could not be answered.
    pub(super) unconfirmed: usize,
    /// The cause of the last deviation, which ends the run if it cannot be
    /// recovered.
    pub(super) cause: Option<TerminalCause>,
    /// Steps executed so far.
    pub(super) index: usize,
}

pub(super) fn step_text(s: &ssg::PlanStep) -> String {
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

impl Executor<'_> {
    /// Run `plan` (already verified from `initial`) toward `goals`.
    pub fn run(
        &mut self,
        initial: &ssg::RobotState,
        plan: Vec<ssg::PlanStep>,
        goals: &[ssg::Goal],
        planner: &mut dyn Replanner,
        sink: &mut dyn EventSink,
    ) -> RunReport {
        let span = tracing::info_span!(
            "run",
            steps = plan.len(),
            goals = goals.len(),
            recover = self.options.recover,
            end = tracing::field::Empty,
        );
        let _entered = span.enter();
        let mut run = Running {
            ex: self,
            planner,
            sink,
            goals,
            state: initial.clone(),
            remaining: plan,
            executed: Vec::new(),
            completed: Vec::new(),
            last_done: None,
            deviations: 0,
            replans: 0,
            checks: 0,
            unconfirmed: 0,
            cause: None,
            index: 0,
        };
        let started = match run.telemetry(SamplePoint::RunStarted) {
            ControlFlow::Continue(()) => run.frames(),
            failed => failed,
        };
        let end = match started {
            ControlFlow::Break(end) => end,
            ControlFlow::Continue(()) => loop {
                if let ControlFlow::Break(end) = run.turn() {
                    break end;
                }
            },
        };
        // The robot as the run left it; a log that failed takes nothing
        // more.
        let end = match end {
            RunEnd::LogFailed(_) => end,
            end => match run.telemetry(SamplePoint::RunFinished) {
                ControlFlow::Break(failed) => failed,
                ControlFlow::Continue(()) => end,
            },
        };
        let end = match run.sink.event(&Event::Finished { end: end.clone() }) {
            Ok(()) => end,
            Err(_) if matches!(end, RunEnd::LogFailed(_)) => end,
            // The record of how the run ended is missing: it did not end
            // as recorded.
            Err(e) => {
                let end =
                    RunEnd::LogFailed(format!("recording the run's end ({}): {e}", end.status()));
                let _ = run.sink.event(&Event::Finished { end: end.clone() });
                end
            }
        };
        span.record("end", end.status());
        let terminal = match &end {
            RunEnd::Succeeded | RunEnd::Cancelled | RunEnd::LogFailed(_) => None,
            RunEnd::ForceLimit(_) => Some(TerminalCause::Fle),
            RunEnd::Unrecoverable(_) | RunEnd::GaveUp(_) | RunEnd::Failed(_) => run.cause,
        };
        RunReport {
            end,
            executed: run.executed,
            completed: run.completed,
            deviations: run.deviations,
            replans: run.replans,
            semantic_checks: run.checks,
            unconfirmed: run.unconfirmed,
            terminal,
            final_state: run.state,
            safe_stop: momastage_runtime::caps::SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    }
}

impl Running<'_, '_> {
    /// Send `event` before acting on it; a run whose log cannot take it
    /// ends here.
    pub(super) fn emit(&mut self, event: &Event) -> Turn {
        let sent = self.sink.event(event);
        self.recorded(sent)
    }

    /// Record the robot's proprioception now, when the run records it.
    pub(super) fn telemetry(&mut self, point: SamplePoint) -> Turn {
        if !self.ex.options.telemetry {
            return ControlFlow::Continue(());
        }
        let sample = telemetry::sample(self.ex.robot, self.index, point);
        self.emit(&Event::Telemetry(sample))
    }

    /// Record each camera's image now, when the run records frames.
    pub(super) fn frames(&mut self) -> Turn {
        if !self.ex.options.frames {
            return ControlFlow::Continue(());
        }
        for frame in telemetry::capture(self.ex.robot, self.index) {
            self.emit(&Event::Frame(frame))?;
        }
        ControlFlow::Continue(())
    }

    /// Go on when a record was written; otherwise end the run
    /// `log-failed` (the session then stops the robot).
    pub(super) fn recorded(&mut self, written: Result<(), Unrecorded>) -> Turn {
        match written {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                tracing::error!(error = %e, "the run stops: its log cannot be written");
                ControlFlow::Break(RunEnd::LogFailed(e.0))
            }
        }
    }

    /// Verification from the current state, edge-checked after the last
    /// completed step.
    ///
    /// What remains may open with a recovery prefix whose action skills
    /// move the robot.
    pub(super) fn verify_after(&self) -> ssg::VerifyOptions {
        ssg::VerifyOptions {
            after: self.last_done.clone(),
            moving_actions: true,
            ..ssg::VerifyOptions::default()
        }
        .without_trace()
    }

    pub(super) fn goals_hold(&self, state: &ssg::RobotState) -> bool {
        self.goals.iter().all(|g| g.holds(state))
    }

    fn turn(&mut self) -> Turn {
        if self.ex.runner.cancelled() {
            return ControlFlow::Break(RunEnd::Cancelled);
        }
        self.between_steps()?;
        if self.remaining.is_empty() {
            return self.plan_ran_out();
        }
        let step = self.remaining.remove(0);
        let Some(node) = self.ex.graph.node(step.node.as_str()).cloned() else {
            return self.unknown_skill(&step);
        };
        // The step alone against the observed state: its precondition (the
        // plan's edges were verified with the plan).
        let alone = ssg::VerifyOptions::default()
            .allow_moving_actions()
            .without_trace();
        match self
            .ex
            .graph
            .verify_with(&self.state, std::slice::from_ref(&step), &alone)
        {
            Ok(v) => self.step(&step, &node, &v.final_state),
            // The plan no longer fits the state (it was verified against
            // another one).
            Err(rej) => self.refused(&step, &rej),
        }
    }

    /// Execute one step, observe it, and commit it or recover.
    fn step(
        &mut self,
        step: &ssg::PlanStep,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Turn {
        self.index += 1;
        let index = self.index;
        let span = tracing::info_span!("step", index, node = %step.node);
        let _entered = span.enter();
        self.emit(&Event::StepStarted {
            index,
            position: self.completed.len() + 1,
            total: self.completed.len() + self.remaining.len() + 1,
            node: step.node.to_string(),
            args: step
                .args
                .iter()
                .map(|a| (a.name.clone(), a.value.clone()))
                .collect(),
            plugin: self
                .ex
                .runner
                .plugin_of(step.node.as_str())
                .map(str::to_owned),
        })?;
        self.telemetry(SamplePoint::StepStarted)?;
        if let Some(w) = self.ex.world {
            w.begin_step(node, &step.args);
        }
        let outcome = self.ex.runner.execute(node, &step.args);
        if let Some(w) = self.ex.world {
            w.end_step(outcome.ok());
        }
        self.executed.push(step_text(step));
        let mut obs = monitor::observe(self.ex.robot, self.ex.scene, &self.state, expected);
        self.emit(&Event::StepFinished {
            index,
            node: step.node.to_string(),
            outcome: outcome.clone(),
            observed: obs.state.clone(),
            expected: expected.clone(),
            mismatches: obs.mismatches.clone(),
        })?;
        self.telemetry(SamplePoint::StepFinished)?;
        self.frames()?;
        // A robot that could not be made safe after a step does not move
        // again in this run.
        if let Some(stop) = &outcome.unsafe_after {
            return ControlFlow::Break(RunEnd::Unrecoverable(format!(
                "step {index} {}: the robot could not be made safe after it: {stop}",
                step.node
            )));
        }
        match outcome.failure {
            Some(FailureKind::Cancelled) => return ControlFlow::Break(RunEnd::Cancelled),
            // FLE: the episode ends, nothing is replanned.
            Some(FailureKind::ForceLimit) => {
                return ControlFlow::Break(RunEnd::ForceLimit(format!(
                    "step {index} {}: {}",
                    step.node, outcome.message
                )));
            }
            _ => {}
        }
        self.semantic_check(step, node, expected, &outcome, &mut obs)?;
        if outcome.ok() && obs.matches() {
            self.state = obs.state;
            self.completed.push(step_text(step));
            self.last_done = Some(step.node.clone());
            return ControlFlow::Continue(());
        }
        self.recover(step, node, &outcome, obs)
    }

    /// A semantic check, only where proprioception cannot confirm the
    /// outcome or the step changed the scene, and only when the step itself
    /// reports success and proprioception agrees with it.
    ///
    /// A check that says the scene disagrees is a deviation like any other:
    /// `c_obs` loses what the scene does not show (the flags the step was
    /// to set keep their old values; an object it was to put down has no
    /// known place), and the step goes to recovery. A check that cannot be
    /// answered is an `unconfirmed` event: the step stands on
    /// proprioception.
    fn semantic_check(
        &mut self,
        step: &ssg::PlanStep,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
        outcome: &StepOutcome,
        obs: &mut Observation,
    ) -> Turn {
        if !(self.ex.options.semantic_checks
            && outcome.ok()
            && obs.matches()
            && (changes_scene(node, &self.state) || !obs.unconfirmed.is_empty()))
        {
            return ControlFlow::Continue(());
        }
        self.checks += 1;
        let index = self.index;
        let (holds, explanation) = match self.planner.check(node, expected) {
            Ok(verdict) => verdict,
            Err(AskError::Unrecorded(e)) => return self.recorded(Err(e)),
            Err(AskError::Failed(e)) => {
                self.unconfirmed += 1;
                self.emit(&Event::Unconfirmed {
                    index,
                    node: step.node.to_string(),
                    reason: format!("the semantic check could not be answered: {e}"),
                })?;
                obs.unconfirmed.push(format!("semantic check failed: {e}"));
                return ControlFlow::Continue(());
            }
        };
        self.emit(&Event::SemanticCheck {
            index,
            node: step.node.to_string(),
            holds,
            explanation: explanation.clone(),
        })?;
        if !holds {
            obs.state = unseen(&self.state, &obs.state, expected);
            obs.mismatches.push(format!(
                "semantic check: the scene does not show it: {explanation}"
            ));
        }
        ControlFlow::Continue(())
    }
}

/// `c_obs` after a semantic check that says the scene does not show the
/// step's outcome: flags keep their values from `before`, and objects the
/// step was to put down (placed in `expected` but not in `before`) have no
/// known place.
fn unseen(
    before: &ssg::RobotState,
    observed: &ssg::RobotState,
    expected: &ssg::RobotState,
) -> ssg::RobotState {
    let mut c = observed.clone();
    c.flags.clone_from(&before.flags);
    for (object, region) in &expected.placements {
        if before.placements.get(object) != Some(region) {
            c.placements.remove(object);
        }
    }
    c
}
