use std::time::Duration;

use momastage_can::{CanTransport, Runtime, VirtualClock};
use momastage_piper::protocol::{ArmStatus, CtrlMode, JointMit, ParamQuery};
use momastage_piper::{ArmClient, ArmConfig, ArmError, ArmRole, HOME_MARGIN, Health, LimitPolicy};
use momastage_sim::{PiperFault, SimPiper, SimPiperConfig};

fn setup(config: ArmConfig) -> (Runtime, SimPiper, ArmClient) {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let arm = ArmClient::start(&rt, sim.transport(), config).unwrap();
    (rt, sim, arm)
}

fn up() -> (Runtime, SimPiper, ArmClient) {
    let (rt, sim, arm) = setup(ArmConfig::default());
    arm.bring_up().unwrap();
    rt.sleep(Duration::from_millis(20));
    (rt, sim, arm)
}

#[test]
fn bring_up_enables_every_joint_then_enters_can_mode() {
    let (_rt, sim, arm) = up();
    let t = sim.handle().truth();
    assert_eq!(t.enabled, [true; 6]);
    assert_eq!(t.ctrl_mode, CtrlMode::CanCommand);
    let st = arm.state();
    assert_eq!(st.status.unwrap().ctrl_mode, CtrlMode::CanCommand);
    assert!(st.motors.iter().all(|m| m.status.enabled()));
    assert_eq!(arm.health(), Health::Fresh);
    assert_eq!(st.dropped, 0);
}

#[test]
fn bring_up_names_the_joint_that_stays_disabled() {
    let (_rt, sim, arm) = setup(ArmConfig {
        enable_timeout: Duration::from_millis(300),
        ..ArmConfig::default()
    });
    sim.handle()
        .inject(PiperFault::MotorNotEnabled { joint: 3 });
    match arm.bring_up() {
        Err(ArmError::NotEnabled { missing, .. }) => assert_eq!(missing, vec![3]),
        other => panic!("{other:?}"),
    }
}

#[test]
fn joint_motion_reaches_target_and_state_follows() {
    let (_rt, sim, arm) = up();
    let q = [0.5, 1.0, -1.0, 0.3, -0.2, 0.1];
    assert_eq!(arm.move_joints(q).unwrap(), q);
    arm.wait_joints(q, 1e-4, Duration::from_secs(5)).unwrap();
    _rt.sleep(Duration::from_millis(50));
    let truth = sim.handle().truth();
    for (a, b) in truth.joints.iter().zip(q) {
        assert!((a - b).abs() < 1e-4, "{:?} vs {q:?}", truth.joints);
    }
    let st = arm.state();
    assert!(st.end_pose.x.abs() > 0.0);
    assert!(st.motors.iter().all(|m| m.voltage > 20.0));
}

#[test]
fn joint_limits_clamp_or_refuse() {
    let (_rt, sim, arm) = up();
    // J3 must be ≤ 1° (0 plus the home margin): clamped to it by default.
    let sent = arm.move_joints([0.0, 0.5, 0.4, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(sent[2], HOME_MARGIN);

    let (rt, sim2, strict) = setup(ArmConfig {
        limits: momastage_piper::ArmLimits {
            policy: LimitPolicy::Refuse,
            ..Default::default()
        },
        ..ArmConfig::default()
    });
    strict.bring_up().unwrap();
    rt.sleep(Duration::from_millis(10));
    let before = sim2.handle().truth().commands;
    let err = strict
        .move_joints([0.0, 0.5, 0.4, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(matches!(err, ArmError::Limit { .. }), "{err}");
    assert!(strict.move_joints([f64::NAN; 6]).is_err());
    rt.sleep(Duration::from_millis(10));
    assert_eq!(sim2.handle().truth().commands, before, "nothing was sent");
    // Gripper limits.
    assert!(strict.gripper(0.2, 1.0).is_err());
    assert!(strict.gripper(0.05, 9.0).is_err());
    assert_eq!(arm.gripper(0.2, 9.0).unwrap(), (0.07, 5.0));
    drop(sim);
}

#[test]
fn gripper_on_an_object_reads_wider_and_with_effort() {
    let (_rt, sim, arm) = up();
    arm.gripper(0.07, 1.0).unwrap();
    let open = arm.wait_gripper_settled(Duration::from_secs(2)).unwrap();
    assert!((open.width - 0.07).abs() < 1e-4);
    arm.gripper(0.0, 2.0).unwrap();
    let empty = arm.wait_gripper_settled(Duration::from_secs(2)).unwrap();
    arm.gripper(0.07, 1.0).unwrap();
    arm.wait_gripper_settled(Duration::from_secs(2)).unwrap();
    sim.handle().set_object_between_fingers(0.04);
    arm.gripper(0.0, 2.0).unwrap();
    let holding = arm.wait_gripper_settled(Duration::from_secs(2)).unwrap();
    assert!(empty.width < 1e-3, "{empty:?}");
    assert!((holding.width - 0.04).abs() < 1e-3, "{holding:?}");
    assert!(
        holding.effort > empty.effort + 1.0,
        "{holding:?} vs {empty:?}"
    );
    assert!(holding.status.enabled());
    sim.handle().clear_object();
    let dropped = arm.wait_gripper_settled(Duration::from_secs(2)).unwrap();
    assert!(dropped.width < 1e-3);
}

#[test]
fn emergency_stop_halts_and_resume_brings_the_arm_back() {
    let (rt, sim, arm) = up();
    arm.move_joints([1.5, 1.5, -1.5, 0.0, 0.0, 0.0]).unwrap();
    rt.sleep(Duration::from_millis(100));
    arm.emergency_stop().unwrap();
    rt.sleep(Duration::from_millis(20));
    let frozen = sim.handle().truth().joints;
    rt.sleep(Duration::from_millis(200));
    assert_eq!(sim.handle().truth().joints, frozen);
    assert_eq!(
        arm.state().status.unwrap().arm_status,
        ArmStatus::EmergencyStop
    );
    if let Err(e) = arm.resume() {
        panic!("{e}");
    }
    rt.sleep(Duration::from_millis(20));
    assert_eq!(arm.state().status.unwrap().arm_status, ArmStatus::Normal);
    let q = [0.2, 0.2, -0.2, 0.0, 0.0, 0.0];
    arm.move_joints(q).unwrap();
    if let Err(e) = arm.wait_joints(q, 1e-4, Duration::from_secs(5)) {
        panic!("{e}: {:?}", sim.handle().truth());
    }
}

#[test]
fn queries_return_firmware_and_parameters() {
    let (_rt, _sim, arm) = up();
    let t = Duration::from_millis(200);
    assert_eq!(arm.query_firmware(t).unwrap(), "S-V1.8-1");
    let l = arm.query_motor_limits(2, t).unwrap();
    assert!((l.max_angle - 180f64.to_radians()).abs() < 1e-3);
    // The simulated firmware has the driver's default ranges: J2 from −1°.
    assert!((l.min_angle + HOME_MARGIN).abs() < 1e-9, "{l:?}");
    assert!((arm.query_max_accel(1, t).unwrap() - 5.0).abs() < 1e-9);
    let r = arm.query_params(ParamQuery::CollisionLevels, t).unwrap();
    assert!(r.collision_levels.is_some());
    let r = arm.query_params(ParamQuery::GripperParams, t).unwrap();
    assert!((r.gripper_params.unwrap().1.max_stroke - 0.07).abs() < 1e-9);
    assert!(
        arm.query_params(ParamQuery::EndVelAcc, t)
            .unwrap()
            .end_vel_acc
            .is_some()
    );
}

#[test]
fn watchdog_reports_a_silent_arm() {
    let (rt, sim, arm) = up();
    sim.handle().inject(PiperFault::CommLoss);
    rt.sleep(Duration::from_millis(150));
    assert!(matches!(arm.health(), Health::Silent { .. }));
    assert!(matches!(
        arm.query_firmware(Duration::from_millis(50)),
        Err(ArmError::Timeout { .. })
    ));
    sim.handle().clear_faults();
    rt.sleep(Duration::from_millis(20));
    assert_eq!(arm.health(), Health::Fresh);
}

#[test]
fn collision_and_over_limit_faults_show_in_status() {
    let (rt, sim, arm) = up();
    sim.handle().inject(PiperFault::Collision { joint: 2 });
    rt.sleep(Duration::from_millis(30));
    let st = arm.state();
    assert_eq!(st.status.unwrap().arm_status, ArmStatus::Collision);
    assert!(st.motors[1].status.collision_protection());
    sim.handle().clear_faults();
    sim.handle().inject(PiperFault::OverLimit { joint: 4 });
    rt.sleep(Duration::from_millis(30));
    let s = arm.state().status.unwrap();
    assert_eq!(s.arm_status, ArmStatus::TargetOverLimit);
    assert!(s.errors.joint_over_limit(4));
}

#[test]
fn a_joint_over_its_limit_holds_while_the_others_move() {
    let (rt, sim, arm) = up();
    let start = arm.state().joints;
    sim.handle().inject(PiperFault::OverLimit { joint: 2 });
    let target = [0.3, 0.5, -0.5, 0.0, 0.2, 0.0];
    arm.move_joints(target).unwrap();
    rt.sleep(Duration::from_secs(5));
    let q = arm.state().joints;
    assert!((q[1] - start[1]).abs() < 1e-9, "joint 2 held: {q:?}");
    for i in [0, 2, 4] {
        assert!(
            (q[i] - target[i]).abs() < 1e-3,
            "joint {} moved: {q:?}",
            i + 1
        );
    }
    // Cleared, the joint reaches its target too.
    sim.handle().clear_faults();
    rt.sleep(Duration::from_secs(5));
    assert!((arm.state().joints[1] - target[1]).abs() < 1e-3);
}

#[test]
fn mit_commands_move_joints_within_speed_limits() {
    let (rt, sim, arm) = up();
    let sent = arm
        .mit(&[JointMit {
            joint: 1,
            position: 0.4,
            velocity: 50.0,
            kp: 10.0,
            kd: 0.8,
            torque: 0.0,
        }])
        .unwrap();
    assert_eq!(
        sent[0].velocity, 3.0,
        "velocity clamped to the joint speed limit"
    );
    rt.sleep(Duration::from_secs(1));
    assert!((sim.handle().truth().joints[0] - 0.4).abs() < 1e-3);
}

#[test]
fn leader_configuration_streams_leader_frames() {
    let (rt, sim, arm) = setup(ArmConfig {
        role: ArmRole::Leader,
        ..ArmConfig::default()
    });
    arm.bring_up().unwrap();
    sim.handle().set_joints([0.1, 0.2, -0.3, 0.0, 0.0, 0.5]);
    rt.sleep(Duration::from_millis(30));
    assert!(sim.handle().truth().leader);
    let q = arm.state().leader_joints.unwrap();
    assert!((q[5] - 0.5).abs() < 1e-3);
    assert!(matches!(
        arm.move_joints([0.0; 6]),
        Err(ArmError::NotReady { .. })
    ));
}

#[test]
fn corrupted_frames_are_counted_not_fatal() {
    let (rt, sim, arm) = up();
    sim.bus().set_faults(momastage_can::FaultConfig {
        corruption: 0.2,
        seed: 3,
        ..momastage_can::FaultConfig::NONE
    });
    rt.sleep(Duration::from_millis(500));
    // A flipped bit often still decodes (it is a different value), but some frames fail
    // (invalid motor index, bad enum combination) and must be counted, never panic.
    assert!(arm.state().frames > 1000);
    assert!(sim.bus().stats().corrupted > 0);
    let _ = sim.transport().name();
}

/// Count the 0x155 frames waiting on `listener`.
fn drain_joint_frames(listener: &dyn CanTransport) -> usize {
    let mut n = 0;
    while let Ok(Some(_)) = listener.try_recv() {
        n += 1;
    }
    n
}

#[test]
fn joint_stream_sends_every_period_on_a_virtual_clock_and_moves_the_arm() {
    let (rt, sim, arm) = up();
    let listener = sim.transport();
    listener
        .set_filters(&[momastage_can::IdFilter::exact(0x155)])
        .unwrap();
    let q = [0.3, 0.8, -0.8, 0.0, 0.4, 0.0];
    let stream = arm.start_joint_stream(q).unwrap();
    assert_eq!(stream.scheduling(), &momastage_can::Scheduling::Normal);
    rt.sleep(Duration::from_millis(100));
    // t = 0, 5, …, 100 ms: no drift and nothing missed on a virtual clock.
    assert_eq!(drain_joint_frames(&*listener), 21);
    let stats = stream.stats();
    assert_eq!((stats.sent, stats.missed, stats.errors), (21, 0, 0));
    arm.wait_joints(q, 1e-3, Duration::from_secs(3)).unwrap();

    let q2 = [-0.2, 1.0, -0.5, 0.1, 0.2, 0.3];
    assert_eq!(stream.set_target(q2).unwrap(), q2);
    assert_eq!(stream.target(), q2);
    arm.wait_joints(q2, 1e-3, Duration::from_secs(3)).unwrap();
    assert!(stream.is_running());

    // Dropped: nothing more is sent and the arm holds the last target.
    drop(stream);
    rt.sleep(Duration::from_millis(20));
    let _ = drain_joint_frames(&*listener);
    rt.sleep(Duration::from_millis(100));
    assert_eq!(drain_joint_frames(&*listener), 0);
    let held = sim.handle().truth().targets;
    assert!(
        held.iter().zip(q2).all(|(a, b)| (a - b).abs() < 1e-4),
        "{held:?}"
    );
}

#[test]
fn joint_stream_checks_limits_and_configuration() {
    let (rt, _sim, strict) = setup(ArmConfig {
        limits: momastage_piper::ArmLimits {
            policy: LimitPolicy::Refuse,
            ..Default::default()
        },
        ..ArmConfig::default()
    });
    strict.bring_up().unwrap();
    assert!(matches!(
        strict.start_joint_stream([0.0, 0.5, 0.4, 0.0, 0.0, 0.0]),
        Err(ArmError::Limit { .. })
    ));
    let q = [0.0, 0.5, -0.4, 0.0, 0.0, 0.0];
    let stream = strict.start_joint_stream(q).unwrap();
    assert!(stream.set_target([f64::NAN; 6]).is_err());
    assert!(stream.set_target([0.0, 0.5, 0.4, 0.0, 0.0, 0.0]).is_err());
    assert_eq!(stream.target(), q, "a refused target leaves the last one");
    rt.sleep(Duration::from_millis(10));
    stream.stop();

    let (_rt, _sim, fast) = setup(ArmConfig {
        stream_period: Duration::from_micros(100),
        ..ArmConfig::default()
    });
    assert!(matches!(
        fast.start_joint_stream([0.0; 6]),
        Err(ArmError::NotReady { .. })
    ));
    let (_rt, _sim, leader) = setup(ArmConfig {
        role: ArmRole::Leader,
        ..ArmConfig::default()
    });
    assert!(matches!(
        leader.start_joint_stream([0.0; 6]),
        Err(ArmError::NotReady { .. })
    ));
}

#[test]
fn joint_stream_in_real_time_runs_when_its_priority_is_refused() {
    let rt = Runtime::real_time();
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let arm = ArmClient::start(
        &rt,
        sim.transport(),
        ArmConfig {
            // Priority 0 is outside SCHED_FIFO's range, so it is refused even where real-time
            // scheduling is permitted.
            stream_timing: momastage_can::TickTiming::SENDER.with_realtime(0),
            // Wall-clock bounds a busy machine cannot trip: a late feedback frame would halt
            // the arm and end the stream.
            enable_timeout: Duration::from_secs(20),
            feedback_timeout: Duration::from_secs(20),
            ..ArmConfig::default()
        },
    )
    .unwrap();
    arm.bring_up().unwrap();
    let stream = arm
        .start_joint_stream([0.0, 0.5, -0.5, 0.0, 0.0, 0.0])
        .unwrap();
    assert!(matches!(
        stream.scheduling(),
        momastage_can::Scheduling::Fallback { priority: 0, .. }
    ));
    crate::wait_until("five batches sent", || stream.stats().sent >= 5, || {});
    let stats = stream.stats();
    assert!(stats.sent >= 5, "{stats:?}");
    assert_eq!(stats.errors, 0);
}

#[test]
fn every_joint_fault_clear_code_clears_what_it_names() {
    use momastage_piper::protocol::MotorSelect;
    let (rt, sim, arm) = up();
    let latched = |arm: &ArmClient| -> Vec<u8> {
        (1..=6u8)
            .filter(|j| arm.state().motors[usize::from(j - 1)].status.driver_error())
            .collect()
    };
    // 0x475 motor 1..=6: that joint only.
    for joint in 1..=6u8 {
        sim.handle().inject(PiperFault::DriverError { joint });
        sim.handle().inject(PiperFault::DriverError {
            joint: joint % 6 + 1,
        });
        rt.sleep(Duration::from_millis(120));
        assert_eq!(latched(&arm).len(), 2, "joint {joint}");
        arm.clear_joint_error(MotorSelect::Joint(joint)).unwrap();
        rt.sleep(Duration::from_millis(120));
        assert_eq!(latched(&arm), vec![joint % 6 + 1]);
        arm.clear_joint_error(MotorSelect::Joint(joint % 6 + 1))
            .unwrap();
        rt.sleep(Duration::from_millis(120));
        assert!(latched(&arm).is_empty());
    }
    // Code 7: every joint; a latched driver error stops motion until it is cleared.
    for joint in [2, 5] {
        sim.handle().inject(PiperFault::DriverError { joint });
    }
    let q = [0.3, 0.4, -0.4, 0.0, 0.2, 0.0];
    rt.sleep(Duration::from_millis(20));
    let before = sim.handle().truth().joints;
    arm.move_joints(q).unwrap();
    rt.sleep(Duration::from_millis(300));
    assert_eq!(
        sim.handle().truth().joints,
        before,
        "frozen by the driver error"
    );
    arm.clear_joint_error(MotorSelect::All).unwrap();
    rt.sleep(Duration::from_millis(120));
    assert!(latched(&arm).is_empty());
    arm.move_joints(q).unwrap();
    arm.wait_joints(q, 1e-3, Duration::from_secs(3)).unwrap();
    // 0x475 takes motors 1..=6 and 7 only (0xFF is a 0x471 code): refused before sending.
    assert!(matches!(
        arm.clear_joint_error(MotorSelect::AllWithGripper),
        Err(ArmError::Protocol { .. })
    ));
    // A reset (0x150 02) clears every latched error, the gripper's too.
    sim.handle().inject(PiperFault::DriverError { joint: 4 });
    sim.handle().inject(PiperFault::GripperDriverError);
    rt.sleep(Duration::from_millis(120));
    assert_eq!(latched(&arm), vec![4]);
    assert!(arm.state().gripper.status.driver_error());
    arm.resume().unwrap();
    rt.sleep(Duration::from_millis(120));
    assert!(latched(&arm).is_empty());
    assert!(!arm.state().gripper.status.driver_error());
}

#[test]
fn gripper_clear_error_codes_release_a_latched_gripper() {
    let (rt, sim, arm) = up();
    for enable in [false, true] {
        sim.handle().inject(PiperFault::GripperDriverError);
        rt.sleep(Duration::from_millis(20));
        let st = arm.state();
        assert!(st.gripper.status.driver_error());
        assert!(!st.gripper.status.enabled());
        assert!(st.gripper_age(rt.now()).unwrap() <= Duration::from_millis(5));
        // Refused while latched: the fingers do not move.
        arm.gripper(0.05, 1.0).unwrap();
        rt.sleep(Duration::from_millis(300));
        assert_eq!(sim.handle().truth().gripper_width, 0.0);
        // Code 0x02 clears and leaves it disabled; 0x03 clears and enables.
        arm.gripper_clear_error(enable).unwrap();
        rt.sleep(Duration::from_millis(20));
        let st = arm.state();
        assert!(!st.gripper.status.driver_error(), "enable = {enable}");
        assert_eq!(st.gripper.status.enabled(), enable);
        arm.gripper(0.05, 1.0).unwrap();
        rt.sleep(Duration::from_millis(1500));
        assert!((sim.handle().truth().gripper_width - 0.05).abs() < 1e-3);
        arm.gripper(0.0, 1.0).unwrap();
        rt.sleep(Duration::from_millis(1500));
    }
}
