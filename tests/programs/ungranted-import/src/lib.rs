//! A skill that imports the base (and the log). Loaded with a grant of
//! `log` only, or with a manifest that declares only `log`, the host must
//! refuse it, naming the plugin and the base interface.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Mover;

impl Skill for Mover {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("nudge-base", "stop the base")
                .budget_ms(1_000)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        log::info("stopping the base");
        base::stop()?;
        Ok(Success::new("stopped"))
    }
}

momastage_sdk::export_skill!(Mover);
