//! [`MockRobot`]: a scriptable [`Robot`] on a virtual clock that records
//! every call made to it.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use serde::Deserialize;

use momastage_runtime::caps::{self, CallControl, CapabilityError, Robot};
use momastage_scene::Scene;

/// How long a velocity command holds without being re-sent (the `base`
/// interface's contract).
pub const VELOCITY_HOLD: Duration = Duration::from_millis(200);
/// The step the base motion is integrated with.
const INTEGRATION_STEP: Duration = Duration::from_millis(10);
/// The joints of an arm unless the setup says otherwise (a Piper has six).
pub const DEFAULT_JOINTS: usize = 6;
/// The gripper stroke when neither the setup nor the scene gives one, m.
pub const DEFAULT_STROKE: f64 = 0.07;

/// A planar pose in the map frame: metres and radians.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub theta: f64,
}

impl Pose {
    /// A pose from its parts.
    #[must_use]
    pub fn new(x: f64, y: f64, theta: f64) -> Pose {
        Pose { x, y, theta }
    }

    fn to_caps(self) -> caps::Pose2d {
        caps::Pose2d {
            x: self.x,
            y: self.y,
            theta: self.theta,
        }
    }
}

/// The initial state and behaviour of one gripper. Fields left out take
/// the defaults shown.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct GripperSetup {
    /// Opening between the fingers, m (default 0: closed).
    pub width: Option<f64>,
    /// Gripping force, N (default 0).
    pub effort: Option<f64>,
    /// The stroke, reported as `max-width` (default: the scene's
    /// `gripper-stroke`, else 0.07 m).
    pub max_width: Option<f64>,
    /// The width of an object between the fingers, m: closing stops there
    /// and reports the commanded effort, as a real gripper closed on an
    /// object does. `None` (the default): the fingers meet nothing.
    pub object: Option<f64>,
    /// How long a commanded motion takes, ms (default 400).
    pub settle_ms: Option<u32>,
    /// The jaws never settle: every `wait` runs out its timeout.
    pub stuck: bool,
}

/// The initial state and behaviour of one arm.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ArmSetup {
    /// Joint positions, rad (default: the home configuration).
    pub positions: Option<Vec<f64>>,
    /// The home configuration `move-home` goes to (default: six zeros,
    /// the host's home).
    pub home: Option<Vec<f64>>,
    /// The end-effector pose reported (default all zero); `move-pose`
    /// replaces it when the motion settles.
    pub end_pose: Option<[f64; 6]>,
    /// How long a commanded motion takes, ms (default 1000).
    pub settle_ms: Option<u32>,
    /// The arm never settles: every `wait` runs out its timeout.
    pub stuck: bool,
    /// The arm's drivers are off: motion commands and `wait` fail with
    /// `unavailable` (default: enabled).
    pub disabled: bool,
    /// Alarms the arm reports. One containing `collision` makes `wait`
    /// fail with `force-limit`, as the host's driver backend does.
    pub alarms: Vec<String>,
}

/// The initial state and behaviour of the base.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct BaseSetup {
    /// Start at this region's goal pose (overridden by `x`, `y`, `theta`).
    pub region: Option<String>,
    pub x: Option<f64>,
    pub y: Option<f64>,
    pub theta: Option<f64>,
    /// Scripted odometry: each `odometry` call returns the next pose, the
    /// last one repeating. Without a script, the pose integrates the
    /// commanded velocities over the virtual clock.
    pub odometry: Vec<Pose>,
    /// The fraction of the commanded velocity the base achieves (default
    /// 1; 0.5 models wheel slip).
    pub motion_scale: Option<f64>,
    /// The wheels do not turn: velocity commands are accepted and the pose
    /// does not change (same as `motion-scale = 0`).
    pub stalled: bool,
}

/// A policy the mock serves: the same action chunk on every call.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct PolicySetup {
    /// Time between actions, ms (default 50).
    pub period_ms: Option<u32>,
    pub actions: Vec<Vec<f64>>,
}

/// The error a [`Fault`] returns, by its WIT case name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorKind {
    Unavailable,
    Refused,
    InvalidArgument,
    Fault,
    ForceLimit,
    Timeout,
    Cancelled,
}

impl ErrorKind {
    /// The capability error of this kind with `message` (ignored by the
    /// cases that carry none).
    #[must_use]
    pub fn error(self, message: &str) -> CapabilityError {
        let m = message.to_owned();
        match self {
            ErrorKind::Unavailable => CapabilityError::Unavailable(m),
            ErrorKind::Refused => CapabilityError::Refused(m),
            ErrorKind::InvalidArgument => CapabilityError::InvalidArgument(m),
            ErrorKind::Fault => CapabilityError::Fault(m),
            ErrorKind::ForceLimit => CapabilityError::ForceLimit(m),
            ErrorKind::Timeout => CapabilityError::Timeout,
            ErrorKind::Cancelled => CapabilityError::Cancelled,
        }
    }
}

/// An error to return from matching calls instead of doing anything.
///
/// `call` names a fallible capability function as `interface.function`
/// in WIT spelling: `arm.move-joints`, `arm.move-pose`, `arm.move-home`,
/// `arm.wait`, `arm.halt`, `arm.state`, `gripper.command`, `gripper.wait`,
/// `gripper.state`, `base.set-velocity`, `base.stop`, `base.odometry`,
/// `base.region-goal`, `perception.capture`, `policy.run`, `clock.sleep`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Fault {
    pub call: String,
    /// Only calls on this arm, gripper, camera, policy or region.
    #[serde(default)]
    pub target: Option<String>,
    pub error: ErrorKind,
    /// The error's message (default: "injected by the test").
    #[serde(default)]
    pub message: Option<String>,
    /// Let this many matching calls through first (default 0).
    #[serde(default)]
    pub after: u32,
    /// Fail at most this many matching calls (default: every one).
    #[serde(default)]
    pub times: Option<u32>,
}

impl Fault {
    /// Fail every call to `call` (e.g. `"gripper.wait"`) with `error`.
    #[must_use]
    pub fn on(call: &str, error: ErrorKind) -> Fault {
        Fault {
            call: call.to_owned(),
            target: None,
            error,
            message: None,
            after: 0,
            times: None,
        }
    }

    /// Only calls on `target` (an arm, gripper, camera, policy or region).
    #[must_use]
    pub fn target(mut self, target: &str) -> Fault {
        self.target = Some(target.to_owned());
        self
    }

    /// The error's message.
    #[must_use]
    pub fn message(mut self, message: &str) -> Fault {
        self.message = Some(message.to_owned());
        self
    }

    /// Let `n` matching calls through first.
    #[must_use]
    pub fn after(mut self, n: u32) -> Fault {
        self.after = n;
        self
    }

    /// Fail at most `n` matching calls.
    #[must_use]
    pub fn times(mut self, n: u32) -> Fault {
        self.times = Some(n);
        self
    }
}

/// Everything a test scripts about the robot. Every part is optional; the
/// rest comes from the scene (grippers, arms, region goals, the start
/// region) and the defaults documented on each field.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RobotSetup {
    /// The virtual clock's reading at the start, ms.
    pub clock_ms: u64,
    /// Virtual time every device call takes, ms (default 0). Set it for a
    /// skill that polls without sleeping.
    pub call_latency_ms: u64,
    /// Per gripper, by name. Names the scene does not list add grippers.
    pub grippers: BTreeMap<String, GripperSetup>,
    /// Per arm, by name. Names the scene does not list add arms.
    pub arms: BTreeMap<String, ArmSetup>,
    pub base: BaseSetup,
    /// Region goal poses that replace or add to the scene's.
    pub goals: BTreeMap<String, Pose>,
    /// Camera names (default `head`, `left-wrist`, `right-wrist`); each
    /// capture is a small grey RGB8 frame.
    pub cameras: Option<Vec<String>>,
    /// Policies served, by name; any other name is `invalid-argument`.
    pub policies: BTreeMap<String, PolicySetup>,
    /// Errors to return from given calls.
    pub faults: Vec<Fault>,
}

impl RobotSetup {
    /// Parse a setup written as in a case file's `robot` table.
    ///
    /// # Errors
    /// When the text is not TOML of this shape (unknown keys included).
    pub fn from_toml(text: &str) -> Result<RobotSetup, toml::de::Error> {
        toml::from_str(text)
    }

    /// Set up one gripper.
    #[must_use]
    pub fn gripper(mut self, name: &str, setup: GripperSetup) -> RobotSetup {
        self.grippers.insert(name.to_owned(), setup);
        self
    }

    /// Set up one arm.
    #[must_use]
    pub fn arm(mut self, name: &str, setup: ArmSetup) -> RobotSetup {
        self.arms.insert(name.to_owned(), setup);
        self
    }

    /// Set up the base.
    #[must_use]
    pub fn base(mut self, setup: BaseSetup) -> RobotSetup {
        self.base = setup;
        self
    }

    /// Add an error to return from matching calls.
    #[must_use]
    pub fn fault(mut self, fault: Fault) -> RobotSetup {
        self.faults.push(fault);
        self
    }
}

/// One call the robot received, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Call {
    /// Virtual time when it arrived, ms.
    pub at_ms: u64,
    /// `interface.function` in WIT spelling, or `robot.make-safe` for the
    /// host making the robot safe after a call.
    pub name: &'static str,
    /// The arm, gripper, camera, policy or region it was for.
    pub target: Option<String>,
    /// The other arguments, formatted.
    pub args: String,
    /// The error returned, when it failed.
    pub error: Option<String>,
}

impl std::fmt::Display for Call {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:>6} ms {}(", self.at_ms, self.name)?;
        match (&self.target, self.args.is_empty()) {
            (Some(t), true) => write!(f, "{t}")?,
            (Some(t), false) => write!(f, "{t}, {}", self.args)?,
            (None, _) => write!(f, "{}", self.args)?,
        }
        write!(f, ")")?;
        if let Some(e) = &self.error {
            write!(f, " -> {e}")?;
        }
        Ok(())
    }
}

/// A motion under way: from where, to where, from when, until when.
#[derive(Debug, Clone)]
struct Motion<T> {
    from: T,
    to: T,
    start: Duration,
    end: Option<Duration>,
}

#[derive(Debug, Clone)]
struct GripperSim {
    width: f64,
    effort: f64,
    max_width: f64,
    object: Option<f64>,
    settle: Duration,
    stuck: bool,
    motion: Option<Motion<(f64, f64)>>,
}

impl GripperSim {
    fn settle_at(&mut self, now: Duration) {
        if let Some(m) = &self.motion
            && m.end.is_some_and(|e| now >= e)
        {
            (self.width, self.effort) = m.to;
            self.motion = None;
        }
    }

    fn reading(&self, now: Duration) -> caps::GripperReading {
        let (width, effort, moving) = match &self.motion {
            None => (self.width, self.effort, false),
            Some(m) => {
                let f = fraction(m.start, m.end, now);
                (m.from.0 + (m.to.0 - m.from.0) * f, m.from.1, true)
            }
        };
        caps::GripperReading {
            width,
            effort,
            moving,
            max_width: self.max_width,
        }
    }
}

#[derive(Debug, Clone)]
struct ArmSim {
    positions: Vec<f64>,
    home: Vec<f64>,
    end_pose: [f64; 6],
    settle: Duration,
    stuck: bool,
    enabled: bool,
    alarms: Vec<String>,
    motion: Option<Motion<(Vec<f64>, [f64; 6])>>,
}

impl ArmSim {
    fn settle_at(&mut self, now: Duration) {
        if let Some(m) = &self.motion
            && m.end.is_some_and(|e| now >= e)
        {
            (self.positions, self.end_pose) = m.to.clone();
            self.motion = None;
        }
    }

    fn current(&self, now: Duration) -> Vec<f64> {
        match &self.motion {
            None => self.positions.clone(),
            Some(m) => {
                let f = fraction(m.start, m.end, now);
                m.from
                    .0
                    .iter()
                    .zip(&m.to.0)
                    .map(|(a, b)| a + (b - a) * f)
                    .collect()
            }
        }
    }

    fn state(&self, now: Duration) -> caps::ArmState {
        let positions = self.current(now);
        let n = positions.len();
        let velocities = match &self.motion {
            Some(m) => match m.end {
                Some(end) if end > m.start => {
                    let secs = (end - m.start).as_secs_f64();
                    m.from
                        .0
                        .iter()
                        .zip(&m.to.0)
                        .map(|(a, b)| (b - a) / secs)
                        .collect()
                }
                _ => vec![0.0; n],
            },
            None => vec![0.0; n],
        };
        let p = self.end_pose;
        caps::ArmState {
            positions,
            velocities,
            efforts: vec![0.0; n],
            end_pose: caps::Pose {
                x: p[0],
                y: p[1],
                z: p[2],
                roll: p[3],
                pitch: p[4],
                yaw: p[5],
            },
            enabled: self.enabled,
            moving: self.motion.is_some(),
            alarms: self.alarms.clone(),
        }
    }
}

fn fraction(start: Duration, end: Option<Duration>, now: Duration) -> f64 {
    match end {
        Some(end) if end > start => ((now.saturating_sub(start)).as_secs_f64()
            / (end - start).as_secs_f64())
        .clamp(0.0, 1.0),
        Some(_) => 1.0,
        // A stuck motion never gets anywhere.
        None => 0.0,
    }
}

/// What the skill last told the base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BaseCommand {
    /// `set-velocity(linear, angular)`.
    Velocity(f64, f64),
    /// `stop()`.
    Stop,
}

#[derive(Debug, Clone)]
struct BaseSim {
    pose: Pose,
    script: Vec<Pose>,
    script_next: usize,
    scale: f64,
    velocity: (f64, f64),
    hold_until: Duration,
    last_command: Option<BaseCommand>,
}

impl BaseSim {
    fn effective(&self, now: Duration) -> (f64, f64) {
        if now < self.hold_until {
            (self.velocity.0 * self.scale, self.velocity.1 * self.scale)
        } else {
            (0.0, 0.0)
        }
    }
}

#[derive(Debug)]
struct FaultState {
    fault: Fault,
    seen: u32,
    fired: u32,
}

#[derive(Debug)]
struct World {
    now: Duration,
    latency: Duration,
    arm_order: Vec<String>,
    arms: BTreeMap<String, ArmSim>,
    gripper_order: Vec<String>,
    grippers: BTreeMap<String, GripperSim>,
    base: BaseSim,
    goals: BTreeMap<String, Pose>,
    cameras: Vec<String>,
    policies: BTreeMap<String, PolicySetup>,
    faults: Vec<FaultState>,
    calls: Vec<Call>,
    safe_count: usize,
}

/// The most calls a [`MockRobot`] keeps.
pub const MAX_CALLS: usize = 100_000;

impl World {
    fn advance(&mut self, d: Duration) {
        let end = self.now + d;
        while self.now < end {
            let step = (end - self.now).min(INTEGRATION_STEP);
            let (v, w) = self.base.effective(self.now);
            if v != 0.0 || w != 0.0 {
                let dt = step.as_secs_f64();
                let p = &mut self.base.pose;
                // Midpoint heading: exact enough for the short step.
                let mid = p.theta + w * dt / 2.0;
                p.x += v * dt * mid.cos();
                p.y += v * dt * mid.sin();
                p.theta = wrap(p.theta + w * dt);
            }
            self.now += step;
        }
        let now = self.now;
        for g in self.grippers.values_mut() {
            g.settle_at(now);
        }
        for a in self.arms.values_mut() {
            a.settle_at(now);
        }
    }

    fn record(&mut self, name: &'static str, target: Option<&str>, args: String) -> usize {
        if self.calls.len() >= MAX_CALLS {
            // Not kept: `fail` finds nothing at this index.
            return usize::MAX;
        }
        self.calls.push(Call {
            at_ms: millis(self.now),
            name,
            target: target.map(str::to_owned),
            args,
            error: None,
        });
        self.calls.len() - 1
    }

    /// Record a device call, let its latency pass, and fire a matching fault.
    fn enter(
        &mut self,
        name: &'static str,
        target: Option<&str>,
        args: String,
    ) -> Result<usize, CapabilityError> {
        let index = self.record(name, target, args);
        let latency = self.latency;
        self.advance(latency);
        let mut injected = None;
        for f in &mut self.faults {
            if f.fault.call != name || f.fault.target.as_deref().is_some_and(|t| Some(t) != target)
            {
                continue;
            }
            f.seen += 1;
            if f.seen <= f.fault.after || f.fault.times.is_some_and(|n| f.fired >= n) {
                continue;
            }
            f.fired += 1;
            let message = f.fault.message.as_deref().unwrap_or("injected by the test");
            injected = Some(f.fault.error.error(message));
            break;
        }
        match injected {
            Some(e) => {
                self.fail(index, &e);
                Err(e)
            }
            None => Ok(index),
        }
    }

    fn fail(&mut self, index: usize, e: &CapabilityError) {
        if let Some(c) = self.calls.get_mut(index) {
            c.error = Some(error_text(e));
        }
    }

    fn gripper(&mut self, name: &str) -> Result<&mut GripperSim, CapabilityError> {
        let known = self.gripper_order.join(", ");
        self.grippers.get_mut(name).ok_or_else(|| {
            CapabilityError::InvalidArgument(format!(
                "no gripper named {name:?}; this robot has {known}"
            ))
        })
    }

    fn arm(&mut self, name: &str) -> Result<&mut ArmSim, CapabilityError> {
        let known = self.arm_order.join(", ");
        self.arms.get_mut(name).ok_or_else(|| {
            CapabilityError::InvalidArgument(format!(
                "no arm named {name:?}; this robot has {known}"
            ))
        })
    }

    fn start_arm_motion(
        &mut self,
        name: &str,
        joints: Option<Vec<f64>>,
        pose: Option<[f64; 6]>,
    ) -> Result<(), CapabilityError> {
        let now = self.now;
        let a = self.arm(name)?;
        if !a.enabled {
            return Err(CapabilityError::Unavailable(format!(
                "arm {name} is not enabled"
            )));
        }
        if let Some(q) = &joints
            && q.len() != a.positions.len()
        {
            return Err(CapabilityError::InvalidArgument(format!(
                "expected {} joint positions, got {}",
                a.positions.len(),
                q.len()
            )));
        }
        let from = (a.current(now), a.end_pose);
        let to = (
            joints.unwrap_or_else(|| from.0.clone()),
            pose.unwrap_or(a.end_pose),
        );
        let end = (!a.stuck).then_some(now + a.settle);
        a.motion = Some(Motion {
            from,
            to,
            start: now,
            end,
        });
        Ok(())
    }

    /// Wait for a motion to settle: at most `timeout`, then `timeout`.
    fn wait_until(
        &mut self,
        end: Option<Duration>,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<(), CapabilityError> {
        if control.cancelled() {
            return Err(CapabilityError::Cancelled);
        }
        let need = end.map(|e| e.saturating_sub(self.now));
        match need {
            Some(need) if need <= timeout => {
                self.advance(need);
                Ok(())
            }
            _ => {
                self.advance(timeout);
                Err(CapabilityError::Timeout)
            }
        }
    }
}

fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a < -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

/// A capability error as one line: `fault: motor error`, `timeout`.
#[must_use]
pub fn error_text(e: &CapabilityError) -> String {
    match e {
        CapabilityError::Unavailable(m) => format!("unavailable: {m}"),
        CapabilityError::Refused(m) => format!("refused: {m}"),
        CapabilityError::InvalidArgument(m) => format!("invalid-argument: {m}"),
        CapabilityError::Fault(m) => format!("fault: {m}"),
        CapabilityError::ForceLimit(m) => format!("force-limit: {m}"),
        CapabilityError::Timeout => "timeout".to_owned(),
        CapabilityError::Cancelled => "cancelled".to_owned(),
    }
}

fn finite(values: &[f64], what: &str) -> Result<(), CapabilityError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(CapabilityError::InvalidArgument(format!(
            "{what} must be finite"
        )))
    }
}

fn speed_ok(speed: f64) -> Result<(), CapabilityError> {
    if speed.is_finite() && speed > 0.0 && speed <= 1.0 {
        Ok(())
    } else {
        Err(CapabilityError::InvalidArgument(format!(
            "speed {speed} is not a fraction in (0, 1]"
        )))
    }
}

/// A scriptable robot for unit-testing components: every capability the
/// host gives skills, over a virtual clock, recording each call.
///
/// It implements [`Robot`], so a component runs against it through the
/// host's real linker and capability implementations (deadlines, the
/// cancel flag, the call trace). Time passes only when the component
/// sleeps or waits (and by [`RobotSetup::call_latency_ms`] per call), so
/// a 60 s navigation runs in milliseconds and budgets are exact.
///
/// The devices behave like simple, ideal hardware:
/// - a gripper moves to the commanded width in `settle-ms`; closing on a
///   scripted `object` stops at the object's width with the commanded
///   effort, otherwise it reads the commanded width and no effort;
/// - an arm moves to its joint (or pose) target in `settle-ms`;
/// - the base integrates the commanded velocities (each holds for
///   [`VELOCITY_HOLD`]), scaled by `motion-scale`, unless odometry is
///   scripted;
/// - `wait` returns when the motion settles, or fails with `timeout` once
///   its timeout (capped by the host at the call's budget) has passed.
///
/// Clones share the same robot: keep one to inspect it after a run.
///
/// ```
/// use momastage_harness::{GripperSetup, MockRobot, RobotSetup};
/// use momastage_runtime::caps::Robot;
/// use momastage_scene::Scene;
///
/// let scene = Scene::load("cobot-magic-kitchen").unwrap();
/// let mut setup = RobotSetup::default();
/// setup.grippers.insert(
///     "left".into(),
///     GripperSetup { object: Some(0.05), ..GripperSetup::default() },
/// );
/// let robot = MockRobot::new(&scene, &setup);
/// robot.gripper_command("left", 0.0, 10.0).unwrap();
/// robot.sleep(std::time::Duration::from_secs(1), &Default::default()).unwrap();
/// let r = robot.gripper_state("left").unwrap();
/// assert_eq!((r.width, r.effort), (0.05, 10.0));
/// assert_eq!(robot.calls()[0].name, "gripper.command");
/// ```
#[derive(Clone)]
pub struct MockRobot {
    world: Arc<Mutex<World>>,
}

impl std::fmt::Debug for MockRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let w = self.lock();
        f.debug_struct("MockRobot")
            .field("now_ms", &millis(w.now))
            .field("calls", &w.calls.len())
            .finish_non_exhaustive()
    }
}

/// The grippers and the arms, in order: the scene's (its grippers stand
/// for arms when it lists none), then those only the setup names.
fn device_order(scene: Option<&Scene>, setup: &RobotSetup) -> (Vec<String>, Vec<String>) {
    let mut gripper_order: Vec<String> = scene
        .map(|s| s.embodiment.grippers.clone())
        .unwrap_or_default();
    let mut arm_order: Vec<String> = scene
        .map(|s| {
            if s.embodiment.arms.is_empty() {
                s.embodiment.grippers.clone()
            } else {
                s.embodiment.arms.clone()
            }
        })
        .unwrap_or_default();
    for g in setup.grippers.keys() {
        if !gripper_order.contains(g) {
            gripper_order.push(g.clone());
        }
    }
    for a in setup.arms.keys() {
        if !arm_order.contains(a) {
            arm_order.push(a.clone());
        }
    }
    (gripper_order, arm_order)
}

fn gripper_sims(order: &[String], setup: &RobotSetup, stroke: f64) -> BTreeMap<String, GripperSim> {
    let default_gripper = GripperSetup::default();
    order
        .iter()
        .map(|name| {
            let g = setup.grippers.get(name).unwrap_or(&default_gripper);
            let sim = GripperSim {
                width: g.width.unwrap_or(0.0),
                effort: g.effort.unwrap_or(0.0),
                max_width: g.max_width.unwrap_or(stroke),
                object: g.object,
                settle: Duration::from_millis(u64::from(g.settle_ms.unwrap_or(400))),
                stuck: g.stuck,
                motion: None,
            };
            (name.clone(), sim)
        })
        .collect()
}

fn arm_sims(order: &[String], setup: &RobotSetup) -> BTreeMap<String, ArmSim> {
    let default_arm = ArmSetup::default();
    order
        .iter()
        .map(|name| {
            let a = setup.arms.get(name).unwrap_or(&default_arm);
            let home = a.home.clone().unwrap_or_else(|| vec![0.0; DEFAULT_JOINTS]);
            let sim = ArmSim {
                positions: a.positions.clone().unwrap_or_else(|| home.clone()),
                home,
                end_pose: a.end_pose.unwrap_or_default(),
                settle: Duration::from_millis(u64::from(a.settle_ms.unwrap_or(1000))),
                stuck: a.stuck,
                enabled: !a.disabled,
                alarms: a.alarms.clone(),
                motion: None,
            };
            (name.clone(), sim)
        })
        .collect()
}

/// The scene's region goal poses, with the setup's replacing or adding.
fn region_goals(scene: Option<&Scene>, setup: &RobotSetup) -> BTreeMap<String, Pose> {
    let mut goals: BTreeMap<String, Pose> = scene
        .map(|s| {
            s.regions
                .iter()
                .map(|r| (r.name.clone(), Pose::new(r.goal.x, r.goal.y, r.goal.theta)))
                .collect()
        })
        .unwrap_or_default();
    goals.extend(setup.goals.iter().map(|(k, v)| (k.clone(), *v)));
    goals
}

/// The base at rest where `b` (or else the scene's start region) puts it.
fn base_sim(scene: Option<&Scene>, b: &BaseSetup, goals: &BTreeMap<String, Pose>) -> BaseSim {
    let start = b
        .region
        .as_ref()
        .or_else(|| scene.and_then(|s| s.embodiment.start_region.as_ref()))
        .and_then(|r| goals.get(r).copied())
        .unwrap_or_default();
    let pose = Pose::new(
        b.x.unwrap_or(start.x),
        b.y.unwrap_or(start.y),
        b.theta.unwrap_or(start.theta),
    );
    let scale = if b.stalled {
        0.0
    } else {
        b.motion_scale.unwrap_or(1.0)
    };
    BaseSim {
        pose,
        script: b.odometry.clone(),
        script_next: 0,
        scale,
        velocity: (0.0, 0.0),
        hold_until: Duration::ZERO,
        last_command: None,
    }
}

impl MockRobot {
    /// A robot for `scene` (its grippers, arms, region goals and start
    /// region), scripted by `setup`.
    #[must_use]
    pub fn new(scene: &Scene, setup: &RobotSetup) -> MockRobot {
        MockRobot::build(Some(scene), setup)
    }

    /// A robot with no scene: only what `setup` names exists.
    #[must_use]
    pub fn without_scene(setup: &RobotSetup) -> MockRobot {
        MockRobot::build(None, setup)
    }

    fn build(scene: Option<&Scene>, setup: &RobotSetup) -> MockRobot {
        let stroke = scene
            .and_then(|s| s.embodiment.gripper_stroke)
            .unwrap_or(DEFAULT_STROKE);
        let (gripper_order, arm_order) = device_order(scene, setup);
        let grippers = gripper_sims(&gripper_order, setup, stroke);
        let arms = arm_sims(&arm_order, setup);
        let goals = region_goals(scene, setup);
        let base = base_sim(scene, &setup.base, &goals);
        let world = World {
            now: Duration::from_millis(setup.clock_ms),
            latency: Duration::from_millis(setup.call_latency_ms),
            arm_order,
            arms,
            gripper_order,
            grippers,
            base,
            goals,
            cameras: setup.cameras.clone().unwrap_or_else(|| {
                ["head", "left-wrist", "right-wrist"]
                    .map(str::to_owned)
                    .to_vec()
            }),
            policies: setup.policies.clone(),
            faults: setup
                .faults
                .iter()
                .map(|f| FaultState {
                    fault: f.clone(),
                    seen: 0,
                    fired: 0,
                })
                .collect(),
            calls: Vec::new(),
            safe_count: 0,
        };
        MockRobot {
            world: Arc::new(Mutex::new(world)),
        }
    }

    fn lock(&self) -> MutexGuard<'_, World> {
        self.world.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Every call received so far, in order.
    #[must_use]
    pub fn calls(&self) -> Vec<Call> {
        self.lock().calls.clone()
    }

    /// The calls named `name` (e.g. `"base.set-velocity"`).
    #[must_use]
    pub fn calls_to(&self, name: &str) -> Vec<Call> {
        self.lock()
            .calls
            .iter()
            .filter(|c| c.name == name)
            .cloned()
            .collect()
    }

    /// Forget the calls recorded so far.
    pub fn clear_calls(&self) {
        self.lock().calls.clear();
    }

    /// The virtual clock, ms.
    #[must_use]
    pub fn now_ms(&self) -> u64 {
        millis(self.lock().now)
    }

    /// Let `d` of virtual time pass (devices move, the base drives).
    pub fn advance(&self, d: Duration) {
        self.lock().advance(d);
    }

    /// The base's true pose (integrated, whatever odometry is scripted).
    #[must_use]
    pub fn base_pose(&self) -> Pose {
        self.lock().base.pose
    }

    /// What the component last told the base (the host's own stop after
    /// the call does not count).
    #[must_use]
    pub fn last_base_command(&self) -> Option<BaseCommand> {
        self.lock().base.last_command
    }

    /// Whether the component left the base stopped itself: its last base
    /// command was `stop` or a zero velocity, or it never moved the base.
    #[must_use]
    pub fn base_stopped_by_skill(&self) -> bool {
        match self.last_base_command() {
            None | Some(BaseCommand::Stop) => true,
            Some(BaseCommand::Velocity(v, w)) => v == 0.0 && w == 0.0,
        }
    }

    /// A gripper's reading now.
    #[must_use]
    pub fn gripper_reading(&self, name: &str) -> Option<caps::GripperReading> {
        let w = self.lock();
        w.grippers.get(name).map(|g| g.reading(w.now))
    }

    /// An arm's state now.
    #[must_use]
    pub fn arm_snapshot(&self, name: &str) -> Option<caps::ArmState> {
        let w = self.lock();
        w.arms.get(name).map(|a| a.state(w.now))
    }

    /// Put an object of `width` m between a gripper's fingers, or take it
    /// away (`None`).
    pub fn set_object(&self, gripper: &str, width: Option<f64>) {
        if let Some(g) = self.lock().grippers.get_mut(gripper) {
            g.object = width;
        }
    }

    /// Add a fault from now on.
    pub fn add_fault(&self, fault: Fault) {
        self.lock().faults.push(FaultState {
            fault,
            seen: 0,
            fired: 0,
        });
    }

    /// How often the host made the robot safe (once after every call).
    #[must_use]
    pub fn safe_stops(&self) -> usize {
        self.lock().safe_count
    }
}

impl Robot for MockRobot {
    fn arms(&self) -> Vec<String> {
        let mut w = self.lock();
        w.record("arm.arms", None, String::new());
        w.arm_order.clone()
    }

    fn move_joints(&self, arm: &str, positions: &[f64], speed: f64) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter(
            "arm.move-joints",
            Some(arm),
            format!("{positions:.3?}, speed {speed}"),
        )?;
        let r = finite(positions, "joint positions")
            .and_then(|()| speed_ok(speed))
            .and_then(|()| w.start_arm_motion(arm, Some(positions.to_vec()), None));
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn move_pose(&self, arm: &str, target: caps::Pose, speed: f64) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let p = [
            target.x,
            target.y,
            target.z,
            target.roll,
            target.pitch,
            target.yaw,
        ];
        let i = w.enter(
            "arm.move-pose",
            Some(arm),
            format!("{p:.3?}, speed {speed}"),
        )?;
        let r = finite(&p, "pose")
            .and_then(|()| speed_ok(speed))
            .and_then(|()| w.start_arm_motion(arm, None, Some(p)));
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("arm.move-home", Some(arm), format!("speed {speed}"))?;
        let r = speed_ok(speed).and_then(|()| {
            let home = w.arm(arm)?.home.clone();
            w.start_arm_motion(arm, Some(home), None)
        });
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<caps::ArmState, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("arm.wait", Some(arm), format!("{} ms", timeout.as_millis()))?;
        let r = (|| {
            let a = w.arm(arm)?;
            if !a.enabled {
                return Err(CapabilityError::Unavailable(format!(
                    "arm {arm} is not enabled"
                )));
            }
            if a.alarms.iter().any(|x| x.contains("collision")) {
                return Err(CapabilityError::ForceLimit(format!(
                    "arm {arm}: collision protection tripped ({})",
                    a.alarms.join(", ")
                )));
            }
            let end = match &a.motion {
                None => Some(Duration::ZERO),
                Some(m) => m.end,
            };
            w.wait_until(end, timeout, control)?;
            let now = w.now;
            Ok(w.arm(arm)?.state(now))
        })();
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("arm.halt", Some(arm), String::new())?;
        let now = w.now;
        let r = w.arm(arm).map(|a| {
            a.positions = a.current(now);
            a.motion = None;
        });
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn arm_state(&self, arm: &str) -> Result<caps::ArmState, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("arm.state", Some(arm), String::new())?;
        let now = w.now;
        let r = w.arm(arm).map(|a| a.state(now));
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn grippers(&self) -> Vec<String> {
        let mut w = self.lock();
        w.record("gripper.grippers", None, String::new());
        w.gripper_order.clone()
    }

    fn gripper_command(
        &self,
        gripper: &str,
        width: f64,
        effort: f64,
    ) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter(
            "gripper.command",
            Some(gripper),
            format!("width {width:.3} m, effort {effort:.2}"),
        )?;
        let now = w.now;
        let r = finite(&[width, effort], "width and effort").and_then(|()| {
            let g = w.gripper(gripper)?;
            let target = width.clamp(0.0, g.max_width);
            let effort = effort.max(0.0);
            let to = match g.object {
                Some(o) if target < o => (o, effort),
                _ => (target, 0.0),
            };
            let from = {
                let r = g.reading(now);
                (r.width, r.effort)
            };
            let end = (!g.stuck).then_some(now + g.settle);
            g.motion = Some(Motion {
                from,
                to,
                start: now,
                end,
            });
            Ok(())
        });
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn gripper_wait(
        &self,
        gripper: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<caps::GripperReading, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter(
            "gripper.wait",
            Some(gripper),
            format!("{} ms", timeout.as_millis()),
        )?;
        let r = (|| {
            let end = match &w.gripper(gripper)?.motion {
                None => Some(Duration::ZERO),
                Some(m) => m.end,
            };
            w.wait_until(end, timeout, control)?;
            let now = w.now;
            Ok(w.gripper(gripper)?.reading(now))
        })();
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn gripper_state(&self, gripper: &str) -> Result<caps::GripperReading, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("gripper.state", Some(gripper), String::new())?;
        let now = w.now;
        let r = w.gripper(gripper).map(|g| g.reading(now));
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter(
            "base.set-velocity",
            None,
            format!("{linear:.2} m/s, {angular:.2} rad/s"),
        )?;
        if let Err(e) = finite(&[linear, angular], "velocities") {
            w.fail(i, &e);
            return Err(e);
        }
        let now = w.now;
        w.base.velocity = (linear, angular);
        w.base.hold_until = now + VELOCITY_HOLD;
        w.base.last_command = Some(BaseCommand::Velocity(linear, angular));
        Ok(())
    }

    fn base_stop(&self) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        w.enter("base.stop", None, String::new())?;
        w.base.velocity = (0.0, 0.0);
        w.base.last_command = Some(BaseCommand::Stop);
        Ok(())
    }

    fn base_odometry(&self) -> Result<caps::OdometryReading, CapabilityError> {
        let mut w = self.lock();
        w.enter("base.odometry", None, String::new())?;
        let now = w.now;
        let (linear, angular) = w.base.effective(now);
        let b = &mut w.base;
        let pose = if b.script.is_empty() {
            b.pose
        } else {
            let p = b.script[b.script_next.min(b.script.len() - 1)];
            b.script_next += 1;
            p
        };
        Ok(caps::OdometryReading {
            pose: pose.to_caps(),
            linear,
            angular,
        })
    }

    fn region_goal(&self, region: &str) -> Result<caps::Pose2d, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("base.region-goal", Some(region), String::new())?;
        let r = w.goals.get(region).map(|p| p.to_caps()).ok_or_else(|| {
            CapabilityError::InvalidArgument(format!("the map has no region named {region:?}"))
        });
        if let Err(e) = &r {
            w.fail(i, e);
        }
        r
    }

    fn cameras(&self) -> Vec<String> {
        let mut w = self.lock();
        w.record("perception.cameras", None, String::new());
        w.cameras.clone()
    }

    fn capture(&self, camera: &str) -> Result<caps::Image, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("perception.capture", Some(camera), String::new())?;
        if !w.cameras.iter().any(|c| c == camera) {
            let e = CapabilityError::InvalidArgument(format!(
                "no camera named {camera:?}; this robot has {}",
                w.cameras.join(", ")
            ));
            w.fail(i, &e);
            return Err(e);
        }
        Ok(caps::Image {
            camera: camera.to_owned(),
            width: 4,
            height: 4,
            encoding: caps::ImageEncoding::Rgb8,
            data: vec![128; 4 * 4 * 3],
        })
    }

    fn run_policy(
        &self,
        name: &str,
        obs: caps::Observation,
    ) -> Result<caps::ActionChunk, CapabilityError> {
        let mut w = self.lock();
        let i = w.enter(
            "policy.run",
            Some(name),
            format!(
                "{:?}, {} images, {} proprio",
                obs.instruction,
                obs.images.len(),
                obs.proprio.len()
            ),
        )?;
        match w.policies.get(name) {
            Some(p) => Ok(caps::ActionChunk {
                period_ms: p.period_ms.unwrap_or(50),
                actions: p.actions.clone(),
            }),
            None => {
                let e = CapabilityError::InvalidArgument(format!(
                    "no policy named {name:?} is configured"
                ));
                w.fail(i, &e);
                Err(e)
            }
        }
    }

    fn now(&self) -> Duration {
        self.lock().now
    }

    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        let mut w = self.lock();
        let i = w.enter("clock.sleep", None, format!("{} ms", d.as_millis()))?;
        if control.cancelled() {
            w.fail(i, &CapabilityError::Cancelled);
            return Err(CapabilityError::Cancelled);
        }
        w.advance(d);
        Ok(())
    }

    fn virtual_clock(&self) -> bool {
        true
    }

    fn make_safe(&self) -> momastage_runtime::caps::SafeStop {
        use momastage_runtime::caps::{DeviceSafeStop, SafeStop};
        let mut w = self.lock();
        w.record("robot.make-safe", None, String::new());
        w.safe_count += 1;
        w.base.velocity = (0.0, 0.0);
        w.base.hold_until = Duration::ZERO;
        let now = w.now;
        let mut devices = vec![DeviceSafeStop {
            device: "base".to_owned(),
            action: "stopped".to_owned(),
            error: None,
        }];
        for (name, a) in &mut w.arms {
            a.positions = a.current(now);
            a.motion = None;
            devices.push(DeviceSafeStop {
                device: format!("arm {name}"),
                action: "held at its current pose".to_owned(),
                error: None,
            });
        }
        SafeStop { devices }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kitchen() -> Scene {
        Scene::load("cobot-magic-kitchen").expect("built-in scene")
    }

    fn control(deadline_ms: u64) -> CallControl {
        CallControl {
            deadline: Some(Duration::from_millis(deadline_ms)),
            cancel: Arc::default(),
        }
    }

    #[test]
    fn takes_the_embodiment_and_start_from_the_scene() {
        let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
        assert_eq!(robot.grippers(), ["left", "right"]);
        assert_eq!(robot.arms(), ["left", "right"]);
        let odom = robot.base_odometry().expect("odometry");
        assert_eq!((odom.pose.x, odom.pose.y), (1.5, 0.8));
        assert_eq!(robot.gripper_state("left").expect("state").max_width, 0.07);
    }

    #[test]
    fn gripper_closes_on_an_object_and_on_nothing() {
        let mut setup = RobotSetup::default();
        setup.grippers.insert(
            "left".into(),
            GripperSetup {
                width: Some(0.07),
                object: Some(0.05),
                ..GripperSetup::default()
            },
        );
        let robot = MockRobot::new(&kitchen(), &setup);
        let c = control(10_000);
        robot.gripper_command("left", 0.0, 10.0).expect("command");
        let mid = robot.gripper_state("left").expect("state");
        assert!(mid.moving);
        let r = robot
            .gripper_wait("left", Duration::from_secs(4), &c)
            .expect("wait");
        assert_eq!((r.width, r.effort, r.moving), (0.05, 10.0, false));
        assert_eq!(robot.now_ms(), 400);
        robot.gripper_command("right", 0.0, 10.0).expect("command");
        let r = robot
            .gripper_wait("right", Duration::from_secs(4), &c)
            .expect("wait");
        assert_eq!((r.width, r.effort), (0.0, 0.0));
    }

    #[test]
    fn a_stuck_arm_times_out_its_wait() {
        let mut setup = RobotSetup::default();
        setup.arms.insert(
            "left".into(),
            ArmSetup {
                stuck: true,
                ..ArmSetup::default()
            },
        );
        let robot = MockRobot::new(&kitchen(), &setup);
        robot.move_home("left", 0.5).expect("move");
        let err = robot
            .arm_wait("left", Duration::from_millis(300), &control(10_000))
            .expect_err("stuck");
        assert!(matches!(err, CapabilityError::Timeout), "{err:?}");
        assert_eq!(robot.now_ms(), 300);
        assert_eq!(robot.calls()[1].error.as_deref(), Some("timeout"));
    }

    #[test]
    fn base_integrates_velocity_and_the_command_expires() {
        let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
        let start = robot.base_pose();
        robot.base_set_velocity(0.5, 0.0).expect("velocity");
        robot
            .sleep(Duration::from_secs(1), &control(10_000))
            .expect("sleep");
        // The command holds for 200 ms only: 0.5 m/s × 0.2 s along θ = -π/2.
        let p = robot.base_pose();
        assert!((p.y - (start.y - 0.1)).abs() < 1e-6, "{p:?}");
        assert!((p.x - start.x).abs() < 1e-6);
        assert!(!robot.base_stopped_by_skill());
        robot.base_stop().expect("stop");
        assert!(robot.base_stopped_by_skill());
    }

    #[test]
    fn scripted_odometry_replays_then_holds() {
        let mut setup = RobotSetup::default();
        setup.base.odometry = vec![Pose::new(0.0, 0.0, 0.0), Pose::new(1.0, 0.0, 0.0)];
        let robot = MockRobot::new(&kitchen(), &setup);
        let xs: Vec<f64> = (0..3)
            .map(|_| robot.base_odometry().expect("odom").pose.x)
            .collect();
        assert_eq!(xs, [0.0, 1.0, 1.0]);
    }

    #[test]
    fn faults_fire_after_and_times() {
        let mut setup = RobotSetup::default();
        setup.faults.push(
            Fault::on("gripper.state", ErrorKind::Fault)
                .target("left")
                .message("motor error")
                .after(1)
                .times(1),
        );
        let robot = MockRobot::new(&kitchen(), &setup);
        assert!(robot.gripper_state("left").is_ok());
        assert!(matches!(
            robot.gripper_state("left"),
            Err(CapabilityError::Fault(m)) if m == "motor error"
        ));
        assert!(robot.gripper_state("left").is_ok());
        assert!(robot.gripper_state("right").is_ok());
        assert_eq!(
            robot.calls()[1].to_string(),
            "     0 ms gripper.state(left) -> fault: motor error"
        );
    }

    #[test]
    fn setup_parses_from_toml() {
        let setup: RobotSetup = toml::from_str(
            r#"
            clock-ms = 5
            grippers.left = { object = 0.03, settle-ms = 100 }
            arms.right = { stuck = true }
            base = { region = "pantry", stalled = true }
            faults = [{ call = "base.odometry", error = "unavailable", times = 2 }]
            "#,
        )
        .expect("parses");
        let robot = MockRobot::new(&kitchen(), &setup);
        assert_eq!(robot.now_ms(), 5);
        assert_eq!(robot.base_pose(), Pose::new(2.5, 2.3, 0.0));
        assert!(robot.base_odometry().is_err());
    }
}
