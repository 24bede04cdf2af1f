//! A skill whose `describe` sleeps (a WASI sleep, as `std::thread::sleep`
//! makes) for an hour, or for the `sleep-ms` setting when the scene gives
//! one. The host must not wait past its describe deadline.

use std::time::Duration;

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Slow;

impl Skill for Slow {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        let ms = scene
            .settings
            .iter()
            .find(|s| s.key == "sleep-ms")
            .and_then(|s| s.value.parse().ok())
            .unwrap_or(3_600_000);
        std::thread::sleep(Duration::from_millis(ms));
        Ok(vec![
            node::action("slow-nap", "a node served after a slow describe").build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        Ok(Success::new("awake"))
    }
}

momastage_sdk::export_skill!(Slow);
