//! # momastage-tracer: the AgileX Tracer base over CAN
//!
//! * [`protocol`]: pure values and conversions for AGILEX_CAN.md section B ("protocol V2"),
//!   typed SI fields, golden-byte tested, decoders that never panic.
//! * [`BaseClient`]: enters CAN command mode, streams the motion command from its own task,
//!   ramps within [`BaseLimits`], integrates odometry into a [`Pose2`], clears faults, and
//!   stops the base on every path that ends.
//! * [`wrap_angle`]: the heading normalisation to (−π, π] that odometry and the simulated
//!   base share.
//!
//! ## Units and frames
//!
//! | frame | content | SI here | wire | period |
//! |---|---|---|---|---|
//! | 0x111 → | linear, angular velocity | m/s, rad/s | i16 mm/s, i16 0.001 rad/s | client: 20 ms; firmware timeout 500 ms |
//! | 0x121 → | front light: host/base control, mode, brightness, rolling count | % | u8 | on demand ([`BaseClient::set_lights`]) |
//! | 0x421 → | control mode (0x01 = CAN) | — | DLC 1 or 8 (configurable) | at start, after fault clear |
//! | 0x441 → | fault clear: 0x00 all, 0x01 motor 1, 0x02 motor 2 | — | DLC 1 or 8 | on demand ([`BaseClient::clear_fault`]) |
//! | ← 0x211 | state, mode, battery, error bits | V | u16 0.1 V, u16 bits | 20 ms |
//! | ← 0x221 | body velocity | m/s, rad/s | as 0x111 | 20 ms |
//! | ← 0x231 | light state (as 0x121) | % | u8 | 20 ms |
//! | ← 0x251/0x252 | motor speed (+ generic current, pulses) | rad/s, A | i16 rpm, i16 0.1 A | 20 ms |
//! | ← 0x261/0x262 | driver voltage, temperatures, status | V, °C | u16 0.1 V, i16, i8 | 100 ms |
//! | ← 0x311 | cumulative wheel travel | m | i32 mm | 20 ms |
//! | ← 0x361/0x362 | BMS | %, V, A, °C | generic layout, unconfirmed | — |
//! | ← 0x41A / 0x4A1 | version | — | uncertain id (configurable) | on request |
//!
//! Not encoded: 0x131 (braking) and 0x141 (motion-mode set) are generic protocol-V2
//! identifiers that the reference marks unused on the Tracer, with no layout for it.
//!
//! Sign convention: + linear is forward, + angular counter-clockwise.
//!
//! Freshness: readings carry their arrival time on the client's clock ([`BaseState`]'s
//! `pose_at`, `twist_at`, `system_at`, `motors_high_at`, `motors_low_at`, `light_at`);
//! [`BaseClient::odometry_age`] is the age of the
//! pose-and-velocity reading, for refusing stale odometry.
//!
//! ## Stop behaviour
//!
//! | event | result |
//! |---|---|
//! | [`BaseClient::stop`] | zero target; a zero 0x111 sent at once and by the stream |
//! | caller silent > [`BaseConfig::caller_timeout`] (300 ms) | zero at once, [`StopReason::CallerQuiet`] |
//! | no feedback > [`BaseConfig::feedback_timeout`] (200 ms) | zero, [`StopReason::BaseSilent`] |
//! | base reports e-stop / exception | zero, [`StopReason::BaseFault`] |
//! | a send fails | zero on the next tick, [`StopReason::TransportError`] |
//! | client dropped / [`BaseClient::shutdown`] | zero sent at once and by the task's `stop` |
//! | the stream task panics | the runtime catches it and the task's `stop` still sends zero; [`BaseClient::task_state`] reports `Panicked` |
//! | everything above failed | the firmware stops after 500 ms without 0x111 |
//!
//! Speeding up and ordinary slowing down follow the acceleration limits; every forced stop
//! commands zero at once.
//!
//! ## Stream timing
//!
//! The 0x111 stream runs on absolute deadlines (start + k·[`BaseConfig::command_period`]);
//! a period its thread wakes too late for is skipped and counted in
//! [`BaseState::missed_periods`], never sent twice. How the thread keeps time on the wall
//! clock is [`BaseConfig::stream_timing`] ([`momastage_can::TickTiming`]): by default it
//! sleeps until 100 µs before each deadline and spins to it (about 0.5 % of a core at 50 Hz),
//! with 1 ns timer slack and, on Linux ≥ 6.12, a 300 µs scheduler slice. `realtime =
//! Some(p)` asks for `SCHED_FIFO` priority `p` (needs `CAP_SYS_NICE` or `RLIMIT_RTPRIO`); when
//! refused, start-up still succeeds with a warning and the stream runs on the normal
//! scheduler ([`BaseClient::scheduling`]). On a virtual clock none of this applies.
//!
//! ## Example: drive a simulated base and read odometry
//!
//! ```
//! use std::time::Duration;
//! use momastage_can::{Runtime, VirtualClock};
//! use momastage_sim::{SimTracer, SimTracerConfig};
//! use momastage_tracer::{BaseClient, BaseConfig, StopReason};
//!
//! let rt = Runtime::virtual_time(VirtualClock::new());
//! let sim = SimTracer::start(&rt, SimTracerConfig::default())?;
//! let base = BaseClient::start(&rt, sim.transport(), BaseConfig::default())?;
//! base.wait_ready(Duration::from_millis(200))?;
//! for _ in 0..150 {                       // 3 s at 0.4 m/s, turning at 0.2 rad/s
//!     base.set_velocity(0.4, 0.2)?;
//!     rt.sleep(Duration::from_millis(20));
//! }
//! let (odo, truth) = (base.pose(), sim.handle().true_pose());
//! assert!((odo.x - truth.x).abs() < 0.01 && (odo.theta - truth.theta).abs() < 0.01);
//!
//! rt.sleep(Duration::from_millis(800));   // the caller goes quiet: the client stops the base
//! assert_eq!(base.state().last_stop, Some(StopReason::CallerQuiet));
//! assert_eq!(sim.handle().truth().linear, 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod client;
pub mod protocol;

pub use client::{
    BaseClient, BaseConfig, BaseError, BaseLimits, BaseState, DEFAULT_TRACK_WIDTH, LimitPolicy,
    OdometrySource, Pose2, Result, StopReason, Twist, wrap_angle,
};
