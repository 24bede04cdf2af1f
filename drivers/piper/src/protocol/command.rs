//! Host → arm command frames (AGILEX_CAN.md A.1).

use momastage_can::Frame;

use super::enums::{
    CirclePoint, CtrlMode, DragTeach, EmergencyStop, GripperCode, IdOffset, InstallPosition,
    LimitQuery, Linkage, Load, MitMode, MoveMode, ParamQuery, ParamSet, TrackCtrl,
};
use super::ids;
use super::mit::{self, JointMit};
use super::wire::{
    DDEG_PER_RAD, MDEG_PER_RAD, MILLI, UM_PER_M, be_i16, be_i32, be_u16, from_steps, put_i16,
    put_i32, put_u16, to_steps,
};
use super::{Codec, FeedbackSwitchEncoding, JointPair, ProtocolError, ProtocolResult, need};

/// The "set" marker byte used by several configuration frames.
const SET_MARK: u8 = 0xAE;
/// "Leave unchanged" in 16-bit limit fields (firmware ≥ V1.5-2).
const UNCHANGED: u16 = 0x7FFF;
/// The largest gripper effort the protocol carries, N·m (0x159 B4-5: 0..5000 × 0.001).
/// The field is a u16, but AGILEX_CAN.md gives 0..5000 as its range, so the encoder refuses
/// a larger effort and the decoder refuses a frame that carries one.
pub const GRIPPER_EFFORT_MAX_NM: f64 = 5.0;
/// 0x47A level byte the SDK's message class defaults to; presumably "unchanged", which no
/// source confirms (AGILEX_CAN.md tags it `?`).
pub const COLLISION_LEVEL_UNCHANGED: u8 = 0xFF;

/// 0x150: e-stop, resume, trajectory and drag-teach control.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MotionCtrl1 {
    /// B0. `Resume` (0x02) is also the SDK's reset: it can drop motor power so the arm falls,
    /// and clears all errors (AGILEX_CAN.md P13).
    pub emergency_stop: EmergencyStop,
    /// B1.
    pub track_ctrl: TrackCtrl,
    /// B2.
    pub drag_teach: DragTeach,
    /// B3 trajectory point index (the SDK always sends 0).
    pub trajectory_index: u8,
    /// B4-5 trajectory name index (the SDK always sends 0).
    pub name_index: u16,
    /// B6-7 trajectory CRC16 (the SDK always sends 0).
    pub crc16: u16,
}

impl MotionCtrl1 {
    /// Only the e-stop byte set.
    #[must_use]
    pub const fn estop(e: EmergencyStop) -> Self {
        Self {
            emergency_stop: e,
            track_ctrl: TrackCtrl::Off,
            drag_teach: DragTeach::Off,
            trajectory_index: 0,
            name_index: 0,
            crc16: 0,
        }
    }
}

/// 0x151: control mode, move mode, speed and MIT switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModeCtrl {
    /// B0.
    pub ctrl_mode: CtrlMode,
    /// B1.
    pub move_mode: MoveMode,
    /// B2, 0..=100 %.
    pub speed_percent: u8,
    /// B3.
    pub mit_mode: MitMode,
    /// B4, 0..254 s of dwell at offline trajectory points, 255 = end of trajectory.
    pub residence_time: u8,
    /// B5 (firmware ≥ V1.5-2).
    pub installation: InstallPosition,
}

impl ModeCtrl {
    /// CAN command mode with the given move mode and speed, position/velocity control.
    #[must_use]
    pub const fn can_command(move_mode: MoveMode, speed_percent: u8) -> Self {
        Self {
            ctrl_mode: CtrlMode::CanCommand,
            move_mode,
            speed_percent,
            mit_mode: MitMode::PositionVelocity,
            residence_time: 0,
            installation: InstallPosition::Unchanged,
        }
    }
}

/// 0x159 gripper command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperCtrl {
    /// Opening between the fingers, m (0.001 mm steps, i32).
    pub stroke: f64,
    /// Gripping effort, N·m (0.001 N·m steps, 0..=[`GRIPPER_EFFORT_MAX_NM`]; the vendor docs
    /// write "N/m"). Outside that range encoding and decoding both fail with
    /// [`ProtocolError::OutOfRange`] on `gripper.effort`.
    pub effort: f64,
    /// B6.
    pub code: GripperCode,
    /// B7 = 0xAE: take the current position as zero.
    pub set_zero: bool,
}

/// 0x191 leader arm homing (firmware ≥ V1.7-4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HomeMode {
    /// `01 00 00 …`: restore master-slave.
    RestoreMasterSlave,
    /// `01 01 01 …`: master arm to zero.
    MasterToZero,
    /// `01 00 01 …`: master and slave to zero.
    MasterAndSlaveToZero,
}

/// 0x470 leader/follower configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MasterSlaveConfig {
    /// B0.
    pub linkage: Linkage,
    /// B1: feedback identifiers 0x2Ax move by this.
    pub feedback_offset: IdOffset,
    /// B2: control identifiers 0x15x move by this.
    pub control_offset: IdOffset,
    /// B3: offset of the target identifiers of the control frames a leader emits.
    pub target_offset: IdOffset,
}

/// 0x471 B0: which motor(s).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotorSelect {
    /// One joint motor, 1..=6.
    Joint(u8),
    /// Code 7: all motors. The SDK's code and demos use 7 as "all"; one docstring says 7 is
    /// the gripper (AGILEX_CAN.md P1). This crate follows the code.
    All,
    /// Code 0xFF: all joints including the gripper.
    AllWithGripper,
}

impl MotorSelect {
    fn to_byte(self) -> ProtocolResult<u8> {
        match self {
            Self::Joint(j @ 1..=6) => Ok(j),
            Self::Joint(j) => Err(ProtocolError::OutOfRange {
                field: "motor",
                value: f64::from(j),
            }),
            Self::All => Ok(7),
            Self::AllWithGripper => Ok(0xFF),
        }
    }

    fn from_byte(b: u8) -> ProtocolResult<Self> {
        match b {
            1..=6 => Ok(Self::Joint(b)),
            7 => Ok(Self::All),
            0xFF => Ok(Self::AllWithGripper),
            _ => Err(ProtocolError::InvalidValue {
                field: "motor",
                raw: b.into(),
            }),
        }
    }
}

/// 0x474: set one motor's angle limits and maximum speed. `None` = leave unchanged (0x7FFF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetMotorLimits {
    /// Motor 1..=6.
    pub motor: u8,
    /// Upper angle limit, rad (0.1° steps).
    pub max_angle: Option<f64>,
    /// Lower angle limit, rad (0.1° steps).
    pub min_angle: Option<f64>,
    /// Maximum speed, rad/s (0.001 steps, 0..=3).
    pub max_speed: Option<f64>,
}

/// 0x475: joint zeroing, max acceleration and error clearing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointConfig {
    /// Motor 1..=6, or all (7).
    pub motor: MotorSelect,
    /// Take the current position as zero (B1 = 0xAE).
    pub set_zero: bool,
    /// New max acceleration, rad/s² (B2 = 0xAE marks it valid); `None` leaves it unchanged.
    /// Its unit is [`super::ProtocolOptions::joint_accel_set_unit`]. `None` is sent as
    /// B2 = 0x00, B3-4 = 0x7FFF; a frame with B2 = 0x00 (whatever B3-4 hold) or with B3-4 =
    /// 0x7FFF ("unchanged", firmware ≥ V1.5-2) decodes to `None`.
    pub max_accel: Option<f64>,
    /// Clear the joint's error (B5 = 0xAE).
    pub clear_error: bool,
}

/// 0x477: parameter query and configuration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamQueryCmd {
    /// B0.
    pub query: ParamQuery,
    /// B1.
    pub set: ParamSet,
    /// B2: switch the periodic 0x481-0x486 feedback; `None` = no change. Which byte means
    /// "on" is [`super::ProtocolOptions::feedback_switch`].
    pub periodic_end_vel_acc: Option<bool>,
    /// B3-4: end load, when set (B3 = 0xAE). `None` is sent as B3 = 0x00, B4 = 0x03 (the
    /// SDK's default); without B3 = 0xAE the decoder ignores B4.
    pub load: Option<Load>,
}

impl ParamQueryCmd {
    /// Only a query.
    #[must_use]
    pub const fn query(query: ParamQuery) -> Self {
        Self {
            query,
            set: ParamSet::None,
            periodic_end_vel_acc: None,
            load: None,
        }
    }
}

/// 0x479: end-effector velocity and acceleration limits; `None` = unchanged (0x7FFF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetEndVelAcc {
    /// m/s (0.001 steps).
    pub max_linear_vel: Option<f64>,
    /// rad/s (0.001 steps).
    pub max_angular_vel: Option<f64>,
    /// m/s² (0.001 steps).
    pub max_linear_acc: Option<f64>,
    /// rad/s² (0.001 steps).
    pub max_angular_acc: Option<f64>,
}

/// Every host → arm frame.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Command {
    /// 0x150.
    MotionCtrl1(MotionCtrl1),
    /// 0x151.
    ModeCtrl(ModeCtrl),
    /// 0x152: X, Y in m (0.001 mm steps).
    EndPoseXY {
        /// m.
        x: f64,
        /// m.
        y: f64,
    },
    /// 0x153: Z in m, RX in rad (0.001° steps).
    EndPoseZRx {
        /// m.
        z: f64,
        /// rad.
        rx: f64,
    },
    /// 0x154: RY, RZ in rad (0.001° steps, Euler angles).
    EndPoseRyRz {
        /// rad.
        ry: f64,
        /// rad.
        rz: f64,
    },
    /// 0x155-0x157: two joint targets in rad (0.001° steps).
    JointCtrl {
        /// Which pair.
        pair: JointPair,
        /// Lower-numbered joint, rad.
        first: f64,
        /// Higher-numbered joint, rad.
        second: f64,
    },
    /// 0x158.
    CircleUpdate(CirclePoint),
    /// 0x159.
    GripperCtrl(GripperCtrl),
    /// 0x15A-0x15F (firmware ≥ V1.5-2).
    JointMit(JointMit),
    /// 0x191.
    MasterArmHome(HomeMode),
    /// 0x470.
    MasterSlaveConfig(MasterSlaveConfig),
    /// 0x471. Disabling removes motor power at once.
    MotorEnable {
        /// Which motor(s).
        motor: MotorSelect,
        /// Enable (B1 = 0x02) or disable (0x01).
        enable: bool,
    },
    /// 0x472: ask for limits; the reply comes on 0x473 or 0x47C.
    QueryMotorLimits {
        /// Motor 1..=6.
        motor: u8,
        /// Which limits.
        query: LimitQuery,
    },
    /// 0x474.
    SetMotorLimits(SetMotorLimits),
    /// 0x475.
    JointConfig(JointConfig),
    /// 0x476 as a host response, deprecated since SDK 0.5.0 (the arm now uses 0x476 for its
    /// own responses). Kept so a log containing it decodes.
    LegacyResponse {
        /// B0.
        index: u8,
        /// B1.
        flag: u8,
    },
    /// 0x477.
    ParamQuery(ParamQueryCmd),
    /// 0x479.
    SetEndVelAcc(SetEndVelAcc),
    /// 0x47A: collision protection level per joint, 0 = off, 1..=8 thresholds,
    /// [`COLLISION_LEVEL_UNCHANGED`] presumably unchanged.
    CrashProtection([u8; 6]),
    /// 0x47D (firmware ≥ V1.5-2).
    GripperTeachParams(super::GripperTeachParams),
    /// 0x4AF `01 00 …`: ask for the firmware string; the reply comes as several 0x4AF
    /// frames. Decoding takes only B0 = 0x01 as this request.
    FirmwareQuery,
}

fn opt_u16(v: Option<f64>, per: f64, field: &'static str) -> ProtocolResult<u16> {
    match v {
        None => Ok(UNCHANGED),
        Some(x) => {
            let raw: u16 = to_steps(x, per, field)?;
            if raw == UNCHANGED {
                return Err(ProtocolError::OutOfRange { field, value: x });
            }
            Ok(raw)
        }
    }
}

fn opt_i16(v: Option<f64>, per: f64, field: &'static str) -> ProtocolResult<i16> {
    match v {
        None => Ok(0x7FFF),
        Some(x) => {
            let raw: i16 = to_steps(x, per, field)?;
            if raw == 0x7FFF {
                return Err(ProtocolError::OutOfRange { field, value: x });
            }
            Ok(raw)
        }
    }
}

fn un_u16(raw: u16, per: f64) -> Option<f64> {
    (raw != UNCHANGED).then(|| from_steps(raw, per))
}

fn un_i16(raw: i16, per: f64) -> Option<f64> {
    (raw != 0x7FFF).then(|| from_steps(raw, per))
}

fn motor_1_6(m: u8, field: &'static str) -> ProtocolResult<u8> {
    if (1..=6).contains(&m) {
        Ok(m)
    } else {
        Err(ProtocolError::OutOfRange {
            field,
            value: f64::from(m),
        })
    }
}

fn mark(flag: bool) -> u8 {
    if flag { SET_MARK } else { 0 }
}

/// The 0x159 effort if it is within 0..=[`GRIPPER_EFFORT_MAX_NM`]; shared by the encoder and
/// the decoder so both accept exactly the same efforts.
fn gripper_effort(effort: f64) -> ProtocolResult<f64> {
    if (0.0..=GRIPPER_EFFORT_MAX_NM).contains(&effort) {
        Ok(effort)
    } else {
        Err(ProtocolError::OutOfRange {
            field: "gripper.effort",
            value: effort,
        })
    }
}

/// 0x151 B2 if it is 0..=100 %; shared by the encoder and the decoder.
fn speed_percent(speed: u8) -> ProtocolResult<u8> {
    if speed <= 100 {
        Ok(speed)
    } else {
        Err(ProtocolError::OutOfRange {
            field: "speed_percent",
            value: f64::from(speed),
        })
    }
}

/// A 0x47A level if it is 0..=8 or [`COLLISION_LEVEL_UNCHANGED`]; shared by the encoder and
/// the decoder.
fn collision_level(level: u8) -> ProtocolResult<u8> {
    if level <= 8 || level == COLLISION_LEVEL_UNCHANGED {
        Ok(level)
    } else {
        Err(ProtocolError::OutOfRange {
            field: "collision_level",
            value: f64::from(level),
        })
    }
}

fn unmark(b: u8, field: &'static str) -> ProtocolResult<bool> {
    match b {
        0 => Ok(false),
        SET_MARK => Ok(true),
        raw => Err(ProtocolError::InvalidValue {
            field,
            raw: raw.into(),
        }),
    }
}

impl Codec {
    /// The identifier a command is sent on (including the control-id offset for 0x15x).
    #[must_use]
    pub fn command_id(&self, cmd: &Command) -> u16 {
        let ctl = self.opts.control_id_offset.add();
        match cmd {
            Command::MotionCtrl1(_) => ids::MOTION_CTRL_1 + ctl,
            Command::ModeCtrl(_) => ids::MODE_CTRL + ctl,
            Command::EndPoseXY { .. } => ids::END_POSE_XY + ctl,
            Command::EndPoseZRx { .. } => ids::END_POSE_Z_RX + ctl,
            Command::EndPoseRyRz { .. } => ids::END_POSE_RY_RZ + ctl,
            Command::JointCtrl { pair, .. } => {
                // index() is 0..=2.
                #[allow(clippy::cast_possible_truncation, reason = "0..=2")]
                let i = pair.index() as u16;
                ids::JOINT_CTRL_12 + i + ctl
            }
            Command::CircleUpdate(_) => ids::CIRCLE_UPDATE + ctl,
            Command::GripperCtrl(_) => ids::GRIPPER_CTRL + ctl,
            Command::JointMit(m) => ids::JOINT_MIT_1 + u16::from(m.joint.saturating_sub(1)) + ctl,
            Command::MasterArmHome(_) => ids::MASTER_ARM_HOME,
            Command::MasterSlaveConfig(_) => ids::MASTER_SLAVE_CONFIG,
            Command::MotorEnable { .. } => ids::MOTOR_ENABLE,
            Command::QueryMotorLimits { .. } => ids::QUERY_MOTOR_LIMITS,
            Command::SetMotorLimits(_) => ids::SET_MOTOR_LIMITS,
            Command::JointConfig(_) => ids::JOINT_CONFIG,
            Command::LegacyResponse { .. } => ids::SET_RESPONSE,
            Command::ParamQuery(_) => ids::PARAM_QUERY,
            Command::SetEndVelAcc(_) => ids::SET_END_VEL_ACC,
            Command::CrashProtection(_) => ids::CRASH_PROTECTION,
            Command::GripperTeachParams(_) => ids::GRIPPER_TEACH_PARAMS,
            Command::FirmwareQuery => ids::FIRMWARE,
        }
    }

    /// Encode a command as an 8-byte frame.
    ///
    /// # Errors
    /// [`ProtocolError::OutOfRange`] when a value does not fit its field (a speed above
    /// 100 %, a joint index 7, NaN, an effort above 5 N·m).
    pub fn encode_command(&self, cmd: &Command) -> ProtocolResult<Frame> {
        let mut d = [0u8; 8];
        match cmd {
            Command::MotionCtrl1(m) => {
                d[0] = m.emergency_stop.to_byte();
                d[1] = m.track_ctrl.to_byte();
                d[2] = m.drag_teach.to_byte();
                d[3] = m.trajectory_index;
                put_u16(&mut d, 4, m.name_index);
                put_u16(&mut d, 6, m.crc16);
            }
            Command::ModeCtrl(m) => {
                d[0] = m.ctrl_mode.to_byte();
                d[1] = m.move_mode.to_byte();
                d[2] = speed_percent(m.speed_percent)?;
                d[3] = m.mit_mode.to_byte();
                d[4] = m.residence_time;
                d[5] = m.installation.to_byte();
            }
            Command::EndPoseXY { x, y } => {
                put_i32(&mut d, 0, to_steps(*x, UM_PER_M, "x")?);
                put_i32(&mut d, 4, to_steps(*y, UM_PER_M, "y")?);
            }
            Command::EndPoseZRx { z, rx } => {
                put_i32(&mut d, 0, to_steps(*z, UM_PER_M, "z")?);
                put_i32(&mut d, 4, to_steps(*rx, MDEG_PER_RAD, "rx")?);
            }
            Command::EndPoseRyRz { ry, rz } => {
                put_i32(&mut d, 0, to_steps(*ry, MDEG_PER_RAD, "ry")?);
                put_i32(&mut d, 4, to_steps(*rz, MDEG_PER_RAD, "rz")?);
            }
            Command::JointCtrl { first, second, .. } => {
                put_i32(&mut d, 0, to_steps(*first, MDEG_PER_RAD, "joint")?);
                put_i32(&mut d, 4, to_steps(*second, MDEG_PER_RAD, "joint")?);
            }
            Command::CircleUpdate(p) => d[0] = p.to_byte(),
            Command::GripperCtrl(g) => {
                let effort = gripper_effort(g.effort)?;
                put_i32(&mut d, 0, to_steps(g.stroke, UM_PER_M, "gripper.stroke")?);
                put_u16(&mut d, 4, to_steps(effort, MILLI, "gripper.effort")?);
                d[6] = g.code.to_byte();
                d[7] = mark(g.set_zero);
            }
            Command::JointMit(m) => {
                motor_1_6(m.joint, "mit.joint")?;
                d = mit::encode(m, &self.mit_ranges())?;
            }
            Command::MasterArmHome(mode) => {
                d[0] = 0x01;
                (d[1], d[2]) = match mode {
                    HomeMode::RestoreMasterSlave => (0, 0),
                    HomeMode::MasterToZero => (1, 1),
                    HomeMode::MasterAndSlaveToZero => (0, 1),
                };
            }
            Command::MasterSlaveConfig(c) => {
                d[0] = c.linkage.to_byte();
                d[1] = c.feedback_offset.to_byte();
                d[2] = c.control_offset.to_byte();
                d[3] = c.target_offset.to_byte();
            }
            Command::MotorEnable { motor, enable } => {
                d[0] = motor.to_byte()?;
                d[1] = if *enable { 0x02 } else { 0x01 };
            }
            Command::QueryMotorLimits { motor, query } => {
                d[0] = motor_1_6(*motor, "motor")?;
                d[1] = query.to_byte();
            }
            Command::SetMotorLimits(l) => {
                d[0] = motor_1_6(l.motor, "motor")?;
                put_i16(&mut d, 1, opt_i16(l.max_angle, DDEG_PER_RAD, "max_angle")?);
                put_i16(&mut d, 3, opt_i16(l.min_angle, DDEG_PER_RAD, "min_angle")?);
                put_u16(&mut d, 5, opt_u16(l.max_speed, MILLI, "max_speed")?);
            }
            Command::JointConfig(c) => {
                d[0] = match c.motor {
                    MotorSelect::AllWithGripper => {
                        return Err(ProtocolError::OutOfRange {
                            field: "motor",
                            value: 255.0,
                        });
                    }
                    m => m.to_byte()?,
                };
                d[1] = mark(c.set_zero);
                d[2] = mark(c.max_accel.is_some());
                let per = self.opts.joint_accel_set_unit.steps_per_unit();
                put_u16(&mut d, 3, opt_u16(c.max_accel, per, "max_accel")?);
                d[5] = mark(c.clear_error);
            }
            Command::LegacyResponse { index, flag } => {
                d[0] = *index;
                d[1] = *flag;
            }
            Command::ParamQuery(q) => {
                d[0] = q.query.to_byte();
                d[1] = q.set.to_byte();
                d[2] = match (q.periodic_end_vel_acc, self.opts.feedback_switch) {
                    (None, _) => 0x00,
                    (Some(true), FeedbackSwitchEncoding::EnableIs02)
                    | (Some(false), FeedbackSwitchEncoding::EnableIs01) => 0x02,
                    (Some(false), FeedbackSwitchEncoding::EnableIs02)
                    | (Some(true), FeedbackSwitchEncoding::EnableIs01) => 0x01,
                };
                match q.load {
                    // The SDK's default load byte is 3 ("invalid") when not set.
                    None => d[4] = Load::Invalid.to_byte(),
                    Some(l) => {
                        d[3] = SET_MARK;
                        d[4] = l.to_byte();
                    }
                }
            }
            Command::SetEndVelAcc(s) => {
                put_u16(
                    &mut d,
                    0,
                    opt_u16(s.max_linear_vel, MILLI, "max_linear_vel")?,
                );
                put_u16(
                    &mut d,
                    2,
                    opt_u16(s.max_angular_vel, MILLI, "max_angular_vel")?,
                );
                put_u16(
                    &mut d,
                    4,
                    opt_u16(s.max_linear_acc, MILLI, "max_linear_acc")?,
                );
                put_u16(
                    &mut d,
                    6,
                    opt_u16(s.max_angular_acc, MILLI, "max_angular_acc")?,
                );
            }
            Command::CrashProtection(levels) => {
                for (i, l) in levels.iter().enumerate() {
                    d[i] = collision_level(*l)?;
                }
            }
            Command::GripperTeachParams(p) => d = p.encode()?,
            Command::FirmwareQuery => d[0] = 0x01,
        }
        Ok(Frame::standard8(self.command_id(cmd), d))
    }

    /// Decode a host → arm frame (used by the simulated arm, by log tools, and for frames a
    /// leader arm emits).
    ///
    /// The decoder accepts exactly the frames [`Codec::encode_command`] can produce, up to the
    /// bytes the protocol ignores: a decoded command re-encodes to the same identifier and the
    /// same bytes, except that reserved bytes come back as 0x00 and two spellings come back
    /// as the encoder writes them: a 0x475 acceleration "unchanged" (B2 = 0x00 with any
    /// B3-4, or B3-4 = 0x7FFF) as B2 = 0x00, B3-4 = 0x7FFF, and a 0x477 B4 without
    /// B3 = 0xAE as 0x03.
    ///
    /// # Errors
    /// [`ProtocolError::UnknownId`] for identifiers that are not commands, `ShortFrame`,
    /// `InvalidValue` or `Checksum` for malformed payloads, and `OutOfRange` for a value the
    /// encoder would refuse (a speed above 100 %, a gripper effort above 5 N·m), with the
    /// same field name and value the encoder reports.
    pub fn decode_command(&self, frame: &Frame) -> ProtocolResult<Command> {
        let Some(id) = frame.standard_id() else {
            return Err(ProtocolError::UnknownId(frame.id().raw()));
        };
        let ctl = self.opts.control_id_offset.add();
        let base = if (0x150 + ctl..=0x15F + ctl).contains(&id) {
            id - ctl
        } else if ctl != 0 && (0x150..=0x15F).contains(&id) {
            // Control frames for another arm on a shared bus.
            return Err(ProtocolError::UnknownId(id.into()));
        } else {
            id
        };
        let cmd = match base {
            ids::MOTION_CTRL_1 => {
                let d = need(frame, id, 3)?;
                Command::MotionCtrl1(MotionCtrl1 {
                    emergency_stop: EmergencyStop::from_byte(d[0]),
                    track_ctrl: TrackCtrl::from_byte(d[1]),
                    drag_teach: DragTeach::from_byte(d[2]),
                    trajectory_index: d[3],
                    name_index: be_u16(d, 4),
                    crc16: be_u16(d, 6),
                })
            }
            ids::MODE_CTRL => {
                let d = need(frame, id, 4)?;
                Command::ModeCtrl(ModeCtrl {
                    ctrl_mode: CtrlMode::from_byte(d[0]),
                    move_mode: MoveMode::from_byte(d[1]),
                    speed_percent: speed_percent(d[2])?,
                    mit_mode: MitMode::from_byte(d[3]),
                    residence_time: d[4],
                    installation: InstallPosition::from_byte(d[5]),
                })
            }
            ids::END_POSE_XY => {
                let d = need(frame, id, 8)?;
                Command::EndPoseXY {
                    x: from_steps(be_i32(d, 0), UM_PER_M),
                    y: from_steps(be_i32(d, 4), UM_PER_M),
                }
            }
            ids::END_POSE_Z_RX => {
                let d = need(frame, id, 8)?;
                Command::EndPoseZRx {
                    z: from_steps(be_i32(d, 0), UM_PER_M),
                    rx: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            ids::END_POSE_RY_RZ => {
                let d = need(frame, id, 8)?;
                Command::EndPoseRyRz {
                    ry: from_steps(be_i32(d, 0), MDEG_PER_RAD),
                    rz: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            0x155..=0x157 => {
                let d = need(frame, id, 8)?;
                let pair = JointPair::from_index(base - 0x155)
                    .ok_or(ProtocolError::UnknownId(id.into()))?;
                Command::JointCtrl {
                    pair,
                    first: from_steps(be_i32(d, 0), MDEG_PER_RAD),
                    second: from_steps(be_i32(d, 4), MDEG_PER_RAD),
                }
            }
            ids::CIRCLE_UPDATE => {
                let d = need(frame, id, 1)?;
                Command::CircleUpdate(CirclePoint::from_byte(d[0]))
            }
            ids::GRIPPER_CTRL => {
                let d = need(frame, id, 7)?;
                Command::GripperCtrl(GripperCtrl {
                    stroke: from_steps(be_i32(d, 0), UM_PER_M),
                    effort: gripper_effort(from_steps(be_u16(d, 4), MILLI))?,
                    code: GripperCode::from_byte(d[6]),
                    set_zero: unmark(d[7], "gripper.set_zero")?,
                })
            }
            0x15A..=0x15F => {
                let d = need(frame, id, 8)?;
                // 1..=6 by the match arm.
                #[allow(clippy::cast_possible_truncation, reason = "1..=6")]
                let joint = (base - 0x159) as u8;
                Command::JointMit(mit::decode(joint, id, d, &self.mit_ranges())?)
            }
            ids::MASTER_ARM_HOME => {
                let d = need(frame, id, 3)?;
                Command::MasterArmHome(match (d[0], d[1], d[2]) {
                    (1, 0, 0) => HomeMode::RestoreMasterSlave,
                    (1, 1, 1) => HomeMode::MasterToZero,
                    (1, 0, 1) => HomeMode::MasterAndSlaveToZero,
                    _ => {
                        return Err(ProtocolError::InvalidValue {
                            field: "home_mode",
                            raw: u32::from_be_bytes([0, d[0], d[1], d[2]]),
                        });
                    }
                })
            }
            ids::MASTER_SLAVE_CONFIG => {
                let d = need(frame, id, 4)?;
                Command::MasterSlaveConfig(MasterSlaveConfig {
                    linkage: Linkage::from_byte(d[0]),
                    feedback_offset: IdOffset::from_byte(d[1]),
                    control_offset: IdOffset::from_byte(d[2]),
                    target_offset: IdOffset::from_byte(d[3]),
                })
            }
            ids::MOTOR_ENABLE => {
                let d = need(frame, id, 2)?;
                Command::MotorEnable {
                    motor: MotorSelect::from_byte(d[0])?,
                    enable: match d[1] {
                        0x02 => true,
                        0x01 => false,
                        raw => {
                            return Err(ProtocolError::InvalidValue {
                                field: "enable",
                                raw: raw.into(),
                            });
                        }
                    },
                }
            }
            ids::QUERY_MOTOR_LIMITS => {
                let d = need(frame, id, 2)?;
                Command::QueryMotorLimits {
                    motor: motor_raw(d[0])?,
                    query: LimitQuery::from_byte(d[1]),
                }
            }
            ids::SET_MOTOR_LIMITS => {
                let d = need(frame, id, 7)?;
                Command::SetMotorLimits(SetMotorLimits {
                    motor: motor_raw(d[0])?,
                    max_angle: un_i16(be_i16(d, 1), DDEG_PER_RAD),
                    min_angle: un_i16(be_i16(d, 3), DDEG_PER_RAD),
                    max_speed: un_u16(be_u16(d, 5), MILLI),
                })
            }
            ids::JOINT_CONFIG => {
                let d = need(frame, id, 6)?;
                let motor = match MotorSelect::from_byte(d[0])? {
                    MotorSelect::AllWithGripper => {
                        return Err(ProtocolError::InvalidValue {
                            field: "motor",
                            raw: 0xFF,
                        });
                    }
                    m => m,
                };
                let per = self.opts.joint_accel_set_unit.steps_per_unit();
                let accel_valid = unmark(d[2], "accel_valid")?;
                Command::JointConfig(JointConfig {
                    motor,
                    set_zero: unmark(d[1], "set_zero")?,
                    max_accel: if accel_valid {
                        un_u16(be_u16(d, 3), per)
                    } else {
                        None
                    },
                    clear_error: unmark(d[5], "clear_error")?,
                })
            }
            ids::SET_RESPONSE => {
                let d = need(frame, id, 2)?;
                Command::LegacyResponse {
                    index: d[0],
                    flag: d[1],
                }
            }
            ids::PARAM_QUERY => {
                let d = need(frame, id, 5)?;
                let enable_byte = match self.opts.feedback_switch {
                    FeedbackSwitchEncoding::EnableIs02 => 0x02,
                    FeedbackSwitchEncoding::EnableIs01 => 0x01,
                };
                Command::ParamQuery(ParamQueryCmd {
                    query: ParamQuery::from_byte(d[0]),
                    set: ParamSet::from_byte(d[1]),
                    periodic_end_vel_acc: match d[2] {
                        0x00 => None,
                        0x01 | 0x02 => Some(d[2] == enable_byte),
                        raw => {
                            return Err(ProtocolError::InvalidValue {
                                field: "feedback_switch",
                                raw: raw.into(),
                            });
                        }
                    },
                    load: unmark(d[3], "load_valid")?.then(|| Load::from_byte(d[4])),
                })
            }
            ids::SET_END_VEL_ACC => {
                let d = need(frame, id, 8)?;
                Command::SetEndVelAcc(SetEndVelAcc {
                    max_linear_vel: un_u16(be_u16(d, 0), MILLI),
                    max_angular_vel: un_u16(be_u16(d, 2), MILLI),
                    max_linear_acc: un_u16(be_u16(d, 4), MILLI),
                    max_angular_acc: un_u16(be_u16(d, 6), MILLI),
                })
            }
            ids::CRASH_PROTECTION => {
                let d = need(frame, id, 6)?;
                let mut levels = [0u8; 6];
                for (l, b) in levels.iter_mut().zip(&d[..6]) {
                    *l = collision_level(*b)?;
                }
                Command::CrashProtection(levels)
            }
            ids::GRIPPER_TEACH_PARAMS => {
                let d = need(frame, id, 3)?;
                Command::GripperTeachParams(super::GripperTeachParams::decode(d))
            }
            ids::FIRMWARE => {
                // The request is `01 00 …`; any other first byte (a firmware reply chunk, for
                // one) is not a request.
                let d = need(frame, id, 1)?;
                if d[0] != 0x01 {
                    return Err(ProtocolError::InvalidValue {
                        field: "firmware_query",
                        raw: d[0].into(),
                    });
                }
                Command::FirmwareQuery
            }
            _ => return Err(ProtocolError::UnknownId(id.into())),
        };
        Ok(cmd)
    }
}

fn motor_raw(b: u8) -> ProtocolResult<u8> {
    if (1..=6).contains(&b) {
        Ok(b)
    } else {
        Err(ProtocolError::InvalidValue {
            field: "motor",
            raw: b.into(),
        })
    }
}
