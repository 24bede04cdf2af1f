//! Semantic skills that open and close the scene's receptacles.
//!
//! Receptacles come from the scene facts every plugin receives:
//! `receptacle.<name> = "<region> <reach-region> <flag>"`. For each one and
//! each gripper (ids start with `<gripper>-arm-` when the embodiment has
//! several grippers):
//!
//! | node | precondition | delta |
//! | --- | --- | --- |
//! | `open-<r>` | `at(region), free(g), unset(flag)` | `set(flag)` |
//! | `close-<r>` | `at(region), free(g), set(flag)` | `unset(flag)` |
//!
//! Setting `arms = "left"` for this plugin restricts the arms that serve
//! them (default: every gripper).
//!
//! Execution hooks the handle with the partly closed gripper and sweeps it
//! along the door's or drawer's arc with joint targets, then lets go and
//! retracts to home; only arm and gripper capabilities are used. There is
//! no sensor on the receptacle, so success means the sweep completed: a
//! refused motion is `blocked` (stuck or out of reach), a tripped collision
//! protection `force-limit`, a motion that does not settle `timeout`. A
//! gripper that still holds an object refuses with `blocked`. The arm holds
//! its position on every way out.

use momastage_sdk::prelude::*;
use momastage_sdk::types::{CapabilityError, SkillNode};

/// Fraction of the maximum joint speed used.
const SPEED: f64 = 0.4;
/// Longest wait for one arm motion, ms.
const MOTION_MS: u32 = 8_000;
/// Longest wait for the jaws, ms.
const JAW_MS: u32 = 4_000;
/// Jaws closer than this hold nothing, metres.
const EMPTY_WIDTH: f64 = 0.004;
/// Less gripping force than this is no grasp, N.
const MIN_GRIP_EFFORT: f64 = 0.3;
/// The jaw opening that hooks a handle, metres.
const HOOK_WIDTH: f64 = 0.01;
/// Force used on the handle, N.
const HOOK_EFFORT: f64 = 1.0;

/// Joint targets (radians) of the sweep.
mod poses {
    /// In front of the handle.
    pub const HANDLE_PRE: [f64; 6] = [0.0, 0.8, -0.6, 0.0, 0.3, 0.0];
    /// Jaws around the handle.
    pub const HANDLE: [f64; 6] = [0.0, 1.1, -0.5, 0.0, 0.2, 0.0];
    /// Opening: the handle pulled along the arc.
    pub const OPEN_SWEEP: [[f64; 6]; 2] = [
        [0.3, 0.9, -0.6, 0.0, 0.2, 0.0],
        [0.6, 0.6, -0.7, 0.0, 0.3, 0.0],
    ];
    /// Closing: the handle pushed back along the arc.
    pub const CLOSE_SWEEP: [[f64; 6]; 2] = [
        [0.3, 0.9, -0.6, 0.0, 0.2, 0.0],
        [0.0, 1.1, -0.5, 0.0, 0.2, 0.0],
    ];
}

#[derive(Debug, Clone)]
struct Served {
    id: String,
    gripper: String,
    receptacle: String,
    open: bool,
}

#[derive(Default)]
struct Receptacles {
    served: Vec<Served>,
}

/// Holds the arm where it is when dropped, whatever way a step ends.
struct HoldOnDrop<'a>(&'a str);

impl Drop for HoldOnDrop<'_> {
    fn drop(&mut self) {
        let _ = arm::halt(self.0);
    }
}

fn move_to(arm_name: &str, q: &[f64; 6]) -> Result<(), Failure> {
    arm::move_joints(arm_name, q, SPEED).map_err(blocked_if_refused)?;
    let s = arm::wait(arm_name, MOTION_MS)?;
    if s.moving {
        return Err(Failure::new(
            FailureKind::Timeout,
            format!(
                "the {arm_name} arm did not settle within {} s",
                MOTION_MS / 1000
            ),
        ));
    }
    Ok(())
}

fn blocked_if_refused(e: CapabilityError) -> Failure {
    match e {
        CapabilityError::Refused(m) => Failure::new(
            FailureKind::Blocked,
            format!("the handle cannot be reached: {m}"),
        ),
        other => other.into(),
    }
}

fn sweep(g: &str, receptacle: &str, open: bool) -> Outcome {
    let _hold = HoldOnDrop(g);
    let before = gripper::state(g)?;
    if before.width > EMPTY_WIDTH && before.effort >= MIN_GRIP_EFFORT {
        return Err(Failure::new(
            FailureKind::Blocked,
            format!("the {g} gripper holds something; it needs a free hand"),
        )
        .observed(format!("{g}-gripper-width"), before.width, "m"));
    }
    gripper::open(g, JAW_MS)?;
    move_to(g, &poses::HANDLE_PRE)?;
    move_to(g, &poses::HANDLE)?;
    gripper::command(g, HOOK_WIDTH, HOOK_EFFORT)?;
    gripper::wait(g, JAW_MS)?;
    let path = if open {
        &poses::OPEN_SWEEP
    } else {
        &poses::CLOSE_SWEEP
    };
    for q in path {
        move_to(g, q)?;
    }
    gripper::open(g, JAW_MS)?;
    move_to(g, &poses::HANDLE_PRE)?;
    arm::move_home(g, SPEED)?;
    arm::wait(g, MOTION_MS)?;
    let what = receptacle.replace('-', " ");
    Ok(Success::new(if open {
        format!("opened the {what}")
    } else {
        format!("closed the {what}")
    }))
}

impl Skill for Receptacles {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        self.served.clear();
        let arms: Vec<String> = match scene.settings.iter().find(|s| s.key == "arms") {
            Some(s) => {
                let list: Vec<String> = s
                    .value
                    .split(',')
                    .map(str::trim)
                    .filter(|x| !x.is_empty())
                    .map(str::to_owned)
                    .collect();
                if let Some(bad) = list.iter().find(|a| !scene.grippers.contains(a)) {
                    return Err(format!("arms: {bad} is not a gripper of the embodiment"));
                }
                list
            }
            None => scene.grippers.clone(),
        };
        let several = scene.grippers.len() > 1;
        let mut nodes = Vec::new();
        for s in &scene.settings {
            let Some(name) = s.key.strip_prefix("receptacle.") else {
                continue;
            };
            let parts: Vec<&str> = s.value.split_whitespace().collect();
            let [region, _reach, flag] = parts[..] else {
                return Err(format!(
                    "{}: {:?} is not \"<region> <reach-region> <flag>\"",
                    s.key, s.value
                ));
            };
            let what = name.replace('-', " ");
            for g in &arms {
                let p = if several {
                    format!("{g}-arm-")
                } else {
                    String::new()
                };
                let arm_words = if several {
                    format!(" with the {g} arm")
                } else {
                    String::new()
                };
                for open in [true, false] {
                    let verb = if open { "open" } else { "close" };
                    let id = format!("{p}{verb}-{name}");
                    nodes.push(
                        node::semantic(&id, format!("{verb} the {what}{arm_words}"))
                            .in_region(region)
                            .gripper_free(g)
                            .flag(flag, !open)
                            .sets_flag(flag, open)
                            .budget_ms(40_000)
                            .build(),
                    );
                    self.served.push(Served {
                        id,
                        gripper: g.clone(),
                        receptacle: name.to_owned(),
                        open,
                    });
                }
            }
        }
        Ok(nodes)
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let Some(s) = self.served.iter().find(|s| s.id == node.as_str()).cloned() else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not served by receptacles"),
            ));
        };
        log::info(&format!(
            "{node}: sweeping the {} handle with the {} arm",
            s.receptacle, s.gripper
        ));
        sweep(&s.gripper, &s.receptacle, s.open)
    }
}

momastage_sdk::export_skill!(Receptacles);
