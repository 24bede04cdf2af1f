//! Version one of a skill that says which version it is, for the
//! hot-reload tests (version two serves the same node and one more).

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Versioned;

impl Skill for Versioned {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("report-version", "say which version serves this node")
                .budget_ms(1_000)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        Ok(Success::new("version 1"))
    }
}

momastage_sdk::export_skill!(Versioned);
