//! The smallest useful skill: one node whose `execute` reads the left
//! gripper once. A well-behaved neighbour for the hostile programs, and
//! the component of the instantiate-and-execute benchmark.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct OneCall;

impl Skill for OneCall {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("read-left-gripper", "read the left gripper once")
                .budget_ms(1_000)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        let r = gripper::state("left")?;
        Ok(Success::new("read").observed("left-gripper-width", r.width, "m"))
    }
}

momastage_sdk::export_skill!(OneCall);
