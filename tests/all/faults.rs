//! Faults on the CAN buses of the simulated Cobot Magic during a whole
//! run: what the host makes of them, that the run ends with the right
//! outcome, that the simulated devices end stopped, and that the run log
//! holds every event the run emitted. The drivers' own reactions and
//! their timing are measured in `drivers/sim/tests/all/faults.rs`.

use std::sync::Arc;
use std::time::Duration;

use momastage_backend::setup::{CobotMagic, TracerFault};
use momastage_can::FaultConfig;
use momastage_core::db::RunDb;
use momastage_core::executor::{Event, EventSink, RunEnd, RunReport, Unrecorded};
use momastage_core::session::RunOptions;
use momastage_runtime::caps::{CallControl, Robot};

/// What to do to the buses, and when.
#[derive(Debug, Clone, Copy)]
enum Fault {
    /// Every frame on the base's bus is lost from the first navigation on.
    BaseBusDead,
    /// The base's e-stop latches as the first navigation starts.
    BaseEmergencyStop,
}

/// Injects the fault at the first navigation step and keeps every event.
struct Inject {
    devices: Arc<CobotMagic>,
    fault: Option<Fault>,
    injected_at: Option<usize>,
    events: Vec<Event>,
}

impl EventSink for Inject {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        if let Event::StepStarted { node, index, .. } = event
            && node.starts_with("navigate-")
            && self.injected_at.is_none()
            && let Some(fault) = self.fault
        {
            match fault {
                Fault::BaseBusDead => self.devices.buses()[2].set_faults(FaultConfig {
                    loss: 1.0,
                    ..FaultConfig::NONE
                }),
                Fault::BaseEmergencyStop => self.devices.base().inject(TracerFault::EmergencyStop),
            }
            self.injected_at = Some(*index);
        }
        self.events.push(event.clone());
        Ok(())
    }
}

/// The base's truth after `settle` of robot time: no velocity, no target.
fn assert_base_stopped(robot: &dyn Robot, devices: &CobotMagic, settle: Duration) {
    robot.sleep(settle, &CallControl::default()).expect("sleep");
    let base = devices.base().truth();
    assert_eq!(base.target, (0.0, 0.0), "{base:?}");
    assert_eq!((base.linear, base.angular), (0.0, 0.0), "{base:?}");
}

/// The arms' truth: at their targets and still over 200 ms.
fn assert_arms_still(robot: &dyn Robot, devices: &CobotMagic) {
    for (name, arm) in [("left", devices.left_arm()), ("right", devices.right_arm())] {
        let before = arm.truth();
        assert_eq!(
            before.joints, before.targets,
            "the {name} arm is at its target"
        );
        robot
            .sleep(Duration::from_millis(200), &CallControl::default())
            .expect("sleep");
        assert_eq!(
            arm.truth().joints,
            before.joints,
            "the {name} arm stays still"
        );
    }
}

struct Outcome {
    report: RunReport,
    events: Vec<Event>,
    injected_at: Option<usize>,
    devices: Arc<CobotMagic>,
    robot: Arc<dyn Robot>,
    /// The run log's events of this run, and its recorded status.
    logged: Vec<String>,
    status: String,
}

/// Run `task` on a fresh simulated robot with `faults` on every bus from
/// the start and `fault` injected at the first navigation.
fn run(task: &str, faults: FaultConfig, fault: Option<Fault>) -> Outcome {
    let dir = tempfile::tempdir().expect("tempdir");
    let db_path = dir.path().join("runs.sqlite");
    let (builder, slot) = momastage_tests::simulated_session();
    let session = builder.run_log(&db_path).open().expect("session");
    let sim = slot.get().expect("the simulation");
    for bus in sim.devices.buses() {
        bus.set_faults(faults);
    }
    let task = session.task(task).expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    run.plan().expect("plan");
    let id = run.id().expect("recorded");
    let mut sink = Inject {
        devices: sim.devices.clone(),
        fault,
        injected_at: None,
        events: Vec::new(),
    };
    let report = run.execute(&mut sink).expect("execute");
    let db = RunDb::open(&db_path).expect("run log");
    let logged: Vec<String> = db
        .events(id)
        .expect("events")
        .into_iter()
        .map(|e| e.kind)
        .collect();
    let status = db.show(id).expect("show").expect("the run").0.status;
    Outcome {
        report,
        events: sink.events,
        injected_at: sink.injected_at,
        devices: sim.devices.clone(),
        robot: sim.robot.clone(),
        logged,
        status,
    }
}

/// The kinds of `events`, as the run log names them.
fn kinds(events: &[Event]) -> Vec<String> {
    events
        .iter()
        .map(|e| {
            serde_json::to_value(e).expect("event JSON")["event"]
                .as_str()
                .expect("a kind")
                .to_owned()
        })
        .collect()
}

fn first_navigation_failed(o: &Outcome) -> bool {
    let at = o.injected_at.expect("a navigation step ran");
    o.events.iter().any(|e| {
        matches!(e, Event::StepFinished { index, outcome, .. } if *index == at && !outcome.ok())
    })
}

#[test]
fn a_base_bus_that_loses_every_frame_mid_drive_ends_the_run_with_the_base_stopped() {
    let o = run(
        "easy-plate-to-cupboard",
        FaultConfig::NONE,
        Some(Fault::BaseBusDead),
    );
    assert!(first_navigation_failed(&o), "{:?}", kinds(&o.events));
    assert!(
        o.events
            .iter()
            .any(|e| matches!(e, Event::Deviation { .. })),
        "the failed drive is a deviation: {:?}",
        kinds(&o.events)
    );
    assert_ne!(o.report.end, RunEnd::Succeeded, "{:?}", o.report.end);
    // Nothing lost: every event the run emitted is in the log, in order,
    // and the log says how the run ended.
    assert_eq!(o.logged, kinds(&o.events));
    assert_eq!(o.status, o.report.end.status());
    // No command reaches the base any more: its own command timeout
    // (500 ms) stopped it.
    assert_base_stopped(o.robot.as_ref(), &o.devices, Duration::from_millis(600));
    assert_arms_still(o.robot.as_ref(), &o.devices);
}

#[test]
fn a_base_emergency_stop_mid_drive_fails_the_drive_and_ends_the_run_stopped() {
    let o = run(
        "easy-plate-to-cupboard",
        FaultConfig::NONE,
        Some(Fault::BaseEmergencyStop),
    );
    assert!(first_navigation_failed(&o), "{:?}", kinds(&o.events));
    assert_ne!(o.report.end, RunEnd::Succeeded, "{:?}", o.report.end);
    assert_eq!(o.logged, kinds(&o.events));
    assert_eq!(o.status, o.report.end.status());
    assert_base_stopped(o.robot.as_ref(), &o.devices, Duration::from_millis(300));
    assert_arms_still(o.robot.as_ref(), &o.devices);
}

#[test]
fn one_frame_in_ten_lost_on_every_bus_still_completes_an_easy_task() {
    let o = run(
        "easy-plate-to-cupboard",
        FaultConfig {
            loss: 0.1,
            seed: 7,
            ..FaultConfig::NONE
        },
        None,
    );
    assert_eq!(o.report.end, RunEnd::Succeeded, "{:?}", kinds(&o.events));
    assert_eq!(o.logged, kinds(&o.events));
    assert_eq!(o.status, "succeeded");
    assert_base_stopped(o.robot.as_ref(), &o.devices, Duration::from_millis(300));
    assert_arms_still(o.robot.as_ref(), &o.devices);
}
