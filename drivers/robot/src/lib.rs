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
//! | [`Arm`] | `move_joints`, `move_pose`, `emergency_stop`, `resume`, `wait_joints` | `joints`, `end_pose`, `state`, `alarms`, `is_fresh` | rad, m |
//! | [`Gripper`] | `open`, `close`, `set` | `reading` (width, effort) | m, N·m |
//! | [`Base`] | `set_velocity` (repeat ≥ every 300 ms), `stop` | `pose`, `twist`, `state` | m/s, rad/s, m, rad |
//!
//! ## Stop behaviour
//!
//! * Base: commanded at 50 Hz by its own task; zero at once on [`Base::stop`], when the
//!   caller is quiet past `caller_timeout`, when feedback stops, on a base fault, and when
//!   the [`Robot`] (or the last [`Base`] clone) is dropped. The firmware's 500 ms timeout
//!   is a last line.
//! * Arms: a Piper holds its last target; dropping leaves it holding (disabling would drop
//!   it). [`Arm::emergency_stop`] halts it; [`Robot::safe_stop`] stops the base and
//!   freezes both arms where they are.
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

mod config;
mod error;
mod handles;

#[cfg(feature = "sim")]
pub use config::SimOptions;
pub use config::{ArmProfile, BaseProfile, RobotConfig, SafetyConfig, Transport};
pub use error::{ErrorKind, Result, RobotError};
pub use handles::{Arm, Base, Gripper, GripperReading, Robot};

pub use momastage_piper::{ArmLimits, ArmState, EndPose, Health, LimitPolicy};
pub use momastage_tracer::{BaseLimits, BaseState, Pose2, Twist, wrap_angle};
