//! The Tracer CAN protocol, AgileX "protocol V2" (AGILEX_CAN.md section B), as pure values.
//!
//! [`Command`] is what the host sends, [`Feedback`] what the base sends, [`Codec`] converts
//! both ways (the simulated base uses the same code). Units: m, m/s, rad/s, A, V, °C.
//! Unsure rows of the reference are [`ProtocolOptions`] fields or say so on the field.

#[cfg(test)]
mod tests;

use std::f64::consts::PI;

use momastage_can::Frame;

/// Frame identifiers.
pub mod ids {
    /// 0x111 motion command.
    pub const MOTION_CMD: u16 = 0x111;
    /// 0x121 light command.
    pub const LIGHT_CMD: u16 = 0x121;
    /// 0x421 control-mode set.
    pub const CONTROL_MODE: u16 = 0x421;
    /// 0x441 state reset / error clear.
    pub const FAULT_CLEAR: u16 = 0x441;
    /// 0x411 version request (Scout V2 manual, pyagxrobots).
    pub const VERSION_REQUEST: u16 = 0x411;
    /// 0x211 system state.
    pub const SYSTEM_STATE: u16 = 0x211;
    /// 0x221 motion state.
    pub const MOTION_STATE: u16 = 0x221;
    /// 0x231 light state.
    pub const LIGHT_STATE: u16 = 0x231;
    /// 0x241 RC state (generic V2; not in the Tracer manual).
    pub const RC_STATE: u16 = 0x241;
    /// 0x251 motor 1 high-speed info (0x252 motor 2).
    pub const MOTOR_HIGH_SPEED_1: u16 = 0x251;
    /// 0x261 motor 1 low-speed info (0x262 motor 2).
    pub const MOTOR_LOW_SPEED_1: u16 = 0x261;
    /// 0x311 wheel odometry.
    pub const ODOMETRY: u16 = 0x311;
    /// 0x361 BMS basic.
    pub const BMS: u16 = 0x361;
    /// 0x362 BMS alarms.
    pub const BMS_STATUS: u16 = 0x362;
    /// 0x41A version reply (Scout V2 manual, pyagxrobots).
    pub const VERSION_REPLY: u16 = 0x41A;
    /// 0x4A1 version request and ASCII reply (ugv_sdk v0.10).
    pub const VERSION_ASCII: u16 = 0x4A1;
}

/// Why a frame could not be encoded or decoded.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Not a Tracer frame in this direction.
    #[error("unknown Tracer frame identifier {0:#05x}")]
    UnknownId(u32),
    /// Fewer bytes than the layout needs.
    #[error("frame {id:#05x} has {len} bytes, needs {need}")]
    ShortFrame {
        /// Identifier.
        id: u16,
        /// Bytes present.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
    /// A value that does not fit its field.
    #[error("{field} = {value} is outside what the frame can carry")]
    OutOfRange {
        /// Field.
        field: &'static str,
        /// Value in SI units.
        value: f64,
    },
    /// A raw value not allowed in its field.
    #[error("{field} has invalid raw value {raw:#x}")]
    InvalidValue {
        /// Field.
        field: &'static str,
        /// Raw value.
        raw: u32,
    },
}

/// Result alias.
pub type ProtocolResult<T> = Result<T, ProtocolError>;

/// Payload length of the one-byte control frames 0x421 and 0x441 (AGILEX_CAN.md T5: the
/// manuals say DLC 1, ugv_sdk sends 8; the firmware accepts at least one of them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ShortFrameDlc {
    /// DLC 1, per the manuals and pyagxrobots.
    One,
    /// DLC 8 with zero padding, per ugv_sdk.
    Eight,
}

/// Choices where the sources disagree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ProtocolOptions {
    /// T5: DLC of 0x421 and 0x441. Default: 8, as ugv_sdk (the reference C oracle) sends.
    pub control_frame_dlc: ShortFrameDlc,
    /// T3: identifier of the version request, 0x411 (Scout V2 manual, pyagxrobots; default)
    /// or 0x4A1 (ugv_sdk). Probe both on hardware.
    pub version_request_id: u16,
}

impl Default for ProtocolOptions {
    fn default() -> Self {
        Self {
            control_frame_dlc: ShortFrameDlc::Eight,
            version_request_id: ids::VERSION_REQUEST,
        }
    }
}

/// 0x421 B0 / 0x211 B1: control mode. Only 0x01 (CAN command) means the same in every
/// source (AGILEX_CAN.md T1); other values are kept raw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ControlMode {
    /// 0x01: CAN command mode.
    CanCommand,
    /// Any other value: standby, RC, serial or app depending on the manual edition.
    Other(u8),
}

impl ControlMode {
    /// Decode.
    #[must_use]
    pub const fn from_byte(b: u8) -> Self {
        if b == 0x01 {
            Self::CanCommand
        } else {
            Self::Other(b)
        }
    }
    /// Encode.
    #[must_use]
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::CanCommand => 0x01,
            Self::Other(b) => b,
        }
    }
}

/// 0x211 B0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum VehicleState {
    /// 0x00.
    Normal,
    /// 0x01.
    EmergencyStop,
    /// 0x02.
    SystemException,
    /// Anything else.
    Unknown(u8),
}

impl VehicleState {
    /// Decode.
    #[must_use]
    pub const fn from_byte(b: u8) -> Self {
        match b {
            0 => Self::Normal,
            1 => Self::EmergencyStop,
            2 => Self::SystemException,
            o => Self::Unknown(o),
        }
    }
    /// Encode.
    #[must_use]
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::Normal => 0,
            Self::EmergencyStop => 1,
            Self::SystemException => 2,
            Self::Unknown(b) => b,
        }
    }
}

/// Which source's meaning to use for the 0x211 error bits (AGILEX_CAN.md B.3, T2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ErrorBitMap {
    /// ugv_sdk's masks on the 16-bit value (the C parser is the reference oracle).
    UgvSdk,
    /// The English Tracer manual (byte B4 = high byte).
    TracerManual,
}

/// 0x211 B4-5 as a 16-bit value (B4 = high byte). Sources disagree on the meaning of the
/// bits, so the raw value is kept and [`BaseErrorBits::describe`] names them per source.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
pub struct BaseErrorBits(pub u16);

impl BaseErrorBits {
    /// Whether any bit is set.
    #[must_use]
    pub const fn any(self) -> bool {
        self.0 != 0
    }

    /// Names of the set bits under `map`; unnamed bits appear as `bit N`.
    #[must_use]
    pub fn describe(self, map: ErrorBitMap) -> Vec<String> {
        let names: &[(u16, &str)] = match map {
            ErrorBitMap::UgvSdk => &[
                (0x0001, "battery fault"),
                (0x0002, "battery warning"),
                (0x0004, "RC signal lost"),
                (0x0008, "motor 1 communication"),
                (0x0010, "motor 2 communication"),
                (0x0020, "motor 3 communication"),
                (0x0040, "motor 4 communication"),
                (0x0080, "steering encoder"),
                (0x0100, "motor driver error"),
                (0x0200, "high-level communication error"),
            ],
            ErrorBitMap::TracerManual => &[
                (0x0100, "battery under-voltage fault"),
                (0x0200, "battery under-voltage warning"),
                (0x0400, "RC link lost"),
                (0x0800, "motor driver 1 lost"),
                (0x4000, "motor driver 2 lost"),
                (0x0001, "motor driver abnormal"),
            ],
        };
        (0..16)
            .map(|b| 1u16 << b)
            .filter(|m| self.0 & m != 0)
            .map(|m| {
                names.iter().find(|(k, _)| *k == m).map_or_else(
                    || format!("bit {}", m.trailing_zeros()),
                    |(_, n)| (*n).to_owned(),
                )
            })
            .collect()
    }
}

/// 0x121 B1 / 0x231 B1 light mode. The protocol defines 0x00..=0x03; any other byte is
/// refused by the decoders ([`ProtocolError::InvalidValue`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum LightMode {
    /// 0x00.
    Off,
    /// 0x01.
    On,
    /// 0x02.
    Breathing,
    /// 0x03, brightness from the brightness byte.
    Custom,
}

impl LightMode {
    /// Every defined mode, in wire order.
    pub const ALL: [Self; 4] = [Self::Off, Self::On, Self::Breathing, Self::Custom];

    /// Decode; `None` for a byte the protocol does not define.
    #[must_use]
    pub const fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Off),
            1 => Some(Self::On),
            2 => Some(Self::Breathing),
            3 => Some(Self::Custom),
            _ => None,
        }
    }
    /// Encode.
    #[must_use]
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::Off => 0,
            Self::On => 1,
            Self::Breathing => 2,
            Self::Custom => 3,
        }
    }
}

/// Highest brightness 0x121 B2 / 0x231 B2 may carry (percent).
pub const LIGHT_BRIGHTNESS_MAX: u8 = 100;

/// 0x121 and 0x231 payload. The Tracer has a front light only: B3-6 are reserved (the
/// generic V2 layout puts a rear light there) and are sent as zero and ignored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Light {
    /// B0: the host controls the lights (0x01), else the base does (0x00).
    pub host_control: bool,
    /// B1.
    pub front_mode: LightMode,
    /// B2: 0..=100 %, used only in [`LightMode::Custom`].
    pub front_brightness: u8,
    /// B7: rolling counter, +1 per frame.
    pub count: u8,
}

/// 0x441 B0: which latched error to clear. These three codes are every value the protocol
/// defines; the decoder refuses any other byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultClearTarget {
    /// 0x00: every error.
    All,
    /// 0x01: motor 1's errors.
    Motor1,
    /// 0x02: motor 2's errors.
    Motor2,
}

impl FaultClearTarget {
    /// Every defined code, in wire order.
    pub const ALL: [Self; 3] = [Self::All, Self::Motor1, Self::Motor2];

    /// Decode; `None` for a byte the protocol does not define.
    #[must_use]
    pub const fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::All),
            1 => Some(Self::Motor1),
            2 => Some(Self::Motor2),
            _ => None,
        }
    }

    /// Encode.
    #[must_use]
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::All => 0,
            Self::Motor1 => 1,
            Self::Motor2 => 2,
        }
    }

    /// Whether clearing with this code clears motor `motor` (1 or 2).
    #[must_use]
    pub const fn covers(self, motor: u8) -> bool {
        match self {
            Self::All => true,
            Self::Motor1 => motor == 1,
            Self::Motor2 => motor == 2,
        }
    }
}

/// Every host → base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Command {
    /// 0x111: body velocity. Send every 20 ms; the base's receive timeout is 500 ms.
    Motion {
        /// m/s, + forward (mm/s steps).
        linear: f64,
        /// rad/s, + counter-clockwise (0.001 steps).
        angular: f64,
    },
    /// 0x121.
    Light(Light),
    /// 0x421.
    SetControlMode(ControlMode),
    /// 0x441. ugv_sdk has no working encoder for this frame (T6); the layout is the manual's.
    ClearFaults(FaultClearTarget),
    /// Version request, B0 = 0x01, on [`ProtocolOptions::version_request_id`].
    VersionRequest,
}

/// 0x211.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SystemState {
    /// B0.
    pub vehicle_state: VehicleState,
    /// B1.
    pub control_mode: ControlMode,
    /// B2-3, V (0.1 steps).
    pub battery_voltage: f64,
    /// B4-5.
    pub errors: BaseErrorBits,
    /// B7 rolling counter.
    pub count: u8,
}

/// 0x241 (generic V2, not in the Tracer manual).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RcState {
    /// B0: the four switches, two bits each (SWA bits 1..0 … SWD bits 7..6).
    pub switches: u8,
    /// B1-4 sticks in ugv_sdk's order: right horizontal, right vertical, left vertical,
    /// left horizontal (pyagxrobots swaps the first two).
    pub sticks: [i8; 4],
    /// B5.
    pub var_a: i8,
    /// B7.
    pub count: u8,
}

/// 0x251 / 0x252.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorHighSpeed {
    /// 1 or 2.
    pub motor: u8,
    /// Motor speed, rad/s (the frame carries RPM).
    pub speed: f64,
    /// A (0.1 steps). The Tracer manual marks B2-7 reserved; this is ugv_sdk's generic layout.
    pub current: f64,
    /// Encoder pulse count (generic layout, as `current`).
    pub pulses: i32,
}

/// 0x261 / 0x262 (layout of ugv_sdk and the Scout V2 manual; the Tracer manual defines only
/// B5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLowSpeed {
    /// 1 or 2.
    pub motor: u8,
    /// V (0.1 steps).
    pub driver_voltage: f64,
    /// °C.
    pub driver_temperature: f64,
    /// °C.
    pub motor_temperature: f64,
    /// B5 per the Scout V2 manual: bit 0 supply low, 1 motor over-temperature, 2 motor
    /// over-current, 3 driver over-temperature, 4 CAN link lost.
    pub status: u8,
}

/// 0x361 (generic; ugv_sdk scales voltage, current and temperature by 0.1, unconfirmed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bms {
    /// %.
    pub soc_percent: u8,
    /// %.
    pub soh_percent: u8,
    /// V.
    pub voltage: f64,
    /// A.
    pub current: f64,
    /// °C.
    pub temperature: f64,
}

/// Every base → host frame.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Feedback {
    /// 0x211, every 20 ms.
    SystemState(SystemState),
    /// 0x221, every 20 ms.
    MotionState {
        /// m/s.
        linear: f64,
        /// rad/s.
        angular: f64,
    },
    /// 0x231, every 20 ms.
    LightState(Light),
    /// 0x241.
    RcState(RcState),
    /// 0x251/0x252, every 20 ms.
    MotorHighSpeed(MotorHighSpeed),
    /// 0x261/0x262, every 100 ms (Tracer manual; 20 ms per Scout, T4).
    MotorLowSpeed(MotorLowSpeed),
    /// 0x311, every 20 ms: cumulative wheel travel.
    Odometry {
        /// Left wheel, m (mm steps).
        left: f64,
        /// Right wheel, m.
        right: f64,
    },
    /// 0x361.
    Bms(Bms),
    /// 0x362: alarm 1, alarm 2, warning 1, warning 2 bit masks.
    BmsStatus([u8; 4]),
    /// 0x41A: controller HW, driver HW, controller SW, driver SW (high byte major).
    VersionReply([u16; 4]),
    /// 0x4A1: eight ASCII bytes of the version string (ugv_sdk).
    VersionAscii([u8; 8]),
}

const RPM_PER_RAD_S: f64 = 60.0 / (2.0 * PI);

fn be_i16(d: &[u8; 8], at: usize) -> i16 {
    i16::from_be_bytes([d[at], d[at + 1]])
}
fn be_u16(d: &[u8; 8], at: usize) -> u16 {
    u16::from_be_bytes([d[at], d[at + 1]])
}
fn be_i32(d: &[u8; 8], at: usize) -> i32 {
    i32::from_be_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}
fn put16(d: &mut [u8; 8], at: usize, v: [u8; 2]) {
    d[at..at + 2].copy_from_slice(&v);
}

fn steps<T: TryFrom<i64>>(value: f64, per: f64, field: &'static str) -> ProtocolResult<T> {
    let s = (value * per).round();
    if !s.is_finite() || s.abs() > 9.0e15 {
        return Err(ProtocolError::OutOfRange { field, value });
    }
    #[allow(clippy::cast_possible_truncation, reason = "range checked above")]
    let i = s as i64;
    T::try_from(i).map_err(|_| ProtocolError::OutOfRange { field, value })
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

fn motor_1_2(m: u8) -> ProtocolResult<u8> {
    if m == 1 || m == 2 {
        Ok(m)
    } else {
        Err(ProtocolError::OutOfRange {
            field: "motor",
            value: f64::from(m),
        })
    }
}

/// Encoder and decoder for Tracer frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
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

    /// Encode a command.
    ///
    /// # Errors
    /// [`ProtocolError::OutOfRange`] for values that do not fit (|v| > 32.767 m/s, NaN).
    pub fn encode_command(&self, cmd: &Command) -> ProtocolResult<Frame> {
        let mut d = [0u8; 8];
        let short = match self.opts.control_frame_dlc {
            ShortFrameDlc::One => 1,
            ShortFrameDlc::Eight => 8,
        };
        Ok(match cmd {
            Command::Motion { linear, angular } => {
                put16(
                    &mut d,
                    0,
                    steps::<i16>(*linear, 1000.0, "linear")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    2,
                    steps::<i16>(*angular, 1000.0, "angular")?.to_be_bytes(),
                );
                Frame::standard8(ids::MOTION_CMD, d)
            }
            Command::Light(l) => {
                put_light(&mut d, l)?;
                Frame::standard8(ids::LIGHT_CMD, d)
            }
            Command::SetControlMode(m) => {
                d[0] = m.to_byte();
                Frame::standard_short(ids::CONTROL_MODE, d, short)
            }
            Command::ClearFaults(t) => {
                d[0] = t.to_byte();
                Frame::standard_short(ids::FAULT_CLEAR, d, short)
            }
            Command::VersionRequest => {
                d[0] = 0x01;
                Frame::standard_short(self.opts.version_request_id, d, 1)
            }
        })
    }

    /// Decode a host → base frame (for the simulated base and log tools).
    ///
    /// # Errors
    /// `UnknownId`, `ShortFrame` or `InvalidValue`.
    pub fn decode_command(&self, frame: &Frame) -> ProtocolResult<Command> {
        let Some(id) = frame.standard_id() else {
            return Err(ProtocolError::UnknownId(frame.id().raw()));
        };
        Ok(match id {
            ids::MOTION_CMD => {
                let d = need(frame, id, 4)?;
                Command::Motion {
                    linear: f64::from(be_i16(d, 0)) / 1000.0,
                    angular: f64::from(be_i16(d, 2)) / 1000.0,
                }
            }
            ids::LIGHT_CMD => Command::Light(light(need(frame, id, 3)?)?),
            ids::CONTROL_MODE => {
                Command::SetControlMode(ControlMode::from_byte(need(frame, id, 1)?[0]))
            }
            ids::FAULT_CLEAR => {
                let raw = need(frame, id, 1)?[0];
                Command::ClearFaults(FaultClearTarget::from_byte(raw).ok_or(
                    ProtocolError::InvalidValue {
                        field: "fault_clear",
                        raw: raw.into(),
                    },
                )?)
            }
            _ if id == self.opts.version_request_id && need(frame, id, 1)?[0] == 0x01 => {
                Command::VersionRequest
            }
            _ => return Err(ProtocolError::UnknownId(id.into())),
        })
    }

    /// Encode a feedback frame (simulated base, tests).
    ///
    /// # Errors
    /// [`ProtocolError::OutOfRange`] for values that do not fit.
    pub fn encode_feedback(&self, fb: &Feedback) -> ProtocolResult<Frame> {
        let mut d = [0u8; 8];
        let id = match fb {
            Feedback::SystemState(s) => {
                d[0] = s.vehicle_state.to_byte();
                d[1] = s.control_mode.to_byte();
                put16(
                    &mut d,
                    2,
                    steps::<u16>(s.battery_voltage, 10.0, "battery_voltage")?.to_be_bytes(),
                );
                put16(&mut d, 4, s.errors.0.to_be_bytes());
                d[7] = s.count;
                ids::SYSTEM_STATE
            }
            Feedback::MotionState { linear, angular } => {
                put16(
                    &mut d,
                    0,
                    steps::<i16>(*linear, 1000.0, "linear")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    2,
                    steps::<i16>(*angular, 1000.0, "angular")?.to_be_bytes(),
                );
                ids::MOTION_STATE
            }
            Feedback::LightState(l) => {
                put_light(&mut d, l)?;
                ids::LIGHT_STATE
            }
            Feedback::RcState(r) => {
                d[0] = r.switches;
                for (i, s) in r.sticks.iter().enumerate() {
                    d[1 + i] = s.to_be_bytes()[0];
                }
                d[5] = r.var_a.to_be_bytes()[0];
                d[7] = r.count;
                ids::RC_STATE
            }
            Feedback::MotorHighSpeed(m) => {
                put16(
                    &mut d,
                    0,
                    steps::<i16>(m.speed, RPM_PER_RAD_S, "rpm")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    2,
                    steps::<i16>(m.current, 10.0, "current")?.to_be_bytes(),
                );
                d[4..8].copy_from_slice(&m.pulses.to_be_bytes());
                ids::MOTOR_HIGH_SPEED_1 + u16::from(motor_1_2(m.motor)? - 1)
            }
            Feedback::MotorLowSpeed(m) => {
                put16(
                    &mut d,
                    0,
                    steps::<u16>(m.driver_voltage, 10.0, "driver_voltage")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    2,
                    steps::<i16>(m.driver_temperature, 1.0, "driver_temperature")?.to_be_bytes(),
                );
                d[4] = steps::<i8>(m.motor_temperature, 1.0, "motor_temperature")?.to_be_bytes()[0];
                d[5] = m.status;
                ids::MOTOR_LOW_SPEED_1 + u16::from(motor_1_2(m.motor)? - 1)
            }
            Feedback::Odometry { left, right } => {
                d[0..4]
                    .copy_from_slice(&steps::<i32>(*left, 1000.0, "odometry.left")?.to_be_bytes());
                d[4..8].copy_from_slice(
                    &steps::<i32>(*right, 1000.0, "odometry.right")?.to_be_bytes(),
                );
                ids::ODOMETRY
            }
            Feedback::Bms(b) => {
                d[0] = b.soc_percent;
                d[1] = b.soh_percent;
                put16(
                    &mut d,
                    2,
                    steps::<i16>(b.voltage, 10.0, "bms.voltage")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    4,
                    steps::<i16>(b.current, 10.0, "bms.current")?.to_be_bytes(),
                );
                put16(
                    &mut d,
                    6,
                    steps::<i16>(b.temperature, 10.0, "bms.temperature")?.to_be_bytes(),
                );
                ids::BMS
            }
            Feedback::BmsStatus(s) => {
                d[..4].copy_from_slice(s);
                ids::BMS_STATUS
            }
            Feedback::VersionReply(v) => {
                for (i, x) in v.iter().enumerate() {
                    put16(&mut d, 2 * i, x.to_be_bytes());
                }
                ids::VERSION_REPLY
            }
            Feedback::VersionAscii(a) => {
                d = *a;
                ids::VERSION_ASCII
            }
        };
        Ok(Frame::standard8(id, d))
    }

    /// Decode a base → host frame.
    ///
    /// # Errors
    /// `UnknownId`, `ShortFrame` or `InvalidValue`.
    pub fn decode_feedback(&self, frame: &Frame) -> ProtocolResult<Feedback> {
        let Some(id) = frame.standard_id() else {
            return Err(ProtocolError::UnknownId(frame.id().raw()));
        };
        Ok(match id {
            ids::SYSTEM_STATE => {
                let d = need(frame, id, 6)?;
                Feedback::SystemState(SystemState {
                    vehicle_state: VehicleState::from_byte(d[0]),
                    control_mode: ControlMode::from_byte(d[1]),
                    battery_voltage: f64::from(be_u16(d, 2)) / 10.0,
                    errors: BaseErrorBits(be_u16(d, 4)),
                    count: d[7],
                })
            }
            ids::MOTION_STATE => {
                let d = need(frame, id, 4)?;
                Feedback::MotionState {
                    linear: f64::from(be_i16(d, 0)) / 1000.0,
                    angular: f64::from(be_i16(d, 2)) / 1000.0,
                }
            }
            ids::LIGHT_STATE => Feedback::LightState(light(need(frame, id, 3)?)?),
            ids::RC_STATE => {
                let d = need(frame, id, 6)?;
                Feedback::RcState(RcState {
                    switches: d[0],
                    sticks: [
                        i8::from_be_bytes([d[1]]),
                        i8::from_be_bytes([d[2]]),
                        i8::from_be_bytes([d[3]]),
                        i8::from_be_bytes([d[4]]),
                    ],
                    var_a: i8::from_be_bytes([d[5]]),
                    count: d[7],
                })
            }
            0x251 | 0x252 => {
                let d = need(frame, id, 2)?;
                Feedback::MotorHighSpeed(MotorHighSpeed {
                    motor: if id == 0x251 { 1 } else { 2 },
                    speed: f64::from(be_i16(d, 0)) / RPM_PER_RAD_S,
                    current: f64::from(be_i16(d, 2)) / 10.0,
                    pulses: be_i32(d, 4),
                })
            }
            0x261 | 0x262 => {
                let d = need(frame, id, 6)?;
                Feedback::MotorLowSpeed(MotorLowSpeed {
                    motor: if id == 0x261 { 1 } else { 2 },
                    driver_voltage: f64::from(be_u16(d, 0)) / 10.0,
                    driver_temperature: f64::from(be_i16(d, 2)),
                    motor_temperature: f64::from(i8::from_be_bytes([d[4]])),
                    status: d[5],
                })
            }
            ids::ODOMETRY => {
                let d = need(frame, id, 8)?;
                Feedback::Odometry {
                    left: f64::from(be_i32(d, 0)) / 1000.0,
                    right: f64::from(be_i32(d, 4)) / 1000.0,
                }
            }
            ids::BMS => {
                let d = need(frame, id, 8)?;
                Feedback::Bms(Bms {
                    soc_percent: d[0],
                    soh_percent: d[1],
                    voltage: f64::from(be_i16(d, 2)) / 10.0,
                    current: f64::from(be_i16(d, 4)) / 10.0,
                    temperature: f64::from(be_i16(d, 6)) / 10.0,
                })
            }
            ids::BMS_STATUS => {
                let d = need(frame, id, 4)?;
                Feedback::BmsStatus([d[0], d[1], d[2], d[3]])
            }
            ids::VERSION_REPLY => {
                let d = need(frame, id, 8)?;
                Feedback::VersionReply([be_u16(d, 0), be_u16(d, 2), be_u16(d, 4), be_u16(d, 6)])
            }
            ids::VERSION_ASCII => Feedback::VersionAscii(*frame.data8()),
            _ => return Err(ProtocolError::UnknownId(id.into())),
        })
    }
}

fn put_light(d: &mut [u8; 8], l: &Light) -> ProtocolResult<()> {
    if l.front_brightness > LIGHT_BRIGHTNESS_MAX {
        return Err(ProtocolError::OutOfRange {
            field: "light.front_brightness",
            value: f64::from(l.front_brightness),
        });
    }
    d[0] = u8::from(l.host_control);
    d[1] = l.front_mode.to_byte();
    d[2] = l.front_brightness;
    d[7] = l.count;
    Ok(())
}

fn light(d: &[u8; 8]) -> ProtocolResult<Light> {
    let invalid = |field: &'static str, raw: u8| ProtocolError::InvalidValue {
        field,
        raw: raw.into(),
    };
    let host_control = match d[0] {
        0 => false,
        1 => true,
        raw => return Err(invalid("light.enable", raw)),
    };
    let front_mode = LightMode::from_byte(d[1]).ok_or_else(|| invalid("light.front_mode", d[1]))?;
    if d[2] > LIGHT_BRIGHTNESS_MAX {
        return Err(invalid("light.front_brightness", d[2]));
    }
    Ok(Light {
        host_control,
        front_mode,
        front_brightness: d[2],
        count: d[7],
    })
}
