//! A skill whose `execute` recurses until a stack runs out: the engine's
//! call stack (`recurse`), or the shadow stack Rust keeps in linear memory
//! for frames with addressable locals (`recurse-with-frames`).

use momastage_sdk::prelude::*;

#[derive(Default)]
struct Deep;

/// Recurses through a function pointer the optimiser cannot see through,
/// so the recursion is neither a loop nor a tail call; the frames live on
/// the engine's stack.
fn descend(depth: u64) -> u64 {
    if depth == u64::MAX {
        return 0;
    }
    let next: fn(u64) -> u64 = std::hint::black_box(descend);
    next(depth + 1) ^ depth.rotate_left(7)
}

/// Recurses with a buffer per frame in linear memory.
fn descend_with_frames(depth: u64) -> u64 {
    let frame = std::hint::black_box([depth; 64]);
    if std::hint::black_box(depth) == u64::MAX {
        return frame[0];
    }
    descend_with_frames(depth + 1).wrapping_add(frame[63])
}

impl Skill for Deep {
    fn describe(&mut self, _scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        Ok(vec![
            node::action("recurse", "recurse without end")
                .budget_ms(10_000)
                .build(),
            node::action(
                "recurse-with-frames",
                "recurse without end, with large frames",
            )
            .budget_ms(10_000)
            .build(),
        ])
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let depth = if node.as_str() == "recurse" {
            descend(0)
        } else {
            descend_with_frames(0)
        };
        Ok(Success::new(format!("depth {depth}")))
    }
}

momastage_sdk::export_skill!(Deep);
