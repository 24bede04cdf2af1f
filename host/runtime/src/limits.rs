//! The limits of plugin stores and calls, and the bookkeeping of one
//! call: what a store may hold ([`Limits`], enforced by a [`Limiter`]),
//! what a call may use ([`CallSpec`]), why the host interrupted it
//! ([`Interrupt`]) and how it failed ([`CallFailure`] of a
//! [`FailureKind`]).
//!
//! They are plain data shared by every layer that runs guest code: the
//! engine sizes its instance pool from the limits, each store's state
//! (`PluginState`, in `caps`) records the call in progress, the sandbox
//! arms calls and reads their ends with them, and the skill and adapter
//! runners report failures in these terms. They depend on nothing but the
//! contract's bindings, so all of those can build on them.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use serde::Serialize;
use wasmtime::ResourceLimiter;

use crate::bindings::wit;

/// The default cap on a store's linear memory, all memories together.
pub const MEMORY_LIMIT: usize = 256 << 20;
/// The default time `describe` may take.
pub const DESCRIBE_DEADLINE: Duration = Duration::from_secs(5);
/// The default cap on a skill call's time budget: a node may declare more,
/// but no call runs longer than this.
pub const MAX_SKILL_BUDGET: Duration = Duration::from_secs(120);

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
    /// The longest time budget a skill call runs under: a call runs under
    /// the smaller of its node's declared budget and this, and a node
    /// declaring more loads with a warning.
    pub max_skill_budget: Duration,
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
            max_skill_budget: MAX_SKILL_BUDGET,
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

/// Why a step failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// TLE.
    Timeout,
    /// FLE.
    ForceLimit,
    GraspMissed,
    Blocked,
    /// PTF.
    PrecedingFailed,
    Cancelled,
    Other,
    /// The component trapped.
    Trap,
    /// The component hit a sandbox limit: memory, a table, fuel, or the
    /// size of what it returned.
    Limit,
}

impl FailureKind {
    /// The kind a component reported in its own failure.
    pub(crate) fn from_wit(k: wit::FailureKind) -> FailureKind {
        match k {
            wit::FailureKind::Timeout => FailureKind::Timeout,
            wit::FailureKind::ForceLimit => FailureKind::ForceLimit,
            wit::FailureKind::GraspMissed => FailureKind::GraspMissed,
            wit::FailureKind::Blocked => FailureKind::Blocked,
            wit::FailureKind::PrecedingFailed => FailureKind::PrecedingFailed,
            wit::FailureKind::Cancelled => FailureKind::Cancelled,
            wit::FailureKind::Other => FailureKind::Other,
        }
    }

    /// The short name used in logs and the run database.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            FailureKind::Timeout => "timeout",
            FailureKind::ForceLimit => "force-limit",
            FailureKind::GraspMissed => "grasp-missed",
            FailureKind::Blocked => "blocked",
            FailureKind::PrecedingFailed => "preceding-failed",
            FailureKind::Cancelled => "cancelled",
            FailureKind::Other => "other",
            FailureKind::Trap => "trap",
            FailureKind::Limit => "limit",
        }
    }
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
