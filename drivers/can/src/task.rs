//! Driver and device tasks, and the runtime that runs them in real time (a thread each)
//! or on a [`VirtualClock`] (faster than real time, deterministic).

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::clock::{Clock, SystemClock, VirtualClock};
use crate::error::{CanError, Result};
use crate::frame::Frame;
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
    /// being dropped, or by the transport closing. It must leave the hardware safe.
    fn stop(&mut self, now: Duration, bus: &dyn CanTransport) {
        let _ = (now, bus);
    }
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
        let stop = Arc::new(AtomicBool::new(false));
        let finished = Arc::new(AtomicBool::new(false));
        match &self.kind {
            Kind::Virtual(clock) => {
                let mut runner = Runner {
                    task,
                    bus,
                    stop: Arc::clone(&stop),
                    finished: Arc::clone(&finished),
                };
                clock.schedule(clock.now(), Box::new(move |now| runner.run_virtual(now)));
                Ok(TaskHandle {
                    name: name.to_owned(),
                    stop,
                    finished,
                    thread: None,
                })
            }
            Kind::Real(clock) => {
                let clock = *clock;
                let runner = Runner {
                    task,
                    bus,
                    stop: Arc::clone(&stop),
                    finished: Arc::clone(&finished),
                };
                let thread = std::thread::Builder::new()
                    .name(name.to_owned())
                    .spawn(move || runner.run_real(clock))
                    .map_err(|source| CanError::Io {
                        interface: name.to_owned(),
                        source,
                    })?;
                Ok(TaskHandle {
                    name: name.to_owned(),
                    stop,
                    finished,
                    thread: Some(thread),
                })
            }
        }
    }
}

struct Runner<T> {
    task: T,
    bus: Arc<dyn CanTransport>,
    stop: Arc<AtomicBool>,
    finished: Arc<AtomicBool>,
}

impl<T: BusTask> Runner<T> {
    fn finish(&mut self, now: Duration) {
        self.task.stop(now, &*self.bus);
        self.finished.store(true, Ordering::Release);
    }

    fn run_virtual(&mut self, now: Duration) -> Option<Duration> {
        if self.stop.load(Ordering::Acquire) {
            self.finish(now);
            return None;
        }
        loop {
            match self.bus.try_recv() {
                Ok(Some(f)) => self.task.on_frame(&f, now, &*self.bus),
                Ok(None) => break,
                Err(CanError::Closed) => {
                    self.finish(now);
                    return None;
                }
                Err(e) => {
                    log::warn!("{}: receive failed: {e}", self.bus.name());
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

    fn run_real(mut self, clock: SystemClock) {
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
            let wait = (next - now).min(STOP_POLL);
            match self.bus.recv_timeout(wait) {
                Ok(Some(f)) => self.task.on_frame(&f, clock.now(), &*self.bus),
                Ok(None) => {}
                Err(CanError::Closed) => {
                    self.finish(clock.now());
                    return;
                }
                Err(e) => {
                    log::warn!("{}: receive failed: {e}", self.bus.name());
                    std::thread::sleep(wait);
                }
            }
        }
    }
}

/// Owns a running task; dropping it stops the task (and, in real time, joins its thread).
pub struct TaskHandle {
    name: String,
    stop: Arc<AtomicBool>,
    finished: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl TaskHandle {
    /// Whether the task has ended.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.finished.load(Ordering::Acquire)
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
            .field("finished", &self.is_finished())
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
            log::error!("task {} panicked", self.name);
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
