//! # momastage-robot: the robot API the host maps onto capability interfaces
//!
//! Three small handle types over the drivers — [`Arm`], [`Gripper`], [`Base`] — and a
//! [`Robot`] that owns one of each per embodiment part, built from a [`RobotConfig`] for a
//! real Cobot Magic (SocketCAN interfaces) or a simulated one ([`Robot::simulated`],
//! feature `sim`). Limits in [`SafetyConfig`] are enforced by the drivers underneath,
//! whatever a skill asks.
//!
//! | handle | commands | readings | units |
//! |---|---|---|---|
//! | [`Arm`] | `move_joints`, `move_pose`, `hold`, `make_safe`, `emergency_stop`, `resume`, `wait_joints` | `joints`, `end_pose`, `state`, `alarms`, `is_fresh`, `joints_age`, `feedback_age` | rad, m, s |
//! | [`Gripper`] | `open`, `close`, `set` | `reading` (width, effort, received_at), `reading_age` | m, N·m, s |
//! | [`Base`] | `set_velocity` (repeat ≥ every 300 ms), `stop`, `make_safe` | `pose`, `twist`, `state`, `odometry_age` | m/s, rad/s, m, rad, s |
//!
//! ## Stop behaviour
//!
//! * Base: commanded at 50 Hz by its own task; zero at once on [`Base::stop`], when the
//!   caller is quiet past `caller_timeout`, when feedback stops, on a base fault, and when
//!   the [`Robot`] (or the last [`Base`] clone) is dropped. The firmware's 500 ms timeout
//!   is a last line.
//! * Arms: made safe by [`Arm::make_safe`] (and [`Arm::hold`]): held at the measured pose
//!   when a complete joint reading is within the arm's feedback timeout (clamped into the
//!   limits: a hold is never refused because the arm sits at a limit), otherwise *halted*:
//!   no pose is sent, motion commands are refused until feedback returns, and the quick
//!   e-stop goes out if the arm's `estop_on_silence` is set. Never a default pose. The
//!   driver's watchdog does the same by itself when an arm falls silent, and the arm is
//!   made safe when its last handle and the [`Robot`] are dropped. It is never disabled
//!   (that would drop it). [`Arm::emergency_stop`] halts it hard.
//! * [`Robot::safe_stop`] stops the base, then makes every arm safe, and returns a
//!   [`SafeStopReport`] saying, per [`Device`], what happened ([`StopOutcome`]: base
//!   stopped, arm held, arm halted and why, or the failure). Failures are also logged.
//!   Dropping the [`Robot`] does the same.
//! * A driver task that panics still runs its stop hook (the base sends zero, the arm is
//!   held or halted) and then reports [`TaskState::Panicked`] ([`Arm::task_state`],
//!   [`Base::task_state`]).
//!
//! ## Freshness
//!
//! Every reading carries its time on the robot's clock ([`Robot::now`]; virtual in
//! simulation), so stale readings can be refused: [`Arm::joints_age`],
//! [`Arm::feedback_age`], [`Gripper::reading_age`] (or [`GripperReading::received_at`]),
//! [`Base::odometry_age`], and the `*_at` fields of [`ArmState`] and [`BaseState`]. `None`
//! means the reading never arrived.
//!
//! Failures are [`RobotError`]s; [`RobotError::kind`] sorts them into an [`ErrorKind`]
//! (refused by a limit, timed out, unavailable, other fault) without naming the drivers'
//! own error types. [`Arm::HOME`] is the arm's retracted pose.
//!
//! ## Cargo features
//!
//! | feature | default | enables |
//! |---|---|---|
//! | `socketcan` | on | real CAN interfaces through SocketCAN (Linux); without it [`Robot::connect`] fails with [`RobotError::Transport`] |
//! | `sim` | on | `Robot::simulated`, `SimOptions` and `RobotError::Sim`, on the simulated Cobot Magic of `momastage-sim`; turn it off for a hardware-only build that does not carry the simulator |
//!
//! ## Example: simulated Cobot Magic, faster than real time
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use std::time::Duration;
//! use momastage_robot::{Robot, SimOptions};
//!
//! let (robot, sim) = Robot::simulated(SimOptions::default())?;
//! let arm = robot.arm("left").expect("left arm");
//! let gripper = robot.gripper("left").expect("left gripper");
//! arm.move_joints([0.2, 0.6, -0.6, 0.0, 0.3, 0.0])?;
//! arm.wait_joints([0.2, 0.6, -0.6, 0.0, 0.3, 0.0], 1e-3, Duration::from_secs(5))?;
//!
//! gripper.open()?;
//! sim.left_arm().set_object_between_fingers(0.035); // the world model's hook
//! let r = gripper.close(1.5)?;                       // waits until the fingers settle
//! assert!(r.width > 0.03 && r.effort > 1.0);
//!
//! let base = robot.base();
//! for _ in 0..50 {
//!     base.set_velocity(0.2, 0.1)?;
//!     robot.sleep(Duration::from_millis(20));        // advances the virtual clock
//! }
//! base.stop()?;
//! robot.sleep(Duration::from_millis(500));
//! let (est, truth) = (base.pose(), sim.base().true_pose());
//! assert!((est.x - truth.x).abs() < 0.01);
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Example: making the robot safe, and refusing stale readings
//!
//! ```
//! # #[cfg(feature = "sim")] {
//! use std::time::Duration;
//! use momastage_robot::{Device, HaltCause, Robot, SimOptions, StopOutcome};
//! use momastage_sim::PiperFault;
//!
//! let (robot, sim) = Robot::simulated(SimOptions::default())?;
//! let right = robot.arm("right").expect("right arm");
//! sim.right_arm().inject(PiperFault::FeedbackLoss);   // its feedback stops arriving
//! robot.sleep(Duration::from_millis(300));
//!
//! // The host refuses readings older than its tolerance.
//! let stale = |age: Option<Duration>| age.is_none_or(|a| a > Duration::from_millis(100));
//! assert!(stale(right.joints_age()));
//! assert!(!stale(robot.arm("left").expect("left arm").joints_age()));
//! assert!(!stale(robot.base().odometry_age()));
//!
//! // Stop the base, hold the left arm where it is, halt the silent right arm.
//! let report = robot.safe_stop();
//! assert!(report.all_succeeded(), "{report}");
//! assert!(matches!(report.outcome(&Device::Base), Some(StopOutcome::BaseStopped)));
//! assert!(matches!(
//!     report.outcome(&Device::Arm("left".into())),
//!     Some(StopOutcome::ArmHeld { .. })
//! ));
//! assert!(matches!(
//!     report.outcome(&Device::Arm("right".into())),
//!     Some(StopOutcome::ArmHalted { cause: HaltCause::Stale { .. }, estop_sent: false })
//! ));
//! # }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod error;
mod handles;
mod stop;

#[cfg(feature = "sim")]
pub use config::SimOptions;
pub use config::{ArmProfile, BaseProfile, RobotConfig, SafetyConfig, Transport};
pub use error::{ErrorKind, Result, RobotError};
pub use handles::{Arm, Base, Gripper, GripperReading, Robot};
pub use stop::{Device, DeviceStop, SafeStopReport, StopOutcome};

pub use momastage_can::TaskState;
pub use momastage_piper::{
    ArmLimits, ArmState, EndPose, HOME_MARGIN, HaltCause, Health, LimitPolicy, SafeOutcome,
};
pub use momastage_tracer::{BaseLimits, BaseState, Pose2, Twist, wrap_angle};
