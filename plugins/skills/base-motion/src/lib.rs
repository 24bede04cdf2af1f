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

use momastage_sdk::prelude::*;
use momastage_sdk::types::SkillNode;

/// Controller period.
const PERIOD_MS: u32 = 50;
/// Position tolerance, metres.
const POS_TOL: f64 = 0.05;
/// Heading tolerance, radians.
const YAW_TOL: f64 = 0.05;
/// Speed limits the skill asks for (the driver enforces its own).
const MAX_LINEAR: f64 = 0.5;
const MAX_ANGULAR: f64 = 1.0;
/// Slowest forward speed while driving to a goal, m/s.
const MIN_LINEAR: f64 = 0.08;
/// No progress for this long means blocked.
const STALL_MS: u64 = 3_000;
/// Progress smaller than this does not count, metres or radians.
const STALL_EPS: f64 = 0.01;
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

fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a < -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// Stops the base when dropped, whatever way `execute` ends.
struct StopOnDrop;

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        let _ = base::stop();
    }
}

/// Tracks progress toward a target; `Err(blocked)` after a stall.
struct Progress {
    best: f64,
    since: u64,
}

impl Progress {
    fn new() -> Self {
        Progress {
            best: f64::INFINITY,
            since: clock::now_ms(),
        }
    }

    fn update(&mut self, remaining: f64) -> Result<(), Failure> {
        let now = clock::now_ms();
        if remaining < self.best - STALL_EPS {
            self.best = remaining;
            self.since = now;
            Ok(())
        } else if now.saturating_sub(self.since) > STALL_MS {
            Err(Failure::new(
                FailureKind::Blocked,
                format!(
                    "no progress for {} s, {remaining:.2} from the target",
                    STALL_MS / 1000
                ),
            ))
        } else {
            Ok(())
        }
    }
}

fn drive_to(goal: &base::Pose2d) -> Result<base::OdometryReading, Failure> {
    let _stop = StopOnDrop;
    let mut progress = Progress::new();
    // Once in position only the heading is corrected: turning on the spot
    // moves the odometry centre a little, and chasing that would oscillate
    // at the tolerance's edge.
    let mut in_position = false;
    loop {
        let odom = base::odometry()?;
        let p = &odom.pose;
        let (dx, dy) = (goal.x - p.x, goal.y - p.y);
        let dist = dx.hypot(dy);
        let was_in_position = in_position;
        if dist <= POS_TOL {
            in_position = true;
        } else if dist > 3.0 * POS_TOL {
            in_position = false;
        }
        if in_position != was_in_position {
            // Each phase measures progress in its own terms: the heading
            // error left after a long drive can be larger than the last
            // distance error, and must not count as a stall while it
            // shrinks.
            progress = Progress::new();
        }
        let (linear, angular, remaining) = if in_position {
            let yaw = wrap(goal.theta - p.theta);
            if yaw.abs() <= YAW_TOL {
                base::stop()?;
                return Ok(odom);
            }
            (0.0, (2.0 * yaw).clamp(-MAX_ANGULAR, MAX_ANGULAR), yaw.abs())
        } else {
            let bearing = wrap(dy.atan2(dx) - p.theta);
            // Turn in place when off the bearing, then drive: driving while
            // turning hard orbits a goal that lies inside the turn.
            let linear = if bearing.abs() > 0.3 {
                0.0
            } else {
                (0.8 * dist).clamp(MIN_LINEAR, MAX_LINEAR) * bearing.cos()
            };
            (
                linear,
                (2.0 * bearing).clamp(-MAX_ANGULAR, MAX_ANGULAR),
                dist + bearing.abs(),
            )
        };
        progress.update(remaining)?;
        base::set_velocity(linear, angular)?;
        clock::sleep(PERIOD_MS)?;
    }
}

fn turn(angle: f64) -> Result<base::OdometryReading, Failure> {
    let _stop = StopOnDrop;
    let start = base::odometry()?.pose.theta;
    let mut progress = Progress::new();
    loop {
        let odom = base::odometry()?;
        let turned = wrap(odom.pose.theta - start);
        let left = angle - turned;
        if left.abs() <= YAW_TOL {
            base::stop()?;
            return Ok(odom);
        }
        progress.update(left.abs())?;
        base::set_velocity(0.0, (2.0 * left).clamp(-0.6, 0.6))?;
        clock::sleep(PERIOD_MS)?;
    }
}

fn straight(distance: f64) -> Result<base::OdometryReading, Failure> {
    let _stop = StopOnDrop;
    let start = base::odometry()?.pose;
    let mut progress = Progress::new();
    loop {
        let odom = base::odometry()?;
        let done = (odom.pose.x - start.x).hypot(odom.pose.y - start.y);
        let left = distance.abs() - done;
        if left <= POS_TOL / 2.0 {
            base::stop()?;
            return Ok(odom);
        }
        progress.update(left)?;
        let speed = (0.8 * left).clamp(0.05, 0.2).copysign(distance);
        base::set_velocity(speed, 0.0)?;
        clock::sleep(PERIOD_MS)?;
    }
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
    let odom = drive_to(&goal)?;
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
                let odom = turn(a)?;
                report(format!("turned {:.0} degrees", a.to_degrees()), &odom)
            }
            Motion::Straight(d) => {
                let odom = straight(d)?;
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
