//! The sandbox every plugin runs in: one linker builder and one store
//! constructor for both worlds, the limits of every store and every call,
//! and what a call that did not return means.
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
//! next call.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;
use wasmtime::component::{HasSelf, Linker};
use wasmtime::{Engine, ResourceLimiter, Store, UpdateDeadline};

use crate::bindings::skill::momastage::platform::{
    arm, base, clock, errors, gripper, log, perception, policy, types,
};
use crate::caps::{CallControl, PluginState, Robot};
use crate::grants::Capability;
use crate::http::HttpPolicy;
use crate::runtime::Runtime;
use crate::skills::FailureKind;

/// The default cap on a store's linear memory, all memories together.
pub const MEMORY_LIMIT: usize = 256 << 20;
/// The default time `describe` may take.
pub const DESCRIBE_DEADLINE: Duration = Duration::from_secs(5);
/// How long a call whose robot-time budget ran out may still take to
/// return its own failure before the host interrupts it.
pub const BUDGET_GRACE: Duration = Duration::from_millis(250);

/// The limits of every plugin store and call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Limits {
    /// Linear memory per store, bytes, all memories together.
    pub memory: usize,
    /// Elements per table.
    pub table_elements: usize,
    /// Core instances per store.
    pub instances: usize,
    /// Tables per store.
    pub tables: usize,
    /// Linear memories per store.
    pub memories: usize,
    /// Fuel per call (`describe`, `execute`, …), when fuel is on. Off by
    /// default: epoch deadlines bound every call already; fuel makes the
    /// bound deterministic (instructions rather than time).
    pub fuel: Option<u64>,
    /// How long `describe` may take (and instantiation, which may run
    /// guest code).
    pub describe_deadline: Duration,
    /// The wall-clock guard of `execute`: a call is interrupted after
    /// four times its budget, and never sooner than four times this.
    pub execute_wall_min: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            memory: MEMORY_LIMIT,
            table_elements: 1 << 20,
            instances: 64,
            tables: 64,
            memories: 16,
            fuel: None,
            describe_deadline: DESCRIBE_DEADLINE,
            execute_wall_min: Duration::from_secs(1),
        }
    }
}

impl Limits {
    /// The wall-clock guard for a call with robot-time budget `budget`.
    #[must_use]
    pub fn execute_wall(&self, budget: Duration) -> Duration {
        budget.max(self.execute_wall_min).saturating_mul(4)
    }
}

/// A limit a store ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitHit {
    /// Linear memory: the cap, and the total the store asked for.
    Memory { limit: usize, asked: usize },
    /// A table's elements.
    Table { limit: usize, asked: usize },
}

impl std::fmt::Display for LimitHit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LimitHit::Memory { limit, asked } => write!(
                f,
                "exceeded the memory limit of {} (asked for {})",
                bytes(*limit),
                bytes(*asked)
            ),
            LimitHit::Table { limit, asked } => write!(
                f,
                "exceeded the table limit of {limit} elements (asked for {asked})"
            ),
        }
    }
}

impl std::error::Error for LimitHit {}

fn bytes(n: usize) -> String {
    if n >= 1 << 20 && n.is_multiple_of(1 << 20) {
        format!("{} MiB", n >> 20)
    } else if n >= 1 << 20 {
        format!("{:.1} MiB", n as f64 / f64::from(1 << 20))
    } else {
        format!("{n} bytes")
    }
}

/// The resource limiter of one store: memory counted over all its
/// memories, and a record of the first limit hit. Growth past a limit
/// traps the guest.
#[derive(Debug, Clone)]
pub struct Limiter {
    memory: usize,
    table_elements: usize,
    instances: usize,
    tables: usize,
    memories: usize,
    used: usize,
    /// The limit the store ran into, if any.
    pub hit: Option<LimitHit>,
}

impl Limiter {
    /// A limiter enforcing `limits`.
    #[must_use]
    pub fn new(limits: &Limits) -> Limiter {
        Limiter {
            memory: limits.memory,
            table_elements: limits.table_elements,
            instances: limits.instances,
            tables: limits.tables,
            memories: limits.memories,
            used: 0,
            hit: None,
        }
    }

    /// Linear memory the store holds, bytes.
    #[must_use]
    pub fn memory_used(&self) -> usize {
        self.used
    }
}

impl ResourceLimiter for Limiter {
    fn memory_growing(
        &mut self,
        current: usize,
        desired: usize,
        maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        let total = self.used.saturating_sub(current).saturating_add(desired);
        if total > self.memory {
            let hit = LimitHit::Memory {
                limit: self.memory,
                asked: total,
            };
            self.hit.get_or_insert(hit);
            return Err(wasmtime::Error::new(hit));
        }
        if maximum.is_some_and(|m| desired > m) {
            return Ok(false);
        }
        self.used = total;
        Ok(true)
    }

    fn table_growing(
        &mut self,
        _current: usize,
        desired: usize,
        maximum: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired > self.table_elements {
            let hit = LimitHit::Table {
                limit: self.table_elements,
                asked: desired,
            };
            self.hit.get_or_insert(hit);
            return Err(wasmtime::Error::new(hit));
        }
        Ok(maximum.is_none_or(|m| desired <= m))
    }

    fn instances(&self) -> usize {
        self.instances
    }

    fn tables(&self) -> usize {
        self.tables
    }

    fn memories(&self) -> usize {
        self.memories
    }
}

/// The linker of a plugin of `kind` granted `capabilities`: those
/// interfaces, the type-only ones, and WASI linked inert with the robot's
/// clocks. The one linker builder of the host: the loader, the skill
/// runner and the adapter runner all use it.
///
/// # Errors
/// When a definition clashes (a host bug).
pub fn linker(engine: &Engine, capabilities: &BTreeSet<Capability>) -> Result<Linker<PluginState>> {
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

/// Why the host interrupted a call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interrupt {
    /// The run's cancel flag was set.
    Cancelled,
    /// The wall-clock guard ran out.
    Wall,
    /// The robot-time budget ran out and the grace after it too.
    Budget,
    /// A WASI sleep reached the budget.
    Overran,
}

/// What a call may use.
#[derive(Debug, Clone)]
pub struct CallSpec {
    /// What the call is, in messages: `describe`, a node id, …
    pub label: String,
    /// Robot time the call may take.
    pub budget: Duration,
    /// Wall time after which it is interrupted whatever the robot's clock
    /// says.
    pub wall: Duration,
    /// What the budget is called in messages.
    pub budget_name: &'static str,
    /// The run's cancel flag.
    pub cancel: Arc<AtomicBool>,
    /// Fuel for the call, when fuel is on.
    pub fuel: Option<u64>,
}

impl CallSpec {
    /// `describe` (and instantiation) under `limits`.
    #[must_use]
    pub fn describe(limits: &Limits) -> CallSpec {
        CallSpec {
            label: "describe".to_owned(),
            budget: limits.describe_deadline,
            wall: limits.describe_deadline,
            budget_name: "deadline",
            cancel: Arc::new(AtomicBool::new(false)),
            fuel: limits.fuel,
        }
    }

    /// Instantiation, which may run guest code (start functions): the
    /// describe deadline.
    #[must_use]
    pub fn instantiation(limits: &Limits) -> CallSpec {
        CallSpec {
            label: "instantiation".to_owned(),
            ..CallSpec::describe(limits)
        }
    }

    /// `execute` of `node` with time budget `budget`.
    #[must_use]
    pub fn execute(
        node: &str,
        budget: Duration,
        limits: &Limits,
        cancel: Arc<AtomicBool>,
    ) -> CallSpec {
        CallSpec {
            label: node.to_owned(),
            budget,
            wall: limits.execute_wall(budget),
            budget_name: "time budget",
            cancel,
            fuel: limits.fuel,
        }
    }

    /// A call with deadline `d` (robot and wall time alike), e.g. an
    /// adapter's `plan`.
    #[must_use]
    pub fn deadline(label: &str, d: Duration, limits: &Limits) -> CallSpec {
        CallSpec {
            label: label.to_owned(),
            budget: d,
            wall: d,
            budget_name: "deadline",
            cancel: Arc::new(AtomicBool::new(false)),
            fuel: limits.fuel,
        }
    }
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
        let cause = if s.control.cancelled() {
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
        };
        match cause {
            Some(c) => {
                s.interrupt = Some(c);
                Ok(UpdateDeadline::Interrupt)
            }
            None => Ok(UpdateDeadline::Continue(1)),
        }
    });
    store.set_epoch_deadline(1);
}

/// End the call: no deadline, no cancel flag, until the next one.
pub fn end_call(store: &mut Store<PluginState>) {
    let s = store.data_mut();
    s.control = CallControl::default();
}

/// How a call failed: the kind and one line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CallFailure {
    pub kind: FailureKind,
    pub message: String,
}

impl std::fmt::Display for CallFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// A duration as people write it: `5 s`, `1.5 s`, `250 ms`.
#[must_use]
pub fn human(d: Duration) -> String {
    let ms = d.as_millis();
    if ms >= 1000 && ms.is_multiple_of(1000) {
        format!("{} s", ms / 1000)
    } else if ms >= 1000 {
        format!("{:.1} s", d.as_secs_f64())
    } else {
        format!("{ms} ms")
    }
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

/// `s` on one line, at most 400 bytes.
#[must_use]
pub fn one_line(s: &str) -> String {
    let line = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if line.len() > 400 {
        let mut cut = 400;
        while !line.is_char_boundary(cut) {
            cut -= 1;
        }
        format!("{}…", &line[..cut])
    } else {
        line
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn the_limiter_counts_every_memory_of_the_store() {
        let mut l = Limiter::new(&Limits {
            memory: 4 << 20,
            ..Limits::default()
        });
        // Two memories created at 1 MiB, one grown to 3 MiB: 4 MiB in all.
        assert!(l.memory_growing(0, 1 << 20, None).unwrap());
        assert!(l.memory_growing(0, 1 << 20, None).unwrap());
        assert!(l.memory_growing(1 << 20, 3 << 20, None).unwrap());
        assert_eq!(l.memory_used(), 4 << 20);
        assert!(l.hit.is_none());
        // One more page is too much, and traps.
        let e = l
            .memory_growing(3 << 20, (3 << 20) + 65536, None)
            .unwrap_err();
        assert_eq!(
            e.downcast_ref::<LimitHit>(),
            Some(&LimitHit::Memory {
                limit: 4 << 20,
                asked: (4 << 20) + 65536
            })
        );
        assert_eq!(
            l.hit.unwrap().to_string(),
            "exceeded the memory limit of 4 MiB (asked for 4.1 MiB)"
        );
        // A module's own maximum fails the grow without trapping.
        let mut l = Limiter::new(&Limits::default());
        assert!(!l.memory_growing(0, 2 << 20, Some(1 << 20)).unwrap());
        assert!(l.hit.is_none());
    }

    #[test]
    fn tables_and_counts_are_capped() {
        let limits = Limits {
            table_elements: 100,
            instances: 3,
            tables: 2,
            memories: 1,
            ..Limits::default()
        };
        let mut l = Limiter::new(&limits);
        assert!(l.table_growing(0, 100, None).unwrap());
        assert!(l.table_growing(50, 101, None).is_err());
        assert_eq!(
            l.hit,
            Some(LimitHit::Table {
                limit: 100,
                asked: 101
            })
        );
        assert_eq!((l.instances(), l.tables(), l.memories()), (3, 2, 1));
    }

    #[test]
    fn the_wall_guard_grows_with_the_budget() {
        let l = Limits::default();
        assert_eq!(
            l.execute_wall(Duration::from_millis(10)),
            Duration::from_secs(4)
        );
        assert_eq!(
            l.execute_wall(Duration::from_secs(30)),
            Duration::from_secs(120)
        );
        assert_eq!(human(Duration::from_secs(5)), "5 s");
        assert_eq!(human(Duration::from_millis(1500)), "1.5 s");
        assert_eq!(human(Duration::from_millis(250)), "250 ms");
    }
}
