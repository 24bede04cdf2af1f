//! Leaving the devices safe: holds only at fresh measured poses, halts on stale or missing
//! feedback, the arm watchdog, drops, and driver tasks that panic. Every test asserts what
//! the simulated device is actually doing afterwards.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use momastage_can::{CanTransport, Frame, IdFilter, Runtime, TaskState, VirtualClock};
use momastage_piper::protocol::ArmStatus;
use momastage_piper::{
    ArmClient, ArmConfig, ArmError, ArmLimits, HaltCause, LimitPolicy, SafeOutcome,
};
use momastage_sim::{PiperFault, SimPiper, SimPiperConfig, SimTracer, SimTracerConfig};
use momastage_tracer::{BaseClient, BaseConfig};

/// A target far enough that the arm is still on its way after a few hundred ms.
const FAR: [f64; 6] = [1.5, 1.5, -1.5, 0.0, 0.0, 0.0];

fn max_diff(a: [f64; 6], b: [f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A transport that panics on receive once armed, so the driver task reading it panics
/// inside the runtime (the drivers' own decoders never panic).
#[derive(Debug)]
struct PanicOnRecv {
    inner: Arc<dyn CanTransport>,
    armed: Arc<AtomicBool>,
}

impl PanicOnRecv {
    fn wrap(inner: Arc<dyn CanTransport>) -> (Arc<dyn CanTransport>, Arc<AtomicBool>) {
        let armed = Arc::new(AtomicBool::new(false));
        let t = Self {
            inner,
            armed: Arc::clone(&armed),
        };
        (Arc::new(t), armed)
    }

    fn check(&self) {
        assert!(
            !self.armed.load(Ordering::Acquire),
            "injected receive panic"
        );
    }
}

impl CanTransport for PanicOnRecv {
    fn send(&self, frame: &Frame) -> momastage_can::Result<()> {
        self.inner.send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> momastage_can::Result<Option<Frame>> {
        self.check();
        self.inner.recv_timeout(timeout)
    }
    fn try_recv(&self) -> momastage_can::Result<Option<Frame>> {
        self.check();
        self.inner.try_recv()
    }
    fn set_filters(&self, filters: &[IdFilter]) -> momastage_can::Result<()> {
        self.inner.set_filters(filters)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
}

fn arm_on(rt: &Runtime, sim: &SimPiper, config: ArmConfig) -> ArmClient {
    let arm = ArmClient::start(rt, sim.transport(), config).unwrap();
    arm.bring_up().unwrap();
    rt.sleep(Duration::from_millis(20));
    arm
}

fn up_with(config: ArmConfig) -> (Runtime, SimPiper, ArmClient) {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let arm = arm_on(&rt, &sim, config);
    (rt, sim, arm)
}

fn strict() -> ArmConfig {
    ArmConfig {
        limits: ArmLimits {
            policy: LimitPolicy::Refuse,
            ..ArmLimits::default()
        },
        ..ArmConfig::default()
    }
}

/// The arm stands still at its target, and stays there for another `d`.
fn assert_still(rt: &Runtime, sim: &SimPiper, d: Duration) -> [f64; 6] {
    let t = sim.handle().truth();
    assert!(max_diff(t.joints, t.targets) < 1e-9, "moving: {t:?}");
    rt.sleep(d);
    let later = sim.handle().truth();
    assert_eq!(later.joints, t.joints, "the arm moved on");
    t.joints
}

#[test]
fn hold_on_a_fresh_arm_holds_the_measured_pose_mid_motion() {
    let (rt, sim, arm) = up_with(ArmConfig::default());
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    let measured = arm.state().joints;
    let now = rt.now();
    match arm.make_safe().unwrap() {
        SafeOutcome::Held {
            joints,
            measured_at,
        } => {
            assert!(max_diff(joints, measured) < 1e-12, "{joints:?}");
            assert!(now.saturating_sub(measured_at) <= Duration::from_millis(5));
        }
        other => panic!("{other:?}"),
    }
    rt.sleep(Duration::from_millis(100));
    let held = assert_still(&rt, &sim, Duration::from_millis(200));
    // Held where it was measured (one 5 ms step of motion at most), far from the target.
    assert!(max_diff(held, measured) < 0.01, "{held:?} vs {measured:?}");
    assert!(max_diff(held, FAR) > 1.0);
    assert_eq!(arm.halted(), None, "a hold does not halt");
}

#[test]
fn hold_on_a_silent_arm_halts_instead_of_commanding_a_stale_pose() {
    let (rt, sim, arm) = up_with(ArmConfig::default());
    let q1 = [0.3, 0.5, -0.5, 0.0, 0.2, 0.0];
    arm.move_joints(q1).unwrap();
    arm.wait_joints(q1, 1e-4, Duration::from_secs(3)).unwrap();
    sim.handle().inject(PiperFault::FeedbackLoss);
    rt.sleep(Duration::from_millis(300));
    // While nobody could see it, the arm was moved (by hand, by a leader): the last
    // reported pose q1 is stale and commanding it would move the arm back.
    let q2 = [-0.4, 0.8, -0.2, 0.1, 0.0, 0.3];
    sim.handle().set_joints(q2);
    let before = sim.handle().truth().commands;
    match arm.hold() {
        Err(ArmError::NoFeedback {
            cause: HaltCause::Stale { .. },
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    assert!(matches!(arm.halted(), Some(HaltCause::Stale { .. })));
    assert!(matches!(
        arm.move_joints(q1),
        Err(ArmError::NoFeedback { .. })
    ));
    rt.sleep(Duration::from_millis(100));
    let t = sim.handle().truth();
    assert_eq!(t.commands, before, "nothing was sent");
    assert_eq!(t.targets, q2, "the stale pose was not commanded");
    assert_still(&rt, &sim, Duration::from_millis(100));

    // Feedback back: the halt lifts and the arm can be commanded again.
    sim.handle().clear_faults();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(arm.halted(), None);
    arm.move_joints(q1).unwrap();
    arm.wait_joints(q1, 1e-3, Duration::from_secs(3)).unwrap();
}

#[test]
fn hold_on_an_arm_never_heard_from_sends_no_pose() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    // A first client brings the arm up (enabled, CAN command mode: it would execute a
    // joint command), then goes away.
    drop(arm_on(&rt, &sim, ArmConfig::default()));
    rt.sleep(Duration::from_millis(20));
    let pose = sim.handle().truth().targets;
    sim.handle().inject(PiperFault::FeedbackLoss);
    let arm = ArmClient::start(&rt, sim.transport(), ArmConfig::default()).unwrap();
    rt.sleep(Duration::from_millis(50));
    assert_eq!(arm.state().joints_at, None);
    let before = sim.handle().truth().commands;
    match arm.hold() {
        Err(ArmError::NoFeedback {
            cause: HaltCause::NeverHeard,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    rt.sleep(Duration::from_millis(50));
    let t = sim.handle().truth();
    assert_eq!(
        t.commands, before,
        "nothing was sent, least of all all-zero joints"
    );
    assert_eq!(t.targets, pose);
    assert_ne!(t.targets, [0.0; 6]);
}

#[test]
fn halting_a_never_heard_arm_sends_the_emergency_stop_when_configured() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    sim.handle().inject(PiperFault::FeedbackLoss);
    let arm = ArmClient::start(
        &rt,
        sim.transport(),
        ArmConfig {
            estop_on_silence: true,
            ..ArmConfig::default()
        },
    )
    .unwrap();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(
        arm.make_safe().unwrap(),
        SafeOutcome::Halted {
            cause: HaltCause::NeverHeard,
            estop_sent: true
        }
    );
    rt.sleep(Duration::from_millis(10));
    let t = sim.handle().truth();
    assert_eq!(t.commands, 1, "only the e-stop");
    assert_eq!(t.arm_status, ArmStatus::EmergencyStop);
}

#[test]
fn hold_at_and_past_a_joint_limit_under_refuse_is_accepted() {
    let (rt, sim, arm) = up_with(strict());
    let l = ArmLimits::default();
    // J1 a little past its maximum, J2 and J3 a hair past home (J2 min and J3 max are the
    // ends that sit on home), J4 exactly at its minimum.
    let measured = [
        l.joint_max[0] + 0.002,
        -2e-4,
        2e-4,
        l.joint_min[3],
        0.0,
        0.0,
    ];
    sim.handle().set_joints(measured);
    rt.sleep(Duration::from_millis(20));
    let held = arm.hold().unwrap();
    assert_eq!(held[0], l.joint_max[0], "clamped into the limit");
    assert!(max_diff(held, measured) < 0.0021, "{held:?}");
    rt.sleep(Duration::from_millis(100));
    let t = sim.handle().truth();
    assert!(max_diff(t.targets, held) < 1e-4, "{t:?}");
    assert_eq!(
        t.arm_status,
        ArmStatus::Normal,
        "the firmware accepted the hold"
    );
    assert_still(&rt, &sim, Duration::from_millis(100));
}

#[test]
fn home_passes_the_default_limits_under_refuse() {
    let (_rt, _sim, arm) = up_with(strict());
    let home = [0.0; 6];
    assert_eq!(arm.move_joints(home).unwrap(), home);
    arm.wait_joints(home, 1e-4, Duration::from_secs(3)).unwrap();
    assert!(arm.hold().is_ok());
}

#[test]
fn the_watchdog_holds_a_silent_arm_where_it_was_last_seen() {
    let (rt, sim, arm) = up_with(ArmConfig::default());
    let stream = arm.start_joint_stream(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    let last_seen = sim.handle().truth().joints;
    sim.handle().inject(PiperFault::FeedbackLoss);
    rt.sleep(Duration::from_millis(300));
    assert!(matches!(arm.halted(), Some(HaltCause::Stale { .. })));
    assert!(!stream.is_running() && stream.was_halted());
    let held = assert_still(&rt, &sim, Duration::from_millis(200));
    assert!(
        max_diff(held, last_seen) < 0.01,
        "{held:?} vs {last_seen:?}"
    );
    assert!(
        max_diff(held, FAR) > 1.0,
        "the arm did not go on to its target"
    );
    assert_eq!(
        sim.handle().truth().arm_status,
        ArmStatus::Normal,
        "no e-stop by default"
    );
    assert!(matches!(
        arm.move_joints(FAR),
        Err(ArmError::NoFeedback { .. })
    ));
}

#[test]
fn the_watchdog_sends_the_emergency_stop_when_configured() {
    let (rt, sim, arm) = up_with(ArmConfig {
        estop_on_silence: true,
        ..ArmConfig::default()
    });
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    sim.handle().inject(PiperFault::FeedbackLoss);
    rt.sleep(Duration::from_millis(200));
    let t = sim.handle().truth();
    assert_eq!(t.arm_status, ArmStatus::EmergencyStop);
    let held = assert_still(&rt, &sim, Duration::from_millis(200));
    assert!(max_diff(held, FAR) > 1.0);
}

#[test]
fn dropping_the_client_holds_the_arm() {
    let (rt, sim, arm) = up_with(ArmConfig::default());
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    let seen = arm.state().joints;
    drop(arm);
    rt.sleep(Duration::from_millis(100));
    let held = assert_still(&rt, &sim, Duration::from_millis(300));
    assert!(max_diff(held, seen) < 0.01, "{held:?} vs {seen:?}");
    assert!(max_diff(held, FAR) > 1.0);
}

#[test]
fn a_panicking_arm_receive_task_holds_the_arm_and_reports_it() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let (bus, armed) = PanicOnRecv::wrap(sim.transport());
    let arm = ArmClient::start(&rt, bus, ArmConfig::default()).unwrap();
    arm.bring_up().unwrap();
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    let seen = arm.state().joints;
    armed.store(true, Ordering::Release);
    rt.sleep(Duration::from_millis(20));
    match arm.receive_task() {
        TaskState::Panicked { message } => assert!(message.contains("injected"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(arm.halted(), Some(HaltCause::ReceiveTaskEnded));
    assert!(matches!(
        arm.move_joints(FAR),
        Err(ArmError::NoFeedback { .. })
    ));
    rt.sleep(Duration::from_millis(100));
    let held = assert_still(&rt, &sim, Duration::from_millis(200));
    assert!(max_diff(held, seen) < 0.02, "{held:?} vs {seen:?}");
    assert!(max_diff(held, FAR) > 1.0);
}

#[test]
fn a_panicking_base_task_still_stops_the_base() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
    let (bus, armed) = PanicOnRecv::wrap(sim.transport());
    let base = BaseClient::start(&rt, bus, BaseConfig::default()).unwrap();
    base.wait_ready(Duration::from_millis(200)).unwrap();
    for _ in 0..50 {
        base.set_velocity(0.4, 0.0).unwrap();
        rt.sleep(Duration::from_millis(20));
    }
    assert!(sim.handle().truth().linear > 0.3);
    armed.store(true, Ordering::Release);
    // The caller keeps asking for motion: only the stop hook can have stopped the base
    // (the simulated firmware brakes at 2 m/s², so 0.4 m/s takes 200 ms).
    for _ in 0..20 {
        base.set_velocity(0.4, 0.0).unwrap();
        rt.sleep(Duration::from_millis(20));
    }
    assert!(matches!(base.task_state(), TaskState::Panicked { .. }));
    let t = sim.handle().truth();
    assert_eq!(t.target, (0.0, 0.0));
    assert_eq!(t.linear, 0.0);
}
