//! A skill whose `describe` never returns: the host must give up on it at
//! the describe deadline, name the file, and load the others.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Spin;

impl Skill for Spin {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        let mut n: u64 = 0;
        loop {
            n = std::hint::black_box(n.wrapping_add(1));
        }
    }
}

momastage_sdk::export_skill!(Spin);
