//! The capability interfaces a skill may import, as plain functions.
//!
//! A component imports only the interfaces whose functions it calls; the
//! host links what is imported and granted to the plugin, and refuses to
//! load a component that imports an interface it is not granted.
//!
//! Every fallible call returns [`CapabilityError`](crate::types::CapabilityError),
//! which converts into a [`Failure`](crate::Failure) of the matching kind,
//! so `?` works inside [`Skill::execute`](crate::Skill::execute).

/// Arms: joint and pose targets, home, wait, halt, state.
pub mod arm {
    pub use crate::bindings::skill::momastage::platform::arm::{
        ArmState, Pose, arms, halt, move_home, move_joints, move_pose, state, wait,
    };
}

/// Grippers: width and effort commands, wait, state.
pub mod gripper {
    use crate::types::CapabilityError;

    pub use crate::bindings::skill::momastage::platform::gripper::{
        GripperReading, command, grippers, state, wait,
    };

    /// Open `gripper` fully and wait at most `timeout_ms` for it.
    ///
    /// # Errors
    /// Any error of the underlying calls.
    pub fn open(gripper: &str, timeout_ms: u32) -> Result<GripperReading, CapabilityError> {
        let max = state(gripper)?.max_width;
        command(gripper, max, 0.0)?;
        wait(gripper, timeout_ms)
    }

    /// Close `gripper` with at most `effort` newtons and wait at most
    /// `timeout_ms`; the reading tells a grasp (wider, with effort) from a
    /// miss (near zero width).
    ///
    /// # Errors
    /// Any error of the underlying calls.
    pub fn close(
        gripper: &str,
        effort: f64,
        timeout_ms: u32,
    ) -> Result<GripperReading, CapabilityError> {
        command(gripper, 0.0, effort)?;
        wait(gripper, timeout_ms)
    }
}

/// The mobile base: velocity, stop, odometry, region goals.
pub mod base {
    pub use crate::bindings::skill::momastage::platform::base::{
        OdometryReading, Pose2d, odometry, region_goal, set_velocity, stop,
    };
}

/// Cameras.
pub mod perception {
    pub use crate::bindings::skill::momastage::platform::perception::{cameras, capture};
}

/// Learned policies served by the host.
pub mod policy {
    pub use crate::bindings::skill::momastage::platform::policy::{ActionChunk, Observation, run};
}

/// Time, from the host (the simulator's clock in simulation).
pub mod clock {
    pub use crate::bindings::skill::momastage::platform::clock::{now_ms, remaining_ms, sleep};
}

/// Logging into the host's run log.
pub mod log {
    pub use crate::bindings::skill::momastage::platform::log::Level;

    /// Log at info level.
    pub fn info(message: &str) {
        crate::bindings::skill::momastage::platform::log::log(Level::Info, message);
    }

    /// Log at warn level.
    pub fn warn(message: &str) {
        crate::bindings::skill::momastage::platform::log::log(Level::Warn, message);
    }

    /// Log at debug level.
    pub fn debug(message: &str) {
        crate::bindings::skill::momastage::platform::log::log(Level::Debug, message);
    }

    /// Log at error level.
    pub fn error(message: &str) {
        crate::bindings::skill::momastage::platform::log::log(Level::Error, message);
    }
}
