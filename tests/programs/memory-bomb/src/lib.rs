//! A skill whose `execute` allocates (and touches) a mebibyte at a time
//! until the host's memory limit stops it.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Bomb;

impl Skill for Bomb {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("eat-memory", "allocate without end")
                .budget_ms(10_000)
                .build(),
        ])
    }

    fn execute(&mut self, _node: &SkillId, _args: &Args) -> Outcome {
        let mut hoard: Vec<Vec<u8>> = Vec::new();
        loop {
            hoard.push(std::hint::black_box(vec![1u8; 1 << 20]));
            if std::hint::black_box(hoard.len()) == usize::MAX {
                break;
            }
        }
        Ok(Success::new(format!("held {} MiB", hoard.len())))
    }
}

momastage_sdk::export_skill!(Bomb);
