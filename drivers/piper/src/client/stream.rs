//! The periodic joint-command stream: a sender task that sends the latest joint target on
//! absolute deadlines.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, TryLockError};
use std::time::Duration;

use momastage_can::{BusTask, CanError, CanTransport, Periodic, Scheduling, TaskHandle};

use crate::error::Result;
use crate::protocol::{Codec, Command, JointPair, ModeCtrl, MoveMode};

/// The shortest stream period accepted: four frames a period on a bus that also carries the
/// arm's ~3000 feedback frames a second.
pub const MIN_STREAM_PERIOD: Duration = Duration::from_millis(1);

/// Counters of a [`JointStream`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Periods in which the whole batch (0x151, 0x155-0x157) was sent.
    pub sent: u64,
    /// Periods skipped because the sender woke after the following deadline had passed
    /// (nothing is sent twice to catch up).
    pub missed: u64,
    /// Periods in which a frame could not be encoded or sent.
    pub errors: u64,
}

/// What the caller and the sender thread share. The sender never waits for the caller: it
/// takes the target only when the lock is free (else it sends the one it had), and the
/// counters are atomics. The one exception is `halted`, held by the sender for each batch:
/// a safety halt ([`StreamShared::halt`]) waits for a batch in flight, so once it returns no
/// stream frame can follow the hold or e-stop that comes next.
pub(super) struct StreamShared {
    pub(super) target: Mutex<[f64; 6]>,
    halted: Mutex<bool>,
    sent: AtomicU64,
    missed: AtomicU64,
    errors: AtomicU64,
}

impl StreamShared {
    pub(super) fn new(target: [f64; 6]) -> Self {
        Self {
            target: Mutex::new(target),
            halted: Mutex::new(false),
            sent: AtomicU64::new(0),
            missed: AtomicU64::new(0),
            errors: AtomicU64::new(0),
        }
    }

    fn stats(&self) -> StreamStats {
        StreamStats {
            sent: self.sent.load(Ordering::Relaxed),
            missed: self.missed.load(Ordering::Relaxed),
            errors: self.errors.load(Ordering::Relaxed),
        }
    }

    fn halted(&self) -> MutexGuard<'_, bool> {
        self.halted.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// End the stream for a safety halt: after this returns the sender sends nothing more.
    pub(super) fn halt(&self) {
        *self.halted() = true;
    }

    fn target(&self) -> MutexGuard<'_, [f64; 6]> {
        self.target.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The target, unless the caller is writing it right now.
    fn try_target(&self) -> Option<[f64; 6]> {
        match self.target.try_lock() {
            Ok(t) => Some(*t),
            Err(TryLockError::Poisoned(p)) => Some(*p.into_inner()),
            Err(TryLockError::WouldBlock) => None,
        }
    }
}

pub(super) struct StreamTask {
    pub(super) name: String,
    pub(super) codec: Codec,
    pub(super) speed_percent: u8,
    pub(super) period: Duration,
    pub(super) schedule: Option<Periodic>,
    pub(super) shared: Arc<StreamShared>,
    /// The target last taken from `shared`.
    pub(super) target: [f64; 6],
    pub(super) failing: bool,
}

enum BatchError {
    Closed,
    Failed(String),
}

impl StreamTask {
    fn send_batch(
        &self,
        bus: &dyn CanTransport,
        q: [f64; 6],
    ) -> std::result::Result<(), BatchError> {
        let mode = Command::ModeCtrl(ModeCtrl::can_command(MoveMode::J, self.speed_percent));
        let joints = JointPair::ALL.map(|pair| {
            let i = pair.index() * 2;
            Command::JointCtrl {
                pair,
                first: q[i],
                second: q[i + 1],
            }
        });
        for cmd in std::iter::once(&mode).chain(joints.iter()) {
            let frame = self
                .codec
                .encode_command(cmd)
                .map_err(|e| BatchError::Failed(e.to_string()))?;
            match bus.send(&frame) {
                Ok(()) => {}
                Err(CanError::Closed) => return Err(BatchError::Closed),
                Err(e) => return Err(BatchError::Failed(e.to_string())),
            }
        }
        Ok(())
    }
}

impl BusTask for StreamTask {
    fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
        let shared = Arc::clone(&self.shared);
        let halted = shared.halted();
        if *halted {
            tracing::warn!(arm = %self.name, "joint stream ends: the arm was halted or held");
            return None;
        }
        let schedule = self
            .schedule
            .get_or_insert_with(|| Periodic::new(now, self.period));
        let next = schedule.next_after(now);
        let missed = schedule.missed();
        self.shared.missed.store(missed, Ordering::Relaxed);
        if let Some(q) = self.shared.try_target() {
            self.target = q;
        }
        match self.send_batch(bus, self.target) {
            Ok(()) => {
                self.shared.sent.fetch_add(1, Ordering::Relaxed);
                if self.failing {
                    tracing::info!(arm = %self.name, "joint stream sending again");
                    self.failing = false;
                }
            }
            Err(BatchError::Closed) => {
                self.shared.errors.fetch_add(1, Ordering::Relaxed);
                tracing::error!(arm = %self.name, "joint stream ends: transport closed");
                return None;
            }
            Err(BatchError::Failed(e)) => {
                self.shared.errors.fetch_add(1, Ordering::Relaxed);
                if !self.failing {
                    tracing::error!(arm = %self.name, error = %e, "joint stream send failed");
                    self.failing = true;
                }
            }
        }
        Some(next)
    }
}

/// A running joint-position stream, from [`crate::ArmClient::start_joint_stream`].
///
/// Its own thread sends `0x151` (CAN command mode, MOVE J) and `0x155`-`0x157` with the
/// latest target every [`crate::ArmConfig::stream_period`], on absolute deadlines, timed as
/// [`crate::ArmConfig::stream_timing`] says. Dropping it (or [`JointStream::stop`]) ends the
/// stream; the arm then holds the last target it received, as it does after any command.
pub struct JointStream {
    pub(super) name: String,
    pub(super) limits: super::ArmLimits,
    pub(super) shared: Arc<StreamShared>,
    pub(super) task: TaskHandle,
}

impl fmt::Debug for JointStream {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("JointStream")
            .field("arm", &self.name)
            .field("stats", &self.stats())
            .field("scheduling", self.task.scheduling())
            .finish_non_exhaustive()
    }
}

impl JointStream {
    /// Replace the target (rad), checked against the arm's limits; the next period sends
    /// it (or the one after, if the sender came by while it was being written: the sender
    /// never waits for the caller). Returns the target as it will be sent (after clamping).
    ///
    /// # Errors
    /// [`crate::ArmError::Limit`] under the refuse policy; the previous target stays.
    pub fn set_target(&self, q: [f64; 6]) -> Result<[f64; 6]> {
        let q = super::check_joints(&self.name, &self.limits, q)?;
        *self.shared.target() = q;
        Ok(q)
    }

    /// The target being sent.
    #[must_use]
    pub fn target(&self) -> [f64; 6] {
        *self.shared.target()
    }

    /// Counters: periods sent, missed, failed.
    #[must_use]
    pub fn stats(&self) -> StreamStats {
        self.shared.stats()
    }

    /// The scheduler the sender thread runs on (whether a requested real-time priority was
    /// granted).
    #[must_use]
    pub fn scheduling(&self) -> &Scheduling {
        self.task.scheduling()
    }

    /// Whether the stream is still sending (it ends when its transport closes, or when the
    /// arm is held or halted).
    #[must_use]
    pub fn is_running(&self) -> bool {
        !self.task.is_finished()
    }

    /// Whether making the arm safe ended this stream (a hold, a halt, the watchdog). Start a
    /// new stream to move again.
    #[must_use]
    pub fn was_halted(&self) -> bool {
        *self.shared.halted()
    }

    /// End the stream (the same as dropping it). The arm holds the last target.
    pub fn stop(self) {}
}
