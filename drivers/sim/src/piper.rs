//! A simulated Piper arm: decodes commands with the real codec, moves its joints and gripper,
//! and streams the documented feedback.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use momastage_can::{BusTask, CanTransport, Frame};
use momastage_piper::ArmLimits;
use momastage_piper::protocol::{
    ArmErrorBits, ArmStatus, ArmStatusFrame, Codec, Command, CtrlMode, DriverStatusBits,
    EmergencyStop, EndVelAccLimits, Feedback, GripperCode, GripperFeedback, GripperStatusBits,
    GripperTeachParams, IdOffset, JointPair, LimitQuery, Linkage, ModeCtrl, MotionStatus,
    MotorHighSpeed, MotorLimits, MotorLowSpeed, MotorSelect, MoveMode, ParamQuery, ProtocolOptions,
    SetResponse, TeachStatus,
};

/// Period of the fast feedback (0x2A1-0x2A8, 0x251-0x256): 200 Hz.
pub const FAST_PERIOD: Duration = Duration::from_millis(5);
/// The low-speed frames (0x261-0x266) go out every this many fast periods: 40 Hz. These
/// rates are the inferred split in AGILEX_CAN.md A.0 (3040 frames/s in total).
pub const LOW_SPEED_DIVIDER: u32 = 5;

/// A fault to inject into a simulated arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PiperFault {
    /// The arm neither sends nor receives.
    CommLoss,
    /// The arm sends nothing but still receives and executes commands (its feedback is
    /// lost on the way to the host): what a driver's watchdog must act on.
    FeedbackLoss,
    /// Collision protection trips: motion stops, status `Collision`, driver bit 4 on the joint.
    Collision {
        /// Joint 1..=6.
        joint: u8,
    },
    /// A joint reports it is past its angle limit, and the firmware refuses
    /// to move it further: it holds where it is, so a motion that needs it
    /// never reaches its target (the other joints move on).
    OverLimit {
        /// Joint 1..=6.
        joint: u8,
    },
    /// A joint driver refuses to enable.
    MotorNotEnabled {
        /// Joint 1..=6.
        joint: u8,
    },
    /// A joint driver latches an error (0x261-0x266 B5 bit 5) and the arm stops moving
    /// until 0x475 clears that joint's error (its number or 7) or a reset `0x150 02`.
    DriverError {
        /// Joint 1..=6.
        joint: u8,
    },
    /// The gripper driver latches an error (0x2A8 B6 bit 5), disables itself and refuses
    /// to enable until 0x159 carries a clear-error code (0x02 or 0x03) or a reset `0x150 02`.
    GripperDriverError,
}

/// Parameters of a simulated arm.
#[derive(Clone, Debug, PartialEq)]
pub struct SimPiperConfig {
    /// Protocol options (must match the client's).
    pub protocol: ProtocolOptions,
    /// Firmware joint ranges and speed ceilings (defaults: the driver's default limits, the
    /// SDK's ranges with J2's minimum and J3's maximum widened by 1° past home).
    pub firmware_limits: ArmLimits,
    /// Time from an enable request to the driver reporting enabled.
    pub enable_delay: Duration,
    /// Gripper finger speed, m/s.
    pub gripper_speed: f64,
    /// Gripper effort reported when closed on nothing, N·m.
    pub gripper_empty_effort: f64,
    /// Firmware string answered to 0x4AF.
    pub firmware: String,
    /// Initial joint angles, rad.
    pub initial_joints: [f64; 6],
}

impl Default for SimPiperConfig {
    fn default() -> Self {
        Self {
            protocol: ProtocolOptions::default(),
            firmware_limits: ArmLimits::default(),
            enable_delay: Duration::from_millis(30),
            gripper_speed: 0.1,
            gripper_empty_effort: 0.02,
            firmware: "S-V1.8-1".to_owned(),
            initial_joints: [0.0, 0.1, -0.1, 0.0, 0.0, 0.0],
        }
    }
}

/// What a simulated arm is doing, as an outside observer (a world model, a test) sees it.
#[derive(Clone, Debug, PartialEq)]
pub struct PiperTruth {
    /// Joint angles, rad.
    pub joints: [f64; 6],
    /// Joint targets, rad.
    pub targets: [f64; 6],
    /// Which joint drivers are enabled.
    pub enabled: [bool; 6],
    /// Gripper opening, m.
    pub gripper_width: f64,
    /// Gripper effort, N·m.
    pub gripper_effort: f64,
    /// Width of the object between the fingers, m.
    pub object_width: Option<f64>,
    /// Control mode.
    pub ctrl_mode: CtrlMode,
    /// Arm status.
    pub arm_status: ArmStatus,
    /// Leader role.
    pub leader: bool,
    /// Commands received and decoded.
    pub commands: u64,
    /// Frames received that did not decode.
    pub rejected: u64,
}

struct Gripper {
    width: f64,
    target: f64,
    effort_limit: f64,
    enabled: bool,
    homed: bool,
}

pub(crate) struct PiperSim {
    cfg: SimPiperConfig,
    codec: Codec,
    joints: [f64; 6],
    targets: [f64; 6],
    velocity: [f64; 6],
    enabled: [bool; 6],
    enable_at: [Option<Duration>; 6],
    ctrl_mode: CtrlMode,
    move_mode: MoveMode,
    speed_percent: u8,
    arm_status: ArmStatus,
    errors: ArmErrorBits,
    driver_bits: [DriverStatusBits; 6],
    estop: bool,
    leader: bool,
    gripper: Gripper,
    /// The gripper driver's latched error (0x2A8 B6 bit 5).
    gripper_error: bool,
    object_width: Option<f64>,
    faults: Vec<PiperFault>,
    motor_limits: [MotorLimits; 6],
    max_accel: [f64; 6],
    end_vel_acc: EndVelAccLimits,
    collision_levels: [u8; 6],
    gripper_params: GripperTeachParams,
    outbox: Vec<Feedback>,
    ticks: u32,
    last_tick: Option<Duration>,
    commands: u64,
    rejected: u64,
}

impl PiperSim {
    pub(crate) fn new(cfg: SimPiperConfig) -> Self {
        let l = &cfg.firmware_limits;
        let motor_limits = std::array::from_fn(|i| MotorLimits {
            // 1..=6.
            #[allow(clippy::cast_possible_truncation, reason = "0..6")]
            motor: i as u8 + 1,
            max_angle: l.joint_max[i],
            min_angle: l.joint_min[i],
            max_speed: l.joint_max_speed[i],
        });
        Self {
            codec: Codec::new(cfg.protocol),
            joints: cfg.initial_joints,
            targets: cfg.initial_joints,
            velocity: [0.0; 6],
            enabled: [false; 6],
            enable_at: [None; 6],
            ctrl_mode: CtrlMode::Standby,
            move_mode: MoveMode::P,
            speed_percent: 0,
            arm_status: ArmStatus::Normal,
            errors: ArmErrorBits::default(),
            driver_bits: [DriverStatusBits::default(); 6],
            estop: false,
            leader: false,
            gripper: Gripper {
                width: 0.0,
                target: 0.0,
                effort_limit: 0.0,
                enabled: false,
                homed: true,
            },
            gripper_error: false,
            object_width: None,
            faults: Vec::new(),
            motor_limits,
            max_accel: [5.0; 6],
            end_vel_acc: EndVelAccLimits {
                max_linear_vel: 1.0,
                max_angular_vel: 1.0,
                max_linear_acc: 1.0,
                max_angular_acc: 1.0,
            },
            collision_levels: [1; 6],
            gripper_params: GripperTeachParams {
                stroke_coefficient_percent: 100,
                max_stroke: 0.07,
                friction: 1,
            },
            outbox: Vec::new(),
            ticks: 0,
            last_tick: None,
            commands: 0,
            rejected: 0,
            cfg,
        }
    }

    fn comm_lost(&self) -> bool {
        self.faults.contains(&PiperFault::CommLoss)
    }

    fn mute(&self) -> bool {
        self.comm_lost() || self.faults.contains(&PiperFault::FeedbackLoss)
    }

    fn refuses_enable(&self, j: usize) -> bool {
        self.faults.iter().any(
            |f| matches!(f, PiperFault::MotorNotEnabled { joint } if usize::from(*joint) == j + 1),
        )
    }

    fn accepts_motion(&self) -> bool {
        !self.estop
            && !self.leader
            && self.ctrl_mode == CtrlMode::CanCommand
            && self.enabled.iter().all(|e| *e)
            && !matches!(self.arm_status, ArmStatus::Collision)
    }

    fn ack(&mut self, id: u16) {
        self.outbox.push(Feedback::SetResponse(SetResponse {
            command_id: id,
            zero_set_ok: false,
            point_index: 0,
        }));
    }

    fn set_joint_target(&mut self, i: usize, q: f64) {
        let l = &self.cfg.firmware_limits;
        if q < l.joint_min[i] - 1e-9 || q > l.joint_max[i] + 1e-9 {
            // The firmware refuses targets past its limits and says so.
            self.arm_status = ArmStatus::TargetOverLimit;
            // 0..6.
            #[allow(clippy::cast_possible_truncation, reason = "0..6")]
            let j = i as u8 + 1;
            self.errors = self.errors.with_over_limit(j, true);
            return;
        }
        self.targets[i] = q;
    }

    fn handle(&mut self, cmd: Command, now: Duration) {
        self.commands += 1;
        match cmd {
            Command::MotionCtrl1(m) => match m.emergency_stop {
                EmergencyStop::Stop => {
                    self.estop = true;
                    self.arm_status = ArmStatus::EmergencyStop;
                    self.targets = self.joints;
                }
                EmergencyStop::Resume => {
                    // Reset: clears errors and, as the vendor warns, drops motor power.
                    self.estop = false;
                    self.arm_status = ArmStatus::Normal;
                    self.errors = ArmErrorBits::default();
                    self.enabled = [false; 6];
                    self.enable_at = [None; 6];
                    self.ctrl_mode = CtrlMode::Standby;
                    self.targets = self.joints;
                    for b in &mut self.driver_bits {
                        *b = b.with(4, false).with(5, false).with(7, false);
                    }
                    self.gripper_error = false;
                    self.faults.retain(|f| {
                        !matches!(
                            f,
                            PiperFault::Collision { .. } | PiperFault::OverLimit { .. }
                        )
                    });
                }
                _ => {}
            },
            Command::ModeCtrl(ModeCtrl {
                ctrl_mode,
                move_mode,
                speed_percent,
                ..
            }) if !self.leader => {
                self.ctrl_mode = ctrl_mode;
                self.move_mode = move_mode;
                self.speed_percent = speed_percent;
            }
            Command::JointCtrl {
                pair,
                first,
                second,
            } if self.accepts_motion() => {
                let i = pair.index() * 2;
                self.set_joint_target(i, first);
                self.set_joint_target(i + 1, second);
            }
            Command::JointMit(m) if self.accepts_motion() => {
                let i = usize::from(m.joint - 1);
                self.set_joint_target(i, m.position);
            }
            Command::GripperCtrl(g) if !self.estop && !self.leader => {
                if matches!(
                    g.code,
                    GripperCode::DisableClearError | GripperCode::EnableClearError
                ) {
                    self.gripper_error = false;
                }
                match g.code {
                    GripperCode::Enable | GripperCode::EnableClearError if !self.gripper_error => {
                        self.gripper.enabled = true;
                        self.gripper.target = g.stroke.clamp(0.0, self.gripper_params.max_stroke);
                        self.gripper.effort_limit = g.effort;
                    }
                    _ => self.gripper.enabled = false,
                }
                if g.set_zero {
                    self.gripper.width = 0.0;
                    self.gripper.homed = true;
                }
            }
            Command::MasterSlaveConfig(c) => {
                self.leader = c.linkage == Linkage::Leader;
                let mut p = self.cfg.protocol;
                p.feedback_id_offset = if self.leader {
                    c.feedback_offset
                } else {
                    IdOffset::None
                };
                p.control_id_offset = c.control_offset;
                self.codec = Codec::new(p);
                self.ctrl_mode = if self.leader {
                    CtrlMode::LinkageTeach
                } else {
                    CtrlMode::Standby
                };
            }
            Command::MotorEnable { motor, enable } => {
                let which: Vec<usize> = match motor {
                    MotorSelect::Joint(j) => vec![usize::from(j.clamp(1, 6) - 1)],
                    MotorSelect::All | MotorSelect::AllWithGripper => (0..6).collect(),
                };
                for i in which {
                    if enable {
                        if !self.enabled[i]
                            && self.enable_at[i].is_none()
                            && !self.refuses_enable(i)
                        {
                            self.enable_at[i] = Some(now + self.cfg.enable_delay);
                        }
                    } else {
                        self.enabled[i] = false;
                        self.enable_at[i] = None;
                    }
                }
                if matches!(motor, MotorSelect::AllWithGripper) {
                    self.gripper.enabled = enable;
                }
            }
            Command::QueryMotorLimits { motor, query } => {
                let i = usize::from(motor - 1);
                self.outbox.push(match query {
                    LimitQuery::MaxAccel => Feedback::MotorMaxAccel {
                        motor,
                        max_accel: self.max_accel[i],
                    },
                    _ => Feedback::MotorLimits(self.motor_limits[i]),
                });
            }
            Command::SetMotorLimits(l) => {
                let m = &mut self.motor_limits[usize::from(l.motor - 1)];
                if let Some(v) = l.max_angle {
                    m.max_angle = v;
                }
                if let Some(v) = l.min_angle {
                    m.min_angle = v;
                }
                if let Some(v) = l.max_speed {
                    m.max_speed = v;
                }
                self.ack(0x474);
            }
            Command::JointConfig(c) => {
                let which: Vec<usize> = match c.motor {
                    MotorSelect::Joint(j) => vec![usize::from(j.clamp(1, 6) - 1)],
                    _ => (0..6).collect(),
                };
                for i in which {
                    if let Some(a) = c.max_accel {
                        self.max_accel[i] = a;
                    }
                    if c.clear_error {
                        self.driver_bits[i] = self.driver_bits[i].with(4, false).with(5, false);
                    }
                }
                self.outbox.push(Feedback::SetResponse(SetResponse {
                    command_id: 0x475,
                    zero_set_ok: c.set_zero,
                    point_index: 0,
                }));
            }
            Command::ParamQuery(q) => match q.query {
                ParamQuery::EndVelAcc => self.outbox.push(Feedback::EndVelAcc(self.end_vel_acc)),
                ParamQuery::CollisionLevels => self
                    .outbox
                    .push(Feedback::CollisionLevels(self.collision_levels)),
                ParamQuery::GripperParams => self
                    .outbox
                    .push(Feedback::GripperTeachParams(self.gripper_params)),
                _ => self.ack(0x477),
            },
            Command::SetEndVelAcc(s) => {
                let e = &mut self.end_vel_acc;
                for (dst, src) in [
                    (&mut e.max_linear_vel, s.max_linear_vel),
                    (&mut e.max_angular_vel, s.max_angular_vel),
                    (&mut e.max_linear_acc, s.max_linear_acc),
                    (&mut e.max_angular_acc, s.max_angular_acc),
                ] {
                    if let Some(v) = src {
                        *dst = v;
                    }
                }
                self.ack(0x479);
            }
            Command::CrashProtection(levels) => {
                for (dst, l) in self.collision_levels.iter_mut().zip(levels) {
                    if l <= 8 {
                        *dst = l;
                    }
                }
                self.ack(0x47A);
            }
            Command::GripperTeachParams(p) => {
                self.gripper_params = p;
                self.ack(0x47D);
            }
            Command::FirmwareQuery => {
                let mut bytes = self.cfg.firmware.as_bytes().to_vec();
                bytes.resize(bytes.len().div_ceil(8).max(1) * 8, 0);
                for chunk in bytes.chunks(8) {
                    let mut c = [0u8; 8];
                    c.copy_from_slice(chunk);
                    self.outbox.push(Feedback::FirmwareChunk(c));
                }
            }
            _ => {}
        }
    }

    fn step(&mut self, now: Duration) {
        let dt = self
            .last_tick
            .map_or(0.0, |t| now.saturating_sub(t).as_secs_f64());
        self.last_tick = Some(now);
        for i in 0..6 {
            if let Some(at) = self.enable_at[i]
                && now >= at
            {
                self.enabled[i] = true;
                self.enable_at[i] = None;
            }
        }
        for f in &self.faults {
            match *f {
                PiperFault::Collision { joint } => {
                    self.arm_status = ArmStatus::Collision;
                    let i = usize::from(joint.clamp(1, 6) - 1);
                    self.driver_bits[i] = self.driver_bits[i].with(4, true);
                    self.targets = self.joints;
                }
                PiperFault::OverLimit { joint } => {
                    self.arm_status = ArmStatus::TargetOverLimit;
                    self.errors = self.errors.with_over_limit(joint, true);
                }
                _ => {}
            }
        }
        let frozen = self.estop
            || !self.enabled.iter().all(|e| *e)
            || self.driver_bits.iter().any(|b| b.driver_error());
        let scale = f64::from(self.speed_percent.clamp(1, 100)) / 100.0;
        for i in 0..6 {
            let before = self.joints[i];
            let held = self.faults.iter().any(
                |f| matches!(*f, PiperFault::OverLimit { joint } if usize::from(joint) == i + 1),
            );
            if !frozen && !held {
                let vmax = self.motor_limits[i].max_speed * scale;
                let err = self.targets[i] - self.joints[i];
                let step = vmax * dt;
                self.joints[i] = if err.abs() <= step {
                    self.targets[i]
                } else {
                    self.joints[i] + step.copysign(err)
                };
            }
            self.velocity[i] = if dt > 0.0 {
                (self.joints[i] - before) / dt
            } else {
                0.0
            };
        }
        let g = &mut self.gripper;
        if g.enabled && !self.estop {
            let floor = self.object_width.unwrap_or(0.0);
            let target = g.target.max(floor);
            let err = target - g.width;
            let step = self.cfg.gripper_speed * dt;
            g.width = if err.abs() <= step {
                target
            } else {
                g.width + step.copysign(err)
            };
        }
        for (b, e) in self.driver_bits.iter_mut().zip(self.enabled) {
            *b = b.with(6, e);
        }
    }

    fn gripper_effort(&self) -> f64 {
        let g = &self.gripper;
        match self.object_width {
            Some(w) if g.enabled && g.target < w && (g.width - w).abs() < 1e-4 => g.effort_limit,
            _ if g.enabled && g.target <= 1e-4 && g.width <= 1e-4 => self.cfg.gripper_empty_effort,
            _ => 0.0,
        }
    }

    fn periodic(&mut self) {
        let reached = self
            .joints
            .iter()
            .zip(self.targets)
            .all(|(a, b)| (a - b).abs() < 1e-6);
        let status = Feedback::ArmStatus(ArmStatusFrame {
            ctrl_mode: self.ctrl_mode,
            arm_status: self.arm_status,
            mode_feed: self.move_mode,
            teach_status: TeachStatus::Off,
            motion_status: if reached {
                MotionStatus::Reached
            } else {
                MotionStatus::NotReached
            },
            trajectory_point: 0,
            errors: self.errors,
        });
        let q = self.joints;
        let mut fbs = vec![status];
        // A rough planar forward model is enough for a plausible end pose.
        let reach = 0.25 + 0.2 * q[1].cos();
        fbs.push(Feedback::EndPoseXY {
            x: reach * q[0].cos(),
            y: reach * q[0].sin(),
        });
        fbs.push(Feedback::EndPoseZRx {
            z: 0.15 + 0.2 * q[1].sin(),
            rx: q[3],
        });
        fbs.push(Feedback::EndPoseRyRz { ry: q[4], rz: q[5] });
        for pair in JointPair::ALL {
            let i = pair.index() * 2;
            fbs.push(Feedback::Joints {
                pair,
                first: q[i],
                second: q[i + 1],
            });
        }
        fbs.push(Feedback::Gripper(GripperFeedback {
            stroke: self.gripper.width,
            effort: self.gripper_effort(),
            status: GripperStatusBits::default()
                .with(5, self.gripper_error)
                .with(6, self.gripper.enabled)
                .with(7, self.gripper.homed),
        }));
        #[allow(clippy::needless_range_loop, reason = "three arrays indexed together")]
        for i in 0..6 {
            // 0..6.
            #[allow(clippy::cast_possible_truncation, reason = "0..6")]
            let joint = i as u8 + 1;
            fbs.push(Feedback::MotorHighSpeed(MotorHighSpeed {
                joint,
                speed: self.velocity[i],
                current: if self.enabled[i] {
                    0.3 + 0.1 * self.velocity[i].abs()
                } else {
                    0.0
                },
                position: q[i],
            }));
        }
        if self.ticks.is_multiple_of(LOW_SPEED_DIVIDER) {
            for i in 0..6 {
                #[allow(clippy::cast_possible_truncation, reason = "0..6")]
                let joint = i as u8 + 1;
                fbs.push(Feedback::MotorLowSpeed(MotorLowSpeed {
                    joint,
                    voltage: 24.0,
                    driver_temperature: 35.0,
                    motor_temperature: 38.0,
                    status: self.driver_bits[i],
                    bus_current: 0.0,
                }));
            }
        }
        self.ticks = self.ticks.wrapping_add(1);
        self.outbox.extend(fbs);
    }

    pub(crate) fn truth(&self) -> PiperTruth {
        PiperTruth {
            joints: self.joints,
            targets: self.targets,
            enabled: self.enabled,
            gripper_width: self.gripper.width,
            gripper_effort: self.gripper_effort(),
            object_width: self.object_width,
            ctrl_mode: self.ctrl_mode,
            arm_status: self.arm_status,
            leader: self.leader,
            commands: self.commands,
            rejected: self.rejected,
        }
    }
}

/// Shared handle to a simulated arm for world models and tests.
#[derive(Clone)]
pub struct SimPiperHandle {
    pub(crate) inner: Arc<Mutex<PiperSim>>,
}

impl std::fmt::Debug for SimPiperHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimPiperHandle").finish_non_exhaustive()
    }
}

impl SimPiperHandle {
    fn lock(&self) -> MutexGuard<'_, PiperSim> {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Tell the gripper an object of `width` (m) is between the fingers: closing stops at
    /// that width and reports the commanded effort.
    pub fn set_object_between_fingers(&self, width: f64) {
        self.lock().object_width = Some(width.max(0.0));
    }

    /// Remove the object from between the fingers (it was released, or fell).
    pub fn clear_object(&self) {
        self.lock().object_width = None;
    }

    /// Inject a fault (it stays until cleared; a reset `0x150 02` also clears collision and
    /// over-limit).
    pub fn inject(&self, fault: PiperFault) {
        tracing::info!(?fault, "sim piper: injecting a fault");
        let mut s = self.lock();
        match fault {
            PiperFault::MotorNotEnabled { joint } => {
                let i = usize::from(joint.clamp(1, 6) - 1);
                s.enabled[i] = false;
                s.enable_at[i] = None;
            }
            // Latched at once and cleared only over the bus, as the real drivers do.
            PiperFault::DriverError { joint } => {
                let i = usize::from(joint.clamp(1, 6) - 1);
                s.driver_bits[i] = s.driver_bits[i].with(5, true);
                s.targets = s.joints;
                return;
            }
            PiperFault::GripperDriverError => {
                s.gripper_error = true;
                s.gripper.enabled = false;
                return;
            }
            _ => {}
        }
        s.faults.push(fault);
    }

    /// Remove one injected fault and the state it latched (collision: the
    /// status and the joint's collision bit; over-limit: the status and the
    /// joint's limit bit), leaving the others. A joint that refused to
    /// enable is asked again by the next enable request.
    pub fn clear(&self, fault: PiperFault) {
        let mut s = self.lock();
        s.faults.retain(|f| *f != fault);
        match fault {
            PiperFault::Collision { joint } => {
                if s.arm_status == ArmStatus::Collision {
                    s.arm_status = ArmStatus::Normal;
                }
                let i = usize::from(joint.clamp(1, 6) - 1);
                s.driver_bits[i] = s.driver_bits[i].with(4, false);
            }
            PiperFault::OverLimit { joint } => {
                if s.arm_status == ArmStatus::TargetOverLimit {
                    s.arm_status = ArmStatus::Normal;
                }
                s.errors = s.errors.with_over_limit(joint, false);
            }
            PiperFault::CommLoss
            | PiperFault::FeedbackLoss
            | PiperFault::MotorNotEnabled { .. }
            | PiperFault::DriverError { .. }
            | PiperFault::GripperDriverError => {}
        }
    }

    /// Remove every injected fault and the state it latched.
    pub fn clear_faults(&self) {
        let mut s = self.lock();
        s.faults.clear();
        s.arm_status = ArmStatus::Normal;
        s.errors = ArmErrorBits::default();
        for b in &mut s.driver_bits {
            *b = b.with(4, false);
        }
    }

    /// What the arm is doing.
    #[must_use]
    pub fn truth(&self) -> PiperTruth {
        self.lock().truth()
    }

    /// Move the joints by hand (for a leader arm, or to set up a scene).
    pub fn set_joints(&self, q: [f64; 6]) {
        let mut s = self.lock();
        s.joints = q;
        s.targets = q;
    }
}

/// The bus task of a simulated arm.
pub(crate) struct PiperTask {
    pub(crate) inner: Arc<Mutex<PiperSim>>,
}

impl BusTask for PiperTask {
    fn on_frame(&mut self, frame: &Frame, now: Duration, _bus: &dyn CanTransport) {
        let mut s = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if s.comm_lost() {
            return;
        }
        match s.codec.decode_command(frame) {
            Ok(cmd) => s.handle(cmd, now),
            Err(_) => s.rejected += 1,
        }
    }

    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
        let mut s = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        s.step(now);
        if s.mute() {
            s.outbox.clear();
            return Some(now + FAST_PERIOD);
        }
        if s.leader {
            // A leader arm emits its own joints and gripper as control frames.
            let q = s.joints;
            let speed = s.speed_percent;
            let width = s.gripper.width;
            s.outbox
                .push(Feedback::Leader(Command::ModeCtrl(ModeCtrl::can_command(
                    MoveMode::J,
                    speed.min(100),
                ))));
            for pair in JointPair::ALL {
                let i = pair.index() * 2;
                s.outbox.push(Feedback::Leader(Command::JointCtrl {
                    pair,
                    first: q[i],
                    second: q[i + 1],
                }));
            }
            s.outbox.push(Feedback::Leader(Command::GripperCtrl(
                momastage_piper::protocol::GripperCtrl {
                    stroke: width,
                    effort: 1.0,
                    code: GripperCode::Enable,
                    set_zero: false,
                },
            )));
        }
        s.periodic();
        let codec = s.codec;
        let out = std::mem::take(&mut s.outbox);
        drop(s);
        for fb in out {
            match codec.encode_feedback(&fb) {
                Ok(f) => {
                    let _ = bus.send(&f);
                }
                Err(e) => {
                    tracing::debug!(feedback = ?fb, error = %e, "sim piper: cannot encode feedback")
                }
            }
        }
        Some(now + FAST_PERIOD)
    }
}
