//! The WASI clocks a plugin sees: both follow the robot's clock, like the
//! contract's `clock` interface, and a WASI sleep is a sleep on the robot's
//! clock bounded by the call's deadline and the cancel flag.
//!
//! - `wasi:clocks/monotonic-clock` reads the robot's clock (virtual time
//!   in simulation). `subscribe-duration` and `subscribe-instant` give a
//!   pollable that waits on the robot's clock, never past the current
//!   call's deadline, and wakes at once when the run is cancelled. A wait
//!   cut short by the deadline marks the call as overrun: the host
//!   reports it as a timeout whatever the component returns.
//! - `wasi:clocks/wall-clock` is the robot's clock counted from the Unix
//!   epoch: a plugin never learns the date or the host's time.
//!
//! Without this a component could block its thread inside the host in a
//! WASI sleep, where epoch interruption cannot reach it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::Poll;
use std::time::Duration;

use wasmtime::component::{HasData, Linker, Resource, ResourceTable};
use wasmtime_wasi::p2::bindings::clocks::monotonic_clock;
use wasmtime_wasi::p2::{DynPollable, Pollable, subscribe};
use wasmtime_wasi::{HostMonotonicClock, HostWallClock};

use super::{CallControl, PluginState, Robot};

/// How long one blocking slice of a WASI sleep on a real clock may be
/// before the sleep looks at other pollables again.
const SLICE: Duration = Duration::from_millis(5);

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// `wasi:clocks/wall-clock` over the robot's clock.
pub(crate) struct RobotWallClock(pub Arc<dyn Robot>);

impl HostWallClock for RobotWallClock {
    fn resolution(&self) -> Duration {
        Duration::from_micros(1)
    }

    fn now(&self) -> Duration {
        self.0.now()
    }
}

/// `wasi:clocks/monotonic-clock` readings over the robot's clock.
pub(crate) struct RobotMonotonicClock(pub Arc<dyn Robot>);

impl HostMonotonicClock for RobotMonotonicClock {
    fn resolution(&self) -> u64 {
        1_000
    }

    fn now(&self) -> u64 {
        nanos(self.0.now())
    }
}

/// A WASI sleep until robot time `until`.
struct RobotSleep {
    robot: Arc<dyn Robot>,
    control: CallControl,
    until: Duration,
    overran: Arc<AtomicBool>,
}

/// A future that is pending once, so that a readiness check
/// (`pollable.ready`) never blocks.
struct YieldOnce(bool);

impl std::future::Future for YieldOnce {
    type Output = ();
    fn poll(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> Poll<()> {
        if self.0 {
            Poll::Ready(())
        } else {
            self.0 = true;
            cx.waker().wake_by_ref();
            Poll::Pending
        }
    }
}

#[wasmtime_wasi::async_trait]
impl Pollable for RobotSleep {
    async fn ready(&mut self) {
        loop {
            let now = self.robot.now();
            if now >= self.until || self.control.cancelled() {
                return;
            }
            let left = self.control.remaining(now);
            if left.is_zero() {
                // The call's time is up: the wait ends here, and the call
                // is reported as overrunning its budget.
                self.overran.store(true, Ordering::SeqCst);
                return;
            }
            YieldOnce(false).await;
            let mut step = (self.until - now).min(left);
            if !self.robot.virtual_clock() {
                step = step.min(SLICE);
            }
            // Cancellation ends the wait at the top of the loop.
            let _ = self.robot.sleep(step, &self.control);
        }
    }
}

/// The data the monotonic clock's host functions see.
pub(crate) struct RobotClockView<'a> {
    plugin: &'a str,
    robot: &'a Arc<dyn Robot>,
    control: &'a CallControl,
    overran: &'a Arc<AtomicBool>,
    table: &'a mut ResourceTable,
}

impl RobotClockView<'_> {
    fn sleep_until(&mut self, until: Duration) -> wasmtime::Result<Resource<DynPollable>> {
        let sleep = self.table.push(RobotSleep {
            robot: self.robot.clone(),
            control: self.control.clone(),
            until,
            overran: self.overran.clone(),
        })?;
        subscribe(self.table, sleep)
    }
}

impl RobotClockView<'_> {
    /// `f`, with a panic in the robot backend turned into a trap of `call`.
    fn caught<T>(
        &mut self,
        call: &str,
        f: impl FnOnce(&mut Self) -> wasmtime::Result<T>,
    ) -> wasmtime::Result<T> {
        let plugin = self.plugin;
        // As in the capability calls: the call traps and its instance is
        // discarded, so nothing `f` touched is used as it was left.
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(self))).unwrap_or_else(
            |payload| Err(super::panic_trap(plugin, call.to_owned(), payload.as_ref())),
        )
    }
}

impl monotonic_clock::Host for RobotClockView<'_> {
    fn now(&mut self) -> wasmtime::Result<u64> {
        self.caught("monotonic-clock.now()", |v| Ok(nanos(v.robot.now())))
    }

    fn resolution(&mut self) -> wasmtime::Result<u64> {
        Ok(1_000)
    }

    fn subscribe_instant(&mut self, when: u64) -> wasmtime::Result<Resource<DynPollable>> {
        self.caught("monotonic-clock.subscribe-instant()", |v| {
            v.sleep_until(Duration::from_nanos(when))
        })
    }

    fn subscribe_duration(&mut self, duration: u64) -> wasmtime::Result<Resource<DynPollable>> {
        self.caught("monotonic-clock.subscribe-duration()", |v| {
            let until = v.robot.now().saturating_add(Duration::from_nanos(duration));
            v.sleep_until(until)
        })
    }
}

struct RobotClocks;

impl HasData for RobotClocks {
    type Data<'a> = RobotClockView<'a>;
}

/// Replace the `wasi:clocks/monotonic-clock` functions in `linker` (which
/// already has WASI) with the robot-clock ones above.
///
/// # Errors
/// When the linker refuses the definitions (a host bug).
pub(crate) fn shadow_monotonic_clock(linker: &mut Linker<PluginState>) -> wasmtime::Result<()> {
    linker.allow_shadowing(true);
    let r =
        monotonic_clock::add_to_linker::<PluginState, RobotClocks>(linker, |s| RobotClockView {
            plugin: &s.plugin,
            robot: &s.robot,
            control: &s.control,
            overran: &s.overran,
            table: &mut s.table,
        });
    linker.allow_shadowing(false);
    r
}
