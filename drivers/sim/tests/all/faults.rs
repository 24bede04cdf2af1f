//! The drivers over a faulty link: a [`FaultLayer`] on the host's endpoint of each simulated
//! device, so outbound faults hit the commands and inbound faults the feedback (or the
//! device's own layer, `sim.link()`, where outbound is the feedback). Every test
//! states what the driver detects, how long that takes on the virtual clock, and that the
//! simulated device ends stopped within a stated bound. The README's safety section
//! tabulates the bounds measured here.

use std::sync::Arc;
use std::time::Duration;

use momastage_can::{FaultControl, FaultLayer, LinkFaults, Runtime, VirtualClock};
use momastage_piper::{ArmClient, ArmConfig, ArmError, HaltCause, Health};
use momastage_sim::{SimPiper, SimPiperConfig, SimTracer, SimTracerConfig, TracerFault};
use momastage_tracer::{BaseClient, BaseConfig, StopReason};

const MS: Duration = Duration::from_millis(1);

/// Step the virtual clock 1 ms at a time until `done`; the time it took. Fails the test if
/// `limit` passes first.
fn time_until(
    rt: &Runtime,
    limit: Duration,
    what: &str,
    mut done: impl FnMut() -> bool,
) -> Duration {
    let start = rt.now();
    while !done() {
        assert!(rt.now() - start <= limit, "{what}: not within {limit:?}");
        rt.sleep(MS);
    }
    let took = rt.now() - start;
    // Shown with --nocapture: the measured bounds the README tabulates.
    eprintln!("{what}: {took:?}");
    took
}

fn base_over_faults(seed: u64) -> (Runtime, SimTracer, BaseClient, FaultControl) {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
    let layer = FaultLayer::new(sim.transport(), rt.clock(), seed);
    let faults = layer.control();
    let base = BaseClient::start(&rt, Arc::new(layer), BaseConfig::default()).unwrap();
    base.wait_ready(Duration::from_millis(200)).unwrap();
    (rt, sim, base, faults)
}

fn drive(rt: &Runtime, base: &BaseClient, v: f64, d: Duration) {
    for _ in 0..d.as_millis() / 20 {
        base.set_velocity(v, 0.0).unwrap();
        rt.sleep(Duration::from_millis(20));
    }
}

/// The base's true velocities are zero.
fn base_still(sim: &SimTracer) -> bool {
    let t = sim.handle().truth();
    t.linear == 0.0 && t.angular == 0.0
}

fn arm_over_faults(seed: u64) -> (Runtime, SimPiper, ArmClient, FaultControl) {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let layer = FaultLayer::new(sim.transport(), rt.clock(), seed);
    let faults = layer.control();
    let arm = ArmClient::start(&rt, Arc::new(layer), ArmConfig::default()).unwrap();
    arm.bring_up().unwrap();
    rt.sleep(Duration::from_millis(20));
    (rt, sim, arm, faults)
}

/// A target far enough that the arm is still on its way after a few hundred ms.
const FAR: [f64; 6] = [1.5, 1.5, -1.5, 0.0, 0.0, 0.0];

/// The simulated arm's joints no longer move (compared over 50 ms).
fn arm_still(rt: &Runtime, sim: &SimPiper) -> bool {
    let a = sim.handle().truth().joints;
    rt.sleep(Duration::from_millis(50));
    a == sim.handle().truth().joints
}

#[test]
fn base_rides_out_1_and_10_percent_loss_both_ways_and_stops_on_request() {
    for p in [0.01, 0.1] {
        let (rt, sim, base, faults) = base_over_faults(11);
        faults.set_outbound(LinkFaults::loss(p));
        faults.set_inbound(LinkFaults::loss(p));
        drive(&rt, &base, 0.4, Duration::from_secs(3));
        let s = base.state();
        assert_eq!(s.last_stop, None, "p = {p}: no false stop");
        assert!((sim.handle().truth().linear - 0.4).abs() < 1e-9, "p = {p}");
        let st = faults.stats();
        assert!(st.inbound.lost > 0 && st.outbound.lost > 0, "{st:?}");
        base.stop().unwrap();
        // 0.4 m/s at the firmware's 2 m/s² is 200 ms; lost zero frames are resent every 20 ms.
        let t = time_until(&rt, Duration::from_millis(300), "base stopped", || {
            base_still(&sim)
        });
        assert!(t >= Duration::from_millis(190), "p = {p}: {t:?}");
    }
}

#[test]
fn base_with_all_feedback_lost_is_stopped_by_the_client() {
    let (rt, sim, base, faults) = base_over_faults(1);
    drive(&rt, &base, 0.4, Duration::from_secs(1));
    faults.set_inbound(LinkFaults::SILENT);
    let detect = time_until(&rt, Duration::from_millis(240), "BaseSilent", || {
        base.set_velocity(0.4, 0.0).unwrap();
        base.state().last_stop == Some(StopReason::BaseSilent)
    });
    // feedback_timeout 200 ms, checked every 20 ms tick.
    assert!(detect >= Duration::from_millis(200), "{detect:?}");
    assert!(!base.is_fresh());
    let stopped = time_until(&rt, Duration::from_millis(220), "base stopped", || {
        base_still(&sim)
    });
    assert!(detect + stopped <= Duration::from_millis(460));
}

#[test]
fn base_with_all_commands_lost_is_stopped_by_its_own_timeout() {
    let (rt, sim, base, faults) = base_over_faults(2);
    drive(&rt, &base, 0.4, Duration::from_secs(1));
    faults.set_outbound(LinkFaults::SILENT);
    // The client cannot tell: sends succeed and feedback keeps coming. The base's 500 ms
    // receive timeout stops it, and the client sees that in the reported velocity.
    let t = time_until(
        &rt,
        Duration::from_millis(760),
        "reported twist zero",
        || {
            base.set_velocity(0.4, 0.0).unwrap();
            base_still(&sim) && base.state().twist.linear == 0.0
        },
    );
    assert!(t >= Duration::from_millis(500), "{t:?}");
    assert_eq!(sim.handle().truth().timeouts, 1);
    assert_eq!(base.state().last_stop, None, "no error reaches the client");
}

#[test]
fn base_with_delayed_and_reordered_feedback_keeps_its_odometry() {
    let (rt, sim, base, faults) = base_over_faults(3);
    faults.set_inbound(LinkFaults {
        delay: Duration::from_millis(30),
        reorder: 0.2,
        reorder_hold: Duration::from_millis(25),
        ..LinkFaults::NONE
    });
    drive(&rt, &base, 0.4, Duration::from_secs(2));
    // A delay is not an error: the client still drives, and its odometry lags the truth by
    // the distance covered in the delay (0.4 m/s × 30 ms = 12 mm, less one 20 ms tick).
    assert_eq!(base.state().last_stop, None);
    let lag = sim.handle().true_pose().x - base.pose().x;
    assert!(lag > 0.004 && lag < 0.03, "lag {lag} m");
    assert!(faults.stats().inbound.reordered > 0);
    base.stop().unwrap();
    time_until(&rt, Duration::from_millis(300), "base stopped", || {
        base_still(&sim)
    });
    rt.sleep(Duration::from_millis(100));
    // Cumulative wheel counters make out-of-order frames harmless once the last one is in.
    let (est, truth) = (base.pose(), sim.handle().true_pose());
    assert!((est.x - truth.x).abs() < 0.01, "{est:?} vs {truth:?}");
}

#[test]
fn base_drops_corrupted_feedback_without_panicking_and_still_stops() {
    let (rt, sim, base, faults) = base_over_faults(4);
    faults.set_inbound(LinkFaults {
        bit_flip: 0.1,
        wrong_length: 0.1,
        ..LinkFaults::NONE
    });
    drive(&rt, &base, 0.4, Duration::from_secs(2));
    let st = faults.stats().inbound;
    assert!(st.flipped > 0 && st.shortened > 0, "{st:?}");
    // Short frames are refused by the decoders and counted. V2 frames carry no checksum, so
    // a flipped bit decodes as a wrong value; one in the status byte reads as a fault and
    // stops the base, which errs on the safe side.
    assert!(base.state().dropped > 0);
    base.stop().unwrap();
    time_until(&rt, Duration::from_millis(300), "base stopped", || {
        base_still(&sim)
    });
}

#[test]
fn base_bus_off_fails_sends_and_the_base_times_out() {
    let (rt, sim, base, faults) = base_over_faults(5);
    drive(&rt, &base, 0.4, Duration::from_secs(1));
    faults.set_bus_off(true);
    let detect = time_until(&rt, Duration::from_millis(20), "TransportError", || {
        base.state().last_stop == Some(StopReason::TransportError)
    });
    assert!(base.stop().is_err(), "an immediate stop fails too");
    assert!(
        base.set_velocity(0.4, 0.0).is_ok(),
        "targets are accepted; the stream fails"
    );
    // Nothing reaches the base: its 500 ms receive timeout and 200 ms of braking stop it.
    let stopped = time_until(&rt, Duration::from_millis(740), "base stopped", || {
        base_still(&sim)
    });
    assert!(detect + stopped <= Duration::from_millis(740));
    assert_eq!(sim.handle().truth().timeouts, 1);
    faults.set_bus_off(false);
    base.wait_ready(Duration::from_millis(100)).unwrap();
}

#[test]
fn base_reporting_a_fault_is_stopped() {
    let (rt, sim, base, _faults) = base_over_faults(6);
    drive(&rt, &base, 0.4, Duration::from_secs(1));
    sim.handle().inject(TracerFault::EmergencyStop);
    let detect = time_until(&rt, Duration::from_millis(40), "BaseFault", || {
        base.state().last_stop == Some(StopReason::BaseFault)
    });
    assert_eq!(base.state().target.linear, 0.0);
    time_until(&rt, Duration::from_millis(220), "base stopped", || {
        base_still(&sim)
    });
    assert!(detect <= Duration::from_millis(40));

    // A latched protection shows only as error bits (vehicle state normal): the client
    // reports them, and the base itself refuses motion until 0x441.
    sim.handle().clear(TracerFault::EmergencyStop);
    base.clear_faults().unwrap();
    drive(&rt, &base, 0.4, Duration::from_secs(1));
    sim.handle().inject(TracerFault::MotorOverTemperature);
    let bits = time_until(&rt, Duration::from_millis(40), "error bits", || {
        base.state()
            .system
            .is_some_and(|s| s.errors.0 & 0x0100 != 0)
    });
    assert!(bits <= Duration::from_millis(40));
    time_until(&rt, Duration::from_millis(220), "base stopped", || {
        base.set_velocity(0.4, 0.0).unwrap();
        base_still(&sim)
    });
}

#[test]
fn arm_rides_out_1_and_10_percent_feedback_loss() {
    for p in [0.01, 0.1] {
        let (_rt, _sim, arm, faults) = arm_over_faults(21);
        faults.set_inbound(LinkFaults::loss(p));
        let q = [0.3, 0.5, -0.5, 0.0, 0.2, 0.0];
        arm.move_joints(q).unwrap();
        arm.wait_joints(q, 1e-3, Duration::from_secs(3)).unwrap();
        assert_eq!(arm.halted(), None, "p = {p}");
        assert_eq!(arm.health(), Health::Fresh);
        assert!(faults.stats().inbound.lost > 0);
    }
}

#[test]
fn arm_joint_stream_rides_out_10_percent_command_loss() {
    let (rt, sim, arm, faults) = arm_over_faults(25);
    faults.set_outbound(LinkFaults::loss(0.1));
    let q = [0.3, 0.5, -0.5, 0.0, 0.2, 0.0];
    // A stream resends the whole target every period, so a lost frame costs one period.
    let stream = arm.start_joint_stream(q).unwrap();
    arm.wait_joints(q, 1e-3, Duration::from_secs(3)).unwrap();
    assert!(faults.stats().outbound.lost > 0);
    assert_eq!(arm.halted(), None);
    drop(stream);
    assert!(arm_still(&rt, &sim));
}

#[test]
fn arm_single_shot_move_with_its_commands_lost_times_out_in_the_wait() {
    let (rt, sim, arm, faults) = arm_over_faults(26);
    let before = sim.handle().truth().joints;
    faults.set_outbound(LinkFaults::SILENT);
    // A one-off move is sent once: lost, nothing tells the sender but the wait.
    arm.move_joints(FAR).unwrap();
    let waited = rt.now();
    assert!(matches!(
        arm.wait_joints(FAR, 1e-3, Duration::from_millis(500)),
        Err(ArmError::Timeout { .. })
    ));
    assert!(rt.now() - waited <= Duration::from_millis(520));
    assert_eq!(sim.handle().truth().joints, before, "the arm never moved");
    assert!(arm_still(&rt, &sim));
}

#[test]
fn arm_gone_silent_mid_motion_is_held_by_the_watchdog() {
    let (rt, sim, arm, _faults) = arm_over_faults(22);
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    // The device's own link: the arm stops sending and still hears commands.
    sim.link().set_outbound(LinkFaults::SILENT);
    let detect = time_until(&rt, Duration::from_millis(130), "halt", || {
        arm.halted().is_some()
    });
    // feedback_timeout 100 ms, checked every 10 ms, plus up to one 5 ms device tick.
    assert!(detect >= Duration::from_millis(100), "{detect:?}");
    assert!(matches!(arm.halted(), Some(HaltCause::Stale { .. })));
    assert!(matches!(
        arm.move_joints(FAR),
        Err(ArmError::NoFeedback { .. })
    ));
    // The watchdog held the last measured pose: the arm goes back to it (it moved on for the
    // 100 ms of silence) and stops there, short of the target.
    let held = sim.handle().truth().targets;
    assert!((held[0] - FAR[0]).abs() > 0.5, "{held:?}");
    let settle = time_until(&rt, Duration::from_millis(300), "arm at the hold", || {
        let t = sim.handle().truth();
        t.joints == t.targets
    });
    assert!(detect + settle <= Duration::from_millis(420), "{settle:?}");
    assert!(arm_still(&rt, &sim));
    assert_eq!(sim.handle().truth().targets, held);
}

#[test]
fn arm_corrupted_feedback_is_dropped_and_counted() {
    let (rt, _sim, arm, faults) = arm_over_faults(23);
    faults.set_inbound(LinkFaults {
        wrong_length: 0.05,
        ..LinkFaults::NONE
    });
    rt.sleep(Duration::from_millis(500));
    assert!(faults.stats().inbound.shortened > 0);
    assert!(arm.state().dropped > 0);
    assert_eq!(arm.health(), Health::Fresh);
}

#[test]
fn arm_bus_off_mid_motion_fails_commands_and_the_arm_ends_its_motion() {
    let (rt, sim, arm, faults) = arm_over_faults(24);
    arm.move_joints(FAR).unwrap();
    rt.sleep(Duration::from_millis(100));
    faults.set_bus_off(true);
    assert!(matches!(
        arm.move_joints(FAR),
        Err(ArmError::Transport { .. })
    ));
    let detect = time_until(&rt, Duration::from_millis(120), "halt", || {
        arm.halted().is_some()
    });
    assert!(detect >= Duration::from_millis(90), "{detect:?}");
    // Nothing can reach the arm: it finishes its last commanded motion and stands there.
    time_until(&rt, Duration::from_secs(10), "arm at target", || {
        let t = sim.handle().truth();
        t.joints == t.targets
    });
    assert!(arm_still(&rt, &sim));
}

#[test]
fn device_link_faults_repeat_exactly_for_a_seed() {
    let run = |seed| {
        let rt = Runtime::virtual_time(VirtualClock::new());
        let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
        sim.link().reseed(seed);
        sim.link().set_outbound(LinkFaults {
            loss: 0.1,
            wrong_length: 0.05,
            ..LinkFaults::NONE
        });
        let base = BaseClient::start(&rt, sim.transport(), BaseConfig::default()).unwrap();
        base.wait_ready(Duration::from_millis(500)).unwrap();
        drive(&rt, &base, 0.4, Duration::from_secs(2));
        (sim.link().stats(), base.state().dropped, base.pose())
    };
    let (stats, dropped, pose) = run(9);
    assert!(stats.outbound.lost > 0 && dropped > 0, "{stats:?}");
    assert_eq!(run(9), (stats, dropped, pose));
    assert_ne!(run(10).0, stats);
}
