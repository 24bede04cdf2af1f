//! Semantic navigation skills: `navigate-from-<a>-to-<b>` for each route
//! between scene regions.
//!
//! Routes come from the scene's `routes` setting for this plugin
//! (`"a>b, b>a"`); without it, every ordered pair of regions is a route.
//! Each node requires the robot in `a` and moves it to `b`.
//!
//! Execution drives the base to the region's goal pose on odometry: turn
//! toward the goal, drive with a proportional controller, turn to the goal
//! heading once within the position tolerance (and keep turning unless the
//! base drifts to three times the tolerance). The velocity is re-sent every
//! 50 ms; the base is stopped on every way out. A robot that stops making
//! progress for 3 s within a phase (distance while driving, heading error
//! while turning to the goal heading) is `blocked`; one that runs out of
//! its time budget reports `timeout`.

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
/// Slowest forward speed while driving to a goal, m/s.
const MIN_LINEAR: f64 = 0.08;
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

/// Tracks progress in one phase of a drive; `Err` after a stall.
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

    fn update(&mut self, remaining: f64, dist: f64) -> Result<(), CapabilityError> {
        let now = clock::now_ms();
        if remaining < self.best - STALL_EPS {
            self.best = remaining;
            self.since = now;
            Ok(())
        } else if now.saturating_sub(self.since) > STALL_MS {
            Err(CapabilityError::Refused(format!(
                "no progress for {} s, {dist:.2} m from the goal",
                STALL_MS / 1000
            )))
        } else {
            Ok(())
        }
    }
}

fn drive_to(goal: base::Pose2d) -> Result<base::OdometryReading, CapabilityError> {
    let _stop = StopOnDrop;
    let mut progress = Progress::new();
    // Once in position only the heading is corrected, until the base has
    // drifted well outside the tolerance: turning on the spot moves the
    // odometry centre a little, and going back to driving at the edge of
    // the tolerance would turn toward a goal that lies beside the base.
    let mut in_position = false;
    loop {
        let odom = base::odometry()?;
        let p = odom.pose;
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
            // error after a long drive can exceed the last distance error.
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
        progress.update(remaining, dist)?;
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
