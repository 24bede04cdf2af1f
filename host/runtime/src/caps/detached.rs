//! No robot: what plugins see while they are loaded and described.

use std::time::{Duration, Instant};

use super::{
    ActionChunk, ArmState, CallControl, CapabilityError, GripperReading, Image, Observation,
    OdometryReading, Pose, Pose2d, Robot,
};

/// A robot backend with no devices. Every device call fails with
/// `unavailable`; the clock and sleep run on wall time. The host uses it
/// while loading plugins, where `describe` must not touch hardware.
#[derive(Debug)]
pub struct Detached {
    started: Instant,
}

impl Default for Detached {
    fn default() -> Self {
        Detached {
            started: Instant::now(),
        }
    }
}

fn none<T>() -> Result<T, CapabilityError> {
    Err(CapabilityError::Unavailable(
        "no robot is attached (plugins are being loaded or described)".to_owned(),
    ))
}

impl Robot for Detached {
    fn arms(&self) -> Vec<String> {
        Vec::new()
    }
    fn move_joints(&self, _: &str, _: &[f64], _: f64) -> Result<(), CapabilityError> {
        none()
    }
    fn move_pose(&self, _: &str, _: Pose, _: f64) -> Result<(), CapabilityError> {
        none()
    }
    fn move_home(&self, _: &str, _: f64) -> Result<(), CapabilityError> {
        none()
    }
    fn arm_wait(&self, _: &str, _: Duration, _: &CallControl) -> Result<ArmState, CapabilityError> {
        none()
    }
    fn arm_halt(&self, _: &str) -> Result<(), CapabilityError> {
        none()
    }
    fn arm_state(&self, _: &str) -> Result<ArmState, CapabilityError> {
        none()
    }
    fn grippers(&self) -> Vec<String> {
        Vec::new()
    }
    fn gripper_command(&self, _: &str, _: f64, _: f64) -> Result<(), CapabilityError> {
        none()
    }
    fn gripper_wait(
        &self,
        _: &str,
        _: Duration,
        _: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        none()
    }
    fn gripper_state(&self, _: &str) -> Result<GripperReading, CapabilityError> {
        none()
    }
    fn base_set_velocity(&self, _: f64, _: f64) -> Result<(), CapabilityError> {
        none()
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        Ok(())
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        none()
    }
    fn region_goal(&self, _: &str) -> Result<Pose2d, CapabilityError> {
        none()
    }
    fn cameras(&self) -> Vec<String> {
        Vec::new()
    }
    fn capture(&self, _: &str) -> Result<Image, CapabilityError> {
        none()
    }
    fn run_policy(&self, _: &str, _: Observation) -> Result<ActionChunk, CapabilityError> {
        none()
    }
    fn now(&self) -> Duration {
        self.started.elapsed()
    }
    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        control.sleep_wall(d)
    }
    fn make_safe(&self) -> super::SafeStop {
        super::SafeStop::default()
    }
}
