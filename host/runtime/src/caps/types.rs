//! The values a robot backend exchanges with the capability interfaces.
//!
//! These are the host's own types: the generated WIT bindings stay inside
//! this crate, and the linker converts at its edge (the `wire` module). The
//! units are the contract's: radians, metres, seconds of robot time,
//! newtons.

/// An end-effector pose: metres, and roll, pitch, yaw in radians (fixed
/// axes X, Y, Z, applied in that order), in the arm's base frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

/// What an arm reports.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ArmState {
    /// One entry per joint, base to wrist, radians.
    pub positions: Vec<f64>,
    /// rad/s.
    pub velocities: Vec<f64>,
    /// N·m.
    pub efforts: Vec<f64>,
    /// The end-effector pose from the controller's forward kinematics.
    pub end_pose: Pose,
    /// Every joint driver is enabled and the arm accepts commands.
    pub enabled: bool,
    /// A commanded motion is still under way.
    pub moving: bool,
    /// Active error or status bits, named, e.g. `joint-3-over-limit`.
    pub alarms: Vec<String>,
}

/// What a gripper reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperReading {
    /// Opening between the fingers, metres.
    pub width: f64,
    /// Gripping force, newtons.
    pub effort: f64,
    /// The jaws are still moving.
    pub moving: bool,
    /// The configured stroke (fully open width).
    pub max_width: f64,
}

/// A planar pose in the map frame: metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2d {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// What the base reports.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OdometryReading {
    pub pose: Pose2d,
    /// Measured forward speed, m/s.
    pub linear: f64,
    /// Measured yaw rate, rad/s.
    pub angular: f64,
}

/// A device whose readings a backend may date (see
/// [`crate::caps::Robot::reading_age`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor<'a> {
    /// The named arm's joint feedback.
    Arm(&'a str),
    /// The named gripper's width and effort.
    Gripper(&'a str),
    /// The base's odometry.
    Base,
}

/// How an image's bytes are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageEncoding {
    Png,
    Jpeg,
    /// Packed 8-bit RGB, row-major, `width * height * 3` bytes.
    Rgb8,
}

/// One camera frame.
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    /// The camera it came from, e.g. `head` or `left-wrist`.
    pub camera: String,
    pub width: u32,
    pub height: u32,
    pub encoding: ImageEncoding,
    pub data: Vec<u8>,
}

impl std::fmt::Debug for Image {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Image")
            .field("camera", &self.camera)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("encoding", &self.encoding)
            .field("bytes", &self.data.len())
            .finish()
    }
}

/// What a skill gives a learned policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The skill's own instruction to the policy, e.g. "pick the cup".
    pub instruction: String,
    pub images: Vec<Image>,
    /// Proprioception the policy was trained on, in the policy's order.
    pub proprio: Vec<f64>,
}

/// What a learned policy answers.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionChunk {
    /// Time between consecutive actions, milliseconds.
    pub period_ms: u32,
    /// One action per row, each in the policy's own order.
    pub actions: Vec<Vec<f64>>,
}

/// Why a capability call failed. A skill turns these into a failure of the
/// matching kind; the host has made the hardware safe before any of them
/// reaches the skill.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CapabilityError {
    /// The device is absent, silent or not enabled.
    #[error("unavailable: {0}")]
    Unavailable(String),
    /// The driver refused the command (outside a safety limit).
    #[error("refused: {0}")]
    Refused(String),
    /// An argument was malformed: wrong number of joints, an unknown name,
    /// a NaN.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// The device reported a fault.
    #[error("fault: {0}")]
    Fault(String),
    /// A collision or a force/current limit was detected (FLE).
    #[error("force limit: {0}")]
    ForceLimit(String),
    /// The call's time budget ran out while waiting (TLE).
    #[error("timeout")]
    Timeout,
    /// The run was cancelled or e-stopped.
    #[error("cancelled")]
    Cancelled,
}

/// What [`crate::caps::Robot::make_safe`] did to one device.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DeviceSafeStop {
    /// `base`, or `arm <name>`.
    pub device: String,
    /// What was done, in words: `stopped`, `held at the pose measured
    /// 12 ms ago`, `halted: feedback stale`.
    pub action: String,
    /// Why the device could not be made safe, when it could not.
    pub error: Option<String>,
}

/// What [`crate::caps::Robot::make_safe`] did, one entry per device; empty
/// for a robot with no devices.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct SafeStop {
    pub devices: Vec<DeviceSafeStop>,
}

impl SafeStop {
    /// Whether every device was made safe.
    #[must_use]
    pub fn ok(&self) -> bool {
        self.devices.iter().all(|d| d.error.is_none())
    }

    /// The devices that could not be made safe.
    pub fn failures(&self) -> impl Iterator<Item = &DeviceSafeStop> {
        self.devices.iter().filter(|d| d.error.is_some())
    }
}

impl std::fmt::Display for SafeStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.devices.is_empty() {
            return f.write_str("no devices");
        }
        for (i, d) in self.devices.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            match &d.error {
                None => write!(f, "{}: {}", d.device, d.action)?,
                Some(e) => write!(f, "{}: FAILED ({}): {e}", d.device, d.action)?,
            }
        }
        Ok(())
    }
}
