//! The arm client: bring-up, commands with safety limits, live state and a watchdog.

mod limits;
mod safety;
mod state;
mod stream;

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, Weak};
use std::time::Duration;

use momastage_can::{
    BusTask, CanTransport, Frame, Runtime, TaskHandle, TaskOptions, TaskState, TickTiming,
};
use serde::{Deserialize, Serialize};

pub use limits::{ArmLimits, HOME_MARGIN, LimitPolicy, enforce};
pub use safety::{HaltCause, SafeOutcome};
pub use state::{ArmState, EndPose, GripperState, Health, MotorState, Replies};
pub use stream::{JointStream, MIN_STREAM_PERIOD, StreamStats};

use safety::Safety;

use crate::error::{ArmError, Result};
use crate::protocol::{
    Codec, Command, EmergencyStop, Feedback, FirmwareAssembler, GripperCode, GripperCtrl, IdOffset,
    JointConfig, JointMit, JointPair, LimitQuery, Linkage, MasterSlaveConfig, MitMode, ModeCtrl,
    MotionCtrl1, MotorLimits, MotorSelect, MoveMode, ParamQuery, ParamQueryCmd, ProtocolOptions,
    SetMotorLimits,
};

/// Which role the arm plays (0x470).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArmRole {
    /// Motion-output arm: executes control frames (power-on default).
    #[default]
    Follower,
    /// Teach-input arm: moved by hand, emits control frames for a follower.
    Leader,
}

/// Arm client configuration. Every field has a default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ArmConfig {
    /// Name used in logs and errors.
    pub name: String,
    /// Protocol choices for the uncertain rows.
    pub protocol: ProtocolOptions,
    /// Safety limits.
    pub limits: ArmLimits,
    /// Role to configure at bring-up. `Follower` also sends `0x470 FC …` first, which
    /// switches back an arm that was left as a leader.
    pub role: ArmRole,
    /// Feedback older than this makes the arm [`Health::Silent`]: the watchdog then holds
    /// the last measured pose and halts the arm (see [`ArmClient::make_safe`]), and a joint
    /// reading older than this is too stale to hold. The arm streams at about 200 Hz, so
    /// the default 100 ms is about 20 missed periods.
    pub feedback_timeout: Duration,
    /// When the arm falls silent (and whenever it is halted for lack of fresh feedback),
    /// also send the quick emergency stop `0x150 01`. Off by default: leaving e-stop needs
    /// `0x150 02`, which the vendor documents as a reset that can cut motor power so the arm
    /// falls (AGILEX_CAN.md P13), so an automatic e-stop would turn a short feedback glitch
    /// (an adapter hiccup, a bus-off recovery) into a reset that may drop the arm; the hold
    /// the watchdog sends stops the arm with its motors powered. When the bus is dead both
    /// ways neither frame arrives. Turn it on where a silent arm must be stopped hard.
    pub estop_on_silence: bool,
    /// How long bring-up keeps asking the joints to enable.
    pub enable_timeout: Duration,
    /// Interval between enable requests (the SDK uses about 10 ms).
    pub enable_retry: Duration,
    /// Speed percentage used by bring-up and by commands that do not give one.
    pub default_speed_percent: u8,
    /// Firmware ≤ V1.8-2 reports J1-3 torque 4× too small (AGILEX_CAN.md P12).
    pub legacy_torque_feedback: bool,
    /// At bring-up, write `limits.joint_max_speed` into each motor with 0x474. Off by default
    /// because it changes stored firmware parameters.
    pub program_speed_limits: bool,
    /// Period of [`ArmClient::start_joint_stream`]: 5 ms = 200 Hz, the rate the SDK
    /// streams at. At least [`MIN_STREAM_PERIOD`].
    pub stream_period: Duration,
    /// How the joint stream's sender thread keeps time on the wall clock: spin margin
    /// before each deadline, timer slack, and an optional real-time priority
    /// (`realtime = 50` asks for `SCHED_FIFO` 50 and falls back to the normal scheduler
    /// with a warning when refused). Ignored on a virtual clock.
    pub stream_timing: TickTiming,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            name: "arm".to_owned(),
            protocol: ProtocolOptions::default(),
            limits: ArmLimits::default(),
            role: ArmRole::Follower,
            feedback_timeout: Duration::from_millis(100),
            estop_on_silence: false,
            enable_timeout: Duration::from_secs(2),
            enable_retry: Duration::from_millis(10),
            default_speed_percent: 50,
            legacy_torque_feedback: false,
            program_speed_limits: false,
            stream_period: Duration::from_millis(5),
            stream_timing: TickTiming::SENDER,
        }
    }
}

/// Poll interval of blocking waits (queries, bring-up, motion waits).
const POLL: Duration = Duration::from_millis(5);
/// Watchdog period of the receive task.
const WATCHDOG_PERIOD: Duration = Duration::from_millis(10);

struct Shared {
    state: ArmState,
    firmware: FirmwareAssembler,
    /// The watchdog has acted on the current silence.
    silent_logged: bool,
    /// Arrival of 0x2A5, 0x2A6, 0x2A7 (joints) and 0x2A2, 0x2A3, 0x2A4 (end pose).
    joint_pair_at: [Option<Duration>; 3],
    end_pose_part_at: [Option<Duration>; 3],
    /// Set when the arm is halted for lack of fresh feedback; motion is refused until fresh
    /// feedback clears it.
    halted: Option<HaltCause>,
    /// The client's joint streams, ended when the arm is held or halted.
    streams: Vec<Weak<stream::StreamShared>>,
    /// The client is being dropped and has made the arm safe itself.
    closing: bool,
}

impl Shared {
    fn new() -> Self {
        Self {
            state: ArmState::default(),
            firmware: FirmwareAssembler::new(),
            silent_logged: false,
            joint_pair_at: [None; 3],
            end_pose_part_at: [None; 3],
            halted: None,
            streams: Vec::new(),
            closing: false,
        }
    }
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A connected Piper arm.
///
/// Commands are encoded and sent on the caller's thread; a receive task started on the
/// [`Runtime`] keeps [`ArmClient::state`] current and watches freshness: when feedback
/// stops for [`ArmConfig::feedback_timeout`] it holds the last measured pose and halts the
/// arm. Dropping the client makes the arm safe ([`ArmClient::make_safe`]: hold the fresh
/// measured pose, or halt) and stops the task; the arm is *not* disabled, which would drop
/// it.
pub struct ArmClient {
    name: String,
    config: ArmConfig,
    codec: Codec,
    bus: Arc<dyn CanTransport>,
    rt: Runtime,
    shared: Arc<Mutex<Shared>>,
    safety: Safety,
    task: TaskHandle,
}

impl fmt::Debug for ArmClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ArmClient")
            .field("name", &self.name)
            .field("bus", &self.bus.name())
            .finish_non_exhaustive()
    }
}

struct RxTask {
    legacy_torque: bool,
    /// Name, codec, configuration and the shared state, with what the watchdog and the
    /// stop hook need to leave the arm safe.
    safety: Safety,
}

const EFFORT_PER_AMP: [f64; 6] = [1.18125, 1.18125, 1.18125, 0.95844, 0.95844, 0.95844];

/// The time of the oldest of three parts, once all have arrived.
fn complete(parts: [Option<Duration>; 3]) -> Option<Duration> {
    let [a, b, c] = parts;
    Some(a?.min(b?).min(c?))
}

/// Record when the reading `fb` updates arrived.
fn stamp(fb: &Feedback, now: Duration, sh: &mut Shared) {
    let end_pose_part = |i: usize, sh: &mut Shared| {
        sh.end_pose_part_at[i] = Some(now);
        sh.state.end_pose_at = complete(sh.end_pose_part_at);
    };
    match fb {
        Feedback::ArmStatus(_) => sh.state.status_at = Some(now),
        Feedback::EndPoseXY { .. } => end_pose_part(0, sh),
        Feedback::EndPoseZRx { .. } => end_pose_part(1, sh),
        Feedback::EndPoseRyRz { .. } => end_pose_part(2, sh),
        Feedback::Joints { pair, .. } => {
            sh.joint_pair_at[pair.index()] = Some(now);
            sh.state.joints_at = complete(sh.joint_pair_at);
        }
        Feedback::Gripper(_) => sh.state.gripper_at = Some(now),
        Feedback::MotorHighSpeed(m) => {
            if let Some(ms) = sh
                .state
                .motors
                .get_mut(usize::from(m.joint).wrapping_sub(1))
            {
                ms.high_speed_at = Some(now);
            }
        }
        _ => {}
    }
}

impl RxTask {
    fn apply(&self, fb: Feedback, now: Duration, sh: &mut Shared) {
        let st = &mut sh.state;
        match fb {
            Feedback::ArmStatus(s) => st.status = Some(s),
            Feedback::EndPoseXY { x, y } => {
                st.end_pose.x = x;
                st.end_pose.y = y;
            }
            Feedback::EndPoseZRx { z, rx } => {
                st.end_pose.z = z;
                st.end_pose.rx = rx;
            }
            Feedback::EndPoseRyRz { ry, rz } => {
                st.end_pose.ry = ry;
                st.end_pose.rz = rz;
            }
            Feedback::Joints {
                pair,
                first,
                second,
            } => {
                let i = pair.index() * 2;
                st.joints[i] = first;
                st.joints[i + 1] = second;
            }
            Feedback::Gripper(g) => {
                st.gripper = GripperState {
                    width: g.stroke,
                    effort: g.effort,
                    status: g.status,
                };
            }
            Feedback::MotorHighSpeed(m) => {
                let i = usize::from(m.joint - 1);
                let mut effort = m.current * EFFORT_PER_AMP[i];
                if self.legacy_torque && i < 3 {
                    effort *= 4.0;
                }
                let ms = &mut st.motors[i];
                ms.speed = m.speed;
                ms.current = m.current;
                ms.effort = effort;
                ms.position = m.position;
            }
            Feedback::MotorLowSpeed(m) => {
                let ms = &mut st.motors[usize::from(m.joint - 1)];
                ms.voltage = m.voltage;
                ms.driver_temperature = m.driver_temperature;
                ms.motor_temperature = m.motor_temperature;
                ms.status = m.status;
                ms.bus_current = m.bus_current;
                ms.low_speed_at = Some(now);
                ms.low_speed_frames += 1;
                ms.enabled_streak = if m.status.enabled() {
                    ms.enabled_streak + 1
                } else {
                    0
                };
            }
            Feedback::MotorLimits(l) => {
                st.replies.motor_limits[usize::from(l.motor - 1)] = Some((now, l));
            }
            Feedback::MotorMaxAccel { motor, max_accel } => {
                st.replies.max_accel[usize::from(motor - 1)] = Some((now, max_accel));
            }
            Feedback::SetResponse(r) => st.replies.set_response = Some((now, r)),
            Feedback::EndVelAcc(l) => st.replies.end_vel_acc = Some((now, l)),
            Feedback::CollisionLevels(l) => st.replies.collision_levels = Some((now, l)),
            Feedback::GripperTeachParams(p) => st.replies.gripper_params = Some((now, p)),
            Feedback::FirmwareChunk(c) => {
                if let Some(v) = sh.firmware.push(&c) {
                    sh.state.replies.firmware = Some((now, v));
                    sh.firmware.clear();
                }
            }
            Feedback::Leader(cmd) => match cmd {
                Command::JointCtrl {
                    pair,
                    first,
                    second,
                } => {
                    let q = st.leader_joints.get_or_insert([0.0; 6]);
                    q[pair.index() * 2] = first;
                    q[pair.index() * 2 + 1] = second;
                }
                Command::GripperCtrl(g) => st.leader_gripper = Some(g.stroke),
                _ => {}
            },
            // Not needed for the live state.
            _ => {}
        }
    }
}

impl BusTask for RxTask {
    fn on_frame(&mut self, frame: &Frame, now: Duration, _bus: &dyn CanTransport) {
        let decoded = self.safety.codec.decode_feedback(frame);
        let name = &self.safety.name;
        let mut sh = lock(&self.safety.shared);
        match decoded {
            Ok(fb) => {
                sh.state.frames += 1;
                sh.state.last_feedback = Some(now);
                if sh.silent_logged {
                    tracing::info!(arm = %name, "feedback is back");
                    sh.silent_logged = false;
                }
                if let Some(cause) = sh.halted.take() {
                    tracing::info!(arm = %name, %cause, "fresh feedback: motion commands accepted again");
                }
                stamp(&fb, now, &mut sh);
                self.apply(fb, now, &mut sh);
            }
            Err(e) => {
                sh.state.dropped += 1;
                tracing::debug!(arm = %name, %frame, error = %e, "dropped an undecodable frame");
            }
        }
    }

    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
        let timeout = self.safety.config.feedback_timeout;
        let fell_silent = {
            let mut sh = lock(&self.safety.shared);
            let since = sh
                .state
                .last_feedback
                .filter(|t| now.saturating_sub(*t) > timeout);
            let first = since.is_some() && !sh.silent_logged;
            if first {
                sh.silent_logged = true;
            }
            since.filter(|_| first)
        };
        if let Some(since) = fell_silent {
            tracing::warn!(
                arm = %self.safety.name,
                ?timeout,
                "arm fell silent: no feedback within the watchdog timeout"
            );
            self.safety.on_silence(bus, since);
        }
        Some(now + WATCHDOG_PERIOD)
    }

    fn stop(&mut self, now: Duration, bus: &dyn CanTransport) {
        if !lock(&self.safety.shared).closing {
            self.safety.on_receive_end(bus, now);
        }
    }
}

/// Check joint targets (rad) against the limits.
fn check_joints(name: &str, l: &ArmLimits, q: [f64; 6]) -> Result<[f64; 6]> {
    let mut out = [0.0; 6];
    for i in 0..6 {
        out[i] = enforce(
            name,
            || format!("joint {} position (rad)", i + 1),
            q[i],
            l.joint_min[i],
            l.joint_max[i],
            l.policy,
        )
        .map_err(|violation| ArmError::Limit {
            arm: name.to_owned(),
            violation,
        })?;
    }
    Ok(out)
}

impl ArmClient {
    /// Attach to an arm on `bus` and start the receive task. Nothing is sent yet; call
    /// [`ArmClient::bring_up`] to enable the arm.
    ///
    /// # Errors
    /// [`ArmError::Transport`] when the task cannot start.
    pub fn start(rt: &Runtime, bus: Arc<dyn CanTransport>, config: ArmConfig) -> Result<Self> {
        let codec = Codec::new(config.protocol);
        let shared = Arc::new(Mutex::new(Shared::new()));
        let safety = Safety {
            name: config.name.clone(),
            codec,
            config: config.clone(),
            shared: Arc::clone(&shared),
        };
        let task = RxTask {
            legacy_torque: config.legacy_torque_feedback,
            safety: safety.clone(),
        };
        let handle = rt
            .spawn(&format!("arm-{}", config.name), Arc::clone(&bus), task)
            .map_err(|source| ArmError::Transport {
                arm: config.name.clone(),
                source,
            })?;
        Ok(Self {
            name: config.name.clone(),
            config,
            codec,
            bus,
            rt: rt.clone(),
            shared,
            safety,
            task: handle,
        })
    }

    /// The arm's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &ArmConfig {
        &self.config
    }

    /// The runtime the client runs on.
    #[must_use]
    pub fn runtime(&self) -> &Runtime {
        &self.rt
    }

    /// A snapshot of the live state.
    #[must_use]
    pub fn state(&self) -> ArmState {
        lock(&self.shared).state.clone()
    }

    /// Whether feedback is arriving.
    #[must_use]
    pub fn health(&self) -> Health {
        let last = lock(&self.shared).state.last_feedback;
        match last {
            None => Health::NeverHeard,
            Some(t) if self.rt.now().saturating_sub(t) > self.config.feedback_timeout => {
                Health::Silent { since: t }
            }
            Some(_) => Health::Fresh,
        }
    }

    /// Make the arm safe now: end this client's joint streams, then hold the measured pose
    /// if a complete joint reading is at most [`ArmConfig::feedback_timeout`] old (`0x151`
    /// MOVE J, then `0x155`-`0x157` with the joints clamped into the limits: a hold is never
    /// refused, whatever the limit policy); otherwise *halt*: send no pose, refuse motion
    /// commands with [`ArmError::NoFeedback`] until fresh feedback arrives, and send the
    /// quick e-stop `0x150 01` if [`ArmConfig::estop_on_silence`] is set. Never a default
    /// pose. Logged: `info` when held, `warn` when halted.
    ///
    /// # Errors
    /// [`ArmError::NotReady`] for a leader arm (it ignores control frames); transport or
    /// encoding errors of the hold or e-stop frames.
    pub fn make_safe(&self) -> Result<SafeOutcome> {
        self.safety.make_safe(&*self.bus, self.rt.now())
    }

    /// Hold the arm at its fresh measured pose ([`ArmClient::make_safe`]) and return the
    /// target sent.
    ///
    /// # Errors
    /// [`ArmError::NoFeedback`] when feedback is stale or missing: the arm was halted
    /// instead and no pose was sent. Otherwise as [`ArmClient::make_safe`].
    pub fn hold(&self) -> Result<[f64; 6]> {
        match self.make_safe()? {
            SafeOutcome::Held { joints, .. } => Ok(joints),
            SafeOutcome::Halted { cause, .. } => Err(ArmError::NoFeedback {
                arm: self.name.clone(),
                cause,
            }),
        }
    }

    /// Why the arm is halted, if it is: motion commands are refused until fresh feedback
    /// arrives (which clears it).
    #[must_use]
    pub fn halted(&self) -> Option<HaltCause> {
        lock(&self.shared).halted
    }

    /// Whether the receive task (feedback and watchdog) is running, or how it ended. A
    /// panicked task has made the arm safe in its stop hook and left it halted.
    #[must_use]
    pub fn receive_task(&self) -> TaskState {
        self.task.state()
    }

    /// Encode and send one command, unchecked against the limits. Prefer the typed methods.
    ///
    /// # Errors
    /// [`ArmError::Protocol`] or [`ArmError::Transport`].
    pub fn send_raw(&self, cmd: &Command) -> Result<()> {
        safety::send_command(&self.name, &self.codec, self.bus.as_ref(), cmd)
    }

    fn limit_err(&self, violation: crate::LimitViolation) -> ArmError {
        ArmError::Limit {
            arm: self.name.clone(),
            violation,
        }
    }

    fn wait_for<T>(
        &self,
        what: &'static str,
        timeout: Duration,
        mut f: impl FnMut(&ArmState) -> Option<T>,
    ) -> Result<T> {
        let deadline = self.rt.now() + timeout;
        loop {
            if let Some(v) = f(&lock(&self.shared).state) {
                return Ok(v);
            }
            if self.rt.now() >= deadline {
                return Err(ArmError::Timeout {
                    arm: self.name.clone(),
                    what,
                    after: timeout,
                });
            }
            self.rt.sleep(POLL);
        }
    }

    /// Bring the arm up as the SDK does (AGILEX_CAN.md A.4): configure the role, send
    /// `0x471 07 02` every `enable_retry` until all six joint drivers report enabled in fresh
    /// 0x261-0x266 frames, then enter CAN command mode (MOVE J, default speed).
    ///
    /// # Errors
    /// [`ArmError::NotEnabled`] naming the joints that stayed disabled, or a transport error.
    pub fn bring_up(&self) -> Result<()> {
        self.configure_role(self.config.role, IdOffset::None)?;
        if self.config.role == ArmRole::Leader {
            return Ok(());
        }
        self.enable()?;
        if self.config.program_speed_limits {
            for j in 1..=6u8 {
                self.send_raw(&Command::SetMotorLimits(SetMotorLimits {
                    motor: j,
                    max_angle: None,
                    min_angle: None,
                    max_speed: Some(
                        self.config.limits.joint_max_speed[usize::from(j - 1)].min(3.0),
                    ),
                }))?;
            }
        }
        self.set_mode(MoveMode::J, self.default_speed())
    }

    /// Enable all joints and wait until each reports enabled.
    ///
    /// # Errors
    /// [`ArmError::NotEnabled`] after `enable_timeout`.
    pub fn enable(&self) -> Result<()> {
        let start = self.rt.now();
        let before = lock(&self.shared).state.low_speed_counts();
        let deadline = start + self.config.enable_timeout;
        loop {
            self.send_raw(&Command::MotorEnable {
                motor: MotorSelect::All,
                enable: true,
            })?;
            self.rt.sleep(self.config.enable_retry);
            let missing = lock(&self.shared).state.disabled_joints_after(before);
            if missing.is_empty() {
                tracing::info!(arm = %self.name, "all joints enabled");
                return Ok(());
            }
            if self.rt.now() >= deadline {
                tracing::error!(arm = %self.name, ?missing, "joints did not enable");
                return Err(ArmError::NotEnabled {
                    arm: self.name.clone(),
                    missing,
                    after: self.config.enable_timeout,
                });
            }
        }
    }

    /// Disable every motor. The arm goes limp and falls: only for a supported arm.
    ///
    /// # Errors
    /// Transport errors.
    pub fn disable(&self) -> Result<()> {
        tracing::warn!(arm = %self.name, "disabling all motors");
        self.send_raw(&Command::MotorEnable {
            motor: MotorSelect::All,
            enable: false,
        })
    }

    /// Configure leader or follower role, with an identifier offset for shared buses.
    ///
    /// # Errors
    /// Transport errors.
    pub fn configure_role(&self, role: ArmRole, offset: IdOffset) -> Result<()> {
        let linkage = match role {
            ArmRole::Leader => Linkage::Leader,
            ArmRole::Follower => Linkage::Follower,
        };
        self.send_raw(&Command::MasterSlaveConfig(MasterSlaveConfig {
            linkage,
            feedback_offset: offset,
            control_offset: offset,
            target_offset: offset,
        }))
    }

    /// The configured default speed, capped by the limit (a configuration value, so never
    /// refused).
    fn default_speed(&self) -> u8 {
        self.safety.speed_percent()
    }

    fn speed(&self, percent: u8) -> Result<u8> {
        let max = self.config.limits.max_speed_percent.min(100);
        let v = enforce(
            &self.name,
            || "speed percentage".to_owned(),
            f64::from(percent),
            0.0,
            f64::from(max),
            self.config.limits.policy,
        )
        .map_err(|v| self.limit_err(v))?;
        // Clamped to 0..=100 above.
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "0..=100"
        )]
        Ok(v as u8)
    }

    /// Enter CAN command mode with a move mode and speed percentage (0x151).
    ///
    /// # Errors
    /// Limit or transport errors.
    pub fn set_mode(&self, move_mode: MoveMode, speed_percent: u8) -> Result<()> {
        let speed = self.speed(speed_percent)?;
        self.send_raw(&Command::ModeCtrl(ModeCtrl::can_command(move_mode, speed)))
    }

    fn check_joints(&self, q: [f64; 6]) -> Result<[f64; 6]> {
        check_joints(&self.name, &self.config.limits, q)
    }

    fn ready_for_motion(&self) -> Result<()> {
        if self.config.role == ArmRole::Leader {
            return Err(ArmError::NotReady {
                arm: self.name.clone(),
                reason: "a leader arm ignores control frames".into(),
            });
        }
        if let Some(cause) = self.halted() {
            return Err(ArmError::NoFeedback {
                arm: self.name.clone(),
                cause,
            });
        }
        Ok(())
    }

    /// Move the joints to `q` (rad) in MOVE J at the default speed. Returns the targets
    /// actually sent (after clamping).
    ///
    /// # Errors
    /// [`ArmError::Limit`] under the refuse policy, or transport errors.
    pub fn move_joints(&self, q: [f64; 6]) -> Result<[f64; 6]> {
        self.move_joints_at(q, self.default_speed())
    }

    /// As [`ArmClient::move_joints`] with an explicit speed percentage. Sends 0x151 before the
    /// joint frames, as the SDK does for every batch.
    ///
    /// # Errors
    /// As [`ArmClient::move_joints`].
    pub fn move_joints_at(&self, q: [f64; 6], speed_percent: u8) -> Result<[f64; 6]> {
        self.ready_for_motion()?;
        let q = self.check_joints(q)?;
        self.set_mode(MoveMode::J, speed_percent)?;
        for pair in JointPair::ALL {
            let i = pair.index() * 2;
            self.send_raw(&Command::JointCtrl {
                pair,
                first: q[i],
                second: q[i + 1],
            })?;
        }
        Ok(q)
    }

    /// Start streaming joint targets (rad) from a sender thread of the arm's own: `0x151`
    /// (MOVE J at the default speed) and `0x155`-`0x157` every
    /// [`ArmConfig::stream_period`], on absolute deadlines, starting with `q` now. Update the
    /// target with [`JointStream::set_target`]; drop the stream to end it (the arm holds the
    /// last target). Periods the thread wakes too late for are skipped and counted, never
    /// sent in a burst. [`ArmConfig::stream_timing`] sets the spin margin and the optional
    /// real-time priority; a refused priority is logged and the stream runs anyway
    /// ([`JointStream::scheduling`]).
    ///
    /// Other commands may still be sent meanwhile; their frames go out between the
    /// stream's.
    ///
    /// # Errors
    /// [`ArmError::NotReady`] for a leader arm or a period below [`MIN_STREAM_PERIOD`];
    /// [`ArmError::Limit`] for a refused `q`; [`ArmError::Transport`] if the thread cannot
    /// start.
    pub fn start_joint_stream(&self, q: [f64; 6]) -> Result<JointStream> {
        self.ready_for_motion()?;
        if self.config.stream_period < MIN_STREAM_PERIOD {
            return Err(ArmError::NotReady {
                arm: self.name.clone(),
                reason: format!(
                    "stream period {:?} is below the minimum {MIN_STREAM_PERIOD:?}",
                    self.config.stream_period
                ),
            });
        }
        let q = self.check_joints(q)?;
        let speed_percent = self.speed(self.default_speed())?;
        let shared = Arc::new(stream::StreamShared::new(q));
        {
            let mut sh = lock(&self.shared);
            sh.streams.retain(|w| w.strong_count() > 0);
            sh.streams.push(Arc::downgrade(&shared));
        }
        let task = stream::StreamTask {
            name: self.name.clone(),
            codec: self.codec,
            speed_percent,
            period: self.config.stream_period,
            schedule: None,
            shared: Arc::clone(&shared),
            target: q,
            failing: false,
        };
        // The stream only sends: the receive task keeps every frame from the arm.
        let handle = self
            .rt
            .spawn_with(
                &format!("arm-{}-tx", self.name),
                Arc::clone(&self.bus),
                task,
                TaskOptions::sender(self.config.stream_timing),
            )
            .map_err(|source| ArmError::Transport {
                arm: self.name.clone(),
                source,
            })?;
        Ok(JointStream {
            name: self.name.clone(),
            limits: self.config.limits.clone(),
            shared,
            task: handle,
        })
    }

    /// Move the end effector to `pose` with MOVE P (`linear = false`) or MOVE L (`true`).
    /// Joint limits are enforced by the arm's own IK (it reports `NoSolution` or
    /// `TargetOverLimit` in [`ArmState::status`]).
    ///
    /// # Errors
    /// Transport or encoding errors.
    pub fn move_pose(&self, pose: EndPose, linear: bool) -> Result<()> {
        self.ready_for_motion()?;
        let mode = if linear { MoveMode::L } else { MoveMode::P };
        self.set_mode(mode, self.default_speed())?;
        self.send_raw(&Command::EndPoseXY {
            x: pose.x,
            y: pose.y,
        })?;
        self.send_raw(&Command::EndPoseZRx {
            z: pose.z,
            rx: pose.rx,
        })?;
        self.send_raw(&Command::EndPoseRyRz {
            ry: pose.ry,
            rz: pose.rz,
        })
    }

    /// MIT control of several joints (0x151 MOVE M + 0xAD, then 0x15A-0x15F). Position,
    /// velocity, gain and torque are checked against the limits.
    ///
    /// # Errors
    /// Limit, encoding or transport errors.
    pub fn mit(&self, commands: &[JointMit]) -> Result<Vec<JointMit>> {
        self.ready_for_motion()?;
        let l = &self.config.limits;
        let mut sent = Vec::with_capacity(commands.len());
        let mut checked = Vec::with_capacity(commands.len());
        for c in commands {
            let j = usize::from(c.joint.clamp(1, 6) - 1);
            let mut m = *c;
            m.position = enforce(
                &self.name,
                || format!("joint {} MIT position (rad)", j + 1),
                c.position,
                l.joint_min[j],
                l.joint_max[j],
                l.policy,
            )
            .map_err(|v| self.limit_err(v))?;
            m.velocity = enforce(
                &self.name,
                || format!("joint {} MIT velocity (rad/s)", j + 1),
                c.velocity,
                -l.joint_max_speed[j],
                l.joint_max_speed[j],
                l.policy,
            )
            .map_err(|v| self.limit_err(v))?;
            m.kp = enforce(
                &self.name,
                || "MIT kp".to_owned(),
                c.kp,
                0.0,
                l.mit_max_kp.min(500.0),
                l.policy,
            )
            .map_err(|v| self.limit_err(v))?;
            m.kd = enforce(
                &self.name,
                || "MIT kd".to_owned(),
                c.kd,
                -5.0,
                5.0,
                l.policy,
            )
            .map_err(|v| self.limit_err(v))?;
            let tmax = l
                .mit_max_torque
                .min(self.config.protocol.mit_torque_limit_nm);
            m.torque = enforce(
                &self.name,
                || "MIT torque (N·m)".to_owned(),
                c.torque,
                -tmax,
                tmax,
                l.policy,
            )
            .map_err(|v| self.limit_err(v))?;
            checked.push(m);
        }
        self.send_raw(&Command::ModeCtrl(ModeCtrl {
            mit_mode: MitMode::Mit,
            ..ModeCtrl::can_command(MoveMode::M, self.speed(self.default_speed())?)
        }))?;
        for m in checked {
            self.send_raw(&Command::JointMit(m))?;
            sent.push(m);
        }
        Ok(sent)
    }

    /// Drive the gripper to `width` (m) with at most `effort` (N·m). Returns the values sent.
    ///
    /// # Errors
    /// Limit or transport errors.
    pub fn gripper(&self, width: f64, effort: f64) -> Result<(f64, f64)> {
        self.ready_for_motion()?;
        let l = &self.config.limits;
        let width = enforce(
            &self.name,
            || "gripper width (m)".to_owned(),
            width,
            0.0,
            l.gripper_max_stroke,
            l.policy,
        )
        .map_err(|v| self.limit_err(v))?;
        let max_effort = l
            .gripper_max_effort
            .min(crate::protocol::GRIPPER_EFFORT_MAX_NM);
        let effort = enforce(
            &self.name,
            || "gripper effort (N·m)".to_owned(),
            effort,
            0.0,
            max_effort,
            l.policy,
        )
        .map_err(|v| self.limit_err(v))?;
        self.send_raw(&Command::GripperCtrl(GripperCtrl {
            stroke: width,
            effort,
            code: GripperCode::Enable,
            set_zero: false,
        }))?;
        Ok((width, effort))
    }

    /// Disable the gripper motor (it stops holding).
    ///
    /// # Errors
    /// Transport errors.
    pub fn gripper_disable(&self) -> Result<()> {
        self.send_raw(&Command::GripperCtrl(GripperCtrl {
            stroke: 0.0,
            effort: 0.0,
            code: GripperCode::Disable,
            set_zero: false,
        }))
    }

    /// Clear the gripper driver's latched error (0x159 code 0x02, disable + clear error; with
    /// `enable`, code 0x03, enable + clear error, holding at the current opening). The
    /// reading in [`ArmState::gripper`] shows the error bit (`status.driver_error()`).
    ///
    /// # Errors
    /// Transport errors.
    pub fn gripper_clear_error(&self, enable: bool) -> Result<()> {
        tracing::info!(arm = %self.name, enable, "clearing the gripper error");
        let stroke = lock(&self.shared).state.gripper.width.max(0.0);
        self.send_raw(&Command::GripperCtrl(GripperCtrl {
            stroke,
            effort: 0.0,
            code: if enable {
                GripperCode::EnableClearError
            } else {
                GripperCode::DisableClearError
            },
            set_zero: false,
        }))
    }

    /// Quick emergency stop (`0x150 01`): the arm halts and reports `EmergencyStop`.
    ///
    /// # Errors
    /// Transport errors.
    pub fn emergency_stop(&self) -> Result<()> {
        tracing::warn!(arm = %self.name, "emergency stop");
        self.send_raw(&Command::MotionCtrl1(MotionCtrl1::estop(
            EmergencyStop::Stop,
        )))
    }

    /// Leave e-stop (`0x150 02`) and bring the arm up again. The vendor documents that this
    /// byte also resets the arm, which can cut motor power so the arm falls (AGILEX_CAN.md
    /// P13); support the arm first. Re-enabling afterwards is therefore part of resuming.
    ///
    /// # Errors
    /// As [`ArmClient::bring_up`].
    pub fn resume(&self) -> Result<()> {
        tracing::warn!(arm = %self.name, "resume/reset (motors may lose power)");
        self.send_raw(&Command::MotionCtrl1(MotionCtrl1::estop(
            EmergencyStop::Resume,
        )))?;
        self.rt.sleep(self.config.enable_retry);
        self.bring_up()
    }

    /// Clear a joint's error (0x475 with B5 = 0xAE): one joint (1..=6), every joint (code
    /// 7), or every joint and the gripper (code 0xFF).
    ///
    /// # Errors
    /// Transport errors.
    pub fn clear_joint_error(&self, motor: MotorSelect) -> Result<()> {
        self.send_raw(&Command::JointConfig(JointConfig {
            motor,
            set_zero: false,
            max_accel: None,
            clear_error: true,
        }))
    }

    /// Ask for the firmware string (`0x4AF 01`) and wait for it, e.g. `S-V1.6-5`.
    ///
    /// # Errors
    /// [`ArmError::Timeout`].
    pub fn query_firmware(&self, timeout: Duration) -> Result<String> {
        let since = self.rt.now();
        self.send_raw(&Command::FirmwareQuery)?;
        self.wait_for("firmware query", timeout, |s| {
            s.replies
                .firmware
                .as_ref()
                .filter(|(t, _)| *t >= since)
                .map(|(_, v)| v.clone())
        })
    }

    /// Ask one motor (1..=6) for its angle and speed limits (0x472 → 0x473).
    ///
    /// # Errors
    /// [`ArmError::Timeout`], or an encoding error for a bad motor number.
    pub fn query_motor_limits(&self, motor: u8, timeout: Duration) -> Result<MotorLimits> {
        let since = self.rt.now();
        self.send_raw(&Command::QueryMotorLimits {
            motor,
            query: LimitQuery::AngleAndSpeed,
        })?;
        let i = usize::from(motor.clamp(1, 6) - 1);
        self.wait_for("motor limit query", timeout, |s| {
            s.replies.motor_limits[i]
                .filter(|(t, _)| *t >= since)
                .map(|(_, l)| l)
        })
    }

    /// Ask one motor (1..=6) for its maximum acceleration, rad/s² (0x472 → 0x47C).
    ///
    /// # Errors
    /// [`ArmError::Timeout`].
    pub fn query_max_accel(&self, motor: u8, timeout: Duration) -> Result<f64> {
        let since = self.rt.now();
        self.send_raw(&Command::QueryMotorLimits {
            motor,
            query: LimitQuery::MaxAccel,
        })?;
        let i = usize::from(motor.clamp(1, 6) - 1);
        self.wait_for("max acceleration query", timeout, |s| {
            s.replies.max_accel[i]
                .filter(|(t, _)| *t >= since)
                .map(|(_, a)| a)
        })
    }

    /// Ask for a parameter set with 0x477 and wait for its reply in [`Replies`]
    /// (`EndVelAcc` → 0x478, `CollisionLevels` → 0x47B, `GripperParams` → 0x47E).
    ///
    /// # Errors
    /// [`ArmError::Timeout`]; `NotReady` for queries without a reply frame.
    pub fn query_params(&self, query: ParamQuery, timeout: Duration) -> Result<Replies> {
        let since = self.rt.now();
        self.send_raw(&Command::ParamQuery(ParamQueryCmd::query(query)))?;
        let arrived = move |s: &ArmState| -> bool {
            match query {
                ParamQuery::EndVelAcc => s.replies.end_vel_acc.is_some_and(|(t, _)| t >= since),
                ParamQuery::CollisionLevels => {
                    s.replies.collision_levels.is_some_and(|(t, _)| t >= since)
                }
                ParamQuery::GripperParams => {
                    s.replies.gripper_params.is_some_and(|(t, _)| t >= since)
                }
                _ => false,
            }
        };
        if !matches!(
            query,
            ParamQuery::EndVelAcc | ParamQuery::CollisionLevels | ParamQuery::GripperParams
        ) {
            return Err(ArmError::NotReady {
                arm: self.name.clone(),
                reason: format!("{query:?} has no reply frame"),
            });
        }
        self.wait_for("parameter query", timeout, |s| {
            arrived(s).then(|| s.replies.clone())
        })
    }

    /// Wait until every joint is within `tolerance` (rad) of `target`.
    ///
    /// # Errors
    /// [`ArmError::Timeout`].
    pub fn wait_joints(&self, target: [f64; 6], tolerance: f64, timeout: Duration) -> Result<()> {
        self.wait_for("joint motion", timeout, |s| {
            s.joints
                .iter()
                .zip(target.iter())
                .all(|(a, b)| (a - b).abs() <= tolerance)
                .then_some(())
        })
    }

    /// Wait until the gripper has stopped moving and return its state: after a first
    /// 30 ms (so a command just sent has taken effect), three readings `POLL` apart must agree
    /// within 0.1 mm.
    ///
    /// # Errors
    /// [`ArmError::Timeout`].
    pub fn wait_gripper_settled(&self, timeout: Duration) -> Result<GripperState> {
        self.rt.sleep(Duration::from_millis(30));
        let mut history: Vec<f64> = Vec::new();
        self.wait_for("gripper settle", timeout, |s| {
            history.push(s.gripper.width);
            let n = history.len();
            let settled = n >= 3
                && history[n - 3..]
                    .iter()
                    .all(|w| (w - s.gripper.width).abs() < 1e-4);
            settled.then_some(s.gripper)
        })
    }
}

impl Drop for ArmClient {
    fn drop(&mut self) {
        lock(&self.shared).closing = true;
        if self.config.role == ArmRole::Leader {
            // A leader ignores control frames: there is nothing to hold.
            return;
        }
        match self.make_safe() {
            Ok(outcome) => {
                tracing::debug!(arm = %self.name, ?outcome, "client dropped: arm made safe")
            }
            Err(e) => {
                tracing::error!(arm = %self.name, error = %e, "client dropped: making the arm safe failed")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joints(pair: JointPair) -> Feedback {
        Feedback::Joints {
            pair,
            first: 0.1,
            second: 0.2,
        }
    }

    #[test]
    fn a_joint_reading_is_stamped_only_when_complete_and_with_its_oldest_frame() {
        let ms = Duration::from_millis;
        let mut sh = Shared::new();
        stamp(&joints(JointPair::ALL[0]), ms(10), &mut sh);
        stamp(&joints(JointPair::ALL[1]), ms(11), &mut sh);
        assert_eq!(sh.state.joints_at, None, "J5/J6 not heard yet");
        stamp(&joints(JointPair::ALL[2]), ms(12), &mut sh);
        assert_eq!(sh.state.joints_at, Some(ms(10)));
        stamp(&joints(JointPair::ALL[0]), ms(15), &mut sh);
        assert_eq!(sh.state.joints_at, Some(ms(11)));
        assert_eq!(sh.state.joints_age(ms(20)), Some(ms(9)));

        stamp(&Feedback::EndPoseXY { x: 0.0, y: 0.0 }, ms(3), &mut sh);
        assert_eq!(sh.state.end_pose_at, None);
        stamp(&Feedback::EndPoseZRx { z: 0.0, rx: 0.0 }, ms(4), &mut sh);
        stamp(&Feedback::EndPoseRyRz { ry: 0.0, rz: 0.0 }, ms(5), &mut sh);
        assert_eq!(sh.state.end_pose_at, Some(ms(3)));
        assert_eq!(sh.state.gripper_age(ms(20)), None);
    }
}
