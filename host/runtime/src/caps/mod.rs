//! The capability interfaces the host provides to skills, over a [`Robot`].
//!
//! Each plugin instance's store holds a [`PluginState`]; the generated
//! `Host` traits are implemented on it and forward to the robot backend the
//! host was started with. Blocking calls (`wait`, `sleep`) observe the
//! current call's deadline and the run's cancel flag, so a skill can never
//! wait past its time budget inside the host. Once the run is cancelled
//! every call that commands, waits or reads returns `cancelled`; only
//! `arm.halt` and `base.stop` still reach the robot.
//!
//! WASI sleeps and clocks follow the same rules, on the robot's clock (see
//! the `clocks` module).
//!
//! A backend that panics inside a call does not unwind through the guest:
//! the host function returns a [`HostPanic`] trap naming the call, the
//! plugin's call fails as a trap and its instance is discarded, and the
//! skill runner makes the robot safe as after any call.

mod clocks;
mod detached;
mod state;
mod types;
mod wire;

pub(crate) use clocks::shadow_monotonic_clock;
pub use detached::Detached;
pub use state::{CallControl, HostPanic, LogLine, PluginState, panic_becomes_trap};
pub(crate) use state::{catching, panic_trap};

use std::time::Duration;

pub use types::{
    ActionChunk, ArmState, CapabilityError, DeviceSafeStop, GripperReading, Image, ImageEncoding,
    Observation, OdometryReading, Pose, Pose2d, SafeStop, Sensor,
};

/// The robot as the capability interfaces see it: simulated devices on a
/// virtual bus, real CAN hardware, or nothing at all ([`Detached`]).
///
/// Every method returns at once except the `*_wait` methods and
/// [`Robot::sleep`], which block at most until `deadline` runs out or the
/// run is cancelled (checked through `control`).
pub trait Robot: Send + Sync {
    /// Arm names.
    fn arms(&self) -> Vec<String>;
    fn move_joints(&self, arm: &str, positions: &[f64], speed: f64) -> Result<(), CapabilityError>;
    fn move_pose(&self, arm: &str, target: Pose, speed: f64) -> Result<(), CapabilityError>;
    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError>;
    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<ArmState, CapabilityError>;
    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError>;
    fn arm_state(&self, arm: &str) -> Result<ArmState, CapabilityError>;

    /// Gripper names.
    fn grippers(&self) -> Vec<String>;
    fn gripper_command(
        &self,
        gripper: &str,
        width: f64,
        effort: f64,
    ) -> Result<(), CapabilityError>;
    fn gripper_wait(
        &self,
        gripper: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<GripperReading, CapabilityError>;
    fn gripper_state(&self, gripper: &str) -> Result<GripperReading, CapabilityError>;

    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError>;
    fn base_stop(&self) -> Result<(), CapabilityError>;
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError>;

    /// How old the last reading of `sensor` is now, by the robot's clock,
    /// when the backend dates its feedback; `None` when it does not (or
    /// has no such device). Read right after a reading, it is that
    /// reading's age.
    fn reading_age(&self, sensor: Sensor<'_>) -> Option<Duration> {
        let _ = sensor;
        None
    }
    fn region_goal(&self, region: &str) -> Result<Pose2d, CapabilityError>;

    fn cameras(&self) -> Vec<String>;
    fn capture(&self, camera: &str) -> Result<Image, CapabilityError>;

    fn run_policy(&self, name: &str, obs: Observation) -> Result<ActionChunk, CapabilityError>;

    /// Time since the robot backend started (the simulator's clock in
    /// simulation).
    fn now(&self) -> Duration;
    /// Sleep `d` of robot time, returning early with `timeout` or
    /// `cancelled` as `control` says.
    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError>;

    /// Whether the clock is virtual: time moves only when someone sleeps
    /// (the mock robot). A WASI sleep then advances it in one step rather
    /// than in short wall-clock slices.
    fn virtual_clock(&self) -> bool {
        false
    }

    /// Make everything safe: stop the base, hold the arms (at a fresh
    /// measured pose, or halted when feedback is stale). Called by the
    /// host after every skill call, trap and cancel. Every device is
    /// tried; the report says what was done to each and what failed.
    fn make_safe(&self) -> SafeStop;
}
