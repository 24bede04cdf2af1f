//! The base client: CAN command mode, a 50 Hz motion stream with ramping, odometry, and a
//! stop on every path that ends.

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use momastage_can::{
    BusTask, CanTransport, Frame, Periodic, Runtime, Scheduling, TaskHandle, TaskOptions,
    TaskState, TickTiming,
};
use serde::{Deserialize, Serialize};

use crate::protocol::{
    Bms, Codec, Command, ControlMode, FaultClearTarget, Feedback, Light, LightMode, MotorHighSpeed,
    MotorLowSpeed, ProtocolOptions, SystemState, VehicleState,
};

/// What to do with a request outside a limit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LimitPolicy {
    /// Bring the value inside the limit, log a warning, go on.
    #[default]
    Clamp,
    /// Refuse with [`BaseError::Limit`].
    Refuse,
}

/// Base limits. Defaults are conservative indoor values, well inside the Tracer's
/// documented 2.3 m/s unloaded top speed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BaseLimits {
    /// |linear| ≤ this, m/s.
    pub max_linear: f64,
    /// |angular| ≤ this, rad/s.
    pub max_angular: f64,
    /// Linear acceleration of the commanded ramp, m/s².
    pub max_linear_accel: f64,
    /// Angular acceleration of the commanded ramp, rad/s².
    pub max_angular_accel: f64,
    /// Clamp or refuse.
    pub policy: LimitPolicy,
}

impl Default for BaseLimits {
    fn default() -> Self {
        Self {
            max_linear: 0.8,
            max_angular: 1.0,
            max_linear_accel: 0.5,
            max_angular_accel: 1.5,
            policy: LimitPolicy::Clamp,
        }
    }
}

/// How odometry is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OdometrySource {
    /// From the cumulative wheel distances in 0x311 with this track width, m. The track
    /// width is not in the protocol reference: measure it on the robot.
    Wheels {
        /// Distance between the wheel contact lines, m.
        track_width: f64,
    },
    /// From the body velocities in 0x221 (needs no geometry; drifts with timing jitter).
    MotionState,
}

/// Default track width used by the client and the simulated base: an assumption to be
/// calibrated, not a vendor figure.
pub const DEFAULT_TRACK_WIDTH: f64 = 0.36;

/// Base client configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BaseConfig {
    /// Name in logs and errors.
    pub name: String,
    /// Protocol choices.
    pub protocol: ProtocolOptions,
    /// Safety limits.
    pub limits: BaseLimits,
    /// Motion command period; 20 ms = 50 Hz (ugv_sdk: call at ≥ 50 Hz). The stream keeps
    /// absolute deadlines (start + k·period); periods it wakes too late for are skipped and
    /// counted in [`BaseState::missed_periods`].
    pub command_period: Duration,
    /// How the stream's thread keeps time on the wall clock: spin margin before each
    /// deadline, timer slack, scheduler slice, and an optional real-time priority
    /// (`realtime = 50` asks for `SCHED_FIFO` 50 and falls back to the normal scheduler
    /// with a warning when refused). Ignored on a virtual clock.
    pub stream_timing: TickTiming,
    /// If the caller sends no velocity for this long, the base is stopped.
    pub caller_timeout: Duration,
    /// Feedback older than this counts as a silent base, which stops it.
    pub feedback_timeout: Duration,
    /// Odometry integration.
    pub odometry: OdometrySource,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            name: "base".to_owned(),
            protocol: ProtocolOptions::default(),
            limits: BaseLimits::default(),
            command_period: Duration::from_millis(20),
            stream_timing: TickTiming::SENDER,
            caller_timeout: Duration::from_millis(300),
            feedback_timeout: Duration::from_millis(200),
            odometry: OdometrySource::Wheels {
                track_width: DEFAULT_TRACK_WIDTH,
            },
        }
    }
}

/// A planar pose: m, m, rad (counter-clockwise from +X).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// rad, wrapped to (−π, π] by [`wrap_angle`].
    pub theta: f64,
}

/// `a` (rad) wrapped into (−π, π], the range of [`Pose2::theta`].
///
/// ```
/// use std::f64::consts::PI;
/// use momastage_tracer::wrap_angle;
///
/// assert_eq!(wrap_angle(-PI), PI);
/// assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    // `%` keeps the sign of `a`, so small negative headings stay exact instead of
    // round-tripping through 2π.
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// Body velocity: m/s forward, rad/s counter-clockwise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Twist {
    /// m/s.
    pub linear: f64,
    /// rad/s.
    pub angular: f64,
}

/// Why the client last forced a stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum StopReason {
    /// [`BaseClient::stop`].
    Requested,
    /// The caller sent nothing within `caller_timeout`.
    CallerQuiet,
    /// No feedback within `feedback_timeout`.
    BaseSilent,
    /// The base reported e-stop or a system exception.
    BaseFault,
    /// Sending a frame failed.
    TransportError,
    /// The client was dropped or shut down.
    Dropped,
}

/// Everything the base reports, plus what the client commands.
///
/// Readings carry the time they arrived on the client's clock (the runtime's, virtual in
/// simulation), so a caller can refuse stale ones: [`BaseState::odometry_age`], or compare
/// the `*_at` fields with the runtime's `now()`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BaseState {
    /// Integrated pose since start (or the last reset).
    pub pose: Pose2,
    /// When the last frame the pose is integrated from arrived (0x311 with
    /// [`OdometrySource::Wheels`], 0x221 with [`OdometrySource::MotionState`]).
    pub pose_at: Option<Duration>,
    /// Reported body velocity (0x221).
    pub twist: Twist,
    /// When the last 0x221 arrived.
    pub twist_at: Option<Duration>,
    /// Cumulative wheel travel, m (0x311).
    pub wheels: Option<(f64, f64)>,
    /// Last 0x211.
    pub system: Option<SystemState>,
    /// When the last 0x211 arrived.
    pub system_at: Option<Duration>,
    /// Last 0x251/0x252 (index 0 = motor 1; the Tracer numbers two motors).
    pub motors_high: [Option<MotorHighSpeed>; 2],
    /// When each 0x251/0x252 arrived.
    pub motors_high_at: [Option<Duration>; 2],
    /// Last 0x261/0x262.
    pub motors_low: [Option<MotorLowSpeed>; 2],
    /// When each 0x261/0x262 arrived.
    pub motors_low_at: [Option<Duration>; 2],
    /// Last 0x231: who controls the lights and how they are lit.
    pub light: Option<Light>,
    /// When the last 0x231 arrived.
    pub light_at: Option<Duration>,
    /// Last 0x361.
    pub bms: Option<Bms>,
    /// Velocity the caller asked for (after limits).
    pub target: Twist,
    /// Velocity in the last 0x111 sent (after ramping).
    pub commanded: Twist,
    /// The last forced stop, if any.
    pub last_stop: Option<StopReason>,
    /// Time of the last decoded feedback frame.
    pub last_feedback: Option<Duration>,
    /// Motion frames sent.
    pub commands_sent: u64,
    /// Stream periods skipped because the stream woke after the following deadline had
    /// passed (nothing is sent twice to catch up).
    pub missed_periods: u64,
    /// Frames dropped because they did not decode.
    pub dropped: u64,
}

impl BaseState {
    /// Age at `now` of the odometry reading (pose and velocity): the older of the two, or
    /// `None` until both have arrived.
    #[must_use]
    pub fn odometry_age(&self, now: Duration) -> Option<Duration> {
        let oldest = self.pose_at?.min(self.twist_at?);
        Some(now.saturating_sub(oldest))
    }

    /// Age at `now` of motor `motor`'s (1 or 2) latest driver readings: high-speed
    /// (0x251/0x252) and low-speed (0x261/0x262); each `None` until it arrived or for a
    /// motor the protocol does not number.
    #[must_use]
    pub fn motor_ages(&self, motor: u8, now: Duration) -> (Option<Duration>, Option<Duration>) {
        let Some(i) = motor_index(motor) else {
            return (None, None);
        };
        let age = |at: Option<Duration>| at.map(|t| now.saturating_sub(t));
        (age(self.motors_high_at[i]), age(self.motors_low_at[i]))
    }

    /// Age at `now` of the light state (0x231); `None` until it arrived.
    #[must_use]
    pub fn light_age(&self, now: Duration) -> Option<Duration> {
        self.light_at.map(|t| now.saturating_sub(t))
    }

    /// Whether the base reports CAN command mode and no fault.
    #[must_use]
    pub fn in_command_mode(&self) -> bool {
        self.system.is_some_and(|s| {
            s.control_mode == ControlMode::CanCommand && s.vehicle_state == VehicleState::Normal
        })
    }
}

/// What can go wrong with the base.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BaseError {
    /// The transport failed.
    #[error("base {base}: transport: {source}")]
    Transport {
        /// Base name.
        base: String,
        /// Cause.
        #[source]
        source: momastage_can::CanError,
    },
    /// The request broke a limit and the policy is to refuse.
    #[error("base {base}: refused {what} = {requested}, allowed ±{max}")]
    Limit {
        /// Base name.
        base: String,
        /// Which limit.
        what: &'static str,
        /// What was asked.
        requested: f64,
        /// The limit.
        max: f64,
    },
    /// A value could not be encoded (for example a NaN).
    #[error("base {base}: {source}")]
    Protocol {
        /// Base name.
        base: String,
        /// Cause.
        #[source]
        source: crate::protocol::ProtocolError,
    },
    /// No answer in time.
    #[error("base {base}: {what} timed out after {after:?}")]
    Timeout {
        /// Base name.
        base: String,
        /// What.
        what: &'static str,
        /// How long.
        after: Duration,
    },
}

/// Result alias.
pub type Result<T, E = BaseError> = std::result::Result<T, E>;

struct Shared {
    state: BaseState,
    last_call: Duration,
    hard_stop: bool,
    stopping: bool,
    odo_ref: Option<(f64, f64)>,
    last_motion_at: Option<Duration>,
    last_tick: Option<Duration>,
    /// The stop reason last logged as a warning, until its cause clears
    /// (the base reports a normal state again, feedback returns, the
    /// caller commands again), so a cause that persists while a skill
    /// keeps commanding warns once, not on every frame.
    logged: Option<StopReason>,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Index into the per-motor arrays for motor 1 or 2.
fn motor_index(motor: u8) -> Option<usize> {
    matches!(motor, 1 | 2).then(|| usize::from(motor - 1))
}

fn step_toward(current: f64, target: f64, max_step: f64) -> f64 {
    if (target - current).abs() <= max_step {
        target
    } else {
        current + max_step.copysign(target - current)
    }
}

struct StreamTask {
    name: String,
    codec: Codec,
    config: BaseConfig,
    schedule: Option<Periodic>,
    shared: Arc<Mutex<Shared>>,
}

impl StreamTask {
    fn force_stop(&self, sh: &mut Shared, reason: StopReason) {
        if sh.state.target != Twist::default() || sh.state.commanded != Twist::default() {
            if sh.logged == Some(reason) {
                tracing::debug!(base = %self.name, ?reason, "stopping the base again");
            } else {
                tracing::warn!(base = %self.name, ?reason, "stopping the base");
                sh.logged = Some(reason);
            }
        }
        sh.state.target = Twist::default();
        sh.state.last_stop = Some(reason);
        sh.hard_stop = true;
    }

    fn send_motion(&self, bus: &dyn CanTransport, t: Twist) -> bool {
        match self.codec.encode_command(&Command::Motion {
            linear: t.linear,
            angular: t.angular,
        }) {
            Ok(f) => bus.send(&f).is_ok(),
            Err(_) => false,
        }
    }

    fn integrate(&self, fb: &Feedback, now: Duration, sh: &mut Shared) {
        match (fb, self.config.odometry) {
            (Feedback::Odometry { left, right }, OdometrySource::Wheels { track_width }) => {
                sh.state.pose_at = Some(now);
                if let Some((l0, r0)) = sh.odo_ref {
                    let (dl, dr) = (left - l0, right - r0);
                    let ds = (dl + dr) / 2.0;
                    let dth = (dr - dl) / track_width;
                    let p = &mut sh.state.pose;
                    let mid = p.theta + dth / 2.0;
                    p.x += ds * mid.cos();
                    p.y += ds * mid.sin();
                    p.theta = wrap_angle(p.theta + dth);
                }
                sh.odo_ref = Some((*left, *right));
            }
            (Feedback::MotionState { linear, angular }, OdometrySource::MotionState) => {
                sh.state.pose_at = Some(now);
                if let Some(t0) = sh.last_motion_at {
                    let dt = now.saturating_sub(t0).as_secs_f64().min(0.1);
                    let p = &mut sh.state.pose;
                    let mid = p.theta + angular * dt / 2.0;
                    p.x += linear * dt * mid.cos();
                    p.y += linear * dt * mid.sin();
                    p.theta = wrap_angle(p.theta + angular * dt);
                }
                sh.last_motion_at = Some(now);
            }
            _ => {}
        }
    }
}

impl BusTask for StreamTask {
    fn on_frame(&mut self, frame: &Frame, now: Duration, _bus: &dyn CanTransport) {
        let decoded = self.codec.decode_feedback(frame);
        let mut sh = lock(&self.shared);
        let fb = match decoded {
            Ok(fb) => fb,
            Err(e) => {
                sh.state.dropped += 1;
                tracing::debug!(base = %self.name, %frame, error = %e, "dropped an undecodable frame");
                return;
            }
        };
        sh.state.last_feedback = Some(now);
        if sh.logged == Some(StopReason::BaseSilent) {
            sh.logged = None;
        }
        self.integrate(&fb, now, &mut sh);
        match fb {
            Feedback::SystemState(s) => {
                sh.state.system = Some(s);
                sh.state.system_at = Some(now);
                if s.vehicle_state != VehicleState::Normal {
                    self.force_stop(&mut sh, StopReason::BaseFault);
                } else if sh.logged == Some(StopReason::BaseFault) {
                    sh.logged = None;
                }
            }
            Feedback::MotionState { linear, angular } => {
                sh.state.twist = Twist { linear, angular };
                sh.state.twist_at = Some(now);
            }
            Feedback::Odometry { left, right } => sh.state.wheels = Some((left, right)),
            Feedback::MotorHighSpeed(m) => {
                if let Some(i) = motor_index(m.motor) {
                    sh.state.motors_high[i] = Some(m);
                    sh.state.motors_high_at[i] = Some(now);
                }
            }
            Feedback::MotorLowSpeed(m) => {
                if let Some(i) = motor_index(m.motor) {
                    sh.state.motors_low[i] = Some(m);
                    sh.state.motors_low_at[i] = Some(now);
                }
            }
            Feedback::LightState(l) => {
                sh.state.light = Some(l);
                sh.state.light_at = Some(now);
            }
            Feedback::Bms(b) => sh.state.bms = Some(b),
            _ => {}
        }
    }

    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
        let period = self.config.command_period;
        let schedule = self
            .schedule
            .get_or_insert_with(|| Periodic::new(now, period));
        let next_tick = schedule.next_after(now);
        let missed = schedule.missed();
        let mut sh = lock(&self.shared);
        if sh.stopping {
            return None;
        }
        sh.state.missed_periods = missed;
        let moving = sh.state.target != Twist::default();
        if moving && now.saturating_sub(sh.last_call) > self.config.caller_timeout {
            self.force_stop(&mut sh, StopReason::CallerQuiet);
        }
        let silent = sh
            .state
            .last_feedback
            .is_none_or(|t| now.saturating_sub(t) > self.config.feedback_timeout);
        if silent && sh.state.target != Twist::default() {
            self.force_stop(&mut sh, StopReason::BaseSilent);
        }
        let dt = sh
            .last_tick
            .map_or(self.config.command_period, |t| now.saturating_sub(t))
            .min(self.config.command_period * 2)
            .as_secs_f64();
        sh.last_tick = Some(now);
        let l = &self.config.limits;
        let next = if sh.hard_stop {
            sh.hard_stop = false;
            Twist::default()
        } else {
            Twist {
                linear: step_toward(
                    sh.state.commanded.linear,
                    sh.state.target.linear,
                    l.max_linear_accel * dt,
                ),
                angular: step_toward(
                    sh.state.commanded.angular,
                    sh.state.target.angular,
                    l.max_angular_accel * dt,
                ),
            }
        };
        sh.state.commanded = next;
        sh.state.commands_sent += 1;
        drop(sh);
        if !self.send_motion(bus, next) {
            tracing::error!(base = %self.name, "sending the motion command failed");
            let mut sh = lock(&self.shared);
            self.force_stop(&mut sh, StopReason::TransportError);
        }
        Some(next_tick)
    }

    fn stop(&mut self, _now: Duration, bus: &dyn CanTransport) {
        {
            let mut sh = lock(&self.shared);
            sh.state.target = Twist::default();
            sh.state.commanded = Twist::default();
            sh.state.last_stop.get_or_insert(StopReason::Dropped);
        }
        if !self.send_motion(bus, Twist::default()) {
            tracing::error!(base = %self.name, "could not send the final stop");
        }
    }
}

/// A connected Tracer base.
///
/// [`BaseClient::start`] sends `0x421 01` (CAN command mode) and starts a task that sends
/// 0x111 every `command_period`, ramping toward the last requested velocity within the
/// acceleration limits, and integrates odometry from feedback. The base is commanded to
/// zero at once when: [`BaseClient::stop`] is called; the caller is quiet longer than
/// `caller_timeout`; feedback stops; the base reports a fault; a send fails; the client is
/// dropped or shut down. The firmware's own 500 ms command timeout is the last line.
pub struct BaseClient {
    name: String,
    config: BaseConfig,
    codec: Codec,
    bus: Arc<dyn CanTransport>,
    rt: Runtime,
    shared: Arc<Mutex<Shared>>,
    task: Option<TaskHandle>,
    light_count: Mutex<u8>,
}

impl fmt::Debug for BaseClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BaseClient")
            .field("name", &self.name)
            .field("bus", &self.bus.name())
            .finish_non_exhaustive()
    }
}

impl BaseClient {
    /// Enter CAN command mode and start streaming zero velocity.
    ///
    /// # Errors
    /// [`BaseError::Transport`].
    pub fn start(rt: &Runtime, bus: Arc<dyn CanTransport>, config: BaseConfig) -> Result<Self> {
        let codec = Codec::new(config.protocol);
        let shared = Arc::new(Mutex::new(Shared {
            state: BaseState::default(),
            last_call: rt.now(),
            hard_stop: false,
            stopping: false,
            odo_ref: None,
            last_motion_at: None,
            last_tick: None,
            logged: None,
        }));
        let mut client = Self {
            name: config.name.clone(),
            codec,
            bus: Arc::clone(&bus),
            rt: rt.clone(),
            shared: Arc::clone(&shared),
            task: None,
            light_count: Mutex::new(0),
            config,
        };
        client.send(&Command::SetControlMode(ControlMode::CanCommand))?;
        let task = StreamTask {
            name: client.name.clone(),
            codec,
            config: client.config.clone(),
            schedule: None,
            shared,
        };
        let options = TaskOptions {
            receive: true,
            timing: client.config.stream_timing,
        };
        let handle = rt
            .spawn_with(&format!("base-{}", client.name), bus, task, options)
            .map_err(|source| BaseError::Transport {
                base: client.name.clone(),
                source,
            })?;
        client.task = Some(handle);
        Ok(client)
    }

    fn send(&self, cmd: &Command) -> Result<()> {
        let frame = self
            .codec
            .encode_command(cmd)
            .map_err(|source| BaseError::Protocol {
                base: self.name.clone(),
                source,
            })?;
        self.bus
            .send(&frame)
            .map_err(|source| BaseError::Transport {
                base: self.name.clone(),
                source,
            })
    }

    /// The base's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &BaseConfig {
        &self.config
    }

    fn limit(&self, what: &'static str, v: f64, max: f64) -> Result<f64> {
        if v.abs() <= max {
            return Ok(v);
        }
        if v.is_nan() || self.config.limits.policy == LimitPolicy::Refuse {
            tracing::warn!(base = %self.name, what, requested = v, max, "limit violation refused");
            return Err(BaseError::Limit {
                base: self.name.clone(),
                what,
                requested: v,
                max,
            });
        }
        tracing::warn!(base = %self.name, what, requested = v, max, "limit violation clamped");
        Ok(v.clamp(-max, max))
    }

    /// Ask for a body velocity. Must be repeated faster than `caller_timeout` (it is the
    /// caller's heartbeat); the stream ramps toward it. Returns the target after limits.
    ///
    /// # Errors
    /// [`BaseError::Limit`] under the refuse policy.
    pub fn set_velocity(&self, linear: f64, angular: f64) -> Result<Twist> {
        let l = &self.config.limits;
        let t = Twist {
            linear: self.limit("linear velocity (m/s)", linear, l.max_linear)?,
            angular: self.limit("angular velocity (rad/s)", angular, l.max_angular)?,
        };
        let mut sh = lock(&self.shared);
        sh.state.target = t;
        sh.last_call = self.rt.now();
        if sh.logged == Some(StopReason::CallerQuiet) {
            sh.logged = None;
        }
        Ok(t)
    }

    /// Stop now: zero velocity at once, and a zero frame sent immediately as well as by the
    /// stream.
    ///
    /// # Errors
    /// [`BaseError::Transport`] if the immediate frame could not be sent (the stream still
    /// sends zero).
    pub fn stop(&self) -> Result<()> {
        {
            let mut sh = lock(&self.shared);
            sh.state.target = Twist::default();
            sh.state.commanded = Twist::default();
            sh.state.last_stop = Some(StopReason::Requested);
            sh.hard_stop = true;
        }
        self.send(&Command::Motion {
            linear: 0.0,
            angular: 0.0,
        })
    }

    /// Clear latched faults (0x441 00) and re-enter CAN command mode.
    ///
    /// # Errors
    /// [`BaseError::Transport`].
    pub fn clear_faults(&self) -> Result<()> {
        self.clear_fault(FaultClearTarget::All)
    }

    /// Clear the latched errors `target` names (0x441 with code 0x00 all, 0x01 motor 1,
    /// 0x02 motor 2) and re-enter CAN command mode, which the base may have left.
    ///
    /// # Errors
    /// [`BaseError::Transport`].
    pub fn clear_fault(&self, target: FaultClearTarget) -> Result<()> {
        tracing::info!(base = %self.name, ?target, "clearing latched faults");
        self.send(&Command::ClearFaults(target))?;
        self.send(&Command::SetControlMode(ControlMode::CanCommand))
    }

    /// Take the front light (0x121 B0 = 0x01) and light it in `mode`; `brightness` (0..=100
    /// %) counts only in [`LightMode::Custom`]. Each frame carries the next rolling count. The
    /// base answers on 0x231 ([`BaseState::light`]). Returns the frame's payload.
    ///
    /// # Errors
    /// [`BaseError::Protocol`] for a brightness above 100; [`BaseError::Transport`].
    pub fn set_lights(&self, mode: LightMode, brightness: u8) -> Result<Light> {
        self.send_light(true, mode, brightness)
    }

    /// Hand the lights back to the base (0x121 B0 = 0x00); it then lights them itself.
    ///
    /// # Errors
    /// [`BaseError::Transport`].
    pub fn release_lights(&self) -> Result<Light> {
        self.send_light(false, LightMode::Off, 0)
    }

    fn send_light(&self, host_control: bool, mode: LightMode, brightness: u8) -> Result<Light> {
        let mut count = self
            .light_count
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let light = Light {
            host_control,
            front_mode: mode,
            front_brightness: brightness,
            count: *count,
        };
        self.send(&Command::Light(light))?;
        *count = count.wrapping_add(1);
        Ok(light)
    }

    /// Wait until the base reports CAN command mode with no fault.
    ///
    /// # Errors
    /// [`BaseError::Timeout`].
    pub fn wait_ready(&self, timeout: Duration) -> Result<()> {
        let deadline = self.rt.now() + timeout;
        loop {
            if lock(&self.shared).state.in_command_mode() {
                return Ok(());
            }
            if self.rt.now() >= deadline {
                return Err(BaseError::Timeout {
                    base: self.name.clone(),
                    what: "command mode",
                    after: timeout,
                });
            }
            self.rt.sleep(self.config.command_period);
        }
    }

    /// The scheduler the stream's thread runs on (whether a requested real-time priority
    /// was granted); `None` once the client is shut down.
    #[must_use]
    pub fn scheduling(&self) -> Option<&Scheduling> {
        self.task.as_ref().map(TaskHandle::scheduling)
    }

    /// A snapshot of the state.
    #[must_use]
    pub fn state(&self) -> BaseState {
        lock(&self.shared).state.clone()
    }

    /// Integrated pose.
    #[must_use]
    pub fn pose(&self) -> Pose2 {
        lock(&self.shared).state.pose
    }

    /// Reset the integrated pose to `pose`.
    pub fn reset_odometry(&self, pose: Pose2) {
        lock(&self.shared).state.pose = pose;
    }

    /// Age of the odometry reading (pose and velocity) on the client's clock: the older of
    /// the two; `None` until both have arrived. See [`BaseState::odometry_age`].
    #[must_use]
    pub fn odometry_age(&self) -> Option<Duration> {
        lock(&self.shared).state.odometry_age(self.rt.now())
    }

    /// Whether the stream task is running, or how it ended. A panicked task has still sent
    /// zero velocity from its stop hook; [`BaseClient::stop`] still sends a zero frame itself.
    #[must_use]
    pub fn task_state(&self) -> TaskState {
        self.task
            .as_ref()
            .map_or(TaskState::Stopped, TaskHandle::state)
    }

    /// Whether feedback is fresh (within `feedback_timeout`).
    #[must_use]
    pub fn is_fresh(&self) -> bool {
        lock(&self.shared)
            .state
            .last_feedback
            .is_some_and(|t| self.rt.now().saturating_sub(t) <= self.config.feedback_timeout)
    }

    /// Stop the base and end the stream; the same as dropping, but explicit.
    pub fn shutdown(mut self) {
        self.finish();
    }

    fn finish(&mut self) {
        {
            let mut sh = lock(&self.shared);
            sh.state.target = Twist::default();
            sh.state.last_stop = Some(StopReason::Dropped);
        }
        if let Err(e) = self.send(&Command::Motion {
            linear: 0.0,
            angular: 0.0,
        }) {
            tracing::error!(base = %self.name, error = %e, "final stop failed");
        }
        if let Some(t) = self.task.take() {
            // In real time this joins the thread after its `stop` sent zero again; on a
            // virtual clock `stop` runs at the task's next due time.
            lock(&self.shared).stopping = true;
            drop(t);
        }
    }
}

impl Drop for BaseClient {
    fn drop(&mut self) {
        self.finish();
    }
}
