//! What a run records of the robot itself: proprioception sampled at the
//! run's start, at each step's start and finish, and at its end, and the
//! cameras' frames at the start and after each step.
//!
//! A sample keeps each device's reading as the robot gave it, with the
//! reading's age when the backend dates its feedback. A read that fails
//! is kept as [`Reading::Failed`] with the robot's error: nothing is
//! filled in for a device that did not answer.
//!
//! Both travel as run events (`Event::Telemetry`,
//! `Event::Frame`), so they reach the run log and
//! the live views the same way as every other event, before the run goes
//! on. In an event's JSON a frame's bytes are base64; the run log keeps
//! them apart, as a blob beside the event's metadata.

use momastage_runtime::caps::{ImageEncoding, Robot, Sensor};
use serde::{Deserialize, Serialize};

/// Where in a run a telemetry sample was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SamplePoint {
    RunStarted,
    StepStarted,
    StepFinished,
    RunFinished,
}

/// One device's reading, or why it could not be had.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "status")]
pub enum Reading<T> {
    Ok(T),
    /// The read failed; `error` is the robot's reason.
    Failed {
        error: String,
    },
}

impl<T> Reading<T> {
    /// The reading, when there is one.
    #[must_use]
    pub fn ok(&self) -> Option<&T> {
        match self {
            Reading::Ok(t) => Some(t),
            Reading::Failed { .. } => None,
        }
    }
}

/// An arm's joints: radians, rad/s, N·m, base to wrist.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joints {
    pub positions: Vec<f64>,
    /// Empty when the arm does not report them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub velocities: Vec<f64>,
    /// Empty when the arm does not report them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub efforts: Vec<f64>,
    /// How old the reading was, ms; `None` when the robot does not say.
    pub age_ms: Option<f64>,
}

/// A gripper's opening (metres) and gripping force (newtons).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Jaws {
    pub width: f64,
    pub effort: f64,
    /// How old the reading was, ms; `None` when the robot does not say.
    pub age_ms: Option<f64>,
}

/// The base's odometry: its pose in the map frame (metres, radians) and
/// its measured speeds (m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub linear: f64,
    pub angular: f64,
    /// How old the reading was, ms; `None` when the robot does not say.
    pub age_ms: Option<f64>,
}

/// One arm's sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmSample {
    pub arm: String,
    pub reading: Reading<Joints>,
}

/// One gripper's sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GripperSample {
    pub gripper: String,
    pub reading: Reading<Jaws>,
}

/// The robot's proprioception at one point of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// The step it belongs to (0 at the run's start).
    pub index: usize,
    pub point: SamplePoint,
    pub arms: Vec<ArmSample>,
    pub grippers: Vec<GripperSample>,
    pub base: Reading<Odometry>,
}

/// How a frame's bytes are encoded: `png`, `jpeg` or `rgb8` (packed 8-bit
/// RGB, row-major, `width * height * 3` bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameEncoding {
    Png,
    Jpeg,
    Rgb8,
}

impl FrameEncoding {
    /// `png`, `jpeg` or `rgb8`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            FrameEncoding::Png => "png",
            FrameEncoding::Jpeg => "jpeg",
            FrameEncoding::Rgb8 => "rgb8",
        }
    }
}

impl From<ImageEncoding> for FrameEncoding {
    fn from(e: ImageEncoding) -> FrameEncoding {
        match e {
            ImageEncoding::Png => FrameEncoding::Png,
            ImageEncoding::Jpeg => FrameEncoding::Jpeg,
            ImageEncoding::Rgb8 => FrameEncoding::Rgb8,
        }
    }
}

/// One camera's image at one point of a run.
#[derive(Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// The step it was taken after (0 at the run's start).
    pub index: usize,
    pub camera: String,
    pub encoding: FrameEncoding,
    pub width: u32,
    pub height: u32,
    /// The image's bytes; base64 in JSON. Empty in a run log's event row
    /// (the bytes are in its `frames` table).
    #[serde(default, with = "base64_bytes")]
    pub data: Vec<u8>,
}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("index", &self.index)
            .field("camera", &self.camera)
            .field("encoding", &self.encoding)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("bytes", &self.data.len())
            .finish()
    }
}

mod base64_bytes {
    use base64::Engine as _;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

fn age_ms(robot: &dyn Robot, sensor: Sensor<'_>) -> Option<f64> {
    robot.reading_age(sensor).map(|a| a.as_secs_f64() * 1e3)
}

/// Read every arm, gripper and the base of `robot` now.
#[must_use]
pub fn sample(robot: &dyn Robot, index: usize, point: SamplePoint) -> Telemetry {
    let arms = robot
        .arms()
        .into_iter()
        .map(|arm| {
            let reading = match robot.arm_state(&arm) {
                Ok(s) => Reading::Ok(Joints {
                    positions: s.positions,
                    velocities: s.velocities,
                    efforts: s.efforts,
                    age_ms: age_ms(robot, Sensor::Arm(&arm)),
                }),
                Err(e) => Reading::Failed {
                    error: e.to_string(),
                },
            };
            ArmSample { arm, reading }
        })
        .collect();
    let grippers = robot
        .grippers()
        .into_iter()
        .map(|gripper| {
            let reading = match robot.gripper_state(&gripper) {
                Ok(r) => Reading::Ok(Jaws {
                    width: r.width,
                    effort: r.effort,
                    age_ms: age_ms(robot, Sensor::Gripper(&gripper)),
                }),
                Err(e) => Reading::Failed {
                    error: e.to_string(),
                },
            };
            GripperSample { gripper, reading }
        })
        .collect();
    let base = match robot.base_odometry() {
        Ok(o) => Reading::Ok(Odometry {
            x: o.pose.x,
            y: o.pose.y,
            theta: o.pose.theta,
            linear: o.linear,
            angular: o.angular,
            age_ms: age_ms(robot, Sensor::Base),
        }),
        Err(e) => Reading::Failed {
            error: e.to_string(),
        },
    };
    Telemetry {
        index,
        point,
        arms,
        grippers,
        base,
    }
}

/// Capture every camera of `robot` now. A camera that gives no frame is
/// left out (and logged): there is no image to record for it.
#[must_use]
pub fn capture(robot: &dyn Robot, index: usize) -> Vec<Frame> {
    robot
        .cameras()
        .into_iter()
        .filter_map(|camera| match robot.capture(&camera) {
            Ok(image) => Some(Frame {
                index,
                camera,
                encoding: image.encoding.into(),
                width: image.width,
                height: image.height,
                data: image.data,
            }),
            Err(e) => {
                tracing::warn!(%camera, error = %e, "no frame from the camera");
                None
            }
        })
        .collect()
}
