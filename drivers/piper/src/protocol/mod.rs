//! The Piper CAN protocol (AGILEX_CAN.md section A) as pure values and conversions.
//!
//! [`Command`] is everything the host sends, [`Feedback`] everything the arm sends;
//! [`Codec`] turns them into [`Frame`]s and back, in both directions (the simulated arm uses
//! the same code). All fields are SI: metres, radians, rad/s, rad/s², N·m, A, V, °C.
//!
//! Where the vendor sources disagree (rows tagged `?` or `INF` in the reference), the choice
//! is a field of [`ProtocolOptions`] with the disagreement documented on it.

mod command;
mod enums;
mod feedback;
pub mod ids;
mod mit;
#[cfg(test)]
mod tests;
mod wire;

use momastage_can::Frame;

pub use command::{
    COLLISION_LEVEL_UNCHANGED, Command, GRIPPER_EFFORT_MAX_NM, GripperCtrl, HomeMode, JointConfig,
    MasterSlaveConfig, ModeCtrl, MotionCtrl1, MotorSelect, ParamQueryCmd, SetEndVelAcc,
    SetMotorLimits,
};
pub use enums::{
    ArmStatus, CirclePoint, CtrlMode, DragTeach, EmergencyStop, GripperCode, IdOffset,
    InstallPosition, LimitQuery, Linkage, Load, MitMode, MotionStatus, MoveMode, ParamQuery,
    ParamSet, TeachStatus, TrackCtrl,
};
pub use feedback::{
    ArmErrorBits, ArmStatusFrame, DriverStatusBits, EndVelAccLimits, Feedback, FirmwareAssembler,
    GripperFeedback, GripperStatusBits, GripperTeachParams, MotorHighSpeed, MotorLimits,
    MotorLowSpeed, SetResponse,
};
pub use mit::{JointMit, MitRanges};

/// Which pair of joints a 0x155-0x157 command or 0x2A5-0x2A7 feedback frame carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JointPair {
    /// Joints 1 and 2.
    J12,
    /// Joints 3 and 4.
    J34,
    /// Joints 5 and 6.
    J56,
}

impl JointPair {
    /// All three pairs in order.
    pub const ALL: [Self; 3] = [Self::J12, Self::J34, Self::J56];

    /// 0, 1 or 2.
    #[must_use]
    pub const fn index(self) -> usize {
        match self {
            Self::J12 => 0,
            Self::J34 => 1,
            Self::J56 => 2,
        }
    }

    const fn from_index(i: u16) -> Option<Self> {
        match i {
            0 => Some(Self::J12),
            1 => Some(Self::J34),
            2 => Some(Self::J56),
            _ => None,
        }
    }
}

/// Why a frame could not be encoded or decoded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// The identifier is not a Piper frame in this direction.
    #[error("unknown Piper frame identifier {0:#05x}")]
    UnknownId(u32),
    /// The frame has fewer bytes than its layout needs.
    #[error("frame {id:#05x} has {len} bytes, needs {need}")]
    ShortFrame {
        /// Identifier.
        id: u16,
        /// Bytes present.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
    /// A value is outside the range of its field: it does not fit the wire format (too
    /// large, negative where unsigned, NaN), or it is beyond the range AGILEX_CAN.md gives
    /// for the field (a gripper effort above 5 N·m). Encoding refuses such a value, and
    /// decoding refuses a frame that carries one, with the same field name and value.
    #[error("{field} = {value} is outside the range of its field")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Offending value in SI units.
        value: f64,
    },
    /// A received raw value is not allowed in its field (a motor index 9, a flag byte 0x13).
    #[error("{field} has invalid raw value {raw:#x}")]
    InvalidValue {
        /// Field name.
        field: &'static str,
        /// The raw value.
        raw: u32,
    },
    /// The 4-bit check of an MIT frame does not match.
    #[error("MIT frame {id:#05x}: check nibble {got:#x}, expected {expected:#x}")]
    Checksum {
        /// Identifier.
        id: u16,
        /// Check value computed from the bytes.
        expected: u8,
        /// Check value in the frame.
        got: u8,
    },
}

/// Result alias for protocol functions.
pub type ProtocolResult<T> = Result<T, ProtocolError>;

/// Unit of a joint acceleration field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum AccelUnit {
    /// 0.01 rad/s² per count.
    CentiRadPerS2,
    /// 0.001 rad/s² per count.
    MilliRadPerS2,
}

impl AccelUnit {
    const fn steps_per_unit(self) -> f64 {
        match self {
            Self::CentiRadPerS2 => 100.0,
            Self::MilliRadPerS2 => 1000.0,
        }
    }
}

/// Which 0x477 B2 byte turns the periodic 0x481-0x486 feedback on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum FeedbackSwitchEncoding {
    /// 0x02 enables, 0x01 disables (message class and English docs).
    EnableIs02,
    /// 0x01 enables, 0x02 disables (Chinese interface docstring and CHANGELOG).
    EnableIs01,
}

/// Choices for the places where the vendor sources disagree (AGILEX_CAN.md C.2). The
/// defaults follow the SDK code where there is code, and the documentation otherwise.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ProtocolOptions {
    /// P2: unit of the 0x475 max-acceleration field. The SDK code and docstring say
    /// 0.01 rad/s² (the default); the CHANGELOG says 0.001. Unresolved; confirm with a
    /// read-back on hardware.
    pub joint_accel_set_unit: AccelUnit,
    /// P2: unit of the 0x47C reply. Its docstring says 0.001 rad/s² (the default).
    pub joint_accel_reply_unit: AccelUnit,
    /// P3: meaning of 0x477 B2. Default: the message class (0x02 = enable). Check which one
    /// makes 0x481-0x486 appear.
    pub feedback_switch: FeedbackSwitchEncoding,
    /// P10: radians per count of the 0x251-0x256 position field. The docs say "rad" with no
    /// scale; third-party code treats it as 0.001°, which is the default. Verify against
    /// 0x2A5-0x2A7.
    pub high_speed_position_rad_per_count: f64,
    /// P4: MIT torque range ±this, N·m. The code says 8 (default), a docstring 18.
    pub mit_torque_limit_nm: f64,
    /// Offset of the control identifiers 0x15x (0x470 B2; 0x10 → 0x16x, 0x20 → 0x17x).
    pub control_id_offset: IdOffset,
    /// Offset of the periodic feedback identifiers 0x2Ax (0x470 B1; 0x10 → 0x2Bx).
    pub feedback_id_offset: IdOffset,
}

impl Default for ProtocolOptions {
    fn default() -> Self {
        Self {
            joint_accel_set_unit: AccelUnit::CentiRadPerS2,
            joint_accel_reply_unit: AccelUnit::MilliRadPerS2,
            feedback_switch: FeedbackSwitchEncoding::EnableIs02,
            high_speed_position_rad_per_count: 0.001_f64.to_radians(),
            mit_torque_limit_nm: 8.0,
            control_id_offset: IdOffset::None,
            feedback_id_offset: IdOffset::None,
        }
    }
}

/// Encoder and decoder for Piper frames under a set of [`ProtocolOptions`].
///
/// Encoding always produces DLC 8 with zeroed reserved bytes, as the SDK does. Decoding
/// accepts longer-than-needed payloads and ignores reserved bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Codec {
    opts: ProtocolOptions,
}

impl Codec {
    /// A codec with the given options.
    #[must_use]
    pub const fn new(opts: ProtocolOptions) -> Self {
        Self { opts }
    }

    /// The options.
    #[must_use]
    pub const fn options(&self) -> &ProtocolOptions {
        &self.opts
    }

    /// MIT quantisation ranges under these options.
    #[must_use]
    pub fn mit_ranges(&self) -> MitRanges {
        MitRanges::with_torque_limit(self.opts.mit_torque_limit_nm)
    }
}

fn need(frame: &Frame, id: u16, n: usize) -> ProtocolResult<&[u8; 8]> {
    if frame.len() < n {
        return Err(ProtocolError::ShortFrame {
            id,
            len: frame.len(),
            need: n,
        });
    }
    Ok(frame.data8())
}
