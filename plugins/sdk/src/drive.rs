//! Driving the base on odometry, for skills that move it.
//!
//! [`to_pose`] turns toward a goal pose, drives with a proportional
//! controller and, once within [`POS_TOL`], turns to the goal heading (and
//! keeps turning unless the base drifts to three times the tolerance:
//! turning on the spot moves the odometry centre a little, and going back
//! to driving at the tolerance's edge would turn toward a goal beside the
//! base). [`turn`] and [`straight`] are the small relative motions. Each
//! re-sends the velocity every [`PERIOD_MS`] and stops the base on every
//! way out (also on an error or a cancel). No progress for [`STALL_MS`]
//! within a phase (the distance while driving, the heading error while
//! turning) is a `blocked` failure; capability errors keep their kind.

use crate::caps::{base, clock};
use crate::types::FailureKind;
use crate::{Failure, FailureExt};

/// Controller period, milliseconds.
pub const PERIOD_MS: u32 = 50;
/// Position tolerance, metres.
pub const POS_TOL: f64 = 0.05;
/// Heading tolerance, radians.
pub const YAW_TOL: f64 = 0.05;
/// Speed limits the skills ask for (the driver enforces its own), m/s and
/// rad/s.
pub const MAX_LINEAR: f64 = 0.5;
pub const MAX_ANGULAR: f64 = 1.0;
/// Slowest forward speed while driving to a goal, m/s.
pub const MIN_LINEAR: f64 = 0.08;
/// No progress for this long means blocked, milliseconds.
pub const STALL_MS: u64 = 3_000;
/// Progress smaller than this does not count, metres or radians.
pub const STALL_EPS: f64 = 0.01;

/// `a` wrapped into (-π, π].
#[must_use]
pub fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a < -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// Stops the base when dropped, whatever way a motion ends.
struct StopOnDrop;

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        let _ = base::stop();
    }
}

/// Progress in one phase of a motion; `blocked` after a stall.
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

    /// `remaining` is what is left to go; `what` says it in the message.
    fn update(&mut self, remaining: f64, what: impl FnOnce() -> String) -> Result<(), Failure> {
        let now = clock::now_ms();
        if remaining < self.best - STALL_EPS {
            self.best = remaining;
            self.since = now;
            Ok(())
        } else if now.saturating_sub(self.since) > STALL_MS {
            Err(Failure::new(
                FailureKind::Blocked,
                format!("no progress for {} s, {}", STALL_MS / 1000, what()),
            ))
        } else {
            Ok(())
        }
    }
}

/// Drive to `goal` (map frame); the last odometry reading on arrival.
///
/// # Errors
/// `blocked` on a stall; a capability error with its kind.
pub fn to_pose(goal: &base::Pose2d) -> Result<base::OdometryReading, Failure> {
    let _stop = StopOnDrop;
    let mut progress = Progress::new();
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
        progress.update(remaining, || format!("{dist:.2} m from the goal"))?;
        base::set_velocity(linear, angular)?;
        clock::sleep(PERIOD_MS)?;
    }
}

/// Turn on the spot by `angle` radians (positive: left).
///
/// # Errors
/// As [`to_pose`].
pub fn turn(angle: f64) -> Result<base::OdometryReading, Failure> {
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
        progress.update(left.abs(), || {
            format!("{:.2} rad from the turn", left.abs())
        })?;
        base::set_velocity(0.0, (2.0 * left).clamp(-0.6, 0.6))?;
        clock::sleep(PERIOD_MS)?;
    }
}

/// Drive `distance` metres straight (negative: backwards).
///
/// # Errors
/// As [`to_pose`].
pub fn straight(distance: f64) -> Result<base::OdometryReading, Failure> {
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
        progress.update(left, || format!("{left:.2} m short"))?;
        let speed = (0.8 * left).clamp(0.05, 0.2).copysign(distance);
        base::set_velocity(speed, 0.0)?;
        clock::sleep(PERIOD_MS)?;
    }
}
