//! Semantic navigation skills: `navigate-from-<a>-to-<b>` for each route
//! between scene regions.
//!
//! Routes come from the scene's `routes` setting for this plugin
//! (`"a>b, b>a"`); without it, every ordered pair of regions is a route.
//! Each node requires the robot in `a` and moves it to `b`.
//!
//! Execution drives the base to the region's goal pose on odometry: turn
//! toward the goal, drive with a proportional controller, turn to the goal
//! heading. The velocity is re-sent every 50 ms; the base is stopped on
//! every way out. A robot that stops making progress for 3 s is `blocked`;
//! one that runs out of its time budget reports `timeout`.

use momastage_sdk::prelude::*;
use momastage_sdk::types::CapabilityError;

/// Controller period.
const PERIOD_MS: u32 = 50;
/// Position tolerance, metres.
const POS_TOL: f64 = 0.05;
/// Heading tolerance, radians.
const YAW_TOL: f64 = 0.05;
/// Speed limits the skill asks for (the driver enforces its own).
const MAX_LINEAR: f64 = 0.5;
const MAX_ANGULAR: f64 = 1.0;
/// No progress for this long means blocked.
const STALL_MS: u64 = 3_000;
/// Progress smaller than this does not count, metres or radians.
const STALL_EPS: f64 = 0.01;

#[derive(Default)]
struct Navigate {
    routes: Vec<(String, String)>,
}

fn node_id(from: &str, to: &str) -> String {
    format!("navigate-from-{from}-to-{to}")
}

fn parse_routes(text: &str, regions: &[String]) -> Result<Vec<(String, String)>, String> {
    let mut routes = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((a, b)) = part.split_once('>') else {
            return Err(format!("routes: {part:?} is not of the form from>to"));
        };
        let (a, b) = (a.trim(), b.trim());
        for r in [a, b] {
            if !regions.iter().any(|x| x == r) {
                return Err(format!("routes: {r} is not a region of the scene"));
            }
        }
        if a == b {
            return Err(format!("routes: {part:?} goes nowhere"));
        }
        routes.push((a.to_owned(), b.to_owned()));
    }
    Ok(routes)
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

fn drive_to(goal: base::Pose2d) -> Result<base::OdometryReading, CapabilityError> {
    let _stop = StopOnDrop;
    let mut best = f64::INFINITY;
    let mut last_progress = clock::now_ms();
    loop {
        let odom = base::odometry()?;
        let p = odom.pose;
        let (dx, dy) = (goal.x - p.x, goal.y - p.y);
        let dist = dx.hypot(dy);
        let (linear, angular, remaining) = if dist > POS_TOL {
            let bearing = wrap(dy.atan2(dx) - p.theta);
            // Turn in place first when far off the bearing, then drive.
            let linear = if bearing.abs() > 0.5 {
                0.0
            } else {
                (0.8 * dist).min(MAX_LINEAR) * bearing.cos()
            };
            (
                linear,
                (2.0 * bearing).clamp(-MAX_ANGULAR, MAX_ANGULAR),
                dist + bearing.abs(),
            )
        } else {
            let yaw = wrap(goal.theta - p.theta);
            if yaw.abs() <= YAW_TOL {
                base::stop()?;
                return Ok(odom);
            }
            (0.0, (2.0 * yaw).clamp(-MAX_ANGULAR, MAX_ANGULAR), yaw.abs())
        };
        if remaining < best - STALL_EPS {
            best = remaining;
            last_progress = clock::now_ms();
        } else if clock::now_ms().saturating_sub(last_progress) > STALL_MS {
            return Err(CapabilityError::Refused(format!(
                "no progress for {} s, {dist:.2} m from the goal",
                STALL_MS / 1000
            )));
        }
        base::set_velocity(linear, angular)?;
        clock::sleep(PERIOD_MS)?;
    }
}

impl Skill for Navigate {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        let regions: Vec<String> = scene.regions.iter().map(|r| r.name.clone()).collect();
        self.routes = match scene.settings.iter().find(|s| s.key == "routes") {
            Some(s) => parse_routes(&s.value, &regions)?,
            None => regions
                .iter()
                .flat_map(|a| {
                    regions
                        .iter()
                        .filter(move |b| *b != a)
                        .map(move |b| (a.clone(), b.clone()))
                })
                .collect(),
        };
        Ok(self
            .routes
            .iter()
            .map(|(a, b)| {
                node::semantic(
                    node_id(a, b),
                    format!("drive the base from the {a} to the {b}"),
                )
                .in_region(a)
                .moves(a, b)
                .budget_ms(60_000)
                .build()
            })
            .collect())
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let Some((_, to)) = self
            .routes
            .iter()
            .find(|(a, b)| node_id(a, b) == node.as_str())
        else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not a route of this scene"),
            ));
        };
        let goal = base::region_goal(to)?;
        log::info(&format!(
            "{node}: driving to ({:.2}, {:.2})",
            goal.x, goal.y
        ));
        match drive_to(goal) {
            Ok(odom) => Ok(Success::new(format!("arrived at the {to}"))
                .observed("base-x", odom.pose.x, "m")
                .observed("base-y", odom.pose.y, "m")
                .observed("base-theta", odom.pose.theta, "rad")),
            Err(CapabilityError::Refused(m)) => Err(Failure::new(FailureKind::Blocked, m)),
            Err(e) => Err(e.into()),
        }
    }
}

momastage_sdk::export_skill!(Navigate);
