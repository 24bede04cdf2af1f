//! Base motion on odometry, with the base and clock capabilities only.
//!
//! # Nodes
//!
//! Recovery actions, served in every scene with regions:
//!
//! | node | precondition | delta | motion |
//! | --- | --- | --- | --- |
//! | `rotate-base-in-place-left` / `-right` | — | — | turn 30° on the spot |
//! | `back-off` | — | — | drive 0.3 m backwards |
//! | `creep-forward` | — | — | drive 0.15 m forwards |
//! | `return-to-<region>` | — | `MOVE(* -> region)` | drive to the region's goal pose from wherever the robot is |
//!
//! The small motions keep the robot in its region (they exist to free a
//! blocked arm or base and to change the view), so they declare no delta.
//!
//! Semantic navigation, when the scene's setting `navigation` for this
//! plugin asks for it (the route-based `navigate-from-<a>-to-<b>` nodes of
//! the `navigate` plugin serve per-object scenes):
//!
//! | `navigation` | node | precondition | delta |
//! | --- | --- | --- | --- |
//! | `agnostic` | `navigate` (region parameter `to`) | — | `MOVE(* -> $to)` |
//! | `per-region` | `navigate-to-<region>` | — | `MOVE(* -> region)` |
//! | `none` (default) | — | | |
//!
//! # Execution and failures
//!
//! The velocity is re-sent every 50 ms and the base is stopped on every way
//! out. Driving to a goal turns toward it, drives with a proportional
//! controller and, once in position, turns to the goal heading. No progress for 3 s
//! within a phase (the distance while driving, the heading error while
//! turning to the goal heading) is `blocked`; the time budget running out is
//! `timeout`; a tripped bumper or e-stop reported by the base keeps its
//! capability kind.

use momastage_sdk::drive;
use momastage_sdk::prelude::*;
use momastage_sdk::types::SkillNode;

/// The in-place turn of the rotate actions, radians (30°).
const TURN: f64 = std::f64::consts::FRAC_PI_6;
/// How far `back-off` reverses and `creep-forward` advances, metres.
const BACK_OFF: f64 = 0.3;
const CREEP: f64 = 0.15;

#[derive(Debug, Clone, PartialEq)]
enum Motion {
    Turn(f64),
    Straight(f64),
    /// To the goal of this region.
    Region(String),
    /// To the goal of the region in the `to` argument.
    RegionArg,
}

#[derive(Default)]
struct BaseMotion {
    served: Vec<(String, Motion)>,
    regions: Vec<String>,
}

fn report(message: String, odom: &base::OdometryReading) -> Outcome {
    Ok(Success::new(message)
        .observed("base-x", odom.pose.x, "m")
        .observed("base-y", odom.pose.y, "m")
        .observed("base-theta", odom.pose.theta, "rad"))
}

fn go_to_region(region: &str) -> Outcome {
    let goal = base::region_goal(region)?;
    log::info(&format!(
        "driving to the {region} goal ({:.2}, {:.2})",
        goal.x, goal.y
    ));
    let odom = drive::to_pose(&goal)?;
    report(
        format!("arrived at the {}", region.replace('-', " ")),
        &odom,
    )
}

impl Skill for BaseMotion {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        self.served.clear();
        self.regions = scene.regions.iter().map(|r| r.name.clone()).collect();
        if self.regions.is_empty() {
            return Ok(Vec::new());
        }
        let mut nodes = Vec::new();
        let navigation = scene
            .settings
            .iter()
            .find(|s| s.key == "navigation")
            .map_or("none", |s| s.value.as_str());
        match navigation {
            "agnostic" => {
                nodes.push(
                    node::semantic("navigate", "drive the base to the given region")
                        .region_param("to")
                        .moves_to(node::param("to"))
                        .budget_ms(60_000)
                        .build(),
                );
                self.served.push(("navigate".to_owned(), Motion::RegionArg));
            }
            "per-region" => {
                for r in &self.regions {
                    let id = format!("navigate-to-{r}");
                    nodes.push(
                        node::semantic(
                            &id,
                            format!("drive the base to the {}", r.replace('-', " ")),
                        )
                        .moves_to(r)
                        .budget_ms(60_000)
                        .build(),
                    );
                    self.served.push((id, Motion::Region(r.clone())));
                }
            }
            "none" => {}
            other => {
                return Err(format!(
                    "navigation: {other:?} is not agnostic, per-region or none"
                ));
            }
        }
        for (id, what, motion, budget) in [
            (
                "rotate-base-in-place-left",
                "turn the base 30 degrees left on the spot",
                Motion::Turn(TURN),
                8_000,
            ),
            (
                "rotate-base-in-place-right",
                "turn the base 30 degrees right on the spot",
                Motion::Turn(-TURN),
                8_000,
            ),
            (
                "back-off",
                "drive the base 0.3 m straight back",
                Motion::Straight(-BACK_OFF),
                8_000,
            ),
            (
                "creep-forward",
                "drive the base 0.15 m straight ahead",
                Motion::Straight(CREEP),
                6_000,
            ),
        ] {
            nodes.push(node::action(id, what).budget_ms(budget).build());
            self.served.push((id.to_owned(), motion));
        }
        for r in &self.regions {
            let id = format!("return-to-{r}");
            nodes.push(
                node::action(
                    &id,
                    format!(
                        "drive back to the {} from wherever the base is",
                        r.replace('-', " ")
                    ),
                )
                .moves_to(r)
                .budget_ms(60_000)
                .build(),
            );
            self.served.push((id, Motion::Region(r.clone())));
        }
        Ok(nodes)
    }

    fn execute(&mut self, node: &SkillId, args: &Args) -> Outcome {
        let Some((_, motion)) = self
            .served
            .iter()
            .find(|(id, _)| id == node.as_str())
            .cloned()
        else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not served by base-motion"),
            ));
        };
        match motion {
            Motion::Turn(a) => {
                let odom = drive::turn(a)?;
                report(format!("turned {:.0} degrees", a.to_degrees()), &odom)
            }
            Motion::Straight(d) => {
                let odom = drive::straight(d)?;
                report(format!("moved {d:.2} m"), &odom)
            }
            Motion::Region(r) => go_to_region(&r),
            Motion::RegionArg => {
                let to = args.require("to")?;
                if !self.regions.iter().any(|r| r == to) {
                    return Err(Failure::new(
                        FailureKind::Other,
                        format!("{to} is not a region of the scene"),
                    ));
                }
                go_to_region(to)
            }
        }
    }
}

momastage_sdk::export_skill!(BaseMotion);
