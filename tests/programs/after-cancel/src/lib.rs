//! A skill that ignores every error and keeps commanding the base: after
//! the run is cancelled the host must refuse its calls and preempt it.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Stubborn;

impl Skill for Stubborn {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("keep-driving", "drive the base whatever happens")
                .budget_ms(60_000)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        let mut refused = 0u32;
        loop {
            if let Err(e) = base::set_velocity(0.2, 0.0) {
                refused += 1;
                if refused <= 3 {
                    log::warn(&format!("set-velocity refused: {e:?}"));
                }
            }
            let _ = clock::sleep(20);
            if std::hint::black_box(refused) == u32::MAX {
                break;
            }
        }
        Ok(Success::new("never"))
    }
}

momastage_sdk::export_skill!(Stubborn);
