//! The sandbox every plugin runs in: one linker builder and one store
//! constructor for both worlds, arming every call with its limits, and
//! what a call that did not return means.
//!
//! The limits and the call types themselves are plain data in
//! [`crate::limits`], re-exported here: the engine and the capability
//! layer, which the sandbox builds on, need them too.
//!
//! # What a plugin gets
//!
//! - **Its linker** ([`linker`]): the capability interfaces the granter
//!   allowed (see [`crate::grants`]), the type-only interfaces, and WASI
//!   0.2 linked inert (no preopened directories, no sockets, no
//!   environment or arguments, empty stdin, discarded stdout and stderr)
//!   with clocks that follow the robot's clock (`crate::caps` clocks).
//! - **Its store** ([`store`]): a [`PluginState`] over the robot, and a
//!   [`Limiter`] capping the store's linear memory in total, the size of
//!   each table, and the number of instances, tables and memories.
//! - **Per call** ([`begin_call`]): a robot-time budget (the node's time
//!   budget for `execute`, the describe deadline for `describe`), a
//!   wall-clock guard, the run's cancel flag, checked at every epoch tick
//!   (10 ms), and optionally fuel.
//!
//! A call that traps, overruns or hits a limit ends with a [`CallFailure`]
//! of the matching [`FailureKind`] ([`failure`]); the store is then dead
//! and its owner drops it and instantiates afresh from the `…Pre` for the
//! next call. A panic in the robot backend while a plugin calls it (a
//! capability, the robot-clock WASI functions, the deadline check) is
//! caught at the linker's edge and traps the call as a
//! [`HostPanic`](crate::caps::HostPanic): a `trap` failure naming the
//! call, never an unwind through the guest.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use wasmtime::component::{HasSelf, Linker};
use wasmtime::{Engine, Store, UpdateDeadline};

use crate::bindings::skill::momastage::platform::{
    arm, base, clock, errors, gripper, log, perception, policy, types,
};
use crate::caps::{CallControl, HostPanic, PluginState, Robot};
use crate::engine::Runtime;
use crate::error::{Error, Result};
use crate::grants::Capability;
use crate::http::HttpPolicy;

use crate::limits::FailureKind;

pub use crate::limits::{
    CallFailure, CallSpec, DESCRIBE_DEADLINE, Interrupt, LimitHit, Limiter, Limits,
    MAX_SKILL_BUDGET, MEMORY_LIMIT, human, one_line,
};

/// How long a call whose robot-time budget ran out may still take to
/// return its own failure before the host interrupts it.
pub const BUDGET_GRACE: Duration = Duration::from_millis(250);

/// The linker of a plugin of `kind` granted `capabilities`: those
/// interfaces, the type-only ones, and WASI linked inert with the robot's
/// clocks. The one linker builder of the host: the loader, the skill
/// runner and the adapter runner all use it.
///
/// # Errors
/// [`Error::Linker`] when a definition clashes (a host bug).
pub fn linker(engine: &Engine, capabilities: &BTreeSet<Capability>) -> Result<Linker<PluginState>> {
    build_linker(engine, capabilities).map_err(Error::Linker)
}

fn build_linker(
    engine: &Engine,
    capabilities: &BTreeSet<Capability>,
) -> wasmtime::Result<Linker<PluginState>> {
    let mut l: Linker<PluginState> = Linker::new(engine);
    wasmtime_wasi::p2::add_to_linker_sync(&mut l)?;
    crate::caps::shadow_monotonic_clock(&mut l)?;
    types::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut l, |s| s)?;
    errors::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut l, |s| s)?;
    for c in capabilities {
        match c {
            Capability::Arm => arm::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?,
            Capability::Gripper => {
                gripper::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?;
            }
            Capability::Base => base::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?,
            Capability::Perception => {
                perception::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?;
            }
            Capability::Policy => {
                policy::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?;
            }
            Capability::Clock => clock::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?,
            Capability::Log => log::add_to_linker::<PluginState, HasSelf<_>>(&mut l, |s| s)?,
            Capability::Http => wasmtime_wasi_http::p2::add_only_http_to_linker_sync(&mut l)?,
        }
    }
    // Components of the frozen 0.1.0 release import the same interfaces
    // under their old names.
    crate::compat::add_to_linker(&mut l, capabilities)?;
    Ok(l)
}

/// A store for `plugin` over `robot` with the runtime's limits, ready to
/// instantiate: instantiation runs under the describe deadline. The one
/// store constructor of the host.
#[must_use]
pub fn store(
    runtime: &Runtime,
    plugin: &str,
    robot: Arc<dyn Robot>,
    http: HttpPolicy,
) -> Store<PluginState> {
    store_on(runtime.engine(), runtime.limits(), plugin, robot, http)
}

/// [`store`] on `engine` with `limits` (for owners that keep the engine
/// rather than the runtime).
#[must_use]
pub fn store_on(
    engine: &Engine,
    limits: &Limits,
    plugin: &str,
    robot: Arc<dyn Robot>,
    http: HttpPolicy,
) -> Store<PluginState> {
    let state = PluginState::new(plugin.to_owned(), robot, Limiter::new(limits), http);
    let mut store = Store::new(engine, state);
    store.limiter(|s| &mut s.limiter);
    begin_call(&mut store, &CallSpec::instantiation(limits));
    store
}

/// Arm the store for one call: its deadline and cancel flag for the
/// capabilities and WASI sleeps, fuel, and the epoch callback that
/// interrupts it (cancel, wall guard, budget plus [`BUDGET_GRACE`], a
/// WASI sleep cut short by the budget).
pub fn begin_call(store: &mut Store<PluginState>, spec: &CallSpec) {
    let state = store.data_mut();
    let now = state.robot.now();
    state.control = CallControl {
        deadline: Some(now.saturating_add(spec.budget)),
        cancel: spec.cancel.clone(),
    };
    state.interrupt = None;
    state.overran.store(false, Ordering::SeqCst);
    state.call = Some(spec.clone());
    if let Some(f) = spec.fuel {
        // Fails only when the engine has no fuel, which `Runtime` rules out.
        let _ = store.set_fuel(f);
    }
    let wall_end = Instant::now() + spec.wall;
    let mut budget_spent_at: Option<Instant> = None;
    store.epoch_deadline_callback(move |mut ctx| {
        let s = ctx.data_mut();
        // The callback reads the robot's clock: a panic there traps the
        // call like one in a capability rather than unwinding through it.
        let checked = crate::caps::catching(|| interruption(s, wall_end, &mut budget_spent_at));
        match checked {
            Ok(Some(c)) => {
                s.interrupt = Some(c);
                Ok(UpdateDeadline::Interrupt)
            }
            Ok(None) => Ok(UpdateDeadline::Continue(1)),
            Err(payload) => Err(crate::caps::panic_trap(
                &s.plugin,
                "the deadline check (robot.now)".to_owned(),
                payload.as_ref(),
            )),
        }
    });
    store.set_epoch_deadline(1);
}

/// Why the call in `s` must be interrupted now, if it must: the cancel, a
/// WASI sleep cut short by the budget, the wall guard (`wall_end`), or the
/// budget spent and [`BUDGET_GRACE`] after it (counted from
/// `budget_spent_at`).
fn interruption(
    s: &PluginState,
    wall_end: Instant,
    budget_spent_at: &mut Option<Instant>,
) -> Option<Interrupt> {
    if s.control.cancelled() {
        Some(Interrupt::Cancelled)
    } else if s.overran.load(Ordering::SeqCst) {
        Some(Interrupt::Overran)
    } else if Instant::now() >= wall_end {
        Some(Interrupt::Wall)
    } else if s.control.remaining(s.robot.now()).is_zero() {
        let since = *budget_spent_at.get_or_insert_with(Instant::now);
        (since.elapsed() >= BUDGET_GRACE).then_some(Interrupt::Budget)
    } else {
        None
    }
}

/// End the call: no deadline, no cancel flag, until the next one.
pub fn end_call(store: &mut Store<PluginState>) {
    let s = store.data_mut();
    s.control = CallControl::default();
}

/// A call that returned normally but whose WASI sleep was cut short by its
/// budget: it overran, whatever it returned.
#[must_use]
pub fn overrun(store: &Store<PluginState>) -> Option<CallFailure> {
    let s = store.data();
    if !s.overran.load(Ordering::SeqCst) {
        return None;
    }
    let spec = s.call.as_ref()?;
    Some(CallFailure {
        kind: FailureKind::Timeout,
        message: format!(
            "{} waited past its {} of {}",
            spec.label,
            spec.budget_name,
            human(spec.budget)
        ),
    })
}

/// What the error `e` of the call armed by [`begin_call`] means.
#[must_use]
pub fn failure(store: &Store<PluginState>, e: &wasmtime::Error) -> CallFailure {
    let s = store.data();
    let label = s.call.as_ref().map_or("the call", |c| c.label.as_str());
    let fail = |kind, message: String| CallFailure { kind, message };
    let trap = e.downcast_ref::<wasmtime::Trap>().copied();
    if trap == Some(wasmtime::Trap::Interrupt) {
        let spec = s.call.as_ref();
        let budget = || {
            spec.map_or_else(String::new, |c| {
                format!("{} of {}", c.budget_name, human(c.budget))
            })
        };
        return match s.interrupt {
            Some(Interrupt::Cancelled) => fail(
                FailureKind::Cancelled,
                format!("{label} was preempted by the cancel"),
            ),
            Some(Interrupt::Budget) => fail(
                FailureKind::Timeout,
                format!("{label} ran past its {}", budget()),
            ),
            Some(Interrupt::Overran) => fail(
                FailureKind::Timeout,
                format!("{label} waited past its {}", budget()),
            ),
            Some(Interrupt::Wall) | None => fail(
                FailureKind::Timeout,
                format!(
                    "{label} did not return within {} of wall time",
                    human(spec.map_or(Duration::ZERO, |c| c.wall))
                ),
            ),
        };
    }
    if let Some(hit) = s
        .limiter
        .hit
        .or_else(|| e.downcast_ref::<LimitHit>().copied())
    {
        return fail(FailureKind::Limit, format!("{label} {hit}"));
    }
    if trap == Some(wasmtime::Trap::OutOfFuel) {
        return fail(
            FailureKind::Limit,
            format!(
                "{label} ran out of fuel ({} units per call)",
                s.call.as_ref().and_then(|c| c.fuel).unwrap_or_default()
            ),
        );
    }
    if let Some(p) = e.downcast_ref::<HostPanic>() {
        return fail(FailureKind::Trap, format!("{label} stopped: {p}"));
    }
    if let Some(t) = trap {
        let text = t.to_string();
        let text = text.strip_prefix("wasm trap: ").unwrap_or(&text);
        return fail(FailureKind::Trap, format!("{label} trapped: {text}"));
    }
    fail(
        FailureKind::Trap,
        format!("{label} failed: {}", one_line(&format!("{e:#}"))),
    )
}
