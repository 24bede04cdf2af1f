//! A skill whose `describe` returns far more nodes than a plugin may serve.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Huge;

impl Skill for Huge {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok((0..20_000)
            .map(|i| node::action(format!("node-{i}"), "one of very many").build())
            .collect())
    }
}

momastage_sdk::export_skill!(Huge);
