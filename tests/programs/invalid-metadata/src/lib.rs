//! A skill whose metadata the host must refuse: two nodes share an id, and
//! one node's delta puts an object into a gripper its own precondition
//! requires to be holding something already.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Invalid;

impl Skill for Invalid {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::semantic("broken-pick", "pick into a full gripper")
                .gripper_holding_any("left")
                .adds("left", "cup")
                .build(),
            node::semantic("broken-pick", "the same id again").build(),
        ])
    }
}

momastage_sdk::export_skill!(Invalid);
