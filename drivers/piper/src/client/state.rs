//! The arm's live state as assembled from feedback frames.

use std::time::Duration;

use crate::protocol::{
    ArmStatusFrame, DriverStatusBits, EndVelAccLimits, GripperStatusBits, GripperTeachParams,
    MotorLimits, SetResponse,
};

/// Cartesian end pose: position in m, orientation as Euler angles in rad.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EndPose {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// m.
    pub z: f64,
    /// rad.
    pub rx: f64,
    /// rad.
    pub ry: f64,
    /// rad.
    pub rz: f64,
}

/// Gripper reading.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GripperState {
    /// Opening, m.
    pub width: f64,
    /// Effort, N·m (closed on an object reads a clear effort; closed empty reads ~0).
    pub effort: f64,
    /// Driver status bits.
    pub status: GripperStatusBits,
}

/// One joint motor's driver readings.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MotorState {
    /// rad/s.
    pub speed: f64,
    /// A.
    pub current: f64,
    /// Joint torque estimate, N·m: current × 1.18125 (J1-3) or × 0.95844 (J4-6), the SDK's
    /// coefficients, × 4 for J1-3 when [`crate::ArmConfig::legacy_torque_feedback`] is set.
    pub effort: f64,
    /// Motor position, rad (unit uncertain, see `ProtocolOptions`).
    pub position: f64,
    /// V.
    pub voltage: f64,
    /// °C.
    pub driver_temperature: f64,
    /// °C.
    pub motor_temperature: f64,
    /// Driver status bits.
    pub status: DriverStatusBits,
    /// A.
    pub bus_current: f64,
    /// When the high-speed frame (speed, current, effort, position) last arrived, on the
    /// client's clock.
    pub high_speed_at: Option<Duration>,
    /// When the low-speed frame (with the enabled bit) last arrived.
    pub low_speed_at: Option<Duration>,
    /// Low-speed frames received for this motor.
    pub low_speed_frames: u64,
    /// Consecutive low-speed frames, up to the latest, with the enabled bit set.
    pub enabled_streak: u64,
}

/// Replies to queries, with the time each arrived.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Replies {
    /// 0x473 per motor.
    pub motor_limits: [Option<(Duration, MotorLimits)>; 6],
    /// 0x47C per motor, rad/s².
    pub max_accel: [Option<(Duration, f64)>; 6],
    /// 0x478.
    pub end_vel_acc: Option<(Duration, EndVelAccLimits)>,
    /// 0x47B.
    pub collision_levels: Option<(Duration, [u8; 6])>,
    /// 0x47E.
    pub gripper_params: Option<(Duration, GripperTeachParams)>,
    /// Last 0x476.
    pub set_response: Option<(Duration, SetResponse)>,
    /// Firmware string assembled from 0x4AF.
    pub firmware: Option<(Duration, String)>,
}

/// Whether the arm is talking.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Health {
    /// Feedback arrived within the configured timeout.
    Fresh,
    /// No feedback for longer than the timeout; `since` is the last frame's time.
    Silent {
        /// Clock time of the last feedback frame.
        since: Duration,
    },
    /// Nothing heard since the client started.
    NeverHeard,
}

/// A snapshot of everything the arm reports.
///
/// Every reading carries the time it was received on the client's clock (the
/// [`momastage_can::Runtime`] it runs on, virtual in simulation): compare with
/// [`crate::ArmClient::runtime`]`.now()`, or use the `*_age` methods, to refuse stale readings.
/// A multi-frame reading (joints, end pose) is stamped with its *oldest* frame, and stays
/// `None` until every frame of it has arrived, so a partly received reading (the zeros of
/// [`Default`] in the joints not heard yet) is never taken for a measurement.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArmState {
    /// Joint angles, rad (0x2A5-0x2A7). All zero until [`ArmState::joints_at`] is set.
    pub joints: [f64; 6],
    /// When the joint angles were measured: the arrival of the oldest of 0x2A5-0x2A7 in the
    /// current reading; `None` until all three have arrived.
    pub joints_at: Option<Duration>,
    /// End pose (0x2A2-0x2A4).
    pub end_pose: EndPose,
    /// When the end pose was measured (oldest of 0x2A2-0x2A4; `None` until all three arrived).
    pub end_pose_at: Option<Duration>,
    /// Gripper (0x2A8).
    pub gripper: GripperState,
    /// When the gripper reading (0x2A8) arrived.
    pub gripper_at: Option<Duration>,
    /// Arm status (0x2A1), once received.
    pub status: Option<ArmStatusFrame>,
    /// When the arm status (0x2A1) arrived.
    pub status_at: Option<Duration>,
    /// Per-motor readings (0x251-0x256, 0x261-0x266).
    pub motors: [MotorState; 6],
    /// Joint targets a leader arm on the bus is sending, rad.
    pub leader_joints: Option<[f64; 6]>,
    /// Gripper stroke a leader arm is sending, m.
    pub leader_gripper: Option<f64>,
    /// Time of the last decoded feedback frame.
    pub last_feedback: Option<Duration>,
    /// Feedback frames decoded.
    pub frames: u64,
    /// Frames dropped because they did not decode (counted, never fatal).
    pub dropped: u64,
    /// Query replies.
    pub replies: Replies,
}

/// How old a reading received at `at` is at `now`; `None` if it never arrived.
fn age(at: Option<Duration>, now: Duration) -> Option<Duration> {
    at.map(|t| now.saturating_sub(t))
}

impl ArmState {
    /// Age of the joint angles at `now` (client clock); `None` until a complete reading
    /// arrived.
    #[must_use]
    pub fn joints_age(&self, now: Duration) -> Option<Duration> {
        age(self.joints_at, now)
    }

    /// Age of the end pose at `now`; `None` until a complete reading arrived.
    #[must_use]
    pub fn end_pose_age(&self, now: Duration) -> Option<Duration> {
        age(self.end_pose_at, now)
    }

    /// Age of the gripper reading at `now`; `None` until one arrived.
    #[must_use]
    pub fn gripper_age(&self, now: Duration) -> Option<Duration> {
        age(self.gripper_at, now)
    }

    /// Age of the newest feedback frame of any kind at `now`; `None` if nothing arrived.
    #[must_use]
    pub fn feedback_age(&self, now: Duration) -> Option<Duration> {
        age(self.last_feedback, now)
    }

    /// Low-speed frame counts per motor, to pass to [`ArmState::disabled_joints_after`].
    #[must_use]
    pub fn low_speed_counts(&self) -> [u64; 6] {
        std::array::from_fn(|i| self.motors[i].low_speed_frames)
    }

    /// Joints (1..=6) not yet reported enabled by at least two consecutive low-speed frames
    /// received after the counts in `before` were taken. Two, because one frame already in
    /// flight when the enable request went out may show a state from before it.
    #[must_use]
    pub fn disabled_joints_after(&self, before: [u64; 6]) -> Vec<u8> {
        (1u8..=6)
            .zip(self.motors.iter().zip(before))
            .filter(|(_, (m, b))| !(m.enabled_streak >= 2 && m.low_speed_frames >= b + 2))
            .map(|(j, _)| j)
            .collect()
    }
}
