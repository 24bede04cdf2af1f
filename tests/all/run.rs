//! End-to-end runs on the simulated Cobot Magic through the CLI: plan with
//! the offline adapter, verify, execute through the real skill components
//! and drivers, and read back the run database.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use momastage_host::db::RunDb;
use momastage_tests::{host_binary, plugins_dir, shared_cache};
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

/// The events of the newest run, as (kind, body).
fn events(db: &Path) -> (String, Vec<(String, Value)>) {
    let db = RunDb::open(db).expect("open run db");
    let newest = db.runs().expect("runs").into_iter().next().expect("a run");
    let (row, events, _) = db.show(newest.id).expect("show").expect("run exists");
    let events = events
        .into_iter()
        .map(|(k, b)| (k, serde_json::from_str(&b).expect("event JSON")))
        .collect();
    (row.status, events)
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

#[test]
fn a_killed_run_leaves_its_log_and_is_marked_interrupted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let mut child = Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(&db)
        .args(["--task", "hard-rearrange-everything", "--method", "gt"])
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    // Wait until a few steps are recorded, then kill -9.
    let deadline = Instant::now() + Duration::from_secs(120);
    let seen = loop {
        let n = rusqlite_events(&db);
        if n >= 4 {
            break n;
        }
        assert!(Instant::now() < deadline, "the run never got going");
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before it could be killed");
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    child.kill().expect("kill -9");
    let _ = child.wait();

    let (status, events) = events(&db);
    assert_eq!(status, "interrupted");
    assert!(
        events.len() >= seen,
        "{} events after kill, {seen} before",
        events.len()
    );
    assert!(events.iter().all(|(k, _)| k != "finished"));
    assert_eq!(events[0].0, "step-started");
}

/// Events recorded so far, read without marking anything.
fn rusqlite_events(db: &Path) -> usize {
    if !db.exists() {
        return 0;
    }
    // Opening the database would mark a live run interrupted only if its
    // process were gone; the child is alive, so this only reads.
    RunDb::open(db)
        .ok()
        .and_then(|d| {
            let newest = d.runs().ok()?.into_iter().next()?;
            Some(d.show(newest.id).ok()??.1.len())
        })
        .unwrap_or(0)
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
