//! Safety limits enforced by the arm client whatever the caller asks.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::LimitViolation;

/// What to do with a request outside a limit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimitPolicy {
    /// Bring the value inside the limit, log a warning, and go on.
    #[default]
    Clamp,
    /// Refuse the whole command with [`crate::ArmError::Limit`].
    Refuse,
}

const fn deg(d: f64) -> f64 {
    d * PI / 180.0
}

/// How far the default limits reach past the SDK's joint ranges where those end exactly at
/// the home pose (J2's minimum and J3's maximum are 0°): 1°, so an arm resting at home whose
/// joints read a little past zero is inside its limits, and home passes the refuse policy.
pub const HOME_MARGIN: f64 = PI / 180.0;

/// Arm limits. Defaults are the SDK's joint ranges (AGILEX_CAN.md 0x474: J1 ±150°,
/// J2 0..180°, J3 −170..0°, J4 ±100°, J5 ±70°, J6 ±120°) widened by [`HOME_MARGIN`] (1°) at
/// the two ends that sit on the home pose (all joints 0), so J2 is −1..180° and J3
/// −170..1°; the 3 rad/s ceiling of the 0x474 speed field, the small gripper's 70 mm stroke
/// and the protocol's 5 N·m effort ceiling.
///
/// The firmware keeps its own ranges (the SDK defaults, unless changed with 0x474); whether
/// it accepts a target inside the 1° margin is not documented (AGILEX_CAN.md tags nothing
/// about it): check on hardware before commanding targets there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ArmLimits {
    /// Lowest joint angle, rad, per joint.
    pub joint_min: [f64; 6],
    /// Highest joint angle, rad, per joint.
    pub joint_max: [f64; 6],
    /// Highest joint speed, rad/s, per joint (MIT velocity; programmed into the arm with
    /// [`crate::ArmConfig::program_speed_limits`]).
    pub joint_max_speed: [f64; 6],
    /// Highest speed percentage sent in 0x151.
    pub max_speed_percent: u8,
    /// Widest gripper opening, m.
    pub gripper_max_stroke: f64,
    /// Highest gripper effort, N·m.
    pub gripper_max_effort: f64,
    /// Highest MIT feed-forward torque magnitude, N·m.
    pub mit_max_torque: f64,
    /// Highest MIT position gain.
    pub mit_max_kp: f64,
    /// Clamp or refuse.
    pub policy: LimitPolicy,
}

impl Default for ArmLimits {
    fn default() -> Self {
        Self {
            joint_min: [
                deg(-150.0),
                -HOME_MARGIN,
                deg(-170.0),
                deg(-100.0),
                deg(-70.0),
                deg(-120.0),
            ],
            joint_max: [
                deg(150.0),
                deg(180.0),
                HOME_MARGIN,
                deg(100.0),
                deg(70.0),
                deg(120.0),
            ],
            joint_max_speed: [3.0; 6],
            max_speed_percent: 100,
            gripper_max_stroke: 0.07,
            gripper_max_effort: 5.0,
            mit_max_torque: 8.0,
            mit_max_kp: 500.0,
            policy: LimitPolicy::Clamp,
        }
    }
}

/// Check `value` against `min..=max`: within, it is returned; outside, it is clamped
/// (and logged) or refused per `policy`. NaN is always refused.
///
/// # Errors
/// The violation, when refused.
pub fn enforce(
    arm: &str,
    what: impl FnOnce() -> String,
    value: f64,
    min: f64,
    max: f64,
    policy: LimitPolicy,
) -> Result<f64, LimitViolation> {
    if value >= min && value <= max {
        return Ok(value);
    }
    let violation = LimitViolation {
        what: what(),
        requested: value,
        min,
        max,
    };
    if value.is_nan() || policy == LimitPolicy::Refuse {
        tracing::warn!(arm, %violation, "limit violation refused");
        return Err(violation);
    }
    tracing::warn!(arm, %violation, "limit violation clamped");
    Ok(value.clamp(min, max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_is_inside_the_default_limits_with_a_margin() {
        let l = ArmLimits::default();
        for i in 0..6 {
            assert!(
                l.joint_min[i] <= -HOME_MARGIN && l.joint_max[i] >= HOME_MARGIN,
                "joint {}: {}..={}",
                i + 1,
                l.joint_min[i],
                l.joint_max[i]
            );
            // Home, and home read a little off, pass the refuse policy.
            for q in [0.0, -0.5 * HOME_MARGIN, 0.5 * HOME_MARGIN] {
                let ok = enforce(
                    "arm",
                    || "joint".into(),
                    q,
                    l.joint_min[i],
                    l.joint_max[i],
                    LimitPolicy::Refuse,
                );
                assert_eq!(ok, Ok(q), "joint {} at {q}", i + 1);
            }
        }
        // Only the two ends on home moved; 1° is 0.01745 rad.
        assert!((HOME_MARGIN - 0.017_453_292_519_943_295).abs() < 1e-15);
        assert_eq!(l.joint_min[1], -HOME_MARGIN);
        assert_eq!(l.joint_max[2], HOME_MARGIN);
        assert!((l.joint_max[1] - PI).abs() < 1e-12);
        assert!((l.joint_min[2] + deg(170.0)).abs() < 1e-12);
    }
}
