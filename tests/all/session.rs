//! The run API on the simulated Cobot Magic: a session opened by its
//! builder, a run's events through a channel, the run log, and a cancel
//! from the event stream that leaves the base stopped.

use std::sync::Arc;

use momastage_backend::setup::{self, SimSetup};
use momastage_core::executor::{Event, EventSink, RunEnd, Unrecorded};
use momastage_core::session::{
    Backend, BackendInfo, CancelHandle, RunOptions, Session, SessionBuilder, Task,
};
use momastage_runtime::caps::Robot;
use momastage_runtime::engine::RuntimeOptions;
use momastage_tests::{newest_run, plugins_dir, shared_cache};

fn builder(db: &std::path::Path) -> SessionBuilder {
    Session::builder()
        .scene("cobot-magic-kitchen")
        .plugins(plugins_dir())
        .runtime(RuntimeOptions {
            cache_dir: Some(shared_cache()),
            ..RuntimeOptions::default()
        })
        .robot(|scene| {
            let sim = setup::simulated(scene, &SimSetup::default())?;
            Ok(Backend {
                robot: sim.robot,
                world: Some(sim.world),
                info: BackendInfo::simulated(0, "off"),
            })
        })
        .run_log(db)
}

#[test]
fn a_run_streams_its_events_and_is_recorded() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let session = builder(&db).open().expect("session");
    let task = session.task("easy-plate-to-cupboard").expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    let planned = run.plan().expect("plan");
    let steps = planned.plan.as_ref().expect("a verified plan").len();
    let attempts = planned.attempts.len();
    assert!(planned.verified);

    let (tx, rx) = std::sync::mpsc::channel();
    let report = run.execute(&mut tx.clone()).expect("execute");
    drop(tx);
    let events: Vec<Event> = rx.iter().collect();

    assert_eq!(report.end, RunEnd::Succeeded, "{report:?}");
    assert_eq!(report.completed.len(), steps);
    let started = events
        .iter()
        .filter(|e| matches!(e, Event::StepStarted { .. }))
        .count();
    assert_eq!(started, steps);
    assert_eq!(
        events.last(),
        Some(&Event::Finished {
            end: RunEnd::Succeeded
        })
    );
    assert!(task.goals.iter().all(|g| g.holds(&report.final_state)));

    let logged = newest_run(&db);
    assert_eq!(logged.status, "succeeded");
    assert_eq!(
        logged.events.len(),
        events.len(),
        "every event is in the log"
    );
    // The planning round's attempts, then one per semantic check.
    assert_eq!(
        logged.verdicts.len(),
        attempts + report.semantic_checks,
        "every attempt is in the log: {:?}",
        logged.verdicts
    );
}

/// Forwards events and cancels the run when the second step starts, as a
/// stop button pressed mid-run would.
struct StopAtSecondStep {
    cancel: CancelHandle,
    events: Vec<Event>,
}

impl EventSink for StopAtSecondStep {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        if let Event::StepStarted { index: 2, .. } = event {
            self.cancel.cancel();
        }
        self.events.push(event.clone());
        Ok(())
    }
}

#[test]
fn a_cancel_mid_run_ends_it_cancelled_with_the_base_stopped() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let session = builder(&db).open().expect("session");
    let robot: Arc<dyn Robot> = session.robot().cloned().expect("a robot");
    let task = session.task("medium-breakfast").expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    run.plan().expect("plan");
    let mut sink = StopAtSecondStep {
        cancel: run.cancel_handle(),
        events: Vec::new(),
    };
    let report = run.execute(&mut sink).expect("execute");

    assert_eq!(report.end, RunEnd::Cancelled, "{report:?}");
    assert_eq!(report.completed.len(), 1, "only the first step ran");
    assert!(matches!(
        sink.events.last(),
        Some(Event::Finished {
            end: RunEnd::Cancelled
        })
    ));
    // The simulated base, measured a moment later, does not move.
    robot
        .sleep(std::time::Duration::from_millis(300), &Default::default())
        .expect("sleep");
    let odom = robot.base_odometry().expect("odometry");
    assert!(
        odom.linear.abs() < 1e-3 && odom.angular.abs() < 1e-3,
        "{odom:?}"
    );
    assert_eq!(newest_run(&db).status, "cancelled");
}

#[test]
fn a_session_without_a_robot_plans_but_does_not_run() {
    let session = Session::builder()
        .plugins(plugins_dir())
        .runtime(RuntimeOptions {
            cache_dir: Some(shared_cache()),
            ..RuntimeOptions::default()
        })
        .open()
        .expect("session");
    let task = Task::from_scene(session.scene(), "easy-plate-to-cupboard").expect("task");
    let out = session.plan(&task, &RunOptions::default()).expect("plan");
    assert!(out.planned.plan.is_some() && out.planned.verified);
    let err = session
        .start_run(&task, RunOptions::default())
        .expect_err("no robot");
    assert!(err.to_string().contains("no robot"), "{err}");
}
