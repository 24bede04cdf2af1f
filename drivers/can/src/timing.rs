//! Periodic deadlines, and how a task on the wall clock waits for them.

use std::fmt;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::clock::MIN_JOB_STEP;

/// The longest spin margin the runtime accepts; longer settings are cut to this, so a
/// configuration mistake cannot make a thread spin through whole periods.
pub const MAX_SPIN_MARGIN: Duration = Duration::from_millis(5);

/// How a task's thread keeps time on the wall clock. Nothing here applies on a virtual clock,
/// where tasks run on the caller's thread exactly at their due times.
///
/// The runtime blocks (sleeps, or waits for a frame) until `spin_margin` before the task's
/// next tick, then polls and spins to the exact time. A plain sleep ends late by the timer
/// slack plus however long the scheduler takes to run the thread again; the spin covers the
/// first and, when the thread is already running, the second. It costs up to
/// `spin_margin / period` of one core.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct TickTiming {
    /// Block until this long before each tick, then spin to it. Zero blocks all the way.
    /// Cut to [`MAX_SPIN_MARGIN`].
    pub spin_margin: Duration,
    /// Ask for `SCHED_FIFO` at this priority (1..=99 on Linux) for the task's thread. When
    /// the system refuses (no `CAP_SYS_NICE`, no `RLIMIT_RTPRIO`, another platform) a warning
    /// is logged and the task runs on the normal scheduler; see [`Scheduling`].
    pub realtime: Option<u8>,
    /// Set the thread's timer slack to 1 ns (Linux `PR_SET_TIMERSLACK`; the default is
    /// 50 µs), so that its sleeps end when asked rather than up to 50 µs later.
    pub fine_timer_slack: bool,
    /// On the normal scheduler, ask for this scheduler slice (Linux ≥ 6.12: `sched_attr`'s
    /// `sched_runtime` for `SCHED_OTHER`; no privilege needed; older kernels ignore it). A
    /// slice shorter than the default (0.7 ms × (1 + log₂ CPUs)) lets the thread's wake-ups
    /// preempt busy threads at once instead of waiting for them to use up theirs. Keep
    /// `spin_margin` below it, or the spin itself uses the slice up and is preempted.
    pub fair_slice: Option<Duration>,
}

impl TickTiming {
    /// Block all the way to each tick on the normal scheduler, with the default timer
    /// slack: what [`crate::Runtime::spawn`] uses.
    pub const BLOCKING: Self = Self {
        spin_margin: Duration::ZERO,
        realtime: None,
        fine_timer_slack: false,
        fair_slice: None,
    };

    /// The default for periodic senders: a [`TickTiming::DEFAULT_SPIN_MARGIN`] spin, 1 ns
    /// timer slack, the normal scheduler with a [`TickTiming::DEFAULT_FAIR_SLICE`] slice.
    pub const SENDER: Self = Self {
        spin_margin: Self::DEFAULT_SPIN_MARGIN,
        realtime: None,
        fine_timer_slack: true,
        fair_slice: Some(Self::DEFAULT_FAIR_SLICE),
    };

    /// Default spin margin of [`TickTiming::SENDER`]. Measured with the Piper joint-stream
    /// bench on a saturated two-core machine: with the short [`TickTiming::fair_slice`],
    /// 99 % of wake-ups come within 30-60 µs, which 100 µs covers; longer margins did
    /// worse there, because the time spent spinning counts against the thread when the
    /// scheduler next decides whether its wake-up may preempt. Hardware with slow wake-ups
    /// from deep idle states may want more.
    pub const DEFAULT_SPIN_MARGIN: Duration = Duration::from_micros(100);

    /// Default scheduler slice of [`TickTiming::SENDER`].
    pub const DEFAULT_FAIR_SLICE: Duration = Duration::from_micros(300);

    /// The same with a real-time priority requested.
    #[must_use]
    pub const fn with_realtime(self, priority: u8) -> Self {
        Self {
            realtime: Some(priority),
            ..self
        }
    }

    /// The spin margin the runtime actually uses.
    #[must_use]
    pub fn effective_spin_margin(&self) -> Duration {
        self.spin_margin.min(MAX_SPIN_MARGIN)
    }
}

impl Default for TickTiming {
    /// [`TickTiming::SENDER`].
    fn default() -> Self {
        Self::SENDER
    }
}

/// Which scheduler a task's thread runs on, as found when it started.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Scheduling {
    /// The normal time-sharing scheduler, as asked. Tasks on a virtual clock report this too
    /// (they run on the thread that advances the clock).
    Normal,
    /// `SCHED_FIFO` at this priority.
    Realtime {
        /// The priority granted.
        priority: u8,
    },
    /// A real-time priority was asked for and refused; the thread runs on the normal
    /// scheduler.
    Fallback {
        /// The priority asked for.
        priority: u8,
        /// Why it was refused.
        reason: String,
    },
}

impl Scheduling {
    /// Whether the thread runs with a real-time priority.
    #[must_use]
    pub fn is_realtime(&self) -> bool {
        matches!(self, Self::Realtime { .. })
    }
}

impl fmt::Display for Scheduling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Normal => f.write_str("normal scheduler"),
            Self::Realtime { priority } => write!(f, "SCHED_FIFO priority {priority}"),
            Self::Fallback { priority, reason } => write!(
                f,
                "normal scheduler (SCHED_FIFO priority {priority} refused: {reason})"
            ),
        }
    }
}

fn to_ns(d: Duration) -> u128 {
    d.as_nanos()
}

fn from_ns(ns: u128) -> Duration {
    Duration::from_nanos(u64::try_from(ns).unwrap_or(u64::MAX))
}

/// Absolute periodic deadlines `start + k·period`: a late tick never shifts the ones after
/// it. When a tick comes so late that later deadlines have passed too, those periods are
/// skipped and counted in [`Periodic::missed`] instead of being run back to back.
///
/// A [`crate::BusTask`] keeps one and returns [`Periodic::next_after`] from its `tick`:
///
/// ```
/// use std::time::Duration;
/// use momastage_can::Periodic;
///
/// let ms = Duration::from_millis;
/// let mut p = Periodic::new(ms(0), ms(5));
/// assert_eq!(p.next_after(ms(0)), ms(5));
/// assert_eq!(p.next_after(ms(6)), ms(10)); // 1 ms late: the next deadline does not move
/// assert_eq!(p.next_after(ms(21)), ms(25)); // 11 ms late: 15 and 20 are skipped
/// assert_eq!(p.missed(), 2);
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Periodic {
    start: Duration,
    period: Duration,
    index: u64,
    missed: u64,
}

impl Periodic {
    /// Deadlines at `start`, `start + period`, …; a period below [`MIN_JOB_STEP`] counts as
    /// that.
    #[must_use]
    pub fn new(start: Duration, period: Duration) -> Self {
        Self {
            start,
            period: period.max(MIN_JOB_STEP),
            index: 0,
            missed: 0,
        }
    }

    /// The period.
    #[must_use]
    pub fn period(&self) -> Duration {
        self.period
    }

    /// The current deadline (the one the last [`Periodic::next_after`] returned).
    #[must_use]
    pub fn deadline(&self) -> Duration {
        self.at(self.index)
    }

    /// Deadlines skipped so far.
    #[must_use]
    pub fn missed(&self) -> u64 {
        self.missed
    }

    fn at(&self, k: u64) -> Duration {
        from_ns(to_ns(self.start).saturating_add(to_ns(self.period).saturating_mul(u128::from(k))))
    }

    /// Move on from the current deadline to the first one after `now` and return it,
    /// counting any skipped on the way.
    pub fn next_after(&mut self, now: Duration) -> Duration {
        let after = self.index.saturating_add(1);
        let first_future = match to_ns(now).checked_sub(to_ns(self.start)) {
            Some(since) => {
                u64::try_from(since / to_ns(self.period)).map_or(u64::MAX, |k| k.saturating_add(1))
            }
            None => 0,
        };
        if first_future > after {
            self.missed = self.missed.saturating_add(first_future - after);
            self.index = first_future;
        } else {
            self.index = after;
        }
        self.deadline()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn deadlines_do_not_drift_with_late_ticks() {
        let mut p = Periodic::new(ms(100), ms(5));
        let mut got = Vec::new();
        let mut now = ms(100);
        for late_us in [0, 900, 4_000, 10, 2_500] {
            let next = p.next_after(now);
            got.push(next);
            now = next + Duration::from_micros(late_us);
        }
        assert_eq!(got, vec![ms(105), ms(110), ms(115), ms(120), ms(125)]);
        assert_eq!(p.missed(), 0);
    }

    #[test]
    fn late_wake_ups_skip_and_count_instead_of_bursting() {
        let mut p = Periodic::new(ms(0), ms(5));
        assert_eq!(p.next_after(ms(0)), ms(5));
        // Woke exactly at the following deadline: one period missed.
        assert_eq!(p.next_after(ms(10)), ms(15));
        assert_eq!(p.missed(), 1);
        assert_eq!(p.next_after(ms(37)), ms(40));
        assert_eq!(p.missed(), 1 + 4);
        assert_eq!(p.deadline(), ms(40));
    }

    #[test]
    fn early_ticks_and_odd_inputs_are_harmless() {
        let mut p = Periodic::new(ms(50), Duration::ZERO);
        assert_eq!(p.period(), MIN_JOB_STEP);
        assert_eq!(p.next_after(ms(0)), ms(50) + MIN_JOB_STEP);
        let mut p = Periodic::new(Duration::MAX, ms(5));
        assert_eq!(p.next_after(Duration::MAX), from_ns(u128::MAX));
        let mut p = Periodic::new(ms(0), Duration::MAX);
        assert_eq!(p.next_after(ms(1)), Duration::from_nanos(u64::MAX));
        let _ = p.next_after(Duration::MAX);
        assert_eq!(p.missed(), 0);
    }

    #[test]
    fn spin_margin_is_bounded() {
        let t = TickTiming {
            spin_margin: Duration::from_secs(3),
            ..TickTiming::default()
        };
        assert_eq!(t.effective_spin_margin(), MAX_SPIN_MARGIN);
        assert_eq!(TickTiming::BLOCKING.effective_spin_margin(), Duration::ZERO);
    }
}
