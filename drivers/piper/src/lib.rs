//! # momastage-piper: the AgileX Piper arm over CAN
//!
//! Two layers, kept apart as in socketcan-rs and copper-rs drivers:
//!
//! * [`protocol`]: pure values and conversions for every frame of AGILEX_CAN.md section A,
//!   with typed SI fields. No I/O; golden-byte tested; decoders never panic.
//! * [`ArmClient`]: bring-up, joint / pose / MIT / gripper commands checked against
//!   [`ArmLimits`], e-stop and resume, firmware and parameter queries, leader/follower
//!   configuration, and a live [`ArmState`] with a freshness watchdog ([`Health`]).
//!   The transport is injected ([`momastage_can::CanTransport`]); the client never opens one.
//!
//! ## Units and frames
//!
//! | quantity | SI in this crate | on the wire |
//! |---|---|---|
//! | joint angle (0x155-0x157, 0x2A5-0x2A7) | rad | i32, 0.001° |
//! | end position X/Y/Z (0x152-0x154, 0x2A2-0x2A4) | m | i32, 0.001 mm |
//! | end orientation RX/RY/RZ | rad | i32, 0.001° |
//! | gripper stroke (0x159, 0x2A8) | m | i32, 0.001 mm |
//! | gripper effort (0x159 u16, 0x2A8 i16) | N·m | 0.001 N·m, command 0..=5 |
//! | motor speed (0x251-0x256) | rad/s | i16, 0.001 rad/s |
//! | motor current (0x251-0x256) | A | i16, 0.001 A |
//! | driver voltage (0x261-0x266) | V | u16, 0.1 V |
//! | temperatures (0x261-0x266) | °C | i16 / i8, 1 °C |
//! | angle limits (0x473, 0x474) | rad | i16, 0.1° |
//! | max joint speed (0x473, 0x474) | rad/s | u16, 0.001 rad/s |
//! | max joint acceleration (0x475, 0x47C) | rad/s² | u16, 0.01 or 0.001 (uncertain, [`protocol::ProtocolOptions`]) |
//! | MIT (0x15A-0x15F) | rad, rad/s, N·m | 16/12/12/12/8-bit quantised, check nibble |
//!
//! ## Rates
//!
//! The arm streams 0x2A1-0x2A8 and 0x251-0x256 at about 200 Hz and 0x261-0x266 at about
//! 40 Hz (the split is inferred from the documented 3040 frames/s total). The client's
//! watchdog marks the arm [`Health::Silent`] when no feedback arrived for
//! [`ArmConfig::feedback_timeout`] (100 ms by default) and acts on it once: it holds the
//! pose last measured and halts the arm (see "Stop behaviour"). Commands are sent
//! on the caller's thread when called; a periodic joint stream has its own sender thread
//! ([`ArmClient::start_joint_stream`], below).
//!
//! ## Freshness
//!
//! Every reading in [`ArmState`] carries the time it arrived on the client's clock (the
//! runtime's, virtual in simulation): `joints_at`, `end_pose_at`, `gripper_at`, `status_at`,
//! `last_feedback`, and per motor `high_speed_at` / `low_speed_at`. A multi-frame reading is
//! stamped with its oldest frame and is `None` until all its frames have arrived. Ages:
//! `state.joints_age(arm.runtime().now())` and likewise [`ArmState::gripper_age`],
//! [`ArmState::end_pose_age`], [`ArmState::feedback_age`].
//!
//! ## Joint streaming at 200 Hz
//!
//! [`ArmClient::start_joint_stream`] starts a sender task that sends `0x151` and
//! `0x155`-`0x157` with the latest target ([`JointStream::set_target`]) every
//! [`ArmConfig::stream_period`] (5 ms). Deadlines are absolute (start + k·period), so a late
//! period never shifts the next ones, and a period the thread wakes too late for is skipped
//! and counted ([`StreamStats::missed`]) rather than sent in a burst. The sender only sends;
//! the receive task keeps every feedback frame.
//!
//! How its thread keeps time is [`ArmConfig::stream_timing`]
//! ([`momastage_can::TickTiming`]); on a virtual clock none of it applies and the stream
//! runs exactly on its deadlines, faster than real time.
//!
//! | setting | default | what it does |
//! |---|---|---|
//! | `spin_margin` | 100 µs | sleep until this long before each deadline, then spin to it (at most `spin_margin / period` of a core: 2 % at 200 Hz) |
//! | `fine_timer_slack` | on | `prctl(PR_SET_TIMERSLACK, 1)` for the thread: sleeps end when asked, not up to 50 µs later |
//! | `fair_slice` | 300 µs | Linux ≥ 6.12: a short scheduler slice (`sched_setattr`, no privilege needed), so the thread's wake-ups preempt busy threads at once; older kernels ignore it |
//! | `realtime` | none | `Some(p)`: `SCHED_FIFO` priority `p` for the thread (`pthread_setschedparam`) |
//!
//! On a robot, ask for real-time priority: `realtime = 50` under `[driver.stream_timing]` of
//! an arm in the robot configuration (the other fields keep their defaults). It needs `CAP_SYS_NICE` or an `RLIMIT_RTPRIO` of
//! at least the priority (`@robot - rtprio 60` in `/etc/security/limits.conf`, or
//! `LimitRTPRIO=60` in the systemd unit). When it is refused, bring-up still succeeds: the
//! runtime logs a warning and the stream runs on the normal scheduler;
//! [`JointStream::scheduling`] says which happened.
//!
//! `cargo bench -p momastage-piper --bench joint_stream` measures the send-time jitter
//! against a simulated arm, for a plain sleep, the defaults and `SCHED_FIFO`. On a
//! saturated two-core machine (load average about 5) the p99 was 3-4 ms with a plain sleep
//! and 0.01-0.05 ms with the defaults, at 2 % of a core for the sender thread.
//!
//! ## Stop behaviour
//!
//! | event | what the driver does |
//! |---|---|
//! | [`ArmClient::emergency_stop`] | `0x150 01`: the arm halts and reports `EmergencyStop` |
//! | [`ArmClient::resume`] | `0x150 02` then bring-up again; the vendor warns this reset can cut motor power (the arm falls) |
//! | [`ArmClient::make_safe`] / [`ArmClient::hold`] | joint streams end; with a complete joint reading at most `feedback_timeout` old: *hold* it (`0x151` MOVE J, `0x155`-`0x157`, clamped into the limits, never refused); else *halt*: no pose is sent, motion commands fail with [`ArmError::NoFeedback`] until fresh feedback arrives, `0x150 01` if [`ArmConfig::estop_on_silence`]. Never a default pose |
//! | arm silent for `feedback_timeout` (watchdog, once) | joint streams end, the pose last measured (then at most `feedback_timeout` + 10 ms old) is held, then halt as above ([`ArmClient::halted`]) |
//! | client dropped | [`ArmClient::make_safe`], then the receive task stops (not disabled: that would drop the arm) |
//! | receive task panics, or its transport closes | its stop hook still runs (the runtime catches the panic): hold a fresh pose if there is one, then halt; [`ArmClient::receive_task`] reports how it ended |
//! | [`JointStream`] dropped, or its transport fails | the stream stops sending (a failed send is counted and retried next period; a closed transport ends it); the arm holds the last target it received |
//! | limit broken | clamped and logged, or refused with [`ArmError::Limit`] ([`LimitPolicy`]) — nothing is sent when refused |
//! | arm silent | [`ArmClient::health`] reports it; waits time out with [`ArmError::Timeout`] |
//!
//! The frames these rely on, with their AGILEX_CAN.md confidence: the hold is `0x151`
//! (CAN command mode, MOVE J) and `0x155`-`0x157`, whose layouts are **\[SDK\]** (encoder,
//! golden-tested here) and which the SDK demos send for every joint move (A.4 step 5); that
//! the arm then stays at the target is inferred **\[INF\]**. The e-stop `0x150 01` has an
//! **\[SDK\]** layout; that it halts the arm and makes 0x2A1 report `EmergencyStop` is
//! **\[DOC\]**. Neither has been checked on hardware here.
//!
//! ## Example: bring-up and a gripper grasp against a simulated arm
//!
//! ```
//! use std::time::Duration;
//! use momastage_can::{Runtime, VirtualClock};
//! use momastage_piper::{ArmClient, ArmConfig, Health};
//! use momastage_sim::{SimPiper, SimPiperConfig};
//!
//! let rt = Runtime::virtual_time(VirtualClock::new());   // faster than real time
//! let sim = SimPiper::start(&rt, SimPiperConfig::default())?;
//! let arm = ArmClient::start(&rt, sim.transport(), ArmConfig::default())?;
//! arm.bring_up()?;                                        // enable, then CAN command mode
//! assert_eq!(arm.health(), Health::Fresh);
//! assert_eq!(arm.query_firmware(Duration::from_millis(100))?, "S-V1.8-1");
//!
//! let q = [0.0, 0.8, -0.8, 0.0, 0.4, 0.0];
//! arm.move_joints(q)?;
//! arm.wait_joints(q, 1e-3, Duration::from_secs(3))?;
//!
//! arm.gripper(0.06, 1.0)?;                                // open to 6 cm
//! arm.wait_gripper_settled(Duration::from_secs(2))?;
//! sim.handle().set_object_between_fingers(0.025);        // a 2.5 cm object
//! arm.gripper(0.0, 2.0)?;                                 // close with 2 N·m
//! let g = arm.wait_gripper_settled(Duration::from_secs(2))?;
//! assert!((g.width - 0.025).abs() < 1e-3 && g.effort > 1.5);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod client;
mod error;
pub mod protocol;

pub use client::{
    ArmClient, ArmConfig, ArmLimits, ArmRole, ArmState, EndPose, GripperState, HOME_MARGIN,
    HaltCause, Health, JointStream, LimitPolicy, MIN_STREAM_PERIOD, MotorState, Replies,
    SafeOutcome, StreamStats, enforce,
};
pub use error::{ArmError, LimitViolation, Result};
