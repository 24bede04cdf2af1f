//! The per-store state of a plugin instance and the capability `Host`
//! implementations over it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use wasmtime::component::ResourceTable;
use wasmtime_wasi::{WasiCtx, WasiCtxView, WasiView};
use wasmtime_wasi_http::{WasiHttpCtx, WasiHttpCtxView, WasiHttpView};

use super::wire::out;
use super::{CapabilityError, Robot};
use crate::bindings::skill::momastage::platform::{
    arm, base, clock, errors, gripper, log, perception, policy, types,
};

/// A capability call's result in the contract's form.
type Wire<T> = Result<T, errors::CapabilityError>;
use crate::http::HttpPolicy;
use crate::limits::{CallSpec, Interrupt, Limiter};

/// The deadline and cancel flag of the call in progress.
#[derive(Debug, Clone, Default)]
pub struct CallControl {
    /// Robot time at which the call's budget runs out.
    pub deadline: Option<Duration>,
    /// Set by the host to cancel the run.
    pub cancel: Arc<AtomicBool>,
}

impl CallControl {
    /// Time left before the deadline at robot time `now`.
    #[must_use]
    pub fn remaining(&self, now: Duration) -> Duration {
        match self.deadline {
            Some(d) => d.saturating_sub(now),
            None => Duration::MAX,
        }
    }

    /// Whether the run was cancelled.
    #[must_use]
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Sleep `d` of wall time in short slices, returning `cancelled` as soon
    /// as the run is cancelled. Callers cap `d` at the remaining budget.
    ///
    /// # Errors
    /// `cancelled` as above.
    pub fn sleep_wall(&self, d: Duration) -> Result<(), CapabilityError> {
        let start = Instant::now();
        loop {
            if self.cancelled() {
                return Err(CapabilityError::Cancelled);
            }
            let elapsed = start.elapsed();
            if elapsed >= d {
                return Ok(());
            }
            std::thread::sleep((d - elapsed).min(Duration::from_millis(5)));
        }
    }
}

/// One line a plugin logged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    pub level: &'static str,
    pub message: String,
}

/// The longest log message kept, bytes.
pub const MAX_LOG_MESSAGE: usize = 4096;
/// The most log lines kept per call.
pub const MAX_LOG_LINES: usize = 1000;

/// The data of one plugin instance's store.
pub struct PluginState {
    /// The plugin's file name, for messages.
    pub plugin: String,
    pub robot: Arc<dyn Robot>,
    pub control: CallControl,
    pub logs: Vec<LogLine>,
    /// Capability calls made during the current call, when tracing.
    pub calls: Vec<String>,
    /// Record capability calls in [`PluginState::calls`].
    pub trace: bool,
    /// The store's resource limiter.
    pub limiter: Limiter,
    /// The call in progress (see [`crate::sandbox::begin_call`]).
    pub call: Option<CallSpec>,
    /// Why the host interrupted the call, when it did.
    pub interrupt: Option<Interrupt>,
    /// Set when a WASI sleep reached the call's deadline.
    pub overran: Arc<AtomicBool>,
    wasi: WasiCtx,
    pub(crate) table: ResourceTable,
    http: WasiHttpCtx,
    http_policy: HttpPolicy,
}

impl std::fmt::Debug for PluginState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PluginState")
            .field("plugin", &self.plugin)
            .field("control", &self.control)
            .finish_non_exhaustive()
    }
}

impl PluginState {
    /// State for `plugin` over `robot`, with WASI denied everything it can
    /// be denied (no preopened directories, environment, arguments, stdin,
    /// sockets or name lookups; stdout and stderr discarded), WASI clocks
    /// on the robot's clock, and HTTP limited to `http_policy` (which only
    /// matters when the plugin's linker has `wasi:http`).
    #[must_use]
    pub fn new(
        plugin: String,
        robot: Arc<dyn Robot>,
        limiter: Limiter,
        http_policy: HttpPolicy,
    ) -> PluginState {
        let wasi = WasiCtx::builder()
            .allow_blocking_current_thread(true)
            .allow_tcp(false)
            .allow_udp(false)
            .allow_ip_name_lookup(false)
            .socket_addr_check(|_, _| Box::pin(async { false }))
            .wall_clock(super::clocks::RobotWallClock(robot.clone()))
            .monotonic_clock(super::clocks::RobotMonotonicClock(robot.clone()))
            .build();
        PluginState {
            plugin,
            robot,
            control: CallControl::default(),
            logs: Vec::new(),
            calls: Vec::new(),
            trace: false,
            limiter,
            call: None,
            interrupt: None,
            overran: Arc::new(AtomicBool::new(false)),
            wasi,
            table: ResourceTable::new(),
            http: WasiHttpCtx::new(),
            http_policy,
        }
    }

    fn remaining(&self) -> Duration {
        self.control.remaining(self.robot.now())
    }

    fn wait_budget(&self, timeout_ms: u32) -> Duration {
        Duration::from_millis(u64::from(timeout_ms)).min(self.remaining())
    }

    fn note(&mut self, call: impl FnOnce() -> String) {
        if self.trace && self.calls.len() < MAX_LOG_LINES {
            self.calls.push(call());
        }
    }

    fn guard(&self) -> Result<(), CapabilityError> {
        if self.control.cancelled() {
            return Err(CapabilityError::Cancelled);
        }
        Ok(())
    }
}

impl WasiView for PluginState {
    fn ctx(&mut self) -> WasiCtxView<'_> {
        WasiCtxView {
            ctx: &mut self.wasi,
            table: &mut self.table,
        }
    }
}

impl WasiHttpView for PluginState {
    fn http(&mut self) -> WasiHttpCtxView<'_> {
        WasiHttpCtxView {
            ctx: &mut self.http,
            table: &mut self.table,
            hooks: &mut self.http_policy,
        }
    }
}

impl types::Host for PluginState {}
impl errors::Host for PluginState {}

impl arm::Host for PluginState {
    fn arms(&mut self) -> Vec<String> {
        self.note(|| "arm.arms()".to_owned());
        self.robot.arms()
    }

    fn move_joints(&mut self, arm: String, positions: Vec<f64>, speed: f64) -> Wire<()> {
        self.note(|| format!("arm.move-joints({arm}, {positions:.3?}, speed {speed})"));
        self.guard()?;
        out(self.robot.move_joints(&arm, &positions, speed))
    }

    fn move_pose(&mut self, arm: String, target: arm::Pose, speed: f64) -> Wire<()> {
        self.note(|| {
            format!(
                "arm.move-pose({arm}, ({:.3}, {:.3}, {:.3}), speed {speed})",
                target.x, target.y, target.z
            )
        });
        self.guard()?;
        out(self.robot.move_pose(&arm, target.into(), speed))
    }

    fn move_home(&mut self, arm: String, speed: f64) -> Wire<()> {
        self.note(|| format!("arm.move-home({arm}, speed {speed})"));
        self.guard()?;
        out(self.robot.move_home(&arm, speed))
    }

    fn wait(&mut self, arm: String, timeout_ms: u32) -> Wire<arm::ArmState> {
        self.note(|| format!("arm.wait({arm}, {timeout_ms} ms)"));
        self.guard()?;
        let budget = self.wait_budget(timeout_ms);
        out(self.robot.arm_wait(&arm, budget, &self.control))
    }

    fn halt(&mut self, arm: String) -> Wire<()> {
        self.note(|| format!("arm.halt({arm})"));
        out(self.robot.arm_halt(&arm))
    }

    fn state(&mut self, arm: String) -> Wire<arm::ArmState> {
        self.note(|| format!("arm.state({arm})"));
        self.guard()?;
        out(self.robot.arm_state(&arm))
    }
}

impl gripper::Host for PluginState {
    fn grippers(&mut self) -> Vec<String> {
        self.note(|| "gripper.grippers()".to_owned());
        self.robot.grippers()
    }

    fn command(&mut self, gripper: String, width: f64, effort: f64) -> Wire<()> {
        self.note(|| format!("gripper.command({gripper}, width {width:.3} m, effort {effort:.2})"));
        self.guard()?;
        out(self.robot.gripper_command(&gripper, width, effort))
    }

    fn wait(&mut self, gripper: String, timeout_ms: u32) -> Wire<gripper::GripperReading> {
        self.note(|| format!("gripper.wait({gripper}, {timeout_ms} ms)"));
        self.guard()?;
        let budget = self.wait_budget(timeout_ms);
        out(self.robot.gripper_wait(&gripper, budget, &self.control))
    }

    fn state(&mut self, gripper: String) -> Wire<gripper::GripperReading> {
        self.note(|| format!("gripper.state({gripper})"));
        self.guard()?;
        out(self.robot.gripper_state(&gripper))
    }
}

impl base::Host for PluginState {
    fn set_velocity(&mut self, linear: f64, angular: f64) -> Wire<()> {
        self.note(|| format!("base.set-velocity({linear:.2} m/s, {angular:.2} rad/s)"));
        self.guard()?;
        out(self.robot.base_set_velocity(linear, angular))
    }

    fn stop(&mut self) -> Wire<()> {
        self.note(|| "base.stop()".to_owned());
        out(self.robot.base_stop())
    }

    fn odometry(&mut self) -> Wire<base::OdometryReading> {
        self.note(|| "base.odometry()".to_owned());
        self.guard()?;
        out(self.robot.base_odometry())
    }

    fn region_goal(&mut self, region: String) -> Wire<base::Pose2d> {
        self.note(|| format!("base.region-goal({region})"));
        self.guard()?;
        out(self.robot.region_goal(&region))
    }
}

impl perception::Host for PluginState {
    fn cameras(&mut self) -> Vec<String> {
        self.note(|| "perception.cameras()".to_owned());
        self.robot.cameras()
    }

    fn capture(&mut self, camera: String) -> Wire<types::Image> {
        self.note(|| format!("perception.capture({camera})"));
        self.guard()?;
        out(self.robot.capture(&camera))
    }
}

impl policy::Host for PluginState {
    fn run(&mut self, name: String, obs: policy::Observation) -> Wire<policy::ActionChunk> {
        self.note(|| format!("policy.run({name})"));
        self.guard()?;
        out(self.robot.run_policy(&name, obs.into()))
    }
}

impl clock::Host for PluginState {
    fn now_ms(&mut self) -> u64 {
        u64::try_from(self.robot.now().as_millis()).unwrap_or(u64::MAX)
    }

    fn remaining_ms(&mut self) -> u32 {
        u32::try_from(self.remaining().as_millis()).unwrap_or(u32::MAX)
    }

    fn sleep(&mut self, ms: u32) -> Wire<()> {
        self.note(|| format!("clock.sleep({ms} ms)"));
        self.guard()?;
        let want = Duration::from_millis(u64::from(ms));
        let left = self.remaining();
        if want > left {
            self.robot.sleep(left, &self.control)?;
            return Err(CapabilityError::Timeout.into());
        }
        out(self.robot.sleep(want, &self.control))
    }
}

impl log::Host for PluginState {
    fn log(&mut self, level: log::Level, message: String) {
        if self.logs.len() >= MAX_LOG_LINES {
            return;
        }
        let mut message = message;
        if message.len() > MAX_LOG_MESSAGE {
            let mut cut = MAX_LOG_MESSAGE;
            while !message.is_char_boundary(cut) {
                cut -= 1;
            }
            message.truncate(cut);
            message.push('…');
        }
        let level = match level {
            log::Level::Trace => "trace",
            log::Level::Debug => "debug",
            log::Level::Info => "info",
            log::Level::Warn => "warn",
            log::Level::Error => "error",
        };
        self.logs.push(LogLine { level, message });
    }
}
