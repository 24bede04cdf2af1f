//! A skill whose `execute` traps: a Rust panic, or a raw `unreachable`.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Trap;

impl Skill for Trap {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("trap-panic", "panic").budget_ms(1_000).build(),
            node::action("trap-unreachable", "execute an unreachable instruction")
                .budget_ms(1_000)
                .build(),
        ])
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        if node.as_str() == "trap-panic" {
            panic!("deliberate panic in {node}");
        }
        core::arch::wasm32::unreachable()
    }
}

momastage_sdk::export_skill!(Trap);
