//! Arm → host feedback frames (AGILEX_CAN.md A.2, A.3).

use momastage_can::Frame;

use super::command::Command;
use super::enums::{ArmStatus, CtrlMode, MotionStatus, MoveMode, TeachStatus};
use super::ids;
use super::wire::{
    DDEG_PER_RAD, DECI, MDEG_PER_RAD, MILLI, UM_PER_M, be_i16, be_i32, be_u16, from_steps, put_i16,
    put_i32, put_u16, to_steps,
};
use super::{Codec, JointPair, ProtocolError, ProtocolResult, need};

/// 0x2A1 B6-7: per-joint error bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ArmErrorBits(pub u16);

impl ArmErrorBits {
    /// Joint `j` (1..=6) is past its angle limit (bits 8..13).
    #[must_use]
    pub const fn joint_over_limit(self, j: u8) -> bool {
        j >= 1 && j <= 6 && self.0 & (1 << (8 + j - 1)) != 0
    }

    /// Joint `j` (1..=6) has a communication error (bits 0..5).
    #[must_use]
    pub const fn joint_comm_error(self, j: u8) -> bool {
        j >= 1 && j <= 6 && self.0 & (1 << (j - 1)) != 0
    }

    /// Set or clear joint `j`'s over-limit bit.
    #[must_use]
    pub const fn with_over_limit(self, j: u8, on: bool) -> Self {
        if j < 1 || j > 6 {
            return self;
        }
        let bit = 1 << (8 + j - 1);
        Self(if on { self.0 | bit } else { self.0 & !bit })
    }

    /// Set or clear joint `j`'s communication-error bit.
    #[must_use]
    pub const fn with_comm_error(self, j: u8, on: bool) -> Self {
        if j < 1 || j > 6 {
            return self;
        }
        let bit = 1 << (j - 1);
        Self(if on { self.0 | bit } else { self.0 & !bit })
    }

    /// Whether any bit is set.
    #[must_use]
    pub const fn any(self) -> bool {
        self.0 & 0x3F3F != 0
    }
}

/// 0x2A1: arm status.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArmStatusFrame {
    /// B0.
    pub ctrl_mode: CtrlMode,
    /// B1.
    pub arm_status: ArmStatus,
    /// B2.
    pub mode_feed: MoveMode,
    /// B3.
    pub teach_status: TeachStatus,
    /// B4.
    pub motion_status: MotionStatus,
    /// B5.
    pub trajectory_point: u8,
    /// B6-7.
    pub errors: ArmErrorBits,
}

macro_rules! status_bits {
    ($(#[$m:meta])* $name:ident { $($(#[$bm:meta])* $fn:ident = $bit:expr),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
        pub struct $name(pub u8);
        impl $name {
            $(
                $(#[$bm])*
                #[must_use]
                pub const fn $fn(self) -> bool { self.0 & (1 << $bit) != 0 }
            )+
            /// Set or clear bit `bit` (0..=7).
            #[must_use]
            pub const fn with(self, bit: u8, on: bool) -> Self {
                let m = 1u8 << (bit & 7);
                Self(if on { self.0 | m } else { self.0 & !m })
            }
        }
    };
}

status_bits! {
    /// 0x2A8 B6: gripper driver status.
    GripperStatusBits {
        /// Bit 0.
        voltage_low = 0,
        /// Bit 1.
        motor_over_temperature = 1,
        /// Bit 2.
        driver_over_current = 2,
        /// Bit 3.
        driver_over_temperature = 3,
        /// Bit 4.
        sensor_fault = 4,
        /// Bit 5.
        driver_error = 5,
        /// Bit 6: the gripper driver is enabled.
        enabled = 6,
        /// Bit 7: the gripper has been zeroed.
        homed = 7,
    }
}

status_bits! {
    /// 0x261-0x266 B5: joint driver status. Bits 4 and 7 changed meaning with firmware dated
    /// 2024-07-25 (AGILEX_CAN.md P9): before, bit 4 was "sensor fault" and bit 7 "homed".
    DriverStatusBits {
        /// Bit 0.
        voltage_low = 0,
        /// Bit 1.
        motor_over_temperature = 1,
        /// Bit 2.
        over_current = 2,
        /// Bit 3.
        driver_over_temperature = 3,
        /// Bit 4: collision protection tripped (older firmware: sensor fault).
        collision_protection = 4,
        /// Bit 5.
        driver_error = 5,
        /// Bit 6: the joint driver is enabled.
        enabled = 6,
        /// Bit 7: stall protection tripped (older firmware: homed).
        stall_protection = 7,
    }
}

/// 0x2A8: gripper feedback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperFeedback {
    /// Opening, m (0.001 mm steps).
    pub stroke: f64,
    /// Effort, N·m (0.001 steps, signed).
    pub effort: f64,
    /// B6.
    pub status: GripperStatusBits,
}

/// 0x251-0x256: driver high-speed info for one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorHighSpeed {
    /// Joint 1..=6.
    pub joint: u8,
    /// Motor speed, rad/s (0.001 steps).
    pub speed: f64,
    /// Motor current, A (0.001 steps; signed, as the SDK parser reads it, AGILEX_CAN.md P5).
    pub current: f64,
    /// Motor position, rad, scaled by
    /// [`super::ProtocolOptions::high_speed_position_rad_per_count`] (unit uncertain, P10).
    pub position: f64,
}

/// 0x261-0x266: driver low-speed info for one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLowSpeed {
    /// Joint 1..=6.
    pub joint: u8,
    /// Driver supply voltage, V (0.1 steps).
    pub voltage: f64,
    /// Driver temperature, °C.
    pub driver_temperature: f64,
    /// Motor temperature, °C.
    pub motor_temperature: f64,
    /// B5.
    pub status: DriverStatusBits,
    /// Bus current, A (0.001 steps). The 1.5 kg joint motors always report 0.
    pub bus_current: f64,
}

/// 0x473: one motor's limits (reply to 0x472 with [`super::LimitQuery::AngleAndSpeed`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLimits {
    /// Motor 1..=6.
    pub motor: u8,
    /// Upper angle limit, rad (0.1° steps, signed as the parser reads it, P6).
    pub max_angle: f64,
    /// Lower angle limit, rad.
    pub min_angle: f64,
    /// Maximum speed, rad/s (0.001 steps).
    pub max_speed: f64,
}

/// 0x476: the arm's answer to a 0x47x set command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SetResponse {
    /// The command acknowledged, rebuilt as 0x400 | B0 (for example 0x471).
    pub command_id: u16,
    /// B1 = 0x01: a 0x475 zero-set succeeded.
    pub zero_set_ok: bool,
    /// B2: for trajectory-point acknowledgements (B0 = 0x50), the point index.
    pub point_index: u8,
}

/// 0x478 (and 0x481-0x486): end-effector velocity and acceleration limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndVelAccLimits {
    /// m/s.
    pub max_linear_vel: f64,
    /// rad/s.
    pub max_angular_vel: f64,
    /// m/s².
    pub max_linear_acc: f64,
    /// rad/s².
    pub max_angular_acc: f64,
}

/// 0x47D / 0x47E: gripper and teach-pendant parameters (firmware ≥ V1.5-2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperTeachParams {
    /// B0: teach stroke coefficient, 100..=200 % (leader arm only).
    pub stroke_coefficient_percent: u8,
    /// B1: maximum stroke, m (whole mm; 0 invalid, 0.07 small gripper, 0.1 large). A new
    /// gripper reports stroke 0 until this is set.
    pub max_stroke: f64,
    /// B2: friction 1..=10 (firmware ≥ V1.5-8).
    pub friction: u8,
}

impl GripperTeachParams {
    pub(crate) fn encode(&self) -> ProtocolResult<[u8; 8]> {
        let mut d = [0u8; 8];
        d[0] = self.stroke_coefficient_percent;
        d[1] = to_steps(self.max_stroke, 1000.0, "max_stroke")?;
        d[2] = self.friction;
        Ok(d)
    }

    pub(crate) fn decode(d: &[u8; 8]) -> Self {
        Self {
            stroke_coefficient_percent: d[0],
            max_stroke: from_steps(d[1], 1000.0),
            friction: d[2],
        }
    }
}

/// Every arm → host frame.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Feedback {
    /// 0x2A1.
    ArmStatus(ArmStatusFrame),
    /// 0x2A2: m.
    EndPoseXY {
        /// m.
        x: f64,
        /// m.
        y: f64,
    },
    /// 0x2A3: m, rad.
    EndPoseZRx {
        /// m.
        z: f64,
        /// rad.
        rx: f64,
    },
    /// 0x2A4: rad.
    EndPoseRyRz {
        /// rad.
        ry: f64,
        /// rad.
        rz: f64,
    },
    /// 0x2A5-0x2A7: rad.
    Joints {
        /// Which pair.
        pair: JointPair,
        /// rad.
        first: f64,
        /// rad.
        second: f64,
    },
    /// 0x2A8.
    Gripper(GripperFeedback),
    /// 0x251-0x256.
    MotorHighSpeed(MotorHighSpeed),
    /// 0x261-0x266.
    MotorLowSpeed(MotorLowSpeed),
    /// 0x473.
    MotorLimits(MotorLimits),
    /// 0x476.
    SetResponse(SetResponse),
    /// 0x478.
    EndVelAcc(EndVelAccLimits),
    /// 0x47B: collision level per joint.
    CollisionLevels([u8; 6]),
    /// 0x47C: max acceleration, rad/s², unit per
    /// [`super::ProtocolOptions::joint_accel_reply_unit`] (P2).
    MotorMaxAccel {
        /// Motor 1..=6.
        motor: u8,
        /// rad/s².
        max_accel: f64,
    },
    /// 0x47E.
    GripperTeachParams(GripperTeachParams),
    /// 0x481-0x486, periodic only after 0x477 switches it on. Documented but not decoded by
    /// the vendor SDK, so untested against hardware.
    JointEndVelAcc {
        /// Joint 1..=6.
        joint: u8,
        /// Limits.
        limits: EndVelAccLimits,
    },
    /// 0x4AF: eight ASCII bytes of the firmware string; see [`FirmwareAssembler`].
    FirmwareChunk([u8; 8]),
    /// 0x151, 0x155-0x157, 0x159 sent by a leader arm (same layouts as the commands).
    Leader(Command),
}

fn motor_index(id: u16, base: u16) -> u8 {
    // Callers match id in base..=base+5, so this is 1..=6.
    #[allow(clippy::cast_possible_truncation, reason = "1..=6")]
    let j = (id - base + 1) as u8;
    j
}

fn joint_1_6(j: u8) -> ProtocolResult<u8> {
    if (1..=6).contains(&j) {
        Ok(j)
    } else {
        Err(ProtocolError::OutOfRange {
            field: "joint",
            value: f64::from(j),
        })
    }
}

impl Codec {
    /// The identifier a feedback frame travels on (with the feedback-id offset for 0x2Ax
    /// and the control-id offset for leader frames).
    #[must_use]
    pub fn feedback_id(&self, fb: &Feedback) -> u16 {
        let fo = self.opts.feedback_id_offset.add();
        match fb {
            Feedback::ArmStatus(_) => ids::ARM_STATUS + fo,
            Feedback::EndPoseXY { .. } => ids::FB_END_POSE_XY + fo,
            Feedback::EndPoseZRx { .. } => ids::FB_END_POSE_Z_RX + fo,
            Feedback::EndPoseRyRz { .. } => ids::FB_END_POSE_RY_RZ + fo,
            Feedback::Joints { pair, .. } => {
                #[allow(clippy::cast_possible_truncation, reason = "0..=2")]
                let i = pair.index() as u16;
                ids::FB_JOINTS_12 + i + fo
            }
            Feedback::Gripper(_) => ids::FB_GRIPPER + fo,
            Feedback::MotorHighSpeed(m) => {
                ids::MOTOR_HIGH_SPEED_1 + u16::from(m.joint.saturating_sub(1))
            }
            Feedback::MotorLowSpeed(m) => {
                ids::MOTOR_LOW_SPEED_1 + u16::from(m.joint.saturating_sub(1))
            }
            Feedback::MotorLimits(_) => ids::MOTOR_LIMITS_REPLY,
            Feedback::SetResponse(_) => ids::SET_RESPONSE,
            Feedback::EndVelAcc(_) => ids::END_VEL_ACC_REPLY,
            Feedback::CollisionLevels(_) => ids::CRASH_PROTECTION_REPLY,
            Feedback::MotorMaxAccel { .. } => ids::MAX_ACCEL_REPLY,
            Feedback::GripperTeachParams(_) => ids::GRIPPER_TEACH_PARAMS_REPLY,
            Feedback::JointEndVelAcc { joint, .. } => {
                ids::JOINT_END_VEL_ACC_1 + u16::from(joint.saturating_sub(1))
            }
            Feedback::FirmwareChunk(_) => ids::FIRMWARE,
            Feedback::Leader(c) => self.command_id(c),
        }
    }

    /// Encode a feedback frame (used by the simulated arm and by tests).
    ///
    /// # Errors
    /// [`ProtocolError::OutOfRange`] when a value does not fit its field.
    pub fn encode_feedback(&self, fb: &Feedback) -> ProtocolResult<Frame> {
        let mut d = [0u8; 8];
        match fb {
            Feedback::ArmStatus(s) => {
                d[0] = s.ctrl_mode.to_byte();
                d[1] = s.arm_status.to_byte();
                d[2] = s.mode_feed.to_byte();
                d[3] = s.teach_status.to_byte();
                d[4] = s.motion_status.to_byte();
                d[5] = s.trajectory_point;
                put_u16(&mut d, 6, s.errors.0);
            }
            Feedback::EndPoseXY { x, y } => {
                put_i32(&mut d, 0, to_steps(*x, UM_PER_M, "x")?);
                put_i32(&mut d, 4, to_steps(*y, UM_PER_M, "y")?);
            }
            Feedback::EndPoseZRx { z, rx } => {
                put_i32(&mut d, 0, to_steps(*z, UM_PER_M, "z")?);
                put_i32(&mut d, 4, to_steps(*rx, MDEG_PER_RAD, "rx")?);
            }
            Feedback::EndPoseRyRz { ry, rz } => {
                put_i32(&mut d, 0, to_steps(*ry, MDEG_PER_RAD, "ry")?);
                put_i32(&mut d, 4, to_steps(*rz, MDEG_PER_RAD, "rz")?);
            }
            Feedback::Joints { first, second, .. } => {
                put_i32(&mut d, 0, to_steps(*first, MDEG_PER_RAD, "joint")?);
                put_i32(&mut d, 4, to_steps(*second, MDEG_PER_RAD, "joint")?);
            }
            Feedback::Gripper(g) => {
                put_i32(&mut d, 0, to_steps(g.stroke, UM_PER_M, "gripper.stroke")?);
                put_i16(&mut d, 4, to_steps(g.effort, MILLI, "gripper.effort")?);
                d[6] = g.status.0;
            }
            Feedback::MotorHighSpeed(m) => {
                joint_1_6(m.joint)?;
                put_i16(&mut d, 0, to_steps(m.speed, MILLI, "motor.speed")?);
                put_i16(&mut d, 2, to_steps(m.current, MILLI, "motor.current")?);
                let per = 1.0 / self.opts.high_speed_position_rad_per_count;
                put_i32(&mut d, 4, to_steps(m.position, per, "motor.position")?);
            }
            Feedback::MotorLowSpeed(m) => {
                joint_1_6(m.joint)?;
                put_u16(&mut d, 0, to_steps(m.voltage, DECI, "motor.voltage")?);
                put_i16(
                    &mut d,
                    2,
                    to_steps(m.driver_temperature, 1.0, "driver_temperature")?,
                );
                d[4] =
                    to_steps::<i8>(m.motor_temperature, 1.0, "motor_temperature")?.to_be_bytes()[0];
                d[5] = m.status.0;
                put_u16(&mut d, 6, to_steps(m.bus_current, MILLI, "bus_current")?);
            }
            Feedback::MotorLimits(l) => {
                d[0] = joint_1_6(l.motor)?;
                put_i16(&mut d, 1, to_steps(l.max_angle, DDEG_PER_RAD, "max_angle")?);
                put_i16(&mut d, 3, to_steps(l.min_angle, DDEG_PER_RAD, "min_angle")?);
                put_u16(&mut d, 5, to_steps(l.max_speed, MILLI, "max_speed")?);
            }
            Feedback::SetResponse(r) => {
                d[0] = r.command_id.to_be_bytes()[1];
                d[1] = u8::from(r.zero_set_ok);
                d[2] = r.point_index;
            }
            Feedback::EndVelAcc(l) | Feedback::JointEndVelAcc { limits: l, .. } => {
                if let Feedback::JointEndVelAcc { joint, .. } = fb {
                    joint_1_6(*joint)?;
                }
                put_u16(
                    &mut d,
                    0,
                    to_steps(l.max_linear_vel, MILLI, "max_linear_vel")?,
                );
                put_u16(
                    &mut d,
                    2,
                    to_steps(l.max_angular_vel, MILLI, "max_angular_vel")?,
                );
                put_u16(
                    &mut d,
                    4,
                    to_steps(l.max_linear_acc, MILLI, "max_linear_acc")?,
                );
                put_u16(
                    &mut d,
                    6,
                    to_steps(l.max_angular_acc, MILLI, "max_angular_acc")?,
                );
            }
            Feedback::CollisionLevels(l) => d[..6].copy_from_slice(l),
            Feedback::MotorMaxAccel { motor, max_accel } => {
                d[0] = joint_1_6(*motor)?;
                let per = self.opts.joint_accel_reply_unit.steps_per_unit();
                put_u16(&mut d, 1, to_steps(*max_accel, per, "max_accel")?);
            }
            Feedback::GripperTeachParams(p) => d = p.encode()?,
            Feedback::FirmwareChunk(c) => d = *c,
            Feedback::Leader(c) => return self.encode_command(c),
        }
        Ok(Frame::standard8(self.feedback_id(fb), d))
    }

    /// Decode an arm → host frame.
    ///
    /// # Errors
    /// [`ProtocolError::UnknownId`] for identifiers that are not feedback, `ShortFrame` for
    /// payloads shorter than the layout, `InvalidValue` for impossible raw values.
    pub fn decode_feedback(&self, frame: &Frame) -> ProtocolResult<Feedback> {
        let Some(id) = frame.standard_id() else {
            return Err(ProtocolError::UnknownId(frame.id().raw()));
        };
        let fo = self.opts.feedback_id_offset.add();
        let ctl = self.opts.control_id_offset.add();
        let base = if (0x2A1 + fo..=0x2A8 + fo).contains(&id) {
            id - fo
        } else if fo != 0 && (0x2A1..=0x2A8).contains(&id) {
            // Another arm's feedback on a shared bus, not ours.
            return Err(ProtocolError::UnknownId(id.into()));
        } else {
            id
        };
        let fb = match base {
            ids::ARM_STATUS => {
                let d = need(frame, id, 8)?;
                Feedback::ArmStatus(ArmStatusFrame {
                    ctrl_mode: CtrlMode::from_byte(d[0]),
                    arm_status: ArmStatus::from_byte(d[1]),
                    mode_feed: MoveMode::from_byte(d[2]),
                    teach_status: TeachStatus::from_byte(d[3]),
                    motion_status: MotionStatus::from_byte(d[4]),
                    trajectory_point: d[5],
                    errors: ArmErrorBits(be_u16(d, 6)),
                })
            }
            ids::FB_END_POSE_XY => {
                let d = need(frame, id, 8)?;
                Feedback::EndPoseXY {
                    x: from_steps(be_i32(d, 0), UM_PER_M),
                    y: from_steps(be_i32(d, 4), UM_PER_M),
                }
            }
            ids::FB_END_POSE_Z_RX => {
                let d = need(frame, id, 8)?;
                Feedback::EndPoseZRx {
                    z: from_steps(be_i32(d, 0), UM_PER_M),
                    rx: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            ids::FB_END_POSE_RY_RZ => {
                let d = need(frame, id, 8)?;
                Feedback::EndPoseRyRz {
                    ry: from_steps(be_i32(d, 0), MDEG_PER_RAD),
                    rz: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            0x2A5..=0x2A7 => {
                let d = need(frame, id, 8)?;
                let pair = JointPair::from_index(base - 0x2A5)
                    .ok_or(ProtocolError::UnknownId(id.into()))?;
                Feedback::Joints {
                    pair,
                    first: from_steps(be_i32(d, 0), MDEG_PER_RAD),
                    second: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            ids::FB_GRIPPER => {
                let d = need(frame, id, 7)?;
                Feedback::Gripper(GripperFeedback {
                    stroke: from_steps(be_i32(d, 0), UM_PER_M),
                    effort: from_steps(be_i16(d, 4), MILLI),
                    status: GripperStatusBits(d[6]),
                })
            }
            0x251..=0x256 => {
                let d = need(frame, id, 8)?;
                Feedback::MotorHighSpeed(MotorHighSpeed {
                    joint: motor_index(id, 0x251),
                    speed: from_steps(be_i16(d, 0), MILLI),
                    current: from_steps(be_i16(d, 2), MILLI),
                    position: f64::from(be_i32(d, 4)) * self.opts.high_speed_position_rad_per_count,
                })
            }
            0x261..=0x266 => {
                let d = need(frame, id, 8)?;
                Feedback::MotorLowSpeed(MotorLowSpeed {
                    joint: motor_index(id, 0x261),
                    voltage: from_steps(be_u16(d, 0), DECI),
                    driver_temperature: f64::from(be_i16(d, 2)),
                    motor_temperature: f64::from(i8::from_be_bytes([d[4]])),
                    status: DriverStatusBits(d[5]),
                    bus_current: from_steps(be_u16(d, 6), MILLI),
                })
            }
            ids::MOTOR_LIMITS_REPLY => {
                let d = need(frame, id, 7)?;
                Feedback::MotorLimits(MotorLimits {
                    motor: motor_valid(d[0])?,
                    max_angle: from_steps(be_i16(d, 1), DDEG_PER_RAD),
                    min_angle: from_steps(be_i16(d, 3), DDEG_PER_RAD),
                    max_speed: from_steps(be_u16(d, 5), MILLI),
                })
            }
            ids::SET_RESPONSE => {
                let d = need(frame, id, 2)?;
                Feedback::SetResponse(SetResponse {
                    command_id: 0x400 | u16::from(d[0]),
                    zero_set_ok: d[1] == 0x01,
                    point_index: if frame.len() > 2 { d[2] } else { 0 },
                })
            }
            ids::END_VEL_ACC_REPLY => Feedback::EndVelAcc(vel_acc(need(frame, id, 8)?)),
            0x481..=0x486 => Feedback::JointEndVelAcc {
                joint: motor_index(id, 0x481),
                limits: vel_acc(need(frame, id, 8)?),
            },
            ids::CRASH_PROTECTION_REPLY => {
                let d = need(frame, id, 6)?;
                let mut l = [0u8; 6];
                l.copy_from_slice(&d[..6]);
                Feedback::CollisionLevels(l)
            }
            ids::MAX_ACCEL_REPLY => {
                let d = need(frame, id, 3)?;
                let per = self.opts.joint_accel_reply_unit.steps_per_unit();
                Feedback::MotorMaxAccel {
                    motor: motor_valid(d[0])?,
                    max_accel: from_steps(be_u16(d, 1), per),
                }
            }
            ids::GRIPPER_TEACH_PARAMS_REPLY => {
                Feedback::GripperTeachParams(GripperTeachParams::decode(need(frame, id, 3)?))
            }
            ids::FIRMWARE => Feedback::FirmwareChunk(*frame.data8()),
            _ if id == ids::MODE_CTRL + ctl
                || (ids::JOINT_CTRL_12 + ctl..=ids::JOINT_CTRL_12 + 2 + ctl).contains(&id)
                || id == ids::GRIPPER_CTRL + ctl =>
            {
                Feedback::Leader(self.decode_command(frame)?)
            }
            _ => return Err(ProtocolError::UnknownId(id.into())),
        };
        Ok(fb)
    }
}

fn vel_acc(d: &[u8; 8]) -> EndVelAccLimits {
    EndVelAccLimits {
        max_linear_vel: from_steps(be_u16(d, 0), MILLI),
        max_angular_vel: from_steps(be_u16(d, 2), MILLI),
        max_linear_acc: from_steps(be_u16(d, 4), MILLI),
        max_angular_acc: from_steps(be_u16(d, 6), MILLI),
    }
}

fn motor_valid(b: u8) -> ProtocolResult<u8> {
    if (1..=6).contains(&b) {
        Ok(b)
    } else {
        Err(ProtocolError::InvalidValue {
            field: "motor",
            raw: b.into(),
        })
    }
}

/// Collects 0x4AF chunks into the firmware string. The SDK concatenates every payload,
/// finds `S-V` and takes eight characters (for example `S-V1.6-5`).
#[derive(Clone, Debug, Default)]
pub struct FirmwareAssembler {
    bytes: Vec<u8>,
}

impl FirmwareAssembler {
    /// Longest history kept; the string is short, so older bytes are dropped.
    const MAX_BYTES: usize = 256;

    /// An empty assembler.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one chunk; returns the version once `S-V` and eight characters have arrived.
    pub fn push(&mut self, chunk: &[u8]) -> Option<String> {
        self.bytes.extend_from_slice(chunk);
        if self.bytes.len() > Self::MAX_BYTES {
            let cut = self.bytes.len() - Self::MAX_BYTES;
            self.bytes.drain(..cut);
        }
        self.version()
    }

    /// The version found so far, if any.
    #[must_use]
    pub fn version(&self) -> Option<String> {
        let at = self.bytes.windows(3).position(|w| w == b"S-V")?;
        let v = self.bytes.get(at..at + 8)?;
        Some(String::from_utf8_lossy(v).into_owned())
    }

    /// Forget everything collected.
    pub fn clear(&mut self) {
        self.bytes.clear();
    }
}
