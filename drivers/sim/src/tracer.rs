//! A simulated Tracer base: velocity integration, odometry frames, the 500 ms command
//! timeout, and injectable faults.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use momastage_can::{BusTask, CanTransport, Frame, SplitMix64};
use momastage_tracer::protocol::{
    BaseErrorBits, Bms, Codec, Command, ControlMode, Feedback, Light, LightMode, MotorHighSpeed,
    MotorLowSpeed, ProtocolOptions, SystemState, VehicleState,
};
use momastage_tracer::{DEFAULT_TRACK_WIDTH, Pose2, wrap_angle};

/// Feedback period: 20 ms.
pub const PERIOD: Duration = Duration::from_millis(20);
/// The base stops when no motion command arrived for this long (documented receive timeout).
pub const COMMAND_TIMEOUT: Duration = Duration::from_millis(500);
/// 0x261/0x262 go out every this many periods (100 ms, the Tracer manual's figure).
pub const LOW_SPEED_DIVIDER: u32 = 5;

/// A fault to inject into the simulated base.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TracerFault {
    /// The base neither sends nor receives.
    CommLoss,
    /// The e-stop button is pressed: vehicle state 0x01, no motion.
    EmergencyStop,
    /// Motor over-temperature protection latches on both motors: motion ignored until 0x441
    /// clears both (code 0x00, or 0x01 and 0x02).
    MotorOverTemperature,
    /// Over-temperature protection latches on one motor (1 or 2): motion ignored until
    /// 0x441 clears that motor (its own code or 0x00).
    MotorOverTemperatureOn {
        /// Motor 1 or 2.
        motor: u8,
    },
    /// Battery under-voltage warning bit.
    BatteryLow,
}

/// Parameters of the simulated base.
#[derive(Clone, Debug, PartialEq)]
pub struct SimTracerConfig {
    /// Protocol options.
    pub protocol: ProtocolOptions,
    /// Wheel track width, m.
    pub track_width: f64,
    /// Firmware acceleration limits, m/s² and rad/s².
    pub accel: (f64, f64),
    /// Top speeds, m/s and rad/s.
    pub top_speed: (f64, f64),
    /// Whether the base boots in CAN command mode (2020 manual) or standby (newer manuals).
    pub boots_in_command_mode: bool,
    /// Relative wheel-slip noise on odometry (0 = exact), from the seed.
    pub odometry_noise: f64,
    /// Seed for the noise.
    pub seed: u64,
}

impl Default for SimTracerConfig {
    fn default() -> Self {
        Self {
            protocol: ProtocolOptions::default(),
            track_width: DEFAULT_TRACK_WIDTH,
            accel: (2.0, 4.0),
            top_speed: (2.3, 3.0),
            boots_in_command_mode: false,
            odometry_noise: 0.0,
            seed: 0,
        }
    }
}

/// What the simulated base is doing, seen from outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TracerTruth {
    /// True pose in the world frame.
    pub pose: Pose2,
    /// Actual body velocity, m/s and rad/s.
    pub linear: f64,
    /// rad/s.
    pub angular: f64,
    /// Last commanded velocity.
    pub target: (f64, f64),
    /// Whether the base is in CAN command mode.
    pub command_mode: bool,
    /// How many times the 500 ms timeout stopped it.
    pub timeouts: u64,
    /// Motion commands accepted.
    pub commands: u64,
    /// Per motor (index 0 = motor 1): over-temperature protection latched.
    pub latched: [bool; 2],
    /// The front light as the base shows it (and reports on 0x231).
    pub light: Light,
    /// 0x441 frames received, by code (0x00, 0x01, 0x02).
    pub fault_clears: [u64; 3],
}

/// The light the base shows while it controls the lights itself.
const BASE_LIGHT: Light = Light {
    host_control: false,
    front_mode: LightMode::On,
    front_brightness: 0,
    count: 0,
};

pub(crate) struct TracerSim {
    cfg: SimTracerConfig,
    codec: Codec,
    pose: Pose2,
    v: f64,
    w: f64,
    target: (f64, f64),
    last_cmd: Option<Duration>,
    timed_out: bool,
    mode: ControlMode,
    latched: [bool; 2],
    light: Light,
    fault_clears: [u64; 3],
    faults: Vec<TracerFault>,
    wheels: (f64, f64),
    rng: SplitMix64,
    count: u8,
    ticks: u32,
    last_tick: Option<Duration>,
    timeouts: u64,
    commands: u64,
}

impl TracerSim {
    pub(crate) fn new(cfg: SimTracerConfig) -> Self {
        Self {
            codec: Codec::new(cfg.protocol),
            pose: Pose2::default(),
            v: 0.0,
            w: 0.0,
            target: (0.0, 0.0),
            last_cmd: None,
            timed_out: false,
            mode: if cfg.boots_in_command_mode {
                ControlMode::CanCommand
            } else {
                ControlMode::Other(0)
            },
            latched: [false; 2],
            light: BASE_LIGHT,
            fault_clears: [0; 3],
            faults: Vec::new(),
            wheels: (0.0, 0.0),
            rng: SplitMix64::new(cfg.seed),
            count: 0,
            ticks: 0,
            last_tick: None,
            timeouts: 0,
            commands: 0,
            cfg,
        }
    }

    fn has(&self, f: TracerFault) -> bool {
        self.faults.contains(&f)
    }

    fn any_latched(&self) -> bool {
        self.latched.iter().any(|l| *l)
    }

    fn handle(&mut self, cmd: Command, now: Duration) {
        match cmd {
            Command::SetControlMode(m) => self.mode = m,
            Command::ClearFaults(t) => {
                self.fault_clears[usize::from(t.to_byte())] += 1;
                for motor in [1, 2] {
                    if t.covers(motor) {
                        self.latched[usize::from(motor - 1)] = false;
                    }
                }
            }
            Command::Light(l) => self.light = if l.host_control { l } else { BASE_LIGHT },
            Command::Motion { linear, angular }
                if self.mode == ControlMode::CanCommand
                    && !self.any_latched()
                    && !self.has(TracerFault::EmergencyStop) =>
            {
                self.target = (
                    linear.clamp(-self.cfg.top_speed.0, self.cfg.top_speed.0),
                    angular.clamp(-self.cfg.top_speed.1, self.cfg.top_speed.1),
                );
                self.last_cmd = Some(now);
                self.timed_out = false;
                self.commands += 1;
            }
            _ => {}
        }
    }

    fn step(&mut self, now: Duration) {
        let dt = self
            .last_tick
            .map_or(0.0, |t| now.saturating_sub(t).as_secs_f64());
        self.last_tick = Some(now);
        for f in &self.faults {
            match *f {
                TracerFault::MotorOverTemperature => self.latched = [true; 2],
                TracerFault::MotorOverTemperatureOn { motor: m @ (1 | 2) } => {
                    self.latched[usize::from(m - 1)] = true;
                }
                _ => {}
            }
        }
        let stale = self
            .last_cmd
            .is_none_or(|t| now.saturating_sub(t) > COMMAND_TIMEOUT);
        if stale && !self.timed_out && self.last_cmd.is_some() {
            self.timed_out = true;
            self.timeouts += 1;
            tracing::info!("sim tracer: no motion command for 500 ms, stopping");
        }
        let blocked = stale
            || self.any_latched()
            || self.has(TracerFault::EmergencyStop)
            || self.mode != ControlMode::CanCommand;
        if blocked {
            self.target = (0.0, 0.0);
        }
        let approach = |cur: f64, tgt: f64, a: f64| {
            let step = a * dt;
            if (tgt - cur).abs() <= step {
                tgt
            } else {
                cur + step.copysign(tgt - cur)
            }
        };
        self.v = approach(self.v, self.target.0, self.cfg.accel.0);
        self.w = approach(self.w, self.target.1, self.cfg.accel.1);
        let mid = self.pose.theta + self.w * dt / 2.0;
        self.pose.x += self.v * dt * mid.cos();
        self.pose.y += self.v * dt * mid.sin();
        self.pose.theta = wrap_angle(self.pose.theta + self.w * dt);
        let half = self.cfg.track_width / 2.0;
        let mut dl = (self.v - self.w * half) * dt;
        let mut dr = (self.v + self.w * half) * dt;
        if self.cfg.odometry_noise > 0.0 {
            dl *= 1.0 + self.cfg.odometry_noise * (self.rng.next_f64() * 2.0 - 1.0);
            dr *= 1.0 + self.cfg.odometry_noise * (self.rng.next_f64() * 2.0 - 1.0);
        }
        self.wheels.0 += dl;
        self.wheels.1 += dr;
    }

    fn periodic(&mut self) -> Vec<Feedback> {
        let mut errors = BaseErrorBits::default();
        if self.any_latched() {
            errors.0 |= 0x0100;
        }
        if self.has(TracerFault::BatteryLow) {
            errors.0 |= 0x0002;
        }
        let vehicle_state = if self.has(TracerFault::EmergencyStop) {
            VehicleState::EmergencyStop
        } else {
            VehicleState::Normal
        };
        let count = self.count;
        self.count = self.count.wrapping_add(1);
        let half = self.cfg.track_width / 2.0;
        let wheel_radius = 0.08;
        let rpm = |v: f64| v / wheel_radius;
        let mut out = vec![
            Feedback::SystemState(SystemState {
                vehicle_state,
                control_mode: self.mode,
                battery_voltage: if self.has(TracerFault::BatteryLow) {
                    22.4
                } else {
                    25.2
                },
                errors,
                count,
            }),
            Feedback::MotionState {
                linear: self.v,
                angular: self.w,
            },
            Feedback::LightState(Light {
                count,
                ..self.light
            }),
            Feedback::MotorHighSpeed(MotorHighSpeed {
                motor: 1,
                speed: rpm(self.v + self.w * half),
                current: 0.0,
                pulses: 0,
            }),
            Feedback::MotorHighSpeed(MotorHighSpeed {
                motor: 2,
                speed: rpm(self.v - self.w * half),
                current: 0.0,
                pulses: 0,
            }),
            Feedback::Odometry {
                left: self.wheels.0,
                right: self.wheels.1,
            },
        ];
        if self.ticks.is_multiple_of(LOW_SPEED_DIVIDER) {
            for motor in [1u8, 2] {
                let hot = self.latched[usize::from(motor - 1)];
                out.push(Feedback::MotorLowSpeed(MotorLowSpeed {
                    motor,
                    driver_voltage: 25.0,
                    driver_temperature: 30.0,
                    motor_temperature: if hot { 90.0 } else { 35.0 },
                    // Scout V2 manual bit 1: motor over-temperature.
                    status: if hot { 0x02 } else { 0 },
                }));
            }
            out.push(Feedback::Bms(Bms {
                soc_percent: 80,
                soh_percent: 100,
                voltage: 25.2,
                current: 1.0,
                temperature: 25.0,
            }));
        }
        self.ticks = self.ticks.wrapping_add(1);
        out
    }

    pub(crate) fn truth(&self) -> TracerTruth {
        TracerTruth {
            pose: self.pose,
            linear: self.v,
            angular: self.w,
            target: self.target,
            command_mode: self.mode == ControlMode::CanCommand,
            timeouts: self.timeouts,
            commands: self.commands,
            latched: self.latched,
            light: self.light,
            fault_clears: self.fault_clears,
        }
    }
}

/// Shared handle to the simulated base for world models and tests.
#[derive(Clone)]
pub struct SimTracerHandle {
    pub(crate) inner: Arc<Mutex<TracerSim>>,
}

impl std::fmt::Debug for SimTracerHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimTracerHandle").finish_non_exhaustive()
    }
}

impl SimTracerHandle {
    fn lock(&self) -> MutexGuard<'_, TracerSim> {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The base's true pose in the world frame (ground truth for a world model; the robot's
    /// own estimate is the client's odometry).
    #[must_use]
    pub fn true_pose(&self) -> Pose2 {
        self.lock().pose
    }

    /// Place the base (scene set-up). Odometry counters are not touched.
    pub fn set_true_pose(&self, pose: Pose2) {
        self.lock().pose = pose;
    }

    /// Everything about the simulated base.
    #[must_use]
    pub fn truth(&self) -> TracerTruth {
        self.lock().truth()
    }

    /// Inject a fault.
    pub fn inject(&self, fault: TracerFault) {
        tracing::info!(?fault, "sim tracer: injecting a fault");
        self.lock().faults.push(fault);
    }

    /// Remove one injected fault, leaving the others (a latched
    /// over-temperature still needs 0x441).
    pub fn clear(&self, fault: TracerFault) {
        self.lock().faults.retain(|f| *f != fault);
    }

    /// Remove injected faults (a latched over-temperature still needs 0x441).
    pub fn clear_faults(&self) {
        self.lock().faults.clear();
    }
}

pub(crate) struct TracerTask {
    pub(crate) inner: Arc<Mutex<TracerSim>>,
}

impl BusTask for TracerTask {
    fn on_frame(&mut self, frame: &Frame, now: Duration, _bus: &dyn CanTransport) {
        let mut s = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        if s.has(TracerFault::CommLoss) {
            return;
        }
        if let Ok(cmd) = s.codec.decode_command(frame) {
            s.handle(cmd, now);
        }
    }

    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
        let mut s = self.inner.lock().unwrap_or_else(PoisonError::into_inner);
        s.step(now);
        if s.has(TracerFault::CommLoss) {
            return Some(now + PERIOD);
        }
        let out = s.periodic();
        let codec = s.codec;
        drop(s);
        for fb in out {
            if let Ok(f) = codec.encode_feedback(&fb) {
                let _ = bus.send(&f);
            }
        }
        Some(now + PERIOD)
    }
}
