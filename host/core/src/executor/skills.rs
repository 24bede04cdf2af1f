//! What the executor runs steps through.
//!
//! The executor needs four things of the skill components: run a node,
//! say which plugin serves it, say whether the run was cancelled, and swap
//! in a reloaded plugin set between steps. Asking for exactly these (rather
//! than the runtime's concrete runner) keeps the closed loop independent of
//! wasmtime, so it can be driven by scripted outcomes in tests.

use std::sync::atomic::Ordering;

use momastage_runtime::reload::Update;
use momastage_runtime::skills::{SkillRunner, StepOutcome};
use momastage_ssg as ssg;

/// The skills a run executes: the loaded skill components, or a stand-in.
pub trait Skills {
    /// Execute `node` with `args` under the node's budget; the robot is
    /// left safe afterwards, however the call ended.
    fn execute(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome;

    /// The plugin serving `node`, if any.
    fn plugin_of(&self, node: &str) -> Option<&str>;

    /// Whether the run has been cancelled (checked before every step).
    fn cancelled(&self) -> bool;

    /// Swap in a reloaded plugin set between steps.
    ///
    /// # Errors
    /// Why the new set could not be taken; the old one keeps serving.
    fn apply(&mut self, update: &Update) -> Result<(), String>;
}

impl Skills for SkillRunner<'_> {
    fn execute(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome {
        SkillRunner::execute(self, node, args)
    }

    fn plugin_of(&self, node: &str) -> Option<&str> {
        SkillRunner::plugin_of(self, node)
    }

    fn cancelled(&self) -> bool {
        self.cancel_flag().load(Ordering::SeqCst)
    }

    fn apply(&mut self, update: &Update) -> Result<(), String> {
        SkillRunner::apply(self, update).map_err(|e| format!("{e:#}"))
    }
}
