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
//! | [`SocketCanTransport`] | Linux SocketCAN (`can0`, `vcan0`, slcan); feature `socketcan`, on by default |
//! | [`candump`] | parse and write `candump -l` logs, [`candump::Recorder`] to record a live transport, [`candump::Replay`] to play a log back as a transport |
//! | [`Runtime`], [`BusTask`], [`VirtualClock`] | run driver and device tasks on threads in real time, or on a virtual clock faster than real time |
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

pub mod candump;
mod clock;
mod error;
mod frame;
#[cfg(all(target_os = "linux", feature = "socketcan"))]
mod socketcan;
#[cfg(all(target_os = "linux", feature = "socketcan"))]
mod sys;
mod task;
mod transport;
mod virtual_bus;

pub use clock::{Clock, Job, MIN_JOB_STEP, SystemClock, VirtualClock};
pub use error::{CanError, Result};
pub use frame::{CanId, Frame, IdFilter, MAX_EXTENDED_ID, MAX_STANDARD_ID, passes};
#[cfg(all(target_os = "linux", feature = "socketcan"))]
pub use socketcan::SocketCanTransport;
pub use task::{BusTask, Runtime, TaskHandle};
pub use transport::CanTransport;
pub use virtual_bus::{
    BusStats, DEFAULT_QUEUE_CAPACITY, FaultConfig, NodeStats, SplitMix64, VirtualBus, VirtualNode,
};
