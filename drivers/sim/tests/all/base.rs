use std::time::Duration;

use momastage_can::{CanTransport, Frame, Runtime, VirtualClock};
use momastage_sim::{SimTracer, SimTracerConfig, TracerFault};
use momastage_tracer::{BaseClient, BaseConfig, BaseError, BaseLimits, LimitPolicy, StopReason};

fn setup(config: BaseConfig) -> (Runtime, SimTracer, BaseClient) {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
    let base = BaseClient::start(&rt, sim.transport(), config).unwrap();
    base.wait_ready(Duration::from_millis(200)).unwrap();
    (rt, sim, base)
}

fn drive(rt: &Runtime, base: &BaseClient, v: f64, w: f64, d: Duration) {
    let steps = d.as_millis() / 20;
    for _ in 0..steps {
        base.set_velocity(v, w).unwrap();
        rt.sleep(Duration::from_millis(20));
    }
}

#[test]
fn enters_command_mode_and_streams_at_50_hz() {
    let (rt, sim, base) = setup(BaseConfig::default());
    assert!(sim.handle().truth().command_mode);
    let before = base.state().commands_sent;
    rt.sleep(Duration::from_secs(1));
    assert_eq!(base.state().commands_sent - before, 50);
}

#[test]
fn stream_keeps_its_deadlines_on_a_virtual_clock() {
    let (rt, _sim, base) = setup(BaseConfig::default());
    assert_eq!(base.scheduling(), Some(&momastage_can::Scheduling::Normal));
    rt.sleep(Duration::from_secs(2));
    assert_eq!(base.state().missed_periods, 0);
}

#[test]
fn stream_in_real_time_runs_and_stops_when_its_priority_is_refused() {
    let rt = Runtime::real_time();
    let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
    let base = BaseClient::start(
        &rt,
        sim.transport(),
        BaseConfig {
            stream_timing: momastage_can::TickTiming::SENDER.with_realtime(0),
            ..BaseConfig::default()
        },
    )
    .unwrap();
    assert!(matches!(
        base.scheduling(),
        Some(momastage_can::Scheduling::Fallback { priority: 0, .. })
    ));
    base.wait_ready(Duration::from_secs(20)).unwrap();
    // Keep commanding (the caller's heartbeat) until the stream has sent a few commands and
    // the base has taken a forward target.
    crate::wait_until(
        "five commands sent and the base moving",
        || base.state().commands_sent >= 5 && sim.handle().truth().target.0 > 0.0,
        || {
            base.set_velocity(0.3, 0.0).unwrap();
        },
    );
    drop(base);
    crate::wait_until(
        "the base stopped after the client was dropped",
        || sim.handle().truth().target == (0.0, 0.0),
        || {},
    );
}

#[test]
fn ramps_within_the_acceleration_limit() {
    let (rt, _sim, base) = setup(BaseConfig::default());
    let mut last = 0.0;
    for _ in 0..40 {
        base.set_velocity(0.8, 0.0).unwrap();
        rt.sleep(Duration::from_millis(20));
        let v = base.state().commanded.linear;
        assert!(v - last <= 0.5 * 0.02 + 1e-9, "step {} too big", v - last);
        last = v;
    }
    assert!((last - 0.4).abs() < 0.02, "{last}");
}

#[test]
fn stops_when_the_caller_goes_quiet() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.3, 0.0, Duration::from_secs(1));
    assert!(sim.handle().truth().linear > 0.25);
    rt.sleep(Duration::from_millis(400));
    assert_eq!(base.state().last_stop, Some(StopReason::CallerQuiet));
    rt.sleep(Duration::from_millis(200));
    assert_eq!(sim.handle().truth().linear, 0.0);
}

#[test]
fn stops_when_dropped() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.3, 0.2, Duration::from_secs(1));
    drop(base);
    rt.sleep(Duration::from_millis(300));
    let t = sim.handle().truth();
    assert_eq!((t.linear, t.angular), (0.0, 0.0));
    assert_eq!(t.target, (0.0, 0.0));
    assert_eq!(
        t.timeouts, 0,
        "stopped by the driver, not by the firmware timeout"
    );
}

#[test]
fn explicit_stop_is_immediate() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.3, 0.0, Duration::from_secs(1));
    base.stop().unwrap();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(sim.handle().truth().target, (0.0, 0.0));
}

#[test]
fn firmware_timeout_stops_a_base_nobody_commands() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimTracer::start(&rt, SimTracerConfig::default()).unwrap();
    let raw = sim.transport();
    raw.send(&Frame::standard8(0x421, [1, 0, 0, 0, 0, 0, 0, 0]))
        .unwrap();
    raw.send(&Frame::standard8(0x111, [0x01, 0xF4, 0, 0, 0, 0, 0, 0]))
        .unwrap();
    rt.sleep(Duration::from_millis(400));
    assert!(sim.handle().truth().linear > 0.4);
    rt.sleep(Duration::from_millis(400));
    let t = sim.handle().truth();
    assert_eq!(t.timeouts, 1);
    assert!(t.linear < 0.4);
    rt.sleep(Duration::from_millis(500));
    assert_eq!(sim.handle().truth().linear, 0.0);
}

#[test]
fn odometry_follows_the_true_pose() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.4, 0.3, Duration::from_secs(4));
    base.stop().unwrap();
    rt.sleep(Duration::from_millis(200));
    let est = base.pose();
    let truth = sim.handle().true_pose();
    assert!(truth.x > 0.5);
    assert!((est.x - truth.x).abs() < 0.01, "{est:?} vs {truth:?}");
    assert!((est.y - truth.y).abs() < 0.01, "{est:?} vs {truth:?}");
    assert!(
        (est.theta - truth.theta).abs() < 0.01,
        "{est:?} vs {truth:?}"
    );
}

#[test]
fn latched_fault_blocks_motion_until_cleared() {
    let (rt, sim, base) = setup(BaseConfig::default());
    sim.handle().inject(TracerFault::MotorOverTemperature);
    rt.sleep(Duration::from_millis(40));
    sim.handle().clear_faults();
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(500));
    assert_eq!(sim.handle().truth().linear, 0.0);
    assert!(base.state().system.unwrap().errors.any());
    base.clear_faults().unwrap();
    drive(&rt, &base, 0.3, 0.0, Duration::from_secs(1));
    assert!(sim.handle().truth().linear > 0.25);
}

#[test]
fn base_emergency_stop_forces_a_stop() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(500));
    sim.handle().inject(TracerFault::EmergencyStop);
    rt.sleep(Duration::from_millis(60));
    assert_eq!(base.state().last_stop, Some(StopReason::BaseFault));
    assert_eq!(base.state().target.linear, 0.0);
}

#[test]
fn a_silent_base_is_stopped() {
    let (rt, sim, base) = setup(BaseConfig::default());
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(500));
    sim.handle().inject(TracerFault::CommLoss);
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(400));
    assert_eq!(base.state().last_stop, Some(StopReason::BaseSilent));
    assert!(!base.is_fresh());
}

#[test]
fn velocity_limits_clamp_or_refuse() {
    let (_rt, _sim, base) = setup(BaseConfig::default());
    let t = base.set_velocity(5.0, -5.0).unwrap();
    assert_eq!((t.linear, t.angular), (0.8, -1.0));
    let (_rt2, _sim2, strict) = setup(BaseConfig {
        limits: BaseLimits {
            policy: LimitPolicy::Refuse,
            ..BaseLimits::default()
        },
        ..BaseConfig::default()
    });
    assert!(matches!(
        strict.set_velocity(5.0, 0.0),
        Err(BaseError::Limit { .. })
    ));
    assert!(matches!(
        strict.set_velocity(f64::NAN, 0.0),
        Err(BaseError::Limit { .. })
    ));
    assert_eq!(strict.state().target.linear, 0.0);
}

#[test]
fn lights_follow_the_host_and_are_reported_back_with_their_age() {
    use momastage_tracer::protocol::{Light, LightMode};
    let (rt, sim, base) = setup(BaseConfig::default());
    // Until the host takes them, the base lights its own front light and says so on 0x231.
    let own = base.state().light.unwrap();
    assert!(!own.host_control);
    for (i, mode) in LightMode::ALL.into_iter().enumerate() {
        let sent = base.set_lights(mode, 60).unwrap();
        assert_eq!(usize::from(sent.count), i, "rolling count");
        rt.sleep(Duration::from_millis(40));
        let seen = sim.handle().truth().light;
        assert_eq!((seen.host_control, seen.front_mode), (true, mode));
        let reported = base.state().light.unwrap();
        assert_eq!((reported.front_mode, reported.front_brightness), (mode, 60));
        // 0x231 streams every 20 ms, so the reading is never older than one period.
        assert!(base.state().light_age(rt.now()).unwrap() <= Duration::from_millis(20));
    }
    assert!(matches!(
        base.set_lights(LightMode::Custom, 101),
        Err(BaseError::Protocol { .. })
    ));
    base.release_lights().unwrap();
    rt.sleep(Duration::from_millis(40));
    let back: Light = base.state().light.unwrap();
    assert_eq!(
        (back.host_control, back.front_mode),
        (false, own.front_mode)
    );
}

#[test]
fn each_fault_clear_code_clears_what_it_names() {
    use momastage_tracer::protocol::FaultClearTarget;
    let (rt, sim, base) = setup(BaseConfig::default());
    let latch_both = || {
        for motor in [1, 2] {
            sim.handle()
                .inject(TracerFault::MotorOverTemperatureOn { motor });
        }
        rt.sleep(Duration::from_millis(40));
        for motor in [1, 2] {
            sim.handle()
                .clear(TracerFault::MotorOverTemperatureOn { motor });
        }
        assert_eq!(sim.handle().truth().latched, [true, true]);
    };
    latch_both();
    base.clear_fault(FaultClearTarget::Motor1).unwrap();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(sim.handle().truth().latched, [false, true]);
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(300));
    assert_eq!(sim.handle().truth().linear, 0.0, "motor 2 still latched");
    base.clear_fault(FaultClearTarget::Motor2).unwrap();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(sim.handle().truth().latched, [false, false]);
    drive(&rt, &base, 0.3, 0.0, Duration::from_millis(600));
    assert!(sim.handle().truth().linear > 0.25);
    base.stop().unwrap();

    latch_both();
    base.clear_fault(FaultClearTarget::All).unwrap();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(sim.handle().truth().latched, [false, false]);
    assert_eq!(sim.handle().truth().fault_clears, [1, 1, 1]);
}

#[test]
fn both_motors_report_driver_feedback_with_its_age() {
    let (rt, sim, base) = setup(BaseConfig::default());
    sim.handle()
        .inject(TracerFault::MotorOverTemperatureOn { motor: 2 });
    drive(&rt, &base, 0.0, 0.5, Duration::from_millis(400));
    let s = base.state();
    let now = rt.now();
    for motor in [1u8, 2] {
        let i = usize::from(motor - 1);
        assert_eq!(s.motors_high[i].unwrap().motor, motor);
        assert_eq!(s.motors_low[i].unwrap().motor, motor);
        let (high, low) = s.motor_ages(motor, now);
        assert!(high.unwrap() <= Duration::from_millis(20), "{high:?}");
        // 0x261/0x262 come every 100 ms.
        assert!(low.unwrap() <= Duration::from_millis(100), "{low:?}");
    }
    // Motor 2's low-speed status carries its over-temperature bit (bit 1), motor 1's not.
    assert_eq!(s.motors_low[0].unwrap().status & 0x02, 0);
    assert_eq!(s.motors_low[1].unwrap().status & 0x02, 0x02);
    assert_eq!(s.motor_ages(3, now), (None, None));
}
