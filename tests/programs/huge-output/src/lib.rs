//! A skill whose `execute` returns more than the host takes: a 16 MiB
//! message, or 200 000 measurements.

use momastage_sdk::prelude::*;
use momastage_sdk::types::Measurement;

#[derive(Default)]
struct Huge;

impl Skill for Huge {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("huge-message", "return a 16 MiB message")
                .budget_ms(10_000)
                .build(),
            node::action("huge-list", "return 200000 measurements")
                .budget_ms(10_000)
                .build(),
        ])
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        if node.as_str() == "huge-message" {
            return Ok(Success::new("x".repeat(16 << 20)));
        }
        let mut s = Success::new("many");
        s.observed = (0..200_000)
            .map(|i| Measurement {
                name: String::new(),
                value: f64::from(i),
                unit: String::new(),
            })
            .collect();
        Ok(s)
    }
}

momastage_sdk::export_skill!(Huge);
