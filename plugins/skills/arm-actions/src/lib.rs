//! Action skills for each arm of the embodiment, named after the arm's
//! gripper (`left`, `right`). With several grippers ids start with
//! `<g>-arm-`; with one gripper they read as in the second column.
//!
//! | node | single-gripper id | precondition | delta | what it does |
//! | --- | --- | --- | --- | --- |
//! | `<g>-arm-open-gripper` | `open-gripper` | — | gripper clear | open fully, releasing whatever it held |
//! | `<g>-arm-close-gripper` | `close-gripper` | gripper free | — | close on nothing (to pass a narrow gap, or before a regrasp) |
//! | `<g>-arm-retract-to-home` | `retract-arm-to-home` | — | — | move the arm to its home pose |
//! | `<g>-arm-release-held-object` | `release-held-object` | holding something | gripper clear | lower to the surface, open, confirm the jaws opened, retract |
//! | `<g>-arm-lift` | `lift-arm` | — | — | raise the end effector clear of the surface |
//! | `<g>-arm-move-to-pre-grasp` | `move-arm-to-pre-grasp` | — | — | hover above the work surface, ready to retry a grasp |
//! | `retract-both-arms-to-home` | (only with several arms) | — | — | every arm to home, together |
//!
//! They are outside the semantic planning vocabulary and serve repair:
//! reopen and regrasp, release an unexpected object, retract before
//! navigating.
//!
//! Failures: a motion that does not settle is `timeout`; jaws that stop
//! on something when closing empty are `blocked`, as are jaws that do not
//! open to release; capability errors keep their kind. The arm holds its
//! position on every way out.

use momastage_sdk::prelude::*;

/// Below this width a closed gripper holds nothing, metres.
const EMPTY_WIDTH: f64 = 0.004;
/// Fraction of the maximum joint speed used.
const SPEED: f64 = 0.5;
/// Longest wait for one arm motion, ms.
const MOTION_MS: u32 = 12_000;

/// Joint targets (radians, base to wrist).
mod poses {
    /// Hovering above the work surface.
    pub const PRE_GRASP: [f64; 6] = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0];
    /// End effector raised clear of the surface.
    pub const LIFT: [f64; 6] = [0.0, 1.0, -1.0, 0.0, 0.75, 0.0];
    /// End effector just above the surface, to set an object down.
    pub const PLACE: [f64; 6] = [0.0, 1.2, -0.8, 0.0, 0.6, 0.0];
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Action {
    Open,
    Close,
    Retract,
    Release,
    Lift,
    PreGrasp,
}

#[derive(Default)]
struct ArmActions {
    /// Node id, the arms it moves, the action.
    served: Vec<(String, Vec<String>, Action)>,
}

/// Holds the arm where it is when dropped, whatever way a step ends.
struct HoldOnDrop<'a>(&'a str);

impl Drop for HoldOnDrop<'_> {
    fn drop(&mut self) {
        let _ = arm::halt(self.0);
    }
}

fn settle(g: &str) -> Result<(), Failure> {
    let s = arm::wait(g, MOTION_MS)?;
    if s.moving {
        return Err(Failure::new(
            FailureKind::Timeout,
            format!("the {g} arm is still moving"),
        ));
    }
    Ok(())
}

fn move_to(g: &str, q: &[f64; 6]) -> Result<(), Failure> {
    arm::move_joints(g, q, SPEED)?;
    settle(g)
}

fn width(g: &str, r: &gripper::GripperReading) -> (String, f64, &'static str) {
    (format!("{g}-gripper-width"), r.width, "m")
}

fn run(g: &str, action: Action) -> Outcome {
    let _hold = HoldOnDrop(g);
    match action {
        Action::Open => {
            let r = gripper::open(g, 4_000)?;
            let (n, v, u) = width(g, &r);
            Ok(Success::new(format!("{g} gripper open")).observed(n, v, u))
        }
        Action::Close => {
            let r = gripper::close(g, 10.0, 4_000)?;
            let (n, v, u) = width(g, &r);
            if r.width > EMPTY_WIDTH {
                return Err(Failure::new(
                    FailureKind::Blocked,
                    format!(
                        "{g} gripper stopped at {:.3} m: something is between the fingers",
                        r.width
                    ),
                )
                .observed(n, v, u)
                .observed(format!("{g}-gripper-effort"), r.effort, "N"));
            }
            Ok(Success::new(format!("{g} gripper closed")).observed(n, v, u))
        }
        Action::Retract => {
            arm::move_home(g, SPEED)?;
            settle(g)?;
            Ok(Success::new(format!("{g} arm at home")))
        }
        Action::Release => {
            move_to(g, &poses::PLACE)?;
            let r = gripper::open(g, 4_000)?;
            let (n, v, u) = width(g, &r);
            if r.width < r.max_width * 0.9 {
                return Err(Failure::new(
                    FailureKind::Blocked,
                    format!("the {g} gripper did not open ({:.3} m)", r.width),
                )
                .observed(n, v, u));
            }
            move_to(g, &poses::PRE_GRASP)?;
            arm::move_home(g, SPEED)?;
            settle(g)?;
            Ok(Success::new(format!("the {g} gripper let go")).observed(n, v, u))
        }
        Action::Lift => {
            move_to(g, &poses::LIFT)?;
            Ok(Success::new(format!("{g} arm lifted")))
        }
        Action::PreGrasp => {
            move_to(g, &poses::PRE_GRASP)?;
            Ok(Success::new(format!("{g} arm at the pre-grasp pose")))
        }
    }
}

impl Skill for ArmActions {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        self.served.clear();
        let several = scene.grippers.len() > 1;
        let mut nodes = Vec::new();
        for g in &scene.grippers {
            let id = |multi: &str, single: &str| {
                if several {
                    format!("{g}-arm-{multi}")
                } else {
                    single.to_owned()
                }
            };
            let table = [
                (id("open-gripper", "open-gripper"), Action::Open),
                (id("close-gripper", "close-gripper"), Action::Close),
                (
                    id("retract-to-home", "retract-arm-to-home"),
                    Action::Retract,
                ),
                (
                    id("release-held-object", "release-held-object"),
                    Action::Release,
                ),
                (id("lift", "lift-arm"), Action::Lift),
                (
                    id("move-to-pre-grasp", "move-arm-to-pre-grasp"),
                    Action::PreGrasp,
                ),
            ];
            for (id, action) in table {
                let b = match action {
                    Action::Open => node::action(
                        &id,
                        format!("open the {g} gripper fully, releasing whatever it holds"),
                    )
                    .clears(g)
                    .budget_ms(5_000),
                    Action::Close => node::action(&id, format!("close the empty {g} gripper"))
                        .gripper_free(g)
                        .budget_ms(5_000),
                    Action::Retract => {
                        node::action(&id, format!("retract the {g} arm to its home pose"))
                            .budget_ms(15_000)
                    }
                    Action::Release => node::action(
                        &id,
                        format!("set down whatever the {g} gripper holds and retract"),
                    )
                    .gripper_holding_any(g)
                    .clears(g)
                    .budget_ms(30_000),
                    Action::Lift => node::action(
                        &id,
                        format!("raise the {g} end effector clear of the surface"),
                    )
                    .budget_ms(15_000),
                    Action::PreGrasp => {
                        node::action(&id, format!("hover the {g} arm above the work surface"))
                            .budget_ms(15_000)
                    }
                };
                nodes.push(b.build());
                self.served.push((id, vec![g.clone()], action));
            }
        }
        if several {
            let id = "retract-both-arms-to-home".to_owned();
            nodes.push(
                node::action(&id, "retract every arm to its home pose together")
                    .budget_ms(15_000)
                    .build(),
            );
            self.served
                .push((id, scene.grippers.clone(), Action::Retract));
        }
        Ok(nodes)
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let Some((_, arms, action)) = self
            .served
            .iter()
            .find(|(id, ..)| id == node.as_str())
            .cloned()
        else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not an arm action"),
            ));
        };
        if let [g] = arms.as_slice() {
            return run(g, action);
        }
        // Several arms: start every motion, then wait for each.
        let holds: Vec<HoldOnDrop<'_>> = arms.iter().map(|g| HoldOnDrop(g)).collect();
        for g in &arms {
            arm::move_home(g, SPEED)?;
        }
        for g in &arms {
            settle(g)?;
        }
        drop(holds);
        Ok(Success::new(format!("{} arms at home", arms.len())))
    }
}

momastage_sdk::export_skill!(ArmActions);
