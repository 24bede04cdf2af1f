//! Version two of the skill of `versioned-one`: the same node answers
//! differently, and a second node appears.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Versioned;

impl Skill for Versioned {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("report-version", "say which version serves this node")
                .budget_ms(1_000)
                .build(),
            node::action("report-version-twice", "a node only version two has")
                .budget_ms(1_000)
                .build(),
        ])
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        Ok(Success::new(if node.as_str() == "report-version" {
            "version 2"
        } else {
            "version 2, twice"
        }))
    }
}

momastage_sdk::export_skill!(Versioned);
