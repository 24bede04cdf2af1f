//! Making the robot safe: the per-device report of `safe_stop`, and drops.

use std::time::Duration;

use momastage_robot::{
    Arm, ArmLimits, Device, HaltCause, LimitPolicy, Robot, RobotConfig, SafetyConfig, SimOptions,
    StopOutcome,
};
use momastage_sim::{CobotMagic, PiperFault, PiperTruth};

/// A target far enough that an arm is still on its way after a few hundred ms.
const FAR: [f64; 6] = [1.5, 1.5, -1.5, 0.0, 0.0, 0.0];

fn max_diff(a: [f64; 6], b: [f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn simulated() -> (Robot, CobotMagic) {
    Robot::simulated(SimOptions::default()).unwrap()
}

/// Drive the base forward and send both arms toward `FAR` for 300 ms.
fn get_going(robot: &Robot) {
    robot.arm("left").unwrap().move_joints(FAR).unwrap();
    robot.arm("right").unwrap().move_joints(FAR).unwrap();
    let base = robot.base();
    for _ in 0..15 {
        base.set_velocity(0.3, 0.0).unwrap();
        robot.sleep(Duration::from_millis(20));
    }
}

/// The arm stands at its target, short of `FAR` (it would be there after about 1 s), and
/// stays there for `d`.
fn assert_held_short_of_far(
    sim: &CobotMagic,
    truth: impl Fn(&CobotMagic) -> PiperTruth,
    d: Duration,
) {
    let t = truth(sim);
    assert!(max_diff(t.joints, t.targets) < 1e-9, "moving: {t:?}");
    assert!(
        max_diff(t.joints, FAR) > 0.3,
        "went on to its target: {t:?}"
    );
    sim.advance(d);
    assert_eq!(truth(sim).joints, t.joints, "the arm moved on");
}

#[test]
fn safe_stop_reports_what_it_did_for_each_device() {
    let (robot, sim) = simulated();
    get_going(&robot);
    // The right arm's feedback is lost (it still executes commands).
    sim.right_arm().inject(PiperFault::FeedbackLoss);
    robot.sleep(Duration::from_millis(300));

    let report = robot.safe_stop();
    let devices: Vec<&Device> = report.devices.iter().map(|d| &d.device).collect();
    assert_eq!(
        devices,
        [
            &Device::Base,
            &Device::Arm("left".into()),
            &Device::Arm("right".into())
        ]
    );
    assert!(report.all_succeeded(), "{report}");
    assert!(matches!(
        report.outcome(&Device::Base),
        Some(StopOutcome::BaseStopped)
    ));
    match report.outcome(&Device::Arm("left".into())) {
        Some(StopOutcome::ArmHeld { joints, age }) => {
            assert!(*age <= Duration::from_millis(10), "{age:?}");
            assert!(max_diff(*joints, FAR) > 0.5);
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        report.outcome(&Device::Arm("right".into())),
        Some(StopOutcome::ArmHalted {
            cause: HaltCause::Stale { .. },
            estop_sent: false
        })
    ));

    sim.advance(Duration::from_millis(400));
    let base = sim.base().truth();
    assert_eq!((base.target, base.linear), ((0.0, 0.0), 0.0));
    assert_held_short_of_far(&sim, |s| s.left_arm().truth(), Duration::from_millis(200));
    assert_held_short_of_far(&sim, |s| s.right_arm().truth(), Duration::from_millis(200));
}

#[test]
fn safe_stop_reports_a_failed_device() {
    let (robot, sim) = Robot::simulated(SimOptions {
        robot: RobotConfig {
            arms: RobotConfig::default()
                .arms
                .into_iter()
                .map(|mut a| {
                    if a.name == "right" {
                        a.driver.role = momastage_piper::ArmRole::Leader;
                    }
                    a
                })
                .collect(),
            ..RobotConfig::default()
        },
        ..SimOptions::default()
    })
    .unwrap();
    robot.sleep(Duration::from_millis(30));
    let report = robot.safe_stop();
    assert!(!report.all_succeeded());
    let failed: Vec<&Device> = report.failures().map(|d| &d.device).collect();
    assert_eq!(failed, [&Device::Arm("right".into())]);
    match report.outcome(&Device::Arm("right".into())) {
        Some(StopOutcome::Failed(e)) => assert!(e.to_string().contains("leader"), "{e}"),
        other => panic!("{other:?}"),
    }
    drop(sim);
}

#[test]
fn dropping_the_robot_stops_the_base_and_holds_the_arms_even_with_handles_alive() {
    let (robot, sim) = simulated();
    get_going(&robot);
    // A skill still holds handles: the clients live on, so only Robot::drop can act.
    let (arm, base) = (robot.arm("left").unwrap(), robot.base());
    drop(robot);
    sim.advance(Duration::from_millis(400));
    let b = sim.base().truth();
    assert_eq!((b.target, b.linear), ((0.0, 0.0), 0.0));
    assert_held_short_of_far(&sim, |s| s.left_arm().truth(), Duration::from_millis(200));
    assert_held_short_of_far(&sim, |s| s.right_arm().truth(), Duration::from_millis(200));
    drop((arm, base));
}

#[test]
fn dropping_the_last_arm_handle_makes_the_arm_safe() {
    let (robot, sim) = simulated();
    get_going(&robot);
    let arm = robot.arm("left").unwrap();
    drop(robot);
    // The robot's drop held the arm; command it again, then let its last handle go.
    assert_eq!(arm.client().halted(), None);
    arm.move_joints(FAR).unwrap();
    sim.advance(Duration::from_millis(100));
    let seen = arm.joints();
    drop(arm);
    sim.advance(Duration::from_millis(100));
    assert_held_short_of_far(&sim, |s| s.left_arm().truth(), Duration::from_millis(200));
    assert!(max_diff(sim.left_arm().truth().joints, seen) < 0.01);
}

#[test]
fn home_passes_the_default_limits_and_a_hold_near_it_is_accepted_under_refuse() {
    let (robot, sim) = Robot::simulated(SimOptions {
        robot: RobotConfig {
            safety: SafetyConfig {
                arm: ArmLimits {
                    policy: LimitPolicy::Refuse,
                    ..ArmLimits::default()
                },
                ..SafetyConfig::default()
            },
            ..RobotConfig::default()
        },
        ..SimOptions::default()
    })
    .unwrap();
    let arm = robot.arm("left").unwrap();
    assert_eq!(arm.move_joints(Arm::HOME).unwrap(), Arm::HOME);
    arm.wait_joints(Arm::HOME, 1e-4, Duration::from_secs(5))
        .unwrap();
    // Resting a hair past home, where J2's minimum and J3's maximum were.
    let resting = [0.0, -3e-4, 3e-4, 0.0, 0.0, 0.0];
    sim.left_arm().set_joints(resting);
    robot.sleep(Duration::from_millis(20));
    arm.hold().unwrap();
    robot.sleep(Duration::from_millis(50));
    let t = sim.left_arm().truth();
    assert!(max_diff(t.targets, resting) < 1e-4, "{t:?}");
}
