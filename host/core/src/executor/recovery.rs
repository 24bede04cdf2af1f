//! Deviations and replanning.
//!
//! A run replans in four situations: a step deviated (a failed skill — TLE,
//! PTF, a missed grasp — or an observed state that differs from the
//! expected one), a step's precondition does not hold in the observed
//! state, the plan ran out with goals unmet, and a reload left the rest of
//! the plan unverifiable. They all end in [`Running::replan`], so every
//! replan is planned from the observed state after the completed steps,
//! verified, announced with `Replanned`, counted once, and fails the same
//! way: the run ends unrecoverable, naming the situation. A deviation is
//! counted against the recovery budget wherever it is found; the open-loop
//! methods end their run at the first one.

use std::ops::ControlFlow;

use momastage_runtime::skills::{FailureKind, StepOutcome};
use momastage_ssg as ssg;

use super::run::{Running, Turn, step_text};
use super::{Event, RunEnd};
use crate::events::TerminalCause;
use crate::monitor::{self, Observation};

impl Running<'_, '_> {
    /// Announce and count a deviation of `node`; end the run when the
    /// method does not recover (`no_recovery` says how) or the recovery
    /// budget is spent.
    fn deviate(
        &mut self,
        node: &ssg::SkillId,
        failure: Option<FailureKind>,
        cause: Option<TerminalCause>,
        mismatches: Vec<String>,
        no_recovery: impl FnOnce() -> String,
    ) -> Turn {
        self.emit(&Event::Deviation {
            index: self.index,
            node: node.to_string(),
            failure,
            mismatches,
        })?;
        self.deviations += 1;
        self.cause = cause;
        if !self.ex.options.recover {
            return ControlFlow::Break(RunEnd::Failed(no_recovery()));
        }
        if self.deviations > self.ex.options.max_recoveries {
            return ControlFlow::Break(RunEnd::GaveUp(format!(
                "{} deviations, more than the {} allowed",
                self.deviations, self.ex.options.max_recoveries
            )));
        }
        ControlFlow::Continue(())
    }

    /// The next step's precondition does not hold in the observed state
    /// (a preceding step did not leave what the plan assumed): a deviation,
    /// replanned from the state as it is.
    pub(super) fn refused(&mut self, step: &ssg::PlanStep, rej: &ssg::Rejection) -> Turn {
        let number = self.index + 1;
        self.deviate(
            &step.node,
            None,
            Some(TerminalCause::Ptf),
            vec![rej.to_string()],
            || {
                let lead = format!("step 1 {}: ", step.node);
                let why: Vec<&str> = rej
                    .conflicts
                    .iter()
                    .map(|c| c.message.strip_prefix(&lead).unwrap_or(&c.message))
                    .collect();
                format!(
                    "step {number} {} refused, its precondition does not hold: {}",
                    step.node,
                    why.join("; ")
                )
            },
        )?;
        let context = format!("step {number} {} refused", step.node);
        self.replan(self.state.clone(), Vec::new(), &context)
    }

    /// The next step names no node of the graph: a skill an unverified
    /// plan made up, or one a reload took away. A deviation that nothing
    /// recovers; the run ends at this step, nothing having moved for it.
    pub(super) fn unknown_skill(&mut self, step: &ssg::PlanStep) -> Turn {
        let number = self.index + 1;
        let why = format!(
            "step {number} {}: the graph has no such skill (the plan names an unknown skill, or a \
             reload removed it)",
            step.node
        );
        self.emit(&Event::Deviation {
            index: self.index,
            node: step.node.to_string(),
            failure: None,
            mismatches: vec![why.clone()],
        })?;
        self.deviations += 1;
        self.cause = None;
        ControlFlow::Break(if self.ex.options.recover {
            RunEnd::Unrecoverable(why)
        } else {
            RunEnd::Failed(why)
        })
    }

    /// Nothing left to run: the run succeeded if every goal holds,
    /// otherwise the rest is planned.
    pub(super) fn plan_ran_out(&mut self) -> Turn {
        if self.goals_hold(&self.state) {
            return ControlFlow::Break(RunEnd::Succeeded);
        }
        if !self.ex.options.recover {
            return ControlFlow::Break(RunEnd::Failed(
                "the plan ended with goals unmet".to_owned(),
            ));
        }
        self.replan(
            self.state.clone(),
            Vec::new(),
            "the plan ended with goals unmet",
        )
    }

    /// A step that ran deviated. Keep the rest if it still verifies from
    /// what was observed (a retry of this step); otherwise splice in the
    /// recovery prefix for the failure and replan from the state after it.
    pub(super) fn recover(
        &mut self,
        step: &ssg::PlanStep,
        node: &ssg::SkillNode,
        outcome: &StepOutcome,
        obs: Observation,
    ) -> Turn {
        let index = self.index;
        let mismatches = if obs.mismatches.is_empty() {
            vec![format!(
                "{} failed ({}): {}",
                step.node,
                outcome.failure.map_or("?", FailureKind::as_str),
                outcome.message
            )]
        } else {
            obs.mismatches.clone()
        };
        // A device that gave no feedback is outside the taxonomy: nothing
        // says the skill failed.
        let cause = match outcome.failure {
            Some(FailureKind::ForceLimit) => Some(TerminalCause::Fle),
            _ if outcome.ok() && !obs.no_feedback.is_empty() => None,
            _ => Some(TerminalCause::Tle),
        };
        self.deviate(&step.node, outcome.failure, cause, mismatches, || {
            format!(
                "step {index} {} deviated and the method does not recover",
                step.node
            )
        })?;
        if !obs.no_feedback.is_empty() {
            // Nothing was observed: replanning from a guess could move the
            // robot on a state nobody saw.
            return ControlFlow::Break(RunEnd::Unrecoverable(format!(
                "step {index} {}: no feedback from the {}: the outcome cannot be observed",
                step.node,
                obs.no_feedback.join(", ")
            )));
        }
        let prefix = self.recovery_prefix(node, outcome.failure, &obs);
        let observed = obs.state;
        if prefix.is_empty() {
            let mut rest = vec![step.clone()];
            rest.extend(self.remaining.iter().cloned());
            if self
                .ex
                .graph
                .verify_with(&observed, &rest, &self.verify_after())
                .is_ok()
            {
                self.emit(&Event::Retry {
                    index,
                    reason: "the remaining plan still verifies from the observed state".into(),
                })?;
                self.state = observed;
                self.remaining = rest;
                return ControlFlow::Continue(());
            }
        }
        self.replan(observed, prefix, &format!("step {index} {}", step.node))
    }

    /// The one way a run replans: from `base` (the observed state, after
    /// the completed steps) through the action-skill `prefix`, ask for a
    /// plan toward the goals, verify prefix and plan together from `base`,
    /// and run them next. `context` names the situation in the reason the
    /// run ends with when no corrective sequence is found.
    pub(super) fn replan(
        &mut self,
        base: ssg::RobotState,
        prefix: Vec<ssg::PlanStep>,
        context: &str,
    ) -> Turn {
        let unrecoverable = |why: String| ControlFlow::Break(RunEnd::Unrecoverable(why));
        let from = if prefix.is_empty() {
            base.clone()
        } else {
            match self.ex.graph.verify_with(
                &base,
                &prefix,
                &ssg::VerifyOptions::default().allow_moving_actions(),
            ) {
                Ok(v) => v.final_state,
                Err(_) => {
                    return unrecoverable(format!(
                        "{context}: no recovery verifies from the observed state"
                    ));
                }
            }
        };
        // Without a prefix the replan continues the chain of completed
        // steps: its first semantic step must follow the last completed one
        // by an edge. A recovery prefix restarts the chain from what was
        // observed (the paper's c_obs as the new initial state): the
        // corrective plan is judged from the state after the prefix, with
        // no edge into it; within it, edges hold as everywhere.
        let after = if prefix.is_empty() {
            self.last_done.clone()
        } else {
            None
        };
        let plan = match self.planner.replan(&from, self.goals, after.as_ref()) {
            Ok(p) if p.is_empty() && !self.goals_hold(&from) => {
                return unrecoverable(format!(
                    "{context}: no plan from the observed state: the planner proposed no steps \
                     and the goals do not hold"
                ));
            }
            Ok(p) => p,
            Err(super::AskError::Unrecorded(e)) => return self.recorded(Err(e)),
            Err(super::AskError::Failed(e)) => {
                return unrecoverable(format!("{context}: no plan from the observed state: {e}"));
            }
        };
        let mut corrective = prefix;
        let spliced = corrective.len();
        corrective.extend(plan);
        let judged = ssg::VerifyOptions {
            after: after.clone(),
            ..self.verify_after()
        };
        if let Err(rej) = self.ex.graph.verify_with(&base, &corrective, &judged) {
            return unrecoverable(format!(
                "{context}: the corrective plan does not verify: {rej}"
            ));
        }
        self.replans += 1;
        self.emit(&Event::Replanned {
            index: self.index,
            prefix: corrective[..spliced].iter().map(step_text).collect(),
            plan: corrective[spliced..].iter().map(step_text).collect(),
        })?;
        self.state = base;
        self.remaining = corrective;
        ControlFlow::Continue(())
    }

    /// The action skills that reset what a failed step left behind, named
    /// by the graph: for each gripper, the action node that opens it (see
    /// [`opener`]).
    fn recovery_prefix(
        &self,
        node: &ssg::SkillNode,
        failure: Option<FailureKind>,
        obs: &Observation,
    ) -> Vec<ssg::PlanStep> {
        let mut prefix: Vec<ssg::PlanStep> = Vec::new();
        let mut push = |gripper: &str| {
            if let Some(id) = opener(&self.ex.graph, gripper)
                && !prefix.iter().any(|s| s.node == id)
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
                push(gname);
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
                push(&s.gripper);
            }
        }
        prefix
    }
}

/// The action node that opens `gripper`: an action skill without
/// parameters or preconditions beyond the gripper, whose delta clears that
/// gripper and nothing else (no move, no flag, no other gripper) — e.g.
/// `left-arm-open-gripper` on the Cobot Magic, `open-gripper` on a
/// one-armed robot. The first such node in the graph's order.
pub(super) fn opener(graph: &ssg::SkillGraph, gripper: &str) -> Option<ssg::SkillId> {
    graph
        .nodes()
        .iter()
        .find(|n| {
            let d = &n.delta;
            n.kind == ssg::SkillKind::Action
                && n.parameters.is_empty()
                && d.region.is_none()
                && d.flags.is_empty()
                && d.grippers.len() == 1
                && d.grippers[0].gripper.as_str() == gripper
                && d.grippers[0].change == ssg::GripperChange::Clear
        })
        .map(|n| n.id.clone())
}
