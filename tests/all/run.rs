//! End-to-end runs on the simulated Cobot Magic through the CLI: plan with
//! the offline adapter, verify, execute through the real skill components
//! and drivers, and read back the run database.

use std::path::Path;
use std::process::{Command, Output};

use momastage_tests::{host_binary, newest_run, plugins_dir, shared_cache, wait_for_events};
use serde_json::Value;

fn run(db: &Path, args: &[&str]) -> Output {
    Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(db)
        .args(args)
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .output()
        .expect("run momastage-host")
}

/// The status and events of the newest run.
fn events(db: &Path) -> (String, Vec<(String, Value)>) {
    let run = newest_run(db);
    (run.status, run.events)
}

#[test]
fn a_missed_grasp_is_noticed_from_the_gripper_and_recovered_with_an_action_skill() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let out = run(
        &db,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--force",
            "grasp-miss@0",
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (status, events) = events(&db);
    assert_eq!(status, "succeeded");

    // The first step failed as a missed grasp, and the monitor saw the
    // gripper empty where the delta expected the plate.
    let finished: Vec<&Value> = events
        .iter()
        .filter(|(k, _)| k == "step-finished")
        .map(|(_, v)| v)
        .collect();
    assert_eq!(finished[0]["node"], "left-arm-pick-blue-plate");
    assert_eq!(finished[0]["outcome"]["failure"], "grasp-missed");
    let deviation = events
        .iter()
        .find(|(k, _)| k == "deviation")
        .map(|(_, v)| v)
        .expect("a deviation");
    assert_eq!(deviation["failure"], "grasp-missed");
    let m = deviation["mismatches"][0].as_str().unwrap_or_default();
    assert!(m.starts_with("left gripper free"), "{m}");
    assert!(m.contains("expected holding blue-plate"), "{m}");

    // Recovery: reopen the gripper (an action skill), then the replanned
    // remainder, which runs to the end.
    let replanned = events
        .iter()
        .find(|(k, _)| k == "replanned")
        .map(|(_, v)| v)
        .expect("replanned");
    assert_eq!(replanned["prefix"][0], "left-arm-open-gripper");
    assert_eq!(replanned["plan"][0], "left-arm-pick-blue-plate");
    let nodes: Vec<&str> = finished
        .iter()
        .map(|v| v["node"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(
        nodes,
        [
            "left-arm-pick-blue-plate",
            "left-arm-open-gripper",
            "left-arm-pick-blue-plate",
            "navigate-from-dining-table-to-cupboard",
            "left-arm-place-blue-plate",
            "navigate-from-cupboard-to-dining-table",
        ]
    );
    assert!(stdout.contains("goals met: 3 of 3"), "{stdout}");
}

#[test]
fn a_force_limit_ends_the_run_with_nothing_replanned() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let out = run(
        &db,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--force",
            "force-limit@0",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let (status, events) = events(&db);
    assert_eq!(status, "force-limit");
    assert!(!events.iter().any(|(k, _)| k == "replanned" || k == "retry"));
    let finished = events.iter().filter(|(k, _)| k == "step-finished").count();
    assert_eq!(finished, 1, "nothing runs after the FLE");
    let (_, end) = events.last().expect("events");
    assert_eq!(end["end"]["end"], "force-limit");
    let summary = newest_run(&db).summary.expect("summary");
    assert_eq!(summary["terminal"], "FLE");
}

/// The paper's GT sequencing is open loop: the first deviation ends it.
#[test]
fn the_ground_truth_open_loop_stops_at_its_first_deviation() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let out = run(
        &db,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--method",
            "gt",
            "--force",
            "grasp-miss@0",
        ],
    );
    assert_eq!(out.status.code(), Some(1));
    let run = newest_run(&db);
    assert_eq!(run.status, "failed");
    let finished = run
        .events
        .iter()
        .filter(|(k, _)| k == "step-finished")
        .count();
    assert_eq!(finished, 1, "nothing runs after the first deviation");
    assert!(
        !run.events
            .iter()
            .any(|(k, _)| k == "replanned" || k == "retry")
    );
    let summary = run.summary.expect("summary");
    assert_eq!(summary["deviations"], 1);
    assert_eq!(summary["terminal"], "TLE");
    // `gt-closed` recovers from the same miss.
    let db = dir.path().join("closed.sqlite");
    let out = run_args(&db, "gt-closed");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(newest_run(&db).status, "succeeded");
}

fn run_args(db: &Path, method: &str) -> Output {
    run(
        db,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--method",
            method,
            "--force",
            "grasp-miss@0",
        ],
    )
}

#[test]
fn the_ground_truth_runs_open_loop_to_the_goals_with_noise_off() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let out = run(&db, &["--task", "medium-breakfast", "--method", "gt"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    let (status, events) = events(&db);
    assert_eq!(status, "succeeded");
    assert!(!events.iter().any(|(k, _)| k == "deviation"));
}

/// The object-agnostic set-table: the shared pick requires the receptacle
/// its object is in open, so the oracle planner, which reads the full SSG,
/// opens the fridge and the drawer before reaching in, and the run
/// succeeds with noise off and no deviation.
#[test]
fn the_agnostic_set_table_opens_the_receptacles_before_reaching_in() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let out = run(
        &db,
        &[
            "--scene",
            "set-table-agnostic",
            "--task",
            "set-table",
            "--noise",
            "off",
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (status, events) = events(&db);
    assert_eq!(status, "succeeded", "{stdout}");
    assert!(
        !events.iter().any(|(k, _)| k == "deviation"),
        "deviations: {stdout}"
    );
    let steps: Vec<String> = events
        .iter()
        .filter(|(k, _)| k == "step-started")
        .filter_map(|(_, e)| e.get("node").and_then(Value::as_str).map(str::to_owned))
        .collect();
    // Every pick reaches into a receptacle here, so each comes after an
    // open with no close between.
    let picks = steps.iter().filter(|s| *s == "pick").count();
    assert_eq!(picks, 2, "{steps:?}");
    let mut open = false;
    for s in &steps {
        match s.as_str() {
            "open-fridge" | "open-kitchen-drawer" => open = true,
            "close-fridge" | "close-kitchen-drawer" => open = false,
            "pick" => assert!(open, "a pick with every receptacle closed: {steps:?}"),
            _ => {}
        }
    }
    for r in ["open-fridge", "open-kitchen-drawer"] {
        assert!(steps.iter().any(|s| s == r), "{r}: {steps:?}");
    }
}

#[test]
fn a_robot_table_in_the_configuration_drives_the_real_robot_and_names_a_missing_interface() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let config = dir.path().join("momastage.toml");
    std::fs::write(
        &config,
        "[[robot.arms]]\nname = \"left\"\ntransport = { socketcan = \"momastage-none0\" }\n\
         [robot.base]\ntransport = { socketcan = \"momastage-none1\" }\n",
    )
    .expect("config");
    let cfg = config.to_string_lossy().into_owned();
    let out = run(&db, &["--task", "easy-plate-to-cupboard", "--config", &cfg]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("connecting to the robot"), "{stderr}");
    assert!(stderr.contains("momastage-none0"), "{stderr}");
    // The operating system's reason once, not once per error that wraps it.
    let reason = stderr.rsplit(": ").next().unwrap_or_default().trim();
    assert!(!reason.is_empty(), "{stderr}");
    assert_eq!(stderr.matches(reason).count(), 1, "{stderr}");
    // Simulation-only options are refused on the real robot.
    let out = run(
        &db,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--config",
            &cfg,
            "--noise",
            "on",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("simulated robot only"), "{stderr}");
}

#[test]
fn ctrl_c_cancels_the_run_at_once_and_the_log_says_so() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let child = Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(&db)
        .args(["--task", "hard-rearrange-everything", "--method", "gt"])
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut child = child;
    wait_for_events(&db, &mut child, 2);
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill -INT");
    assert!(sent.success());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the robot is stopped"), "{stderr}");

    let log = newest_run(&db);
    assert_eq!(log.status, "cancelled");
    let (kind, end) = log.events.last().expect("events");
    assert_eq!(kind, "finished");
    assert_eq!(end["end"]["end"], "cancelled");
    // Far fewer than the task's 17 steps ran.
    let ran = log
        .events
        .iter()
        .filter(|(k, _)| k == "step-finished")
        .count();
    assert!(ran < 17, "{ran} steps ran after the cancel");
}
