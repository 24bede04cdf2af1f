//! What the core may see of a simulated world, and what it tells one.
//!
//! On the real robot there is nothing behind this: the monitor reads only
//! proprioception and a semantic check only the cameras. In simulation the
//! world applies each skill's effect when the step ends (its outcome model)
//! and offers a structured observation of the scene to the model's scene
//! checks. The executor and the planner reach it only through this trait,
//! never through a concrete simulator.

use momastage_runtime::caps::Image;
use momastage_ssg as ssg;

/// A world that follows the executor's steps and can be observed.
///
/// Every method has a default that does nothing, so an observer need only
/// implement what it has.
pub trait SceneObserver: Send + Sync {
    /// A step is about to run `node` with `args`.
    fn begin_step(&self, node: &ssg::SkillNode, args: &[ssg::Argument]) {
        let _ = (node, args);
    }

    /// The step begun last ended, successfully or not.
    fn end_step(&self, succeeded: bool) {
        let _ = succeeded;
    }

    /// The scene as structured text (JSON) for a scene check, if there is
    /// one.
    fn observation(&self) -> Option<String> {
        None
    }

    /// The current camera frames for a scene check (none by default).
    fn frames(&self) -> Vec<Image> {
        Vec::new()
    }
}
