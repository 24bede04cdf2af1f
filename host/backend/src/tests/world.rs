//! The simulated world applying skills' effects, seen through the robot.

use momastage_runtime::caps::Robot as _;
use momastage_scene::Scene;
use momastage_ssg as ssg;

use crate::setup::{SimSetup, simulated};
use crate::world::*;

fn node(id: &str, delta: ssg::Delta) -> ssg::SkillNode {
    ssg::SkillNode::new(
        ssg::SkillId::new(id).expect("id"),
        ssg::SkillKind::Semantic,
        id,
    )
    .with_delta(delta)
}

fn right() -> ssg::GripperId {
    ssg::GripperId::new("right").expect("gripper")
}

#[test]
fn a_closed_receptacle_keeps_what_is_inside_out_of_reach() {
    let scene = Scene::load("set-table-per-object").expect("built-in scene");
    let sim = simulated(&scene, &SimSetup::default()).expect("simulated robot");
    let (world, robot) = (&sim.world, &sim.robot);
    let stand_at = |region: &str| {
        let g = scene
            .regions
            .iter()
            .find(|r| r.name == region)
            .expect("region")
            .goal;
        world.sim.base().set_true_pose(momastage_robot::Pose2 {
            x: g.x,
            y: g.y,
            theta: g.theta,
        });
    };
    let grasp = || {
        let pick = node(
            "pick-yogurt",
            ssg::Delta::default().add(right(), ssg::Term::named("yogurt")),
        );
        world.begin_step(&pick, &[]);
        robot.gripper_command("right", 0.0, 2.0).expect("close");
        let held = world.objects()["yogurt"] == ObjectLocation::Held("right".to_owned());
        world.end_step(held);
        held
    };
    let release = || {
        robot.gripper_command("right", 0.07, 1.0).expect("open");
    };
    let fridge = |open: bool| {
        let step = node(
            if open { "open-fridge" } else { "close-fridge" },
            ssg::Delta::default().flag(ssg::FlagId::new("fridge-open").expect("flag"), open),
        );
        world.begin_step(&step, &[]);
        world.end_step(true);
    };
    stand_at("fridge");
    assert!(!grasp(), "grasped through the closed door");
    release();
    assert_eq!(
        world.objects()["yogurt"],
        ObjectLocation::Resting("fridge".to_owned())
    );
    fridge(true);
    assert!(grasp());
    // Put back into the fridge, it is inside again.
    release();
    fridge(false);
    assert!(!grasp());
    release();
    fridge(true);
    assert!(grasp());
    fridge(false);
    // Put down on the table, it is out of the fridge for good.
    stand_at("dining-table");
    release();
    assert_eq!(
        world.objects()["yogurt"],
        ObjectLocation::Resting("dining-table".to_owned())
    );
    assert!(
        grasp(),
        "the closed fridge does not hold the yogurt on the table"
    );
}

#[test]
fn a_step_clears_the_faults_the_world_injected_and_no_others() {
    use momastage_sim::PiperFault;
    let scene = Scene::load("cobot-magic-kitchen").expect("built-in scene");
    let sim = simulated(&scene, &SimSetup::default()).expect("simulated robot");
    let (world, robot) = (&sim.world, &sim.robot);
    let idle = momastage_runtime::caps::CallControl::default();
    // A forced force limit at the first pick, with a silent left arm the
    // world knows nothing of.
    world.force(vec![Forced::ForceLimit { step: 0 }]);
    sim.devices.left_arm().inject(PiperFault::FeedbackLoss);
    let pick = ssg::SkillNode::new(
        ssg::SkillId::new("right-arm-pick-cup").expect("id"),
        ssg::SkillKind::Semantic,
        "pick",
    )
    .with_delta(ssg::Delta::default().add(right(), ssg::Term::named("cup")));
    world.begin_step(&pick, &[]);
    robot
        .sleep(std::time::Duration::from_millis(50), &idle)
        .expect("sleep");
    assert!(
        robot
            .arm_state("right")
            .expect("right arm")
            .alarms
            .iter()
            .any(|a| a.contains("collision")),
        "the world's collision is on"
    );
    world.end_step(false);
    // Long enough for a silent arm's last reading to go stale.
    robot
        .sleep(std::time::Duration::from_millis(200), &idle)
        .expect("sleep");
    assert!(
        robot
            .arm_state("right")
            .expect("right arm")
            .alarms
            .is_empty(),
        "the world cleared its collision"
    );
    assert!(
        robot.arm_state("left").is_err(),
        "the left arm is still silent: the world did not clear a fault it did not inject"
    );
}
