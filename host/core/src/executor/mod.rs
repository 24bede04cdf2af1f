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
//!
//! A plan is replanned in four situations — a step deviated, a step's
//! precondition no longer holds in the observed state, the plan ran out
//! with goals unmet, a reload left the rest of the plan unverifiable — and
//! all four go through one path (in `recovery`), so a replan is always
//! verified, announced with [`Event::Replanned`], counted once, and fails
//! the same way. The open-loop methods ([`ExecOptions::recover`] off) never
//! replan: any of the four ends their run as [`RunEnd::Failed`].
//!
//! With [`ExecOptions::telemetry`] and [`ExecOptions::frames`] the loop
//! also records the robot's proprioception and camera frames around each
//! step, as events like any other.
//!
//! The parts: `run` is the loop and one step; `recovery` handles
//! deviations and replanning; `reload` swaps reloaded plugin sets in
//! between steps; [`Skills`] is what steps run through (the skill
//! components' runner, or a fake), so the loop is testable without
//! components or a simulator.

mod recovery;
mod reload;
mod run;
mod skills;
#[cfg(test)]
pub(crate) mod tests;

use momastage_ssg as ssg;

use std::sync::Arc;

use crate::observe::SceneObserver;
use momastage_runtime::reload::ReloadEvent;
use momastage_scene::Scene;

pub use skills::Skills;

pub use crate::events::{Event, EventSink, RunEnd, RunReport, Unrecorded};

/// Why a replan or a scene check gave nothing to act on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AskError {
    /// No plan or verdict could be had; the message says why.
    #[error("{0}")]
    Failed(String),
    /// The attempt could not be recorded, so nothing it returned may be
    /// used.
    #[error(transparent)]
    Unrecorded(#[from] Unrecorded),
}

impl From<String> for AskError {
    fn from(why: String) -> AskError {
        AskError::Failed(why)
    }
}

/// Asks for plans and scene checks (the planner over the adapter).
pub trait Replanner {
    /// A plan from `state` to `goals`, action skills allowed, to run after
    /// node `after` (for the edge check).
    ///
    /// # Errors
    /// Why no plan could be had, or that the attempts could not be
    /// recorded.
    fn replan(
        &mut self,
        state: &ssg::RobotState,
        goals: &[ssg::Goal],
        after: Option<&ssg::SkillId>,
    ) -> Result<Vec<ssg::PlanStep>, AskError>;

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
    fn set_adapter(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> Result<bool, String> {
        let _ = plugin;
        Ok(false)
    }

    /// A semantic check: does the scene show `expected` after `node`?
    /// Returns the verdict and an explanation.
    ///
    /// # Errors
    /// Why the check could not be made, or that it could not be recorded.
    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), AskError>;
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
    /// Record the robot's proprioception as [`Event::Telemetry`] at the
    /// run's start, at each step's start and finish, and at its end. A
    /// session's runs always do; the loop's own tests leave it off.
    pub telemetry: bool,
    /// Record each camera's image as [`Event::Frame`] at the run's start
    /// and after each step.
    pub frames: bool,
}

impl Default for ExecOptions {
    fn default() -> Self {
        ExecOptions {
            max_recoveries: 6,
            recover: true,
            semantic_checks: true,
            telemetry: false,
            frames: false,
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
pub struct Executor<'e> {
    /// What steps run through: the skill components' runner.
    pub runner: &'e mut dyn Skills,
    pub graph: Arc<ssg::SkillGraph>,
    pub scene: &'e Scene,
    pub robot: &'e dyn momastage_runtime::caps::Robot,
    pub world: Option<&'e dyn SceneObserver>,
    pub options: ExecOptions,
    /// Reloaded plugin sets, applied between steps.
    pub reloads: Option<&'e mut dyn Reloads>,
}

impl std::fmt::Debug for Executor<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Executor").finish_non_exhaustive()
    }
}
