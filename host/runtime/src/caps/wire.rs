//! Conversions between the host's robot values ([`super::types`]) and the
//! generated WIT types, at the linker's edge. Nothing outside this crate
//! sees the generated types.

use super::types as host;
use crate::bindings::skill::momastage::platform::{arm, base, errors, gripper, policy, types};

impl From<arm::Pose> for host::Pose {
    fn from(p: arm::Pose) -> host::Pose {
        host::Pose {
            x: p.x,
            y: p.y,
            z: p.z,
            roll: p.roll,
            pitch: p.pitch,
            yaw: p.yaw,
        }
    }
}

impl From<host::Pose> for arm::Pose {
    fn from(p: host::Pose) -> arm::Pose {
        arm::Pose {
            x: p.x,
            y: p.y,
            z: p.z,
            roll: p.roll,
            pitch: p.pitch,
            yaw: p.yaw,
        }
    }
}

impl From<host::ArmState> for arm::ArmState {
    fn from(s: host::ArmState) -> arm::ArmState {
        arm::ArmState {
            positions: s.positions,
            velocities: s.velocities,
            efforts: s.efforts,
            end_pose: s.end_pose.into(),
            enabled: s.enabled,
            moving: s.moving,
            alarms: s.alarms,
        }
    }
}

impl From<host::GripperReading> for gripper::GripperReading {
    fn from(r: host::GripperReading) -> gripper::GripperReading {
        gripper::GripperReading {
            width: r.width,
            effort: r.effort,
            moving: r.moving,
            max_width: r.max_width,
        }
    }
}

impl From<host::Pose2d> for base::Pose2d {
    fn from(p: host::Pose2d) -> base::Pose2d {
        base::Pose2d {
            x: p.x,
            y: p.y,
            theta: p.theta,
        }
    }
}

impl From<host::OdometryReading> for base::OdometryReading {
    fn from(o: host::OdometryReading) -> base::OdometryReading {
        base::OdometryReading {
            pose: o.pose.into(),
            linear: o.linear,
            angular: o.angular,
        }
    }
}

impl From<host::ImageEncoding> for types::ImageEncoding {
    fn from(e: host::ImageEncoding) -> types::ImageEncoding {
        match e {
            host::ImageEncoding::Png => types::ImageEncoding::Png,
            host::ImageEncoding::Jpeg => types::ImageEncoding::Jpeg,
            host::ImageEncoding::Rgb8 => types::ImageEncoding::Rgb8,
        }
    }
}

impl From<types::ImageEncoding> for host::ImageEncoding {
    fn from(e: types::ImageEncoding) -> host::ImageEncoding {
        match e {
            types::ImageEncoding::Png => host::ImageEncoding::Png,
            types::ImageEncoding::Jpeg => host::ImageEncoding::Jpeg,
            types::ImageEncoding::Rgb8 => host::ImageEncoding::Rgb8,
        }
    }
}

impl From<host::Image> for types::Image {
    fn from(i: host::Image) -> types::Image {
        types::Image {
            camera: i.camera,
            width: i.width,
            height: i.height,
            encoding: i.encoding.into(),
            data: i.data,
        }
    }
}

impl From<types::Image> for host::Image {
    fn from(i: types::Image) -> host::Image {
        host::Image {
            camera: i.camera,
            width: i.width,
            height: i.height,
            encoding: i.encoding.into(),
            data: i.data,
        }
    }
}

impl From<policy::Observation> for host::Observation {
    fn from(o: policy::Observation) -> host::Observation {
        host::Observation {
            instruction: o.instruction,
            images: o.images.into_iter().map(Into::into).collect(),
            proprio: o.proprio,
        }
    }
}

impl From<host::ActionChunk> for policy::ActionChunk {
    fn from(c: host::ActionChunk) -> policy::ActionChunk {
        policy::ActionChunk {
            period_ms: c.period_ms,
            actions: c.actions,
        }
    }
}

impl From<host::CapabilityError> for errors::CapabilityError {
    fn from(e: host::CapabilityError) -> errors::CapabilityError {
        use errors::CapabilityError as W;
        match e {
            host::CapabilityError::Unavailable(m) => W::Unavailable(m),
            host::CapabilityError::Refused(m) => W::Refused(m),
            host::CapabilityError::InvalidArgument(m) => W::InvalidArgument(m),
            host::CapabilityError::Fault(m) => W::Fault(m),
            host::CapabilityError::ForceLimit(m) => W::ForceLimit(m),
            host::CapabilityError::Timeout => W::Timeout,
            host::CapabilityError::Cancelled => W::Cancelled,
        }
    }
}

/// A host result as the contract's.
pub(crate) fn out<T, W: From<T>>(
    r: Result<T, host::CapabilityError>,
) -> Result<W, errors::CapabilityError> {
    r.map(W::from).map_err(errors::CapabilityError::from)
}
