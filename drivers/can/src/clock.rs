//! Time sources: the system clock, and a virtual clock that runs scheduled work faster
//! than real time, deterministically.

use std::cell::Cell;
use std::cmp::{Ordering as CmpOrdering, Reverse};
use std::collections::BinaryHeap;
use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// A monotonic time source measured from the clock's own origin.
pub trait Clock: Send + Sync + fmt::Debug {
    /// Time since the clock's origin.
    fn now(&self) -> Duration;
    /// Let `d` pass. On a [`VirtualClock`] this runs every job due in the interval.
    fn sleep(&self, d: Duration);
    /// Whether time only moves when someone advances it.
    fn is_virtual(&self) -> bool {
        false
    }
    /// Sleep until `t` (no-op if `t` is past).
    fn sleep_until(&self, t: Duration) {
        let now = self.now();
        if t > now {
            self.sleep(t - now);
        }
    }
}

/// Wall-clock time from [`Instant`], with its origin at construction.
#[derive(Clone, Copy, Debug)]
pub struct SystemClock {
    origin: Instant,
}

impl SystemClock {
    /// A clock whose origin is now.
    #[must_use]
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }

    /// The [`Instant`] that corresponds to clock time `t`.
    #[must_use]
    pub fn instant_at(&self, t: Duration) -> Instant {
        self.origin + t
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
    fn sleep(&self, d: Duration) {
        std::thread::sleep(d);
    }
}

/// A job on the virtual clock: called at its due time with the current time, returns
/// when it wants to run next, or `None` to retire.
pub type Job = Box<dyn FnMut(Duration) -> Option<Duration> + Send>;

/// The shortest step a job may ask for; a job that asks for "now" again runs this later,
/// so a buggy job cannot freeze time.
pub const MIN_JOB_STEP: Duration = Duration::from_micros(1);

/// A discrete-event clock: time stands still until [`VirtualClock::advance`] (or
/// [`Clock::sleep`]) moves it, running every scheduled job in due-time order on the
/// calling thread. Jobs due at the same instant run in the order they were scheduled, so a
/// run is deterministic for the same inputs.
///
/// Jobs must be quick and must not sleep on this clock themselves (a nested sleep returns
/// at once and logs a warning).
#[derive(Clone)]
pub struct VirtualClock {
    inner: Arc<VirtualInner>,
}

struct VirtualInner {
    now_ns: AtomicU64,
    advancing: Mutex<()>,
    schedule: Mutex<Schedule>,
}

#[derive(Default)]
struct Schedule {
    next_seq: u64,
    heap: BinaryHeap<Reverse<Entry>>,
}

struct Entry {
    due_ns: u64,
    seq: u64,
    job: Job,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        (self.due_ns, self.seq) == (other.due_ns, other.seq)
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<CmpOrdering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> CmpOrdering {
        (self.due_ns, self.seq).cmp(&(other.due_ns, other.seq))
    }
}

thread_local! {
    static IN_ADVANCE: Cell<bool> = const { Cell::new(false) };
}

fn to_ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl VirtualClock {
    /// A clock at time zero with nothing scheduled.
    #[must_use]
    pub fn new() -> Self {
        Self {
            inner: Arc::new(VirtualInner {
                now_ns: AtomicU64::new(0),
                advancing: Mutex::new(()),
                schedule: Mutex::new(Schedule::default()),
            }),
        }
    }

    /// Schedule `job` to run first at `first` (clock time).
    pub fn schedule(&self, first: Duration, job: Job) {
        let mut s = self
            .inner
            .schedule
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let seq = s.next_seq;
        s.next_seq += 1;
        s.heap.push(Reverse(Entry {
            due_ns: to_ns(first),
            seq,
            job,
        }));
    }

    /// Number of scheduled jobs.
    #[must_use]
    pub fn pending_jobs(&self) -> usize {
        self.inner
            .schedule
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .heap
            .len()
    }

    /// Move time forward by `d`, running every job due on the way.
    pub fn advance(&self, d: Duration) {
        self.advance_to(self.now() + d);
    }

    /// Move time forward to `target` (no-op if it is past), running every job due on the way.
    pub fn advance_to(&self, target: Duration) {
        if IN_ADVANCE.with(Cell::get) {
            tracing::warn!("virtual clock: a scheduled job tried to sleep; ignored");
            return;
        }
        let _serial = self
            .inner
            .advancing
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        IN_ADVANCE.with(|f| f.set(true));
        let target_ns = to_ns(target);
        loop {
            let mut entry = {
                let mut s = self
                    .inner
                    .schedule
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner);
                match s.heap.peek() {
                    Some(Reverse(e)) if e.due_ns <= target_ns => {}
                    _ => break,
                }
                match s.heap.pop() {
                    Some(Reverse(e)) => e,
                    None => break,
                }
            };
            let now_ns = self.inner.now_ns.load(Ordering::Acquire).max(entry.due_ns);
            self.inner.now_ns.store(now_ns, Ordering::Release);
            let now = Duration::from_nanos(now_ns);
            // The schedule lock is released while the job runs so it may schedule more jobs.
            if let Some(next) = (entry.job)(now) {
                entry.due_ns = to_ns(next.max(now + MIN_JOB_STEP));
                let mut s = self
                    .inner
                    .schedule
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner);
                entry.seq = s.next_seq;
                s.next_seq += 1;
                s.heap.push(Reverse(entry));
            }
        }
        let now_ns = self.inner.now_ns.load(Ordering::Acquire).max(target_ns);
        self.inner.now_ns.store(now_ns, Ordering::Release);
        IN_ADVANCE.with(|f| f.set(false));
    }
}

impl Default for VirtualClock {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for VirtualClock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VirtualClock")
            .field("now", &self.now())
            .field("pending_jobs", &self.pending_jobs())
            .finish()
    }
}

impl Clock for VirtualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.inner.now_ns.load(Ordering::Acquire))
    }
    fn sleep(&self, d: Duration) {
        self.advance(d);
    }
    fn is_virtual(&self) -> bool {
        true
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn jobs_run_in_time_order_and_time_stands_still() {
        let clock = VirtualClock::new();
        let log = Arc::new(Mutex::new(Vec::new()));
        for (name, period) in [("a", 3u64), ("b", 2)] {
            let log = Arc::clone(&log);
            clock.schedule(
                Duration::ZERO,
                Box::new(move |now| {
                    log.lock().unwrap().push((name, now.as_millis()));
                    Some(now + Duration::from_millis(period))
                }),
            );
        }
        assert_eq!(clock.now(), Duration::ZERO);
        clock.advance(Duration::from_millis(6));
        assert_eq!(clock.now(), Duration::from_millis(6));
        let got = log.lock().unwrap().clone();
        assert_eq!(
            got,
            vec![
                ("a", 0),
                ("b", 0),
                ("b", 2),
                ("a", 3),
                ("b", 4),
                ("a", 6),
                ("b", 6)
            ]
        );
    }

    #[test]
    fn retired_jobs_leave_and_nested_sleep_is_harmless() {
        let clock = VirtualClock::new();
        let inner = clock.clone();
        clock.schedule(
            Duration::from_millis(1),
            Box::new(move |_| {
                inner.sleep(Duration::from_secs(10));
                None
            }),
        );
        clock.advance(Duration::from_millis(5));
        assert_eq!(clock.pending_jobs(), 0);
        assert_eq!(clock.now(), Duration::from_millis(5));
    }
}
