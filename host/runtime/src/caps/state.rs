//! The per-store state of a plugin instance and the capability `Host`
//! implementations over it. Each host function runs its backend call under
//! [`catching`]: a panic in the backend becomes a [`HostPanic`] trap of
//! the calling plugin instead of unwinding through the guest.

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

use crate::http::HttpPolicy;
use crate::limits::{CallSpec, Interrupt, Limiter};

/// A capability call's result in the contract's form.
type Wire<T> = Result<T, errors::CapabilityError>;
/// What a host function returns: its value, or the trap that ends the call.
type Trappable<T> = wasmtime::Result<T>;

/// A capability implementation panicked while a plugin called it. The
/// host function returns this as a trap, so the panic ends the plugin's
/// call (and its instance) rather than unwinding through the guest.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the host panicked in {call}: {message}")]
pub struct HostPanic {
    /// The capability call, as traced: `arm.wait(left, 4000 ms)`.
    pub call: String,
    /// The panic's message.
    pub message: String,
}

thread_local! {
    /// How many host functions on this thread are running a backend call
    /// under [`catching`].
    static CATCHING: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Whether a panic on this thread now would be caught by the capability
/// layer and become a trap of the plugin calling it (see [`HostPanic`]). A
/// process-wide panic hook uses it to tell a panic the runtime turns into
/// a failed step from one that unwinds.
#[must_use]
pub fn panic_becomes_trap() -> bool {
    CATCHING.with(|c| c.get() > 0)
}

/// `f`, with a panic caught (and [`panic_becomes_trap`] true while it
/// runs).
pub(crate) fn catching<T>(f: impl FnOnce() -> T) -> std::thread::Result<T> {
    struct Depth;
    impl Drop for Depth {
        fn drop(&mut self) {
            CATCHING.with(|c| c.set(c.get().saturating_sub(1)));
        }
    }
    CATCHING.with(|c| c.set(c.get().saturating_add(1)));
    let _depth = Depth;
    // Unwind safety: after a panic the call traps, the instance is
    // discarded with its state and the robot is made safe; nothing `f`
    // touched is used as it was left.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
}

/// The trap for a panic of `plugin`'s call `call`, logged.
pub(crate) fn panic_trap(
    plugin: &str,
    call: String,
    payload: &(dyn std::any::Any + Send),
) -> wasmtime::Error {
    let p = HostPanic {
        call,
        message: panic_message(payload),
    };
    tracing::error!(
        plugin,
        call = %p.call,
        panic = %p.message,
        "a capability implementation panicked; the plugin's call traps"
    );
    wasmtime::Error::new(p)
}

/// The message of a panic payload (`panic!` gives a `&str` or a `String`).
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a panic without a message)".to_owned()
    }
}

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

    /// One capability call: traced as `call` says, and a panic inside `f`
    /// turned into a trap.
    fn host<T>(
        &mut self,
        call: impl Fn() -> String,
        f: impl FnOnce(&mut PluginState) -> T,
    ) -> Trappable<T> {
        self.note(&call);
        catching(|| f(self)).map_err(|payload| self.panicked(call(), payload.as_ref()))
    }

    /// [`PluginState::host`] for a call that is not traced.
    fn host_quiet<T>(
        &mut self,
        call: &'static str,
        f: impl FnOnce(&mut PluginState) -> T,
    ) -> Trappable<T> {
        catching(|| f(self)).map_err(|payload| self.panicked(call.to_owned(), payload.as_ref()))
    }

    fn panicked(&self, call: String, payload: &(dyn std::any::Any + Send)) -> wasmtime::Error {
        panic_trap(&self.plugin, call, payload)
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
    fn arms(&mut self) -> Trappable<Vec<String>> {
        self.host(|| "arm.arms()".to_owned(), |s| s.robot.arms())
    }

    fn move_joints(&mut self, arm: String, positions: Vec<f64>, speed: f64) -> Trappable<Wire<()>> {
        self.host(
            || format!("arm.move-joints({arm}, {positions:.3?}, speed {speed})"),
            |s| -> Wire<()> {
                s.guard()?;
                out(s.robot.move_joints(&arm, &positions, speed))
            },
        )
    }

    fn move_pose(&mut self, arm: String, target: arm::Pose, speed: f64) -> Trappable<Wire<()>> {
        self.host(
            || {
                format!(
                    "arm.move-pose({arm}, ({:.3}, {:.3}, {:.3}), speed {speed})",
                    target.x, target.y, target.z
                )
            },
            |s| -> Wire<()> {
                s.guard()?;
                out(s.robot.move_pose(&arm, target.into(), speed))
            },
        )
    }

    fn move_home(&mut self, arm: String, speed: f64) -> Trappable<Wire<()>> {
        self.host(
            || format!("arm.move-home({arm}, speed {speed})"),
            |s| -> Wire<()> {
                s.guard()?;
                out(s.robot.move_home(&arm, speed))
            },
        )
    }

    fn wait(&mut self, arm: String, timeout_ms: u32) -> Trappable<Wire<arm::ArmState>> {
        self.host(
            || format!("arm.wait({arm}, {timeout_ms} ms)"),
            |s| -> Wire<arm::ArmState> {
                s.guard()?;
                let budget = s.wait_budget(timeout_ms);
                out(s.robot.arm_wait(&arm, budget, &s.control))
            },
        )
    }

    fn halt(&mut self, arm: String) -> Trappable<Wire<()>> {
        self.host(
            || format!("arm.halt({arm})"),
            |s| out(s.robot.arm_halt(&arm)),
        )
    }

    fn state(&mut self, arm: String) -> Trappable<Wire<arm::ArmState>> {
        self.host(
            || format!("arm.state({arm})"),
            |s| -> Wire<arm::ArmState> {
                s.guard()?;
                out(s.robot.arm_state(&arm))
            },
        )
    }
}

impl gripper::Host for PluginState {
    fn grippers(&mut self) -> Trappable<Vec<String>> {
        self.host(|| "gripper.grippers()".to_owned(), |s| s.robot.grippers())
    }

    fn command(&mut self, gripper: String, width: f64, effort: f64) -> Trappable<Wire<()>> {
        self.host(
            || format!("gripper.command({gripper}, width {width:.3} m, effort {effort:.2})"),
            |s| -> Wire<()> {
                s.guard()?;
                out(s.robot.gripper_command(&gripper, width, effort))
            },
        )
    }

    fn wait(
        &mut self,
        gripper: String,
        timeout_ms: u32,
    ) -> Trappable<Wire<gripper::GripperReading>> {
        self.host(
            || format!("gripper.wait({gripper}, {timeout_ms} ms)"),
            |s| -> Wire<gripper::GripperReading> {
                s.guard()?;
                let budget = s.wait_budget(timeout_ms);
                out(s.robot.gripper_wait(&gripper, budget, &s.control))
            },
        )
    }

    fn state(&mut self, gripper: String) -> Trappable<Wire<gripper::GripperReading>> {
        self.host(
            || format!("gripper.state({gripper})"),
            |s| -> Wire<gripper::GripperReading> {
                s.guard()?;
                out(s.robot.gripper_state(&gripper))
            },
        )
    }
}

impl base::Host for PluginState {
    fn set_velocity(&mut self, linear: f64, angular: f64) -> Trappable<Wire<()>> {
        self.host(
            || format!("base.set-velocity({linear:.2} m/s, {angular:.2} rad/s)"),
            |s| -> Wire<()> {
                s.guard()?;
                out(s.robot.base_set_velocity(linear, angular))
            },
        )
    }

    fn stop(&mut self) -> Trappable<Wire<()>> {
        self.host(|| "base.stop()".to_owned(), |s| out(s.robot.base_stop()))
    }

    fn odometry(&mut self) -> Trappable<Wire<base::OdometryReading>> {
        self.host(
            || "base.odometry()".to_owned(),
            |s| -> Wire<base::OdometryReading> {
                s.guard()?;
                out(s.robot.base_odometry())
            },
        )
    }

    fn region_goal(&mut self, region: String) -> Trappable<Wire<base::Pose2d>> {
        self.host(
            || format!("base.region-goal({region})"),
            |s| -> Wire<base::Pose2d> {
                s.guard()?;
                out(s.robot.region_goal(&region))
            },
        )
    }
}

impl perception::Host for PluginState {
    fn cameras(&mut self) -> Trappable<Vec<String>> {
        self.host(|| "perception.cameras()".to_owned(), |s| s.robot.cameras())
    }

    fn capture(&mut self, camera: String) -> Trappable<Wire<types::Image>> {
        self.host(
            || format!("perception.capture({camera})"),
            |s| -> Wire<types::Image> {
                s.guard()?;
                out(s.robot.capture(&camera))
            },
        )
    }
}

impl policy::Host for PluginState {
    fn run(
        &mut self,
        name: String,
        obs: policy::Observation,
    ) -> Trappable<Wire<policy::ActionChunk>> {
        self.host(
            || format!("policy.run({name})"),
            |s| -> Wire<policy::ActionChunk> {
                s.guard()?;
                out(s.robot.run_policy(&name, obs.into()))
            },
        )
    }
}

impl clock::Host for PluginState {
    fn now_ms(&mut self) -> Trappable<u64> {
        self.host_quiet("clock.now-ms()", |s| {
            u64::try_from(s.robot.now().as_millis()).unwrap_or(u64::MAX)
        })
    }

    fn remaining_ms(&mut self) -> Trappable<u32> {
        self.host_quiet("clock.remaining-ms()", |s| {
            u32::try_from(s.remaining().as_millis()).unwrap_or(u32::MAX)
        })
    }

    fn sleep(&mut self, ms: u32) -> Trappable<Wire<()>> {
        self.host(
            || format!("clock.sleep({ms} ms)"),
            |s| -> Wire<()> {
                s.guard()?;
                let want = Duration::from_millis(u64::from(ms));
                let left = s.remaining();
                if want > left {
                    s.robot.sleep(left, &s.control)?;
                    return Err(CapabilityError::Timeout.into());
                }
                out(s.robot.sleep(want, &s.control))
            },
        )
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

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn a_caught_panic_becomes_a_trap_naming_the_call() {
        assert!(!panic_becomes_trap());
        let payload = catching(|| -> u32 {
            assert!(panic_becomes_trap(), "inside: a panic here is caught");
            panic!("odometry frame out of range")
        })
        .unwrap_err();
        assert!(!panic_becomes_trap(), "the depth is back to zero");
        let trap = panic_trap("p", "base.odometry()".to_owned(), payload.as_ref());
        assert_eq!(
            trap.downcast_ref::<HostPanic>(),
            Some(&HostPanic {
                call: "base.odometry()".to_owned(),
                message: "odometry frame out of range".to_owned(),
            })
        );
        assert_eq!(
            trap.to_string(),
            "the host panicked in base.odometry(): odometry frame out of range"
        );
        assert_eq!(catching(|| 7).unwrap(), 7);
    }
}
