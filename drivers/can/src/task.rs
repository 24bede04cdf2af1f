//! Driver and device tasks, and the runtime that runs them in real time (a thread each)
//! or on a [`VirtualClock`] (faster than real time, deterministic).

use std::any::Any;
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::clock::{Clock, SystemClock, VirtualClock};
use crate::error::{CanError, Result};
use crate::frame::Frame;
use crate::sys;
use crate::timing::{Scheduling, TickTiming};
use crate::transport::CanTransport;

/// Longest a real-time task waits for a frame before checking whether it should stop.
const STOP_POLL: Duration = Duration::from_millis(20);

/// A unit of driver or device work bound to one transport, in the copper-rs style: the
/// runtime calls [`BusTask::on_frame`] for each received frame and [`BusTask::tick`] at the
/// times the task asks for. Both must be fast (no blocking, no sleeping).
pub trait BusTask: Send {
    /// A frame arrived at time `now`.
    fn on_frame(&mut self, frame: &Frame, now: Duration, bus: &dyn CanTransport) {
        let _ = (frame, now, bus);
    }

    /// Periodic work at `now`; returns the clock time of the next tick, or `None` to end.
    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration>;

    /// Called exactly once when the task ends, by `tick` returning `None`, by its handle
    /// being dropped, by the transport closing, or by a panic in `on_frame` or `tick` (the
    /// runtime catches it; see [`TaskState::Panicked`]). It must leave the hardware safe, and
    /// after a panic it runs on whatever state the panic left behind.
    fn stop(&mut self, now: Duration, bus: &dyn CanTransport) {
        let _ = (now, bus);
    }
}

/// How [`Runtime::spawn_with`] runs a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskOptions {
    /// Whether the task receives frames ([`BusTask::on_frame`]). A sender that shares its
    /// transport with a receiving task must not, or the two would split the frames between
    /// them; without it the real-time thread sleeps between ticks instead of waiting on the
    /// transport.
    pub receive: bool,
    /// How the thread waits for ticks on the wall clock (ignored on a virtual clock).
    pub timing: TickTiming,
}

impl TaskOptions {
    /// What [`Runtime::spawn`] uses: receive frames, block all the way to each tick.
    pub const DEFAULT: Self = Self {
        receive: true,
        timing: TickTiming::BLOCKING,
    };

    /// A task that only sends, with the given timing.
    #[must_use]
    pub const fn sender(timing: TickTiming) -> Self {
        Self {
            receive: false,
            timing,
        }
    }
}

impl Default for TaskOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Whether a task is still running, from [`TaskHandle::state`].
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TaskState {
    /// The task has not ended (on a virtual clock a requested stop takes effect at the
    /// task's next due time).
    Running,
    /// The task ended normally (`tick` returned `None`, the handle asked it to stop, or the
    /// transport closed); its [`BusTask::stop`] ran.
    Stopped,
    /// `on_frame`, `tick` or the transport panicked; the runtime caught the panic, ran
    /// [`BusTask::stop`] and ended the task.
    Panicked {
        /// The panic message (`"<non-string panic payload>"` when it was not a string).
        message: String,
    },
}

#[derive(Clone, Debug)]
enum Kind {
    Real(SystemClock),
    Virtual(VirtualClock),
}

/// Where tasks run and what time it is.
///
/// * [`Runtime::real_time`]: each task gets a thread; frames are handled as they arrive.
/// * [`Runtime::virtual_time`]: tasks run on the caller's thread while someone advances the
///   [`VirtualClock`] (for example by [`Runtime::sleep`]); a task's received frames are
///   handled at its next tick.
#[derive(Clone, Debug)]
pub struct Runtime {
    kind: Kind,
}

impl Runtime {
    /// Tasks on threads, time from the system clock.
    #[must_use]
    pub fn real_time() -> Self {
        Self {
            kind: Kind::Real(SystemClock::new()),
        }
    }

    /// Tasks on `clock`, time only moves when the clock is advanced.
    #[must_use]
    pub fn virtual_time(clock: VirtualClock) -> Self {
        Self {
            kind: Kind::Virtual(clock),
        }
    }

    /// The runtime's clock.
    #[must_use]
    pub fn clock(&self) -> Arc<dyn Clock> {
        match &self.kind {
            Kind::Real(c) => Arc::new(*c),
            Kind::Virtual(c) => Arc::new(c.clone()),
        }
    }

    /// The virtual clock, when this runtime has one.
    #[must_use]
    pub fn virtual_clock(&self) -> Option<&VirtualClock> {
        match &self.kind {
            Kind::Real(_) => None,
            Kind::Virtual(c) => Some(c),
        }
    }

    /// Current time.
    #[must_use]
    pub fn now(&self) -> Duration {
        match &self.kind {
            Kind::Real(c) => c.now(),
            Kind::Virtual(c) => c.now(),
        }
    }

    /// Let `d` pass (on a virtual clock: run everything due in it).
    pub fn sleep(&self, d: Duration) {
        match &self.kind {
            Kind::Real(c) => c.sleep(d),
            Kind::Virtual(c) => c.sleep(d),
        }
    }

    /// Start `task` on `bus`; its first tick is now. Dropping the handle stops the task.
    ///
    /// # Errors
    /// [`CanError::Io`] if the operating system cannot create the thread.
    pub fn spawn<T: BusTask + 'static>(
        &self,
        name: &str,
        bus: Arc<dyn CanTransport>,
        task: T,
    ) -> Result<TaskHandle> {
        self.spawn_with(name, bus, task, TaskOptions::DEFAULT)
    }

    /// As [`Runtime::spawn`], with options: whether the task receives, and how its thread
    /// keeps time in real time (spin margin, timer slack, real-time priority). A refused
    /// real-time priority is logged and the task runs anyway; [`TaskHandle::scheduling`]
    /// tells which happened.
    ///
    /// # Errors
    /// [`CanError::Io`] if the operating system cannot create the thread.
    pub fn spawn_with<T: BusTask + 'static>(
        &self,
        name: &str,
        bus: Arc<dyn CanTransport>,
        task: T,
        options: TaskOptions,
    ) -> Result<TaskHandle> {
        let stop = Arc::new(AtomicBool::new(false));
        let finished = Arc::new(AtomicBool::new(false));
        let panic = Arc::new(OnceLock::new());
        match &self.kind {
            Kind::Virtual(clock) => {
                let mut runner = Runner {
                    name: name.to_owned(),
                    task,
                    bus,
                    stop: Arc::clone(&stop),
                    finished: Arc::clone(&finished),
                    panic: Arc::clone(&panic),
                    stopped: false,
                    options,
                };
                clock.schedule(clock.now(), Box::new(move |now| runner.run_virtual(now)));
                Ok(TaskHandle {
                    name: name.to_owned(),
                    stop,
                    finished,
                    panic,
                    scheduling: Scheduling::Normal,
                    thread: None,
                })
            }
            Kind::Real(clock) => {
                let clock = *clock;
                if options.timing.spin_margin > options.timing.effective_spin_margin() {
                    tracing::warn!(
                        task = name,
                        requested = ?options.timing.spin_margin,
                        used = ?options.timing.effective_spin_margin(),
                        "spin margin cut"
                    );
                }
                let runner = Runner {
                    name: name.to_owned(),
                    task,
                    bus,
                    stop: Arc::clone(&stop),
                    finished: Arc::clone(&finished),
                    panic: Arc::clone(&panic),
                    stopped: false,
                    options,
                };
                // The thread sets itself up (timer slack, priority, slice: all per thread,
                // and in that order so a slice request cannot undo a granted priority) and
                // reports the outcome before its first tick.
                let (report, outcome) = std::sync::mpsc::sync_channel(1);
                let thread_name = name.to_owned();
                let thread = std::thread::Builder::new()
                    .name(name.to_owned())
                    .spawn(move || {
                        let _ = report.send(prepare_thread(&thread_name, &options.timing));
                        runner.run_real(clock);
                    })
                    .map_err(|source| CanError::Io {
                        interface: name.to_owned(),
                        source,
                    })?;
                let scheduling = outcome.recv().unwrap_or(Scheduling::Normal);
                Ok(TaskHandle {
                    name: name.to_owned(),
                    stop,
                    finished,
                    panic,
                    scheduling,
                    thread: Some(thread),
                })
            }
        }
    }
}

/// Apply `timing` to the calling thread; never fails, only logs.
fn prepare_thread(name: &str, timing: &TickTiming) -> Scheduling {
    if timing.fine_timer_slack
        && let Err(e) = sys::set_timer_slack(1)
    {
        tracing::debug!(task = name, error = %e, "timer slack unchanged");
    }
    let scheduling = match timing.realtime {
        Some(priority) => match sys::set_fifo(priority) {
            Ok(()) => {
                tracing::info!(task = name, priority, "running with SCHED_FIFO priority");
                Scheduling::Realtime { priority }
            }
            Err(reason) => {
                tracing::warn!(
                    task = name,
                    priority,
                    reason = %reason,
                    "real-time priority refused; running on the normal scheduler"
                );
                Scheduling::Fallback { priority, reason }
            }
        },
        None => match sys::inherited_realtime() {
            Some(priority) => Scheduling::Realtime { priority },
            None => Scheduling::Normal,
        },
    };
    if !scheduling.is_realtime()
        && let Some(slice) = timing.fair_slice
    {
        match sys::set_fair_slice(slice) {
            Ok(Some(got)) => tracing::debug!(task = name, slice = ?got, "scheduler slice set"),
            Ok(None) => tracing::debug!(task = name, "scheduler slice request ignored"),
            Err(e) => tracing::debug!(task = name, error = %e, "scheduler slice unchanged"),
        }
    }
    scheduling
}

struct Runner<T> {
    name: String,
    task: T,
    bus: Arc<dyn CanTransport>,
    stop: Arc<AtomicBool>,
    finished: Arc<AtomicBool>,
    panic: Arc<OnceLock<String>>,
    /// Whether `task.stop` has been called (it is called at most once, even when it panics).
    stopped: bool,
    options: TaskOptions,
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "<non-string panic payload>".to_owned()
    }
}

impl<T: BusTask> Runner<T> {
    fn finish(&mut self, now: Duration) {
        if !self.stopped {
            self.stopped = true;
            let (task, bus) = (&mut self.task, &*self.bus);
            if let Err(payload) = catch_unwind(AssertUnwindSafe(|| task.stop(now, bus))) {
                let message = panic_message(&*payload);
                tracing::error!(task = %self.name, %message, "task stop hook panicked");
                let _ = self.panic.set(message);
            }
        }
        self.finished.store(true, Ordering::Release);
    }

    /// A panic escaped the task (or the transport): record it, then run the stop hook so the
    /// hardware is still left safe.
    fn fail(&mut self, now: Duration, payload: &(dyn Any + Send)) {
        let message = panic_message(payload);
        tracing::error!(task = %self.name, %message, "task panicked; running its stop hook");
        let _ = self.panic.set(message);
        self.finish(now);
    }

    fn run_virtual(&mut self, now: Duration) -> Option<Duration> {
        match catch_unwind(AssertUnwindSafe(|| self.step_virtual(now))) {
            Ok(next) => next,
            Err(payload) => {
                self.fail(now, &*payload);
                None
            }
        }
    }

    fn step_virtual(&mut self, now: Duration) -> Option<Duration> {
        if self.stop.load(Ordering::Acquire) {
            self.finish(now);
            return None;
        }
        while self.options.receive {
            match self.bus.try_recv() {
                Ok(Some(f)) => self.task.on_frame(&f, now, &*self.bus),
                Ok(None) => break,
                Err(CanError::Closed) => {
                    self.finish(now);
                    return None;
                }
                Err(e) => {
                    tracing::warn!(interface = %self.bus.name(), error = %e, "receive failed");
                    break;
                }
            }
        }
        let next = self.task.tick(now, &*self.bus);
        if next.is_none() {
            self.finish(now);
        }
        next
    }

    /// Handle one received frame; `false` when the transport closed and the task finished.
    fn handle(&mut self, got: Result<Option<Frame>>, clock: SystemClock, wait: Duration) -> bool {
        match got {
            Ok(Some(f)) => self.task.on_frame(&f, clock.now(), &*self.bus),
            Ok(None) => {}
            Err(CanError::Closed) => {
                self.finish(clock.now());
                return false;
            }
            Err(e) => {
                tracing::warn!(interface = %self.bus.name(), error = %e, "receive failed");
                std::thread::sleep(wait);
            }
        }
        true
    }

    fn run_real(mut self, clock: SystemClock) {
        if let Err(payload) = catch_unwind(AssertUnwindSafe(|| self.loop_real(clock))) {
            self.fail(clock.now(), &*payload);
        }
    }

    fn loop_real(&mut self, clock: SystemClock) {
        let margin = self.options.timing.effective_spin_margin();
        let mut next = clock.now();
        loop {
            let now = clock.now();
            if self.stop.load(Ordering::Acquire) {
                self.finish(now);
                return;
            }
            if now >= next {
                match self.task.tick(now, &*self.bus) {
                    Some(n) => next = n,
                    None => {
                        self.finish(now);
                        return;
                    }
                }
                continue;
            }
            let left = next - now;
            if left > margin {
                // Block until `margin` before the tick (a stop is noticed within STOP_POLL).
                let wait = (left - margin).min(STOP_POLL);
                if !self.options.receive {
                    std::thread::sleep(wait);
                } else if !self.handle(self.bus.recv_timeout(wait), clock, wait) {
                    return;
                }
            } else {
                // The last `margin` before the tick: poll and spin, never block. Bounded by
                // the margin; only ever on the wall clock.
                if self.options.receive && !self.handle(self.bus.try_recv(), clock, left) {
                    return;
                }
                std::hint::spin_loop();
            }
        }
    }
}

/// Owns a running task; dropping it stops the task (and, in real time, joins its thread).
pub struct TaskHandle {
    name: String,
    stop: Arc<AtomicBool>,
    finished: Arc<AtomicBool>,
    panic: Arc<OnceLock<String>>,
    scheduling: Scheduling,
    thread: Option<JoinHandle<()>>,
}

impl TaskHandle {
    /// Whether the task has ended (normally or by a panic).
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.finished.load(Ordering::Acquire)
    }

    /// Whether the task is still running: `!is_finished()`.
    #[must_use]
    pub fn is_running(&self) -> bool {
        !self.is_finished()
    }

    /// Running, stopped, or ended by a panic (with its message). A panic in the stop hook
    /// itself also counts as [`TaskState::Panicked`].
    #[must_use]
    pub fn state(&self) -> TaskState {
        if !self.is_finished() {
            return TaskState::Running;
        }
        match self.panic.get() {
            Some(message) => TaskState::Panicked {
                message: message.clone(),
            },
            None => TaskState::Stopped,
        }
    }

    /// The scheduler the task's thread runs on (whether a requested real-time priority was
    /// granted).
    #[must_use]
    pub fn scheduling(&self) -> &Scheduling {
        &self.scheduling
    }

    /// Ask the task to end. In real time its `stop` runs within about 20 ms; on a virtual
    /// clock it runs at the task's next due time.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::Release);
    }
}

impl fmt::Debug for TaskHandle {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TaskHandle")
            .field("name", &self.name)
            .field("state", &self.state())
            .field("scheduling", &self.scheduling)
            .finish()
    }
}

impl Drop for TaskHandle {
    fn drop(&mut self) {
        self.request_stop();
        if let Some(t) = self.thread.take()
            && t.thread().id() != std::thread::current().id()
            && t.join().is_err()
        {
            tracing::error!(task = %self.name, "task thread panicked");
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;
    use crate::virtual_bus::VirtualBus;
    use std::sync::Mutex;

    struct Echo {
        seen: Arc<Mutex<Vec<(u64, Frame)>>>,
        stopped: Arc<AtomicBool>,
    }

    impl BusTask for Echo {
        fn on_frame(&mut self, frame: &Frame, now: Duration, _bus: &dyn CanTransport) {
            let ms = u64::try_from(now.as_millis()).unwrap();
            self.seen.lock().unwrap().push((ms, *frame));
        }
        fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
            bus.send(&Frame::standard8(0x7, [0; 8])).unwrap();
            Some(now + Duration::from_millis(10))
        }
        fn stop(&mut self, _now: Duration, _bus: &dyn CanTransport) {
            self.stopped.store(true, Ordering::Release);
        }
    }

    #[test]
    fn virtual_task_ticks_on_schedule_and_stops_on_drop() {
        let clock = VirtualClock::new();
        let rt = Runtime::virtual_time(clock.clone());
        let bus = VirtualBus::with_clock("b", rt.clock());
        let peer = bus.node("peer");
        let seen = Arc::new(Mutex::new(Vec::new()));
        let stopped = Arc::new(AtomicBool::new(false));
        let h = rt
            .spawn(
                "echo",
                Arc::new(bus.node("task")),
                Echo {
                    seen: Arc::clone(&seen),
                    stopped: Arc::clone(&stopped),
                },
            )
            .unwrap();
        peer.send(&Frame::standard8(0x1, [1; 8])).unwrap();
        rt.sleep(Duration::from_millis(25));
        let mut ticks = 0;
        while peer.try_recv().unwrap().is_some() {
            ticks += 1;
        }
        assert_eq!(ticks, 3); // t = 0, 10, 20
        assert_eq!(seen.lock().unwrap().len(), 1);
        drop(h);
        rt.sleep(Duration::from_millis(10));
        assert!(stopped.load(Ordering::Acquire));
        assert_eq!(clock.pending_jobs(), 0);
    }

    /// Ticks every 5 ms on absolute deadlines and records when it ran.
    struct Metronome {
        schedule: Option<crate::Periodic>,
        at: Arc<Mutex<Vec<Duration>>>,
    }

    impl BusTask for Metronome {
        fn tick(&mut self, now: Duration, _bus: &dyn CanTransport) -> Option<Duration> {
            self.at.lock().unwrap().push(now);
            let p = self
                .schedule
                .get_or_insert_with(|| crate::Periodic::new(now, Duration::from_millis(5)));
            Some(p.next_after(now))
        }
        fn on_frame(&mut self, _frame: &Frame, _now: Duration, _bus: &dyn CanTransport) {
            panic!("a sender must not receive");
        }
    }

    #[test]
    fn sender_on_a_virtual_clock_ticks_exactly_and_leaves_frames_alone() {
        let clock = VirtualClock::new();
        let rt = Runtime::virtual_time(clock.clone());
        let bus = VirtualBus::with_clock("b", rt.clock());
        let node = Arc::new(bus.node("task"));
        let peer = bus.node("peer");
        let at = Arc::new(Mutex::new(Vec::new()));
        let h = rt
            .spawn_with(
                "metronome",
                Arc::clone(&node) as Arc<dyn CanTransport>,
                Metronome {
                    schedule: None,
                    at: Arc::clone(&at),
                },
                TaskOptions::sender(TickTiming::SENDER.with_realtime(50)),
            )
            .unwrap();
        assert_eq!(h.scheduling(), &Scheduling::Normal);
        peer.send(&Frame::standard8(0x1, [1; 8])).unwrap();
        rt.sleep(Duration::from_millis(20));
        let got: Vec<u128> = at.lock().unwrap().iter().map(Duration::as_millis).collect();
        assert_eq!(got, vec![0, 5, 10, 15, 20]);
        assert!(node.try_recv().unwrap().is_some());
    }

    #[test]
    fn real_time_sender_spins_to_its_deadlines() {
        let rt = Runtime::real_time();
        let bus = VirtualBus::new("b");
        let at = Arc::new(Mutex::new(Vec::new()));
        let h = rt
            .spawn_with(
                "metronome",
                Arc::new(bus.node("task")),
                Metronome {
                    schedule: None,
                    at: Arc::clone(&at),
                },
                TaskOptions::sender(TickTiming {
                    spin_margin: Duration::from_millis(1),
                    ..TickTiming::SENDER
                }),
            )
            .unwrap();
        assert_eq!(h.scheduling(), &Scheduling::Normal);
        // Wait for ticks, not for a time: a busy machine may run the task late.
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        while at.lock().unwrap().len() < 3 {
            assert!(
                std::time::Instant::now() < deadline,
                "{} ticks in 20 s",
                at.lock().unwrap().len()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        drop(h);
        let at = at.lock().unwrap().clone();
        assert!(at.len() >= 3, "{} ticks", at.len());
        // Each tick belongs to its own period of the absolute grid: a late wake-up skips,
        // it never runs two ticks for one deadline. (How late is not asserted: the machine
        // running the tests may be busy.)
        let period = Duration::from_millis(5).as_nanos();
        let slots: Vec<u128> = at
            .iter()
            .map(|t| (*t - at[0]).as_nanos() / period)
            .collect();
        assert!(slots.windows(2).all(|w| w[1] > w[0]), "{slots:?}");
    }

    #[test]
    fn a_refused_realtime_priority_falls_back_and_the_task_runs() {
        let rt = Runtime::real_time();
        let bus = VirtualBus::new("b");
        let peer = bus.node("peer");
        peer.set_filters(&[crate::IdFilter::exact(0x7)]).unwrap();
        let stopped = Arc::new(AtomicBool::new(false));
        // Priority 0 is outside SCHED_FIFO's range everywhere, so this is refused even with
        // the privilege to use real-time scheduling.
        let h = rt
            .spawn_with(
                "echo",
                Arc::new(bus.node("task")),
                Echo {
                    seen: Arc::new(Mutex::new(Vec::new())),
                    stopped: Arc::clone(&stopped),
                },
                TaskOptions {
                    receive: true,
                    timing: TickTiming::SENDER.with_realtime(0),
                },
            )
            .unwrap();
        assert!(matches!(
            h.scheduling(),
            Scheduling::Fallback { priority: 0, .. }
        ));
        assert!(!h.scheduling().is_realtime());
        assert!(
            peer.recv_timeout(Duration::from_secs(20))
                .unwrap()
                .is_some()
        );
        drop(h);
        assert!(stopped.load(Ordering::Acquire));
    }

    /// Panics in `tick` (or in `on_frame`) from the given tick on; records its stop hook.
    struct Faulty {
        panic_on_tick: u32,
        panic_on_frame: bool,
        ticks: u32,
        stopped_at: Arc<Mutex<Option<Duration>>>,
    }

    impl BusTask for Faulty {
        fn on_frame(&mut self, _frame: &Frame, _now: Duration, _bus: &dyn CanTransport) {
            assert!(!self.panic_on_frame, "bad frame");
        }
        fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
            self.ticks += 1;
            assert!(
                self.ticks < self.panic_on_tick,
                "tick {} failed",
                self.ticks
            );
            bus.send(&Frame::standard8(0x7, [0; 8])).unwrap();
            Some(now + Duration::from_millis(10))
        }
        fn stop(&mut self, now: Duration, bus: &dyn CanTransport) {
            // The hardware is left safe even after a panic: a final "stop" frame.
            bus.send(&Frame::standard8(0x8, [0; 8])).unwrap();
            *self.stopped_at.lock().unwrap() = Some(now);
        }
    }

    fn faulty(panic_on_tick: u32, panic_on_frame: bool) -> (Faulty, Arc<Mutex<Option<Duration>>>) {
        let stopped_at = Arc::new(Mutex::new(None));
        let task = Faulty {
            panic_on_tick,
            panic_on_frame,
            ticks: 0,
            stopped_at: Arc::clone(&stopped_at),
        };
        (task, stopped_at)
    }

    fn ids(peer: &dyn CanTransport) -> Vec<u32> {
        let mut out = Vec::new();
        while let Some(f) = peer.try_recv().unwrap() {
            out.push(f.id().raw());
        }
        out
    }

    #[test]
    fn a_virtual_task_that_panics_in_tick_still_stops_and_reports_the_panic() {
        let clock = VirtualClock::new();
        let rt = Runtime::virtual_time(clock.clone());
        let bus = VirtualBus::with_clock("b", rt.clock());
        let peer = bus.node("peer");
        let (task, stopped_at) = faulty(3, false);
        let h = rt
            .spawn("faulty", Arc::new(bus.node("task")), task)
            .unwrap();
        assert_eq!(h.state(), TaskState::Running);
        // Ticks at 0 and 10 ms send; the tick at 20 ms panics. The panic stays inside the
        // runtime: this call returns, and the clock goes on.
        rt.sleep(Duration::from_millis(50));
        assert_eq!(clock.now(), Duration::from_millis(50));
        assert_eq!(*stopped_at.lock().unwrap(), Some(Duration::from_millis(20)));
        assert_eq!(ids(&peer), [0x7, 0x7, 0x8], "the stop frame went out last");
        assert!(!h.is_running());
        assert!(h.is_finished());
        match h.state() {
            TaskState::Panicked { message } => assert!(message.contains("tick 3"), "{message}"),
            other => panic!("{other:?}"),
        }
        assert_eq!(clock.pending_jobs(), 0, "the job retired");
    }

    #[test]
    fn a_virtual_task_that_panics_on_a_frame_still_stops() {
        let clock = VirtualClock::new();
        let rt = Runtime::virtual_time(clock.clone());
        let bus = VirtualBus::with_clock("b", rt.clock());
        let peer = bus.node("peer");
        let (task, stopped_at) = faulty(u32::MAX, true);
        let h = rt
            .spawn("faulty", Arc::new(bus.node("task")), task)
            .unwrap();
        rt.sleep(Duration::from_millis(15));
        assert_eq!(h.state(), TaskState::Running);
        peer.send(&Frame::standard8(0x1, [1; 8])).unwrap();
        rt.sleep(Duration::from_millis(10));
        assert_eq!(*stopped_at.lock().unwrap(), Some(Duration::from_millis(20)));
        assert_eq!(ids(&peer), [0x7, 0x7, 0x8]);
        assert!(matches!(h.state(), TaskState::Panicked { message } if message == "bad frame"));
    }

    #[test]
    fn a_real_time_task_that_panics_still_stops_and_reports_the_panic() {
        let rt = Runtime::real_time();
        let bus = VirtualBus::new("b");
        let peer = bus.node("peer");
        peer.set_filters(&[crate::IdFilter::exact(0x8)]).unwrap();
        let (task, stopped_at) = faulty(1, false);
        let h = rt
            .spawn("faulty", Arc::new(bus.node("task")), task)
            .unwrap();
        // The stop frame is the evidence the hook ran; wait for it rather than for a time.
        let stop = peer.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(stop.map(|f| f.id().raw()), Some(0x8));
        while h.is_running() {
            std::thread::yield_now();
        }
        assert!(stopped_at.lock().unwrap().is_some());
        assert!(matches!(h.state(), TaskState::Panicked { message } if message.contains("tick 1")));
        drop(h);
    }

    #[test]
    fn a_task_that_ends_normally_reports_stopped() {
        let clock = VirtualClock::new();
        let rt = Runtime::virtual_time(clock.clone());
        let bus = VirtualBus::with_clock("b", rt.clock());
        let (task, stopped_at) = faulty(u32::MAX, false);
        let h = rt.spawn("fine", Arc::new(bus.node("task")), task).unwrap();
        rt.sleep(Duration::from_millis(5));
        h.request_stop();
        rt.sleep(Duration::from_millis(10));
        assert!(stopped_at.lock().unwrap().is_some());
        assert_eq!(h.state(), TaskState::Stopped);
    }

    #[test]
    fn real_time_task_stops_on_drop() {
        let rt = Runtime::real_time();
        let bus = VirtualBus::new("b");
        let stopped = Arc::new(AtomicBool::new(false));
        let h = rt
            .spawn(
                "echo",
                Arc::new(bus.node("task")),
                Echo {
                    seen: Arc::new(Mutex::new(Vec::new())),
                    stopped: Arc::clone(&stopped),
                },
            )
            .unwrap();
        drop(h);
        assert!(stopped.load(Ordering::Acquire));
    }
}
