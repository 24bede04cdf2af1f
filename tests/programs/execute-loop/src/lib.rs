//! A skill whose `execute` computes forever without calling the host.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Spin;

impl Skill for Spin {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("spin-forever", "compute without end")
                .budget_ms(200)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        let mut n: u64 = 0;
        loop {
            n = std::hint::black_box(n.wrapping_add(1));
        }
    }
}

momastage_sdk::export_skill!(Spin);
