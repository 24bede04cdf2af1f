//! Every reading the drivers hand out carries its age on the robot's (virtual) clock.

use std::time::Duration;

use momastage_robot::{Robot, SimOptions};
use momastage_sim::{PiperFault, TracerFault};

const MS: Duration = Duration::from_millis(1);

#[test]
fn readings_have_no_age_before_they_arrive() {
    let (robot, _sim) = Robot::simulated(SimOptions {
        skip_bring_up: true,
        ..SimOptions::default()
    })
    .unwrap();
    let (arm, gripper, base) = (
        robot.arm("left").unwrap(),
        robot.gripper("left").unwrap(),
        robot.base(),
    );
    // Nothing has run yet on the virtual clock: the zeros are not measurements.
    assert_eq!(arm.joints_age(), None);
    assert_eq!(arm.feedback_age(), None);
    assert_eq!(arm.state().joints_at, None);
    assert_eq!(gripper.reading().received_at, None);
    assert_eq!(gripper.reading_age(), None);
    assert_eq!(base.odometry_age(), None);
}

#[test]
fn readings_age_on_the_virtual_clock_and_stop_being_fresh() {
    let (robot, sim) = Robot::simulated(SimOptions::default()).unwrap();
    let (arm, gripper, base) = (
        robot.arm("left").unwrap(),
        robot.gripper("left").unwrap(),
        robot.base(),
    );
    robot.sleep(50 * MS);
    // On a virtual clock a driver task takes in its frames at its own ticks, and that is
    // when they count as received: every 10 ms for an arm, 20 ms for the base.
    assert!(
        arm.joints_age().unwrap() <= 10 * MS,
        "{:?}",
        arm.joints_age()
    );
    assert!(gripper.reading_age().unwrap() <= 10 * MS);
    assert!(base.odometry_age().unwrap() <= 20 * MS);
    let s = arm.state();
    assert!(s.joints_at.is_some() && s.end_pose_at.is_some() && s.status_at.is_some());
    assert!(s.motors.iter().all(|m| m.high_speed_at.is_some()));

    sim.left_arm().inject(PiperFault::FeedbackLoss);
    sim.base().inject(TracerFault::CommLoss);
    let silent_from = robot.now();
    robot.sleep(300 * MS);
    let age = arm.joints_age().unwrap();
    assert!(age >= 290 * MS && age <= 300 * MS, "{age:?}");
    let r = gripper.reading();
    assert_eq!(
        r.age(robot.now()),
        Some(robot.now() - r.received_at.unwrap())
    );
    assert!(r.received_at.unwrap() <= silent_from + 10 * MS);
    let odo = base.odometry_age().unwrap();
    assert!(odo >= 280 * MS && odo <= 320 * MS, "{odo:?}");
    assert!(!arm.is_fresh() && !base.is_fresh());
    // The other arm is unaffected.
    assert!(robot.arm("right").unwrap().joints_age().unwrap() <= 10 * MS);
}
