//! The run log loses nothing: a run whose log fails stops with the robot
//! stopped, and a `kill -9` anywhere in a run leaves every record decided
//! before it, the run marked interrupted and the file sound.

use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use momastage_backend::setup::CobotMagic;
use momastage_core::db::RunDb;
use momastage_core::executor::{Event, EventSink, RunEnd, Unrecorded};
use momastage_core::session::RunOptions;
use momastage_runtime::caps::Robot;
use momastage_tests::{events_so_far, host_binary, plugins_dir, shared_cache, simulated_session};

/// Takes the run log's write lock from a second connection when step 2
/// starts (a writer that never lets go), and lets go once the run has
/// ended, so the run's end can be recorded.
struct SecondWriter {
    path: std::path::PathBuf,
    held: Option<rusqlite::Connection>,
    events: Vec<Event>,
}

impl EventSink for SecondWriter {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        match event {
            Event::StepStarted { index: 2, .. } => {
                let c = rusqlite::Connection::open(&self.path).expect("second connection");
                c.execute_batch("BEGIN IMMEDIATE").expect("write lock");
                self.held = Some(c);
            }
            Event::Finished { .. } => {
                if let Some(c) = self.held.take() {
                    c.execute_batch("ROLLBACK").expect("let go");
                }
            }
            _ => {}
        }
        self.events.push(event.clone());
        Ok(())
    }
}

#[test]
fn a_run_whose_log_cannot_be_written_stops_the_robot_and_ends_log_failed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (builder, sim) = simulated_session();
    let session = builder
        .run_log(&db)
        .run_log_busy_timeout(Duration::from_millis(100))
        .open()
        .expect("session");
    let robot: Arc<dyn Robot> = session.robot().cloned().expect("a robot");
    let devices = sim.get().expect("simulated").devices.clone();
    let task = session.task("medium-breakfast").expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    let id = run.id().expect("recorded");
    let steps = run.plan().expect("plan").plan.clone().expect("a plan");
    assert!(steps.len() > 3, "{steps:?}");
    let mut sink = SecondWriter {
        path: db.clone(),
        held: None,
        events: Vec::new(),
    };
    let report = run.execute(&mut sink).expect("the end is recorded");

    // Step 2 was announced; the telemetry sampled as it started could not
    // be recorded, so it never ran, and nothing after it.
    assert!(
        matches!(&report.end, RunEnd::LogFailed(why) if why.contains("locked by another writer")),
        "{:?}",
        report.end
    );
    assert_eq!(report.executed.len(), 1, "{:?}", report.executed);
    assert!(
        !sink
            .events
            .iter()
            .any(|e| matches!(e, Event::StepStarted { index: 3, .. }))
    );
    assert!(
        !report.safe_stop.devices.is_empty() && report.safe_stop.ok(),
        "{}",
        report.safe_stop
    );
    // The simulated devices, a moment later: the base does not move, the
    // arms do not move (beyond settling onto the measured pose they hold,
    // which lags the truth by at most one feedback period: 1e-4 rad).
    let arms = |d: &CobotMagic| [d.left_arm().truth().joints, d.right_arm().truth().joints];
    let before = arms(&devices);
    robot
        .sleep(Duration::from_millis(500), &Default::default())
        .expect("sleep");
    let base = devices.base().truth();
    assert!(
        base.linear.abs() < 1e-6 && base.angular.abs() < 1e-6,
        "{base:?}"
    );
    let after = arms(&devices);
    for (b, a) in before.iter().zip(&after) {
        for (x, y) in b.iter().zip(a) {
            assert!(
                (x - y).abs() < 1e-4,
                "an arm moved: {before:?} -> {after:?}"
            );
        }
    }

    // The log has the run as far as it could be written, ended log-failed.
    let log = RunDb::open(&db).expect("reopen");
    assert_eq!(
        log.status(id).expect("status").as_deref(),
        Some("log-failed")
    );
    let kinds: Vec<String> = log
        .events(id)
        .expect("events")
        .into_iter()
        .map(|e| e.kind)
        .collect();
    assert_eq!(
        kinds.iter().filter(|k| *k == "step-started").count(),
        2,
        "{kinds:?}"
    );
    assert_eq!(
        kinds.iter().filter(|k| *k == "step-finished").count(),
        1,
        "{kinds:?}"
    );
    assert!(log.integrity_check().expect("check").is_empty());
}

/// A viewer that, when step 2 has started, sets the base driving and
/// panics (a bug on the host's side of a run, with the robot moving).
struct PanicsAtSecondStep(Arc<dyn Robot>);

impl EventSink for PanicsAtSecondStep {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        if let Event::StepStarted { index: 2, .. } = event {
            // A slow, long move of the left arm's first joint.
            let mut target = self.0.arm_state("left").expect("left arm").positions;
            target[0] += 1.0;
            self.0.move_joints("left", &target, 0.1).expect("move");
            self.0.base_set_velocity(0.2, 0.0).expect("drive");
            panic!("a viewer bug");
        }
        Ok(())
    }
}

#[test]
fn a_panic_during_a_watched_run_stops_the_robot_and_does_not_hang() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (builder, sim) = simulated_session();
    let session = builder.run_log(&db).open().expect("session");
    let robot: Arc<dyn Robot> = session.robot().cloned().expect("a robot");
    let devices = sim.get().expect("simulated").devices.clone();
    let task = session.task("medium-breakfast").expect("task");
    // Watching the plugin folder: the watcher thread must end with the run.
    let mut run = session
        .start_run(
            &task,
            RunOptions {
                watch: true,
                ..RunOptions::default()
            },
        )
        .expect("run");
    let id = run.id().expect("recorded");
    run.plan().expect("plan");
    let mut viewer = PanicsAtSecondStep(robot.clone());
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        run.execute(&mut viewer)
    }));
    assert!(outcome.is_err(), "the panic reaches the caller");
    robot
        .sleep(Duration::from_millis(500), &Default::default())
        .expect("sleep");
    let base = devices.base().truth();
    assert!(
        base.linear.abs() < 1e-6 && base.angular.abs() < 1e-6,
        "{base:?}"
    );
    // The arm holds where it was stopped instead of going on to its
    // target.
    let before = devices.left_arm().truth().joints;
    robot
        .sleep(Duration::from_millis(300), &Default::default())
        .expect("sleep");
    let after = devices.left_arm().truth().joints;
    assert!(
        before.iter().zip(&after).all(|(a, b)| (a - b).abs() < 1e-6),
        "the left arm still moves: {before:?} -> {after:?}"
    );
    let log = RunDb::open(&db).expect("reopen");
    assert_eq!(
        log.status(id).expect("status").as_deref(),
        Some("interrupted")
    );
    let summary = log.summary(id).expect("summary").expect("a summary");
    assert_eq!(summary["reason"], "the host panicked", "{summary}");
}

/// What a killed run had printed: the live view prints each record after
/// the run log took it, so each line is a record that must survive.
#[derive(Debug, Default)]
struct Printed {
    attempts: usize,
    started: usize,
    finished: usize,
    deviations: usize,
    replans: usize,
}

impl Printed {
    fn of(lines: &[String]) -> Printed {
        let mut p = Printed::default();
        for l in lines {
            if l.starts_with("  attempt ") {
                p.attempts += 1;
            } else if l.starts_with('[') && l.contains("] ") {
                p.started += 1;
            } else if l.starts_with("        ok in ") || l.starts_with("        FAILED ") {
                p.finished += 1;
            } else if l.starts_with("  ! deviation") {
                p.deviations += 1;
            } else if l.starts_with("  ~ replanned") {
                p.replans += 1;
            }
        }
        p
    }
}

/// A small deterministic generator for the kill points (xorshift).
struct Points(u64);

impl Points {
    fn next(&mut self, below: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % below
    }
}

/// One run killed once `target` events are in its log (0: as soon as it
/// has printed anything); whether it was still running when killed.
fn kill_at(db: &Path, target: usize) -> (bool, Vec<String>) {
    let mut child = Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(db)
        // A missed grasp makes replans and their attempts part of the run.
        .args([
            "--task",
            "hard-rearrange-everything",
            "--force",
            "grasp-miss@1",
        ])
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let lines: Arc<Mutex<Vec<String>>> = Arc::default();
    let reader = {
        let lines = lines.clone();
        let out = child.stdout.take().expect("stdout");
        std::thread::spawn(move || {
            for l in std::io::BufReader::new(out).lines() {
                let Ok(l) = l else { break };
                lines.lock().expect("lines").push(l);
            }
        })
    };
    // Generous: a loaded machine may first compile every component.
    let deadline = Instant::now() + Duration::from_secs(600);
    let alive = loop {
        let printed = !lines.lock().expect("lines").is_empty();
        if printed && events_so_far(db) >= target {
            break true;
        }
        if let Ok(Some(_)) = child.try_wait() {
            break false;
        }
        assert!(Instant::now() < deadline, "the run never got going");
        std::thread::sleep(Duration::from_millis(1));
    };
    let _ = child.kill();
    let _ = child.wait();
    // Everything the run wrote before it died arrives; then end of file.
    let _ = reader.join();
    let lines = std::mem::take(&mut *lines.lock().expect("lines"));
    (alive, lines)
}

#[test]
fn a_run_killed_anywhere_keeps_every_record_decided_before_the_kill() {
    const POINTS: usize = 20;
    let seed = std::env::var("MOMASTAGE_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(1, |d| d.as_nanos() as u64 | 1)
        });
    let mut points = Points(seed);
    // The task's run has about 40 events; some points fall in planning
    // (0), most among the steps.
    let targets: Vec<usize> = (0..POINTS).map(|_| points.next(40) as usize).collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let results: Vec<(usize, bool, Vec<String>, std::path::PathBuf)> =
        std::thread::scope(|scope| {
            let chunks: Vec<Vec<(usize, usize)>> = (0..4)
                .map(|w| {
                    targets
                        .iter()
                        .copied()
                        .enumerate()
                        .filter(|(i, _)| i % 4 == w)
                        .collect()
                })
                .collect();
            let handles: Vec<_> = chunks
                .into_iter()
                .map(|chunk| {
                    let dir = dir.path();
                    scope.spawn(move || {
                        chunk
                            .into_iter()
                            .map(|(i, target)| {
                                let db = dir.join(format!("runs-{i}.sqlite"));
                                let (alive, lines) = kill_at(&db, target);
                                (target, alive, lines, db)
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().expect("worker"))
                .collect()
        });

    let mut killed = 0;
    for (target, alive, lines, db) in &results {
        let at = format!("seed {seed}, kill after {target} events");
        let log = RunDb::open(db).expect("reopen");
        assert!(
            log.integrity_check().expect("integrity check").is_empty(),
            "{at}"
        );
        let runs = log.runs().expect("runs");
        let Some(row) = runs.first() else {
            // Killed before the run was recorded: nothing was decided.
            assert!(Printed::of(lines).started == 0, "{at}: {lines:?}");
            continue;
        };
        if !*alive {
            // The run ended before the kill point: a complete record.
            assert_ne!(row.status, "running", "{at}");
            continue;
        }
        killed += 1;
        assert!(
            row.status == "interrupted" || row.ended_at.is_some(),
            "{at}: {}",
            row.status
        );
        let (_, _, attempts) = log.show(row.id).expect("show").expect("the run");
        let events = log.events(row.id).expect("events");
        let count = |kind: &str| events.iter().filter(|e| e.kind == kind).count();
        let printed = Printed::of(lines);
        assert!(attempts.len() >= printed.attempts, "{at}: {printed:?}");
        assert!(
            count("step-started") >= printed.started,
            "{at}: {printed:?}"
        );
        assert!(
            count("step-finished") >= printed.finished,
            "{at}: {printed:?}"
        );
        assert!(
            count("deviation") >= printed.deviations,
            "{at}: {printed:?}"
        );
        assert!(count("replanned") >= printed.replans, "{at}: {printed:?}");
        // A replan's attempts are in the log before the replan is
        // announced.
        if count("replanned") > 0 {
            assert!(
                attempts.iter().any(|a| a.purpose == "replan"),
                "{at}: {attempts:?}"
            );
        }
        // Each finished step has its step row and snapshot with it.
        let snapshots = log.snapshots(row.id).expect("snapshots");
        let after_steps = snapshots
            .iter()
            .filter(|(label, _)| label.starts_with("after step"))
            .count();
        assert_eq!(after_steps, count("step-finished"), "{at}");
    }
    assert!(
        killed >= POINTS / 2,
        "seed {seed}: only {killed} of {POINTS} runs were still going when killed"
    );
}
