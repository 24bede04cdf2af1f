//! # momastage-can: CAN frames, transports and the driver runtime
//!
//! The lowest layer of the MoMaStage drivers. Values are separate from transport, as in
//! socketcan-rs: a [`Frame`] is a plain value; a [`CanTransport`] moves frames. Protocol
//! crates (`momastage-piper`, `momastage-tracer`) only ever see those two.
//!
//! | piece | what it is |
//! |---|---|
//! | [`Frame`], [`CanId`], [`IdFilter`] | classic CAN frame (≤ 8 bytes), 11/29-bit identifier, mask filter with SocketCAN semantics |
//! | [`CanTransport`] | `send`, `recv_timeout`, `try_recv`, `set_filters`; `&self` methods, shareable in an `Arc` |
//! | [`VirtualBus`] / [`VirtualNode`] | in-process bus, any number of nodes, injectable loss, delay and bit corruption ([`FaultConfig`]), deterministic per seed |
//! | [`FaultLayer`], [`FaultControl`] | a transport wrapper applying seeded loss, delay, reordering, bit flips, wrong lengths ([`LinkFaults`]) per direction, and bus-off, changeable while a test runs |
//! | [`SocketCanTransport`] | Linux SocketCAN (`can0`, `vcan0`, slcan); feature `socketcan`, on by default |
//! | [`candump`] | parse and write `candump -l` logs, [`candump::Recorder`] to record a live transport, [`candump::Replay`] to play a log back as a transport |
//! | [`Runtime`], [`BusTask`], [`VirtualClock`] | run driver and device tasks on threads in real time, or on a virtual clock faster than real time |
//! | [`Periodic`], [`TickTiming`], [`Scheduling`] | absolute periodic deadlines; spin margin, timer slack, scheduler slice and optional `SCHED_FIFO` for a task's thread |
//!
//! ## Time
//!
//! Every driver reads time from the [`Runtime`] it was started on. With
//! [`Runtime::real_time`] each task has a thread and frames are handled as they arrive. With
//! [`Runtime::virtual_time`] nothing moves until someone calls [`Runtime::sleep`] (or
//! [`VirtualClock::advance`]); then every task due in the interval runs on the calling
//! thread in time order, so a simulation runs as fast as the CPU allows and repeats exactly
//! for the same inputs. A virtual bus on a virtual clock never blocks in `recv_timeout`.
//!
//! ## Periodic senders on the wall clock
//!
//! A task that streams commands keeps a [`Periodic`] and returns
//! [`Periodic::next_after`] from `tick`: deadlines are `start + k·period` and never drift,
//! and a tick so late that the next deadline has passed already skips (and counts) the
//! missed periods instead of sending a burst.
//!
//! Started with [`Runtime::spawn_with`] and a [`TickTiming`], its thread blocks until
//! `spin_margin` before each deadline and then spins (polling the transport, never yielding:
//! a yield hands the core to a busy thread for its whole slice) to the exact time. A plain
//! sleep wakes late by the timer slack and by the time the scheduler takes to run the thread
//! again, which on a loaded machine is milliseconds. [`TickTiming::SENDER`], the default for
//! the drivers' streams, also sets the thread's timer slack to 1 ns
//! (`prctl(PR_SET_TIMERSLACK)`) and, on Linux ≥ 6.12, asks for a 300 µs scheduler slice
//! (`sched_setattr`, no privilege needed), which lets its wake-ups preempt busy threads at
//! once; the 100 µs spin then covers what is left. The spin costs at most
//! `spin_margin / period` of a core (2 % at 200 Hz).
//!
//! On a robot, the sender thread should also run with a real-time priority:
//! `TickTiming { realtime: Some(50), .. }` asks for `SCHED_FIFO` priority 50
//! (`pthread_setschedparam`). That needs `CAP_SYS_NICE` or an `RLIMIT_RTPRIO` of at least
//! the priority (for example `@robot - rtprio 60` in `/etc/security/limits.conf`, or
//! `LimitRTPRIO=60` in a systemd unit). When it is refused the runtime logs a warning and
//! the task runs on the normal scheduler; [`TaskHandle::scheduling`] reports which happened.
//! Spin margins are cut to [`MAX_SPIN_MARGIN`].
//!
//! None of this applies on a virtual clock: its tasks run exactly at their due times on the
//! thread that advances the clock, so there is nothing to spin for and no thread to
//! prioritise.
//!
//! ## Example
//!
//! ```
//! use std::sync::Arc;
//! use std::time::Duration;
//! use momastage_can::{BusTask, CanTransport, FaultConfig, Frame, IdFilter, Runtime,
//!                     VirtualBus, VirtualClock};
//!
//! // A task that sends a heartbeat every 20 ms.
//! struct Heartbeat;
//! impl BusTask for Heartbeat {
//!     fn tick(&mut self, now: Duration, bus: &dyn CanTransport) -> Option<Duration> {
//!         let _ = bus.send(&Frame::standard8(0x211, [0; 8]));
//!         Some(now + Duration::from_millis(20))
//!     }
//! }
//!
//! let clock = VirtualClock::new();
//! let rt = Runtime::virtual_time(clock.clone());
//! let bus = VirtualBus::with_clock("base", rt.clock());
//! bus.set_faults(FaultConfig { loss: 0.0, ..FaultConfig::NONE });
//! let listener = bus.node("listener");
//! listener.set_filters(&[IdFilter::exact(0x211)])?;
//! let _task = rt.spawn("heartbeat", Arc::new(bus.node("device")), Heartbeat)?;
//!
//! rt.sleep(Duration::from_millis(100)); // instant in wall time
//! let mut n = 0;
//! while listener.try_recv()?.is_some() { n += 1; }
//! assert_eq!(n, 6); // t = 0, 20, 40, 60, 80, 100 ms
//! # Ok::<(), momastage_can::CanError>(())
//! ```
//!
//! ## Real buses
//!
//! [`SocketCanTransport::open`] takes an interface that is already up at the right bit rate
//! (1 Mbit/s for a Piper, 500 kbit/s for a Tracer; on the Cobot Magic the buses come up
//! through slcan). The real-bus test suites are behind the `hardware` feature:
//!
//! ```text
//! sudo drivers/can/scripts/vcan-up.sh vcan0
//! MOMASTAGE_CAN_IFACE=vcan0 cargo test -p momastage-can -p momastage-sim --features hardware
//! ```
//!
//! ## Stop behaviour
//!
//! Dropping a [`TaskHandle`] stops its task and calls [`BusTask::stop`], which drivers use to
//! leave the hardware safe; in real time the thread is joined before `drop` returns.
//!
//! A panic in a task's `on_frame` or `tick` (or in its transport) does not escape the runtime:
//! it is caught, logged with `tracing::error!`, the task's [`BusTask::stop`] still runs, and
//! the task ends. Its handle then reports [`TaskState::Panicked`] with the message
//! ([`TaskHandle::state`], [`TaskHandle::is_running`]). On a virtual clock the panic does not
//! reach the thread advancing the clock; the other tasks go on.

pub mod candump;
mod clock;
mod error;
mod fault_layer;
mod frame;
#[cfg(all(target_os = "linux", feature = "socketcan"))]
mod socketcan;
mod sys;
mod task;
mod timing;
mod transport;
mod virtual_bus;

pub use clock::{Clock, Job, MIN_JOB_STEP, SystemClock, VirtualClock};
pub use error::{CanError, Result};
pub use fault_layer::{FaultControl, FaultLayer, FaultStats, LinkFaults, LinkStats};
pub use frame::{CanId, Frame, IdFilter, MAX_EXTENDED_ID, MAX_STANDARD_ID, passes};
#[cfg(all(target_os = "linux", feature = "socketcan"))]
pub use socketcan::SocketCanTransport;
pub use task::{BusTask, Runtime, TaskHandle, TaskOptions, TaskState};
pub use timing::{MAX_SPIN_MARGIN, Periodic, Scheduling, TickTiming};
pub use transport::CanTransport;
pub use virtual_bus::{
    BusStats, DEFAULT_QUEUE_CAPACITY, FaultConfig, NodeStats, SplitMix64, VirtualBus, VirtualNode,
};
