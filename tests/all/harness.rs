//! The bundled Rust skills, unit-tested through `momastage-harness` on the
//! mock robot, and the `momastage-host test` runner on case files.

use std::process::Command;

use momastage_harness::{
    ArmSetup, BaseCommand, BaseSetup, ErrorKind, FailureKind, Fault, GripperSetup, Harness,
    MockRobot, Pose, RobotSetup, Step,
};
use momastage_tests::{host_binary, plugin};

fn arm_actions() -> Harness {
    Harness::load(plugin("arm-actions")).expect("arm-actions loads")
}

fn navigate() -> Harness {
    Harness::load(plugin("navigate")).expect("navigate loads")
}

#[test]
fn open_gripper_reports_the_width_it_reached() {
    let h = arm_actions();
    let robot = h.robot(&RobotSetup::default());
    let run = h.execute(&robot, "left-arm-open-gripper").expect("runs");
    run.assert_success();
    assert_eq!(run.message(), "left gripper open");
    assert_eq!(run.observed("left-gripper-width"), Some(0.07));
    assert_eq!(
        run.calls()[..3],
        [
            "gripper.state(left)",
            "gripper.command(left, width 0.070 m, effort 0.00)",
            "gripper.wait(left, 4000 ms)",
        ]
    );
    assert_eq!(run.count_calls("*(right*"), 0, "{run}");
    assert_eq!(robot.gripper_reading("left").map(|r| r.width), Some(0.07));
    assert_eq!(run.duration_ms(), 400);
}

#[test]
fn close_on_a_scripted_object_is_blocked() {
    let h = arm_actions();
    let setup = RobotSetup::default().gripper(
        "right",
        GripperSetup {
            width: Some(0.07),
            object: Some(0.05),
            ..GripperSetup::default()
        },
    );
    let robot = h.robot(&setup);
    let run = h.execute(&robot, "right-arm-close-gripper").expect("runs");
    run.assert_failure(FailureKind::Blocked);
    assert!(run.message().contains("stopped at 0.050 m"), "{run}");
    assert_eq!(run.observed("right-gripper-width"), Some(0.05));
    assert_eq!(run.observed("right-gripper-effort"), Some(10.0));

    // Without the object the same call closes.
    let robot = h.robot(&RobotSetup::default());
    let run = h.execute(&robot, "right-arm-close-gripper").expect("runs");
    run.assert_success();
    assert_eq!(run.observed("right-gripper-width"), Some(0.0));
}

#[test]
fn retract_with_a_stuck_arm_times_out_and_holds_the_arm() {
    let h = arm_actions();
    let setup = RobotSetup::default().arm(
        "left",
        ArmSetup {
            positions: Some(vec![0.0, 1.0, -1.0, 0.0, 0.7, 0.0]),
            stuck: true,
            ..ArmSetup::default()
        },
    );
    let robot = h.robot(&setup);
    let run = h.execute(&robot, "left-arm-retract-to-home").expect("runs");
    run.assert_failure(FailureKind::Timeout);
    run.assert_called("arm.move-home(left, speed 0.5)");
    run.assert_called("arm.halt(left)");
    // The wait is capped at the node's 15 s budget, in robot time.
    assert!(run.duration_ms() <= 15_000, "{run}");
    let waits = robot.calls_to("arm.wait");
    assert_eq!(waits[0].error.as_deref(), Some("timeout"));
}

#[test]
fn retract_reaches_home_when_the_arm_moves() {
    let h = arm_actions();
    let setup = RobotSetup::default().arm(
        "right",
        ArmSetup {
            positions: Some(vec![0.3; 6]),
            settle_ms: Some(2_000),
            ..ArmSetup::default()
        },
    );
    let robot = h.robot(&setup);
    let run = h
        .execute(&robot, "right-arm-retract-to-home")
        .expect("runs");
    run.assert_success();
    assert_eq!(run.duration_ms(), 2_000);
    let state = robot.arm_snapshot("right").expect("arm");
    assert_eq!(state.positions, vec![0.0; 6]);
    assert!(!state.moving);
}

#[test]
fn a_gripper_fault_becomes_a_failure_with_its_message() {
    let h = arm_actions();
    let setup = RobotSetup::default().fault(
        Fault::on("gripper.wait", ErrorKind::Fault)
            .target("left")
            .message("jaw motor over current"),
    );
    let robot = h.robot(&setup);
    let run = h.execute(&robot, "left-arm-open-gripper").expect("runs");
    run.assert_failure(FailureKind::Other);
    assert!(run.message().contains("jaw motor over current"), "{run}");
    // The other gripper is not affected.
    let run = h.execute(&robot, "right-arm-open-gripper").expect("runs");
    run.assert_success();
}

#[test]
fn describe_serves_every_arm_of_the_scene() {
    let h = arm_actions();
    assert_eq!(h.plugin().name, "momastage-skill-arm-actions");
    for id in [
        "left-arm-open-gripper",
        "right-arm-close-gripper",
        "left-arm-retract-to-home",
        "retract-both-arms-to-home",
    ] {
        assert!(h.node(id).is_some(), "{id} missing from {:?}", h.node_ids());
    }
    assert!(
        h.imports()
            .iter()
            .any(|i| i == "momastage:platform/gripper@0.2.0")
    );
    let err = h
        .execute(&h.robot(&RobotSetup::default()), "left-arm-wave-hello")
        .expect_err("no such node");
    assert!(err.to_string().contains("serves no node"), "{err}");
}

#[test]
fn navigate_reaches_the_goal_and_stops_the_base() {
    let h = navigate();
    let robot = h.robot(&RobotSetup::default());
    let run = h
        .execute(&robot, "navigate-from-dining-table-to-pantry")
        .expect("runs");
    run.assert_success();
    assert_eq!(run.message(), "arrived at the pantry");
    let (x, y) = (
        run.observed("base-x").expect("x"),
        run.observed("base-y").expect("y"),
    );
    assert!((x - 2.5).abs() < 0.06 && (y - 2.3).abs() < 0.06, "{run}");
    let pose = robot.base_pose();
    assert!(
        (pose.x - 2.5).abs() < 0.06 && (pose.y - 2.3).abs() < 0.06,
        "{pose:?}"
    );
    // The component stopped the base itself before the host did.
    assert_eq!(robot.last_base_command(), Some(BaseCommand::Stop));
    run.assert_called("base.region-goal(pantry)");
    assert!(run.count_calls("base.set-velocity(*)") > 10, "{run}");
    assert!(run.duration_ms() < 60_000);
}

#[test]
fn navigate_on_scripted_odometry_arrives_when_odometry_says_so() {
    let h = navigate();
    // Two readings at the start, then the pantry's goal pose.
    let setup = RobotSetup::default().base(BaseSetup {
        odometry: vec![
            Pose::new(1.5, 0.8, 0.8),
            Pose::new(1.5, 0.8, 0.8),
            Pose::new(2.5, 2.3, 0.0),
        ],
        ..BaseSetup::default()
    });
    let robot = h.robot(&setup);
    let run = h
        .execute(&robot, "navigate-from-dining-table-to-pantry")
        .expect("runs");
    run.assert_success();
    assert_eq!(run.count_calls("base.odometry()"), 3, "{run}");
    assert_eq!(run.count_calls("base.set-velocity(*)"), 2, "{run}");
    assert_eq!(run.observed("base-x"), Some(2.5));
    assert!(robot.base_stopped_by_skill());
}

#[test]
fn a_stalled_base_is_blocked_and_stopped() {
    let h = navigate();
    let setup = RobotSetup::default().base(BaseSetup {
        stalled: true,
        ..BaseSetup::default()
    });
    let robot = h.robot(&setup);
    let run = h
        .execute(&robot, "navigate-from-dining-table-to-cupboard")
        .expect("runs");
    run.assert_failure(FailureKind::Blocked);
    assert!(run.message().contains("no progress"), "{run}");
    assert!(robot.base_stopped_by_skill(), "{run}");
    // Blocked after the 3 s stall window, well inside the budget.
    assert!((3_000..10_000).contains(&run.duration_ms()), "{run}");
}

#[test]
fn an_exhausted_budget_is_a_timeout() {
    let h = navigate();
    let robot = h.robot(&RobotSetup::default());
    let run = h
        .execute(
            &robot,
            Step::new("navigate-from-dining-table-to-pantry").budget_ms(2_000),
        )
        .expect("runs");
    run.assert_failure(FailureKind::Timeout);
    assert_eq!(run.duration_ms(), 2_000);
    assert!(robot.base_stopped_by_skill(), "{run}");
    assert!(
        robot
            .calls()
            .last()
            .is_some_and(|c| c.name == "robot.make-safe")
    );
}

#[test]
fn a_session_keeps_one_instance_across_calls() {
    let h = navigate();
    let robot = MockRobot::new(h.scene().expect("kitchen"), &RobotSetup::default());
    let mut session = h.session(&robot).expect("session");
    session
        .execute("navigate-from-dining-table-to-cupboard")
        .expect("runs")
        .assert_success();
    session
        .execute("navigate-from-cupboard-to-dining-table")
        .expect("runs")
        .assert_success();
    let pose = robot.base_pose();
    assert!(
        (pose.x - 1.5).abs() < 0.06 && (pose.y - 0.8).abs() < 0.06,
        "{pose:?}"
    );
    assert_eq!(robot.safe_stops(), 2);
}

const WRONG_CASES: &str = r#"
[describe]
plugin = "momastage-skill-arm-actions"

[[case]]
name = "closing on nothing succeeds"
node = "left-arm-close-gripper"
expect = { outcome = "success", observed = { left-gripper-width = 0.0 } }

[[case]]
name = "closing on a cup succeeds (wrong on purpose)"
node = "left-arm-close-gripper"
robot.grippers.left = { width = 0.07, object = 0.05 }

[case.expect]
outcome = "success"
message = "gripper closed"
calls = ["gripper.command(left, width 0.000 m, effort 10.00)", "gripper.wait(left, 5000 ms)", "arm.halt(left)"]
"#;

#[test]
fn a_wrong_case_fails_with_a_readable_diff() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases = dir.path().join("cases.toml");
    std::fs::write(&cases, WRONG_CASES).expect("write");
    let out = Command::new(host_binary())
        .arg("test")
        .arg(plugin("arm-actions"))
        .arg(&cases)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    for line in [
        "  ok      describe",
        "  ok      closing on nothing succeeds (left-arm-close-gripper, 400 ms)",
        "  FAILED  closing on a cup succeeds (wrong on purpose) (left-arm-close-gripper, 400 ms)",
        "      outcome:",
        "        - expected: success",
        "        + actual:   failure blocked: \"left gripper stopped at 0.050 m: something is between the fingers\"",
        "      message:",
        "        - expected to contain: \"gripper closed\"",
        "      calls (exact, in order):",
        "          gripper.command(left, width 0.000 m, effort 10.00)",
        "        - gripper.wait(left, 5000 ms)",
        "        + gripper.wait(left, 4000 ms)",
        "          arm.halt(left)",
        "2 passed, 1 failed",
    ] {
        assert!(
            stdout.lines().any(|l| l == line),
            "missing line {line:?} in:\n{stdout}"
        );
    }
    assert_eq!(stdout.lines().last(), Some("2 passed, 1 failed"));
}

#[test]
fn a_right_case_file_passes_with_exit_code_zero() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases = dir.path().join("cases.toml");
    let fixed = WRONG_CASES
        .replace(
            "outcome = \"success\"\nmessage = \"gripper closed\"",
            "outcome = \"blocked\"\nmessage = \"between the fingers\"",
        )
        .replace("5000 ms", "4000 ms");
    std::fs::write(&cases, fixed).expect("write");
    let out = Command::new(host_binary())
        .arg("test")
        .arg(plugin("arm-actions"))
        .arg(&cases)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert_eq!(stdout.lines().last(), Some("3 passed, 0 failed"));
}

/// The JavaScript example is built against the frozen contract 0.1.0 (its
/// imports are `momastage:platform/…@0.1.0`): it still loads next to the
/// 0.2 components and runs its cases through the 0.1 bindings, its values
/// converted to the newest types at the edge.
#[test]
fn a_component_of_contract_0_1_still_loads_and_runs() {
    let h = Harness::load(plugin("grasp-check")).expect("a 0.1 component loads");
    assert!(
        h.imports()
            .iter()
            .any(|i| i == "momastage:platform/gripper@0.1.0"),
        "{:?}",
        h.imports()
    );
    assert!(
        !h.imports().iter().any(|i| i.ends_with("@0.2.0")),
        "{:?}",
        h.imports()
    );
    let cases = momastage_tests::root().join("plugins/skills-js/grasp-check/cases.toml");
    let out = Command::new(host_binary())
        .arg("test")
        .arg(plugin("grasp-check"))
        .arg(&cases)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("ok      a gripper closed on nothing missed the grasp"),
        "{stdout}"
    );
}
