//! One stop path, proven on every way a step or a run ends: a capability
//! implementation that panics, a panic that unwinds through a skill call,
//! an arm that falls silent mid-run, a stale gripper reading, SIGTERM and
//! a second Ctrl-C to the host process. In process, each test asserts on
//! the simulated devices themselves (the base's true velocity, the arm's
//! joints against their targets), not on what the drivers report; across
//! processes, where the simulation lives in the child, on the run log and
//! the stop report the host prints.

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use momastage_backend::robot::DriverRobot;
use momastage_backend::setup::{self, CobotMagic, PiperFault, SimRobot, SimSetup};
use momastage_core::executor::{Event, EventSink, RunEnd, Unrecorded};
use momastage_core::monitor;
use momastage_core::session::RunOptions;
use momastage_runtime::caps::{
    ActionChunk, ArmState, CallControl, CapabilityError, GripperReading, Image, Observation,
    OdometryReading, Pose, Pose2d, Robot, SafeStop,
};
use momastage_runtime::engine::{Runtime, RuntimeOptions};
use momastage_runtime::grants::Grants;
use momastage_runtime::plugin::{LoadReport, Loader};
use momastage_runtime::skills::{FailureKind, SkillRunner};
use momastage_scene::Scene;
use momastage_ssg as ssg;
use momastage_tests::{
    host_binary, newest_run, plugin, plugins_dir, program, shared_cache, wait_for_events,
};

fn kitchen() -> Scene {
    Scene::load("cobot-magic-kitchen").expect("built-in scene")
}

fn runtime() -> Runtime {
    Runtime::with_options(RuntimeOptions {
        cache_dir: Some(shared_cache()),
        ..RuntimeOptions::default()
    })
    .expect("runtime")
}

fn load(rt: &Runtime, files: &[std::path::PathBuf], grants: Grants) -> LoadReport {
    let report = Loader::new(rt)
        .expect("loader")
        .with_grants(grants)
        .load_files(files, Some(&kitchen()));
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    report
}

fn node<'a>(report: &'a LoadReport, id: &str) -> &'a ssg::SkillNode {
    report
        .plugins
        .iter()
        .flat_map(|p| &p.nodes)
        .find(|n| n.id.as_str() == id)
        .unwrap_or_else(|| panic!("no node {id}"))
}

/// Let `d` of robot time pass on the simulated robot.
fn wait(robot: &dyn Robot, d: Duration) {
    robot.sleep(d, &CallControl::default()).expect("sleep");
}

/// The simulated devices after `settle` of robot time: the base has no
/// velocity and no velocity target, and each arm stands at its target.
fn assert_all_safe(robot: &dyn Robot, devices: &CobotMagic, settle: Duration) {
    wait(robot, settle);
    let base = devices.base().truth();
    assert_eq!(base.target, (0.0, 0.0), "{base:?}");
    assert_eq!((base.linear, base.angular), (0.0, 0.0), "{base:?}");
    for (name, arm) in [("left", devices.left_arm()), ("right", devices.right_arm())] {
        let before = arm.truth();
        assert_eq!(
            before.joints, before.targets,
            "the {name} arm is at its target"
        );
        wait(robot, Duration::from_millis(200));
        assert_eq!(
            arm.truth().joints,
            before.joints,
            "the {name} arm stays still"
        );
    }
}

/// Which capability of the robot panics, and after how many calls of it.
#[derive(Debug, Clone, Copy)]
struct PanicAt {
    method: &'static str,
    after: usize,
}

/// The simulated robot, with one capability that panics once armed.
struct Panicky {
    inner: Arc<DriverRobot>,
    at: Mutex<Option<PanicAt>>,
    seen: AtomicUsize,
}

impl Panicky {
    fn new(inner: Arc<DriverRobot>) -> Panicky {
        Panicky {
            inner,
            at: Mutex::new(None),
            seen: AtomicUsize::new(0),
        }
    }

    /// Panic in `method` on its call after the next `after`.
    fn arm(&self, method: &'static str, after: usize) {
        self.seen.store(0, Ordering::SeqCst);
        *self.at.lock().unwrap_or_else(PoisonError::into_inner) = Some(PanicAt { method, after });
    }

    fn disarm(&self) {
        *self.at.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }

    fn check(&self, method: &str) {
        let at = *self.at.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(at) = at
            && at.method == method
            && self.seen.fetch_add(1, Ordering::SeqCst) >= at.after
        {
            panic!("{method} is broken (injected by the test)");
        }
    }
}

impl Robot for Panicky {
    fn arms(&self) -> Vec<String> {
        self.check("arms");
        self.inner.arms()
    }
    fn move_joints(&self, arm: &str, p: &[f64], speed: f64) -> Result<(), CapabilityError> {
        self.check("move_joints");
        self.inner.move_joints(arm, p, speed)
    }
    fn move_pose(&self, arm: &str, target: Pose, speed: f64) -> Result<(), CapabilityError> {
        self.check("move_pose");
        self.inner.move_pose(arm, target, speed)
    }
    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError> {
        self.check("move_home");
        self.inner.move_home(arm, speed)
    }
    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<ArmState, CapabilityError> {
        self.check("arm_wait");
        self.inner.arm_wait(arm, timeout, control)
    }
    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError> {
        self.check("arm_halt");
        self.inner.arm_halt(arm)
    }
    fn arm_state(&self, arm: &str) -> Result<ArmState, CapabilityError> {
        self.check("arm_state");
        self.inner.arm_state(arm)
    }
    fn grippers(&self) -> Vec<String> {
        self.check("grippers");
        self.inner.grippers()
    }
    fn gripper_command(&self, g: &str, width: f64, effort: f64) -> Result<(), CapabilityError> {
        self.check("gripper_command");
        self.inner.gripper_command(g, width, effort)
    }
    fn gripper_wait(
        &self,
        g: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        self.check("gripper_wait");
        self.inner.gripper_wait(g, timeout, control)
    }
    fn gripper_state(&self, g: &str) -> Result<GripperReading, CapabilityError> {
        self.check("gripper_state");
        self.inner.gripper_state(g)
    }
    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError> {
        self.check("base_set_velocity");
        self.inner.base_set_velocity(linear, angular)
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        self.check("base_stop");
        self.inner.base_stop()
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        self.check("base_odometry");
        self.inner.base_odometry()
    }
    fn region_goal(&self, region: &str) -> Result<Pose2d, CapabilityError> {
        self.check("region_goal");
        self.inner.region_goal(region)
    }
    fn cameras(&self) -> Vec<String> {
        self.check("cameras");
        self.inner.cameras()
    }
    fn capture(&self, camera: &str) -> Result<Image, CapabilityError> {
        self.check("capture");
        self.inner.capture(camera)
    }
    fn run_policy(&self, name: &str, obs: Observation) -> Result<ActionChunk, CapabilityError> {
        self.check("run_policy");
        self.inner.run_policy(name, obs)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        self.check("sleep");
        self.inner.sleep(d, control)
    }
    fn virtual_clock(&self) -> bool {
        self.inner.virtual_clock()
    }
    fn make_safe(&self) -> SafeStop {
        self.inner.make_safe()
    }
}

fn simulated() -> SimRobot {
    setup::simulated(&kitchen(), &SimSetup::default()).expect("simulation")
}

#[test]
fn a_capability_that_panics_fails_the_step_and_leaves_the_robot_safe() {
    let rt = runtime();
    let report = load(
        &rt,
        &[plugin("navigate"), plugin("arm-actions")],
        Grants::bundled(),
    );
    let sim = simulated();
    let robot = Arc::new(Panicky::new(sim.robot.clone()));
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, robot.clone(), Some(&kitchen())).expect("runner");

    // The base is driving when its odometry panics.
    robot.arm("base_odometry", 10);
    let drive = node(&report, "navigate-from-dining-table-to-cupboard");
    let out = runner.execute(drive, &[]);
    assert_eq!(out.failure, Some(FailureKind::Trap), "{out:?}");
    assert_eq!(
        out.message,
        "navigate-from-dining-table-to-cupboard stopped: the host panicked in base.odometry(): \
         base_odometry is broken (injected by the test)"
    );
    assert!(
        sim.devices.base().truth().commands > 0,
        "the base was commanded before the panic"
    );
    assert!(
        !runner.is_live(drive.id.as_str()),
        "the instance is dropped"
    );
    robot.disarm();
    assert_all_safe(robot.as_ref(), &sim.devices, Duration::from_millis(400));

    // The arm is on its way to the lift pose when the wait panics.
    let start = sim.devices.left_arm().truth().joints;
    robot.arm("arm_wait", 0);
    let out = runner.execute(node(&report, "left-arm-lift"), &[]);
    assert_eq!(out.failure, Some(FailureKind::Trap), "{out:?}");
    assert!(
        out.message
            .starts_with("left-arm-lift stopped: the host panicked in arm.wait(left, "),
        "{out:?}"
    );
    robot.disarm();
    assert_all_safe(robot.as_ref(), &sim.devices, Duration::from_millis(400));
    let held = sim.devices.left_arm().truth();
    assert!(
        (held.joints[1] - start[1]).abs() < 0.2,
        "held near {start:?}, short of the lift pose: {:?}",
        held.joints
    );

    // The runner goes on with fresh instances.
    let out = runner.execute(node(&report, "left-arm-open-gripper"), &[]);
    assert!(out.ok(), "{out:?}");
}

#[test]
fn a_panic_that_unwinds_through_a_skill_call_still_leaves_the_robot_safe() {
    let rt = runtime();
    // The probe sleeps through WASI: the sleep's pollable calls the robot
    // from inside WASI's own host functions, where a panic unwinds.
    let report = load(&rt, &[program("wasi-probe")], Grants::none());
    let sim = simulated();
    let robot = Arc::new(Panicky::new(sim.robot.clone()));
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, robot.clone(), Some(&kitchen())).expect("runner");

    // Something moved the base before the call (a skill that ran before,
    // an operator): the call's way out must stop it.
    for _ in 0..25 {
        robot.base_set_velocity(0.4, 0.0).expect("drive");
        wait(sim.robot.as_ref(), Duration::from_millis(20));
    }
    assert!(sim.devices.base().truth().linear > 0.1);

    robot.arm("sleep", 0);
    let probe = node(&report, "probe").clone();
    let unwound =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| runner.execute(&probe, &[])));
    let payload = unwound.expect_err("the panic unwinds out of the call");
    let message = payload
        .downcast_ref::<String>()
        .cloned()
        .unwrap_or_default();
    assert_eq!(message, "sleep is broken (injected by the test)");
    robot.disarm();
    assert_all_safe(sim.robot.as_ref(), &sim.devices, Duration::from_millis(400));

    // The instance the panic went through was dropped: the next call runs
    // on a fresh one.
    assert!(!runner.is_live("probe"));
    let out = runner.execute(&probe, &[]);
    assert!(out.ok(), "{out:?}");
}

#[test]
fn a_stale_gripper_reading_fails_the_step_and_the_silent_arm_is_halted() {
    let rt = runtime();
    let report = load(&rt, &[plugin("arm-actions")], Grants::bundled());
    let sim = simulated();
    let mut runner = SkillRunner::new(&rt, &report.plugins, sim.robot.clone(), Some(&kitchen()))
        .expect("runner");
    let scene = kitchen();
    let before = monitor::initial_state(sim.robot.as_ref(), &scene).expect("initial state");

    // The left arm's feedback stops reaching the host as its gripper is
    // told to open; the arm still takes commands. The last reading, frozen,
    // must not pass for jaws that have stopped.
    sim.devices.left_arm().inject(PiperFault::FeedbackLoss);
    let out = runner.execute(node(&report, "left-arm-open-gripper"), &[]);
    assert_eq!(out.failure, Some(FailureKind::Other), "{out:?}");
    assert!(
        out.message.contains("left gripper: the last reading is"),
        "the failure names the stale reading: {out:?}"
    );
    // The monitor confirms nothing from the stale reading.
    let seen = monitor::observe(sim.robot.as_ref(), &scene, &before, &before);
    assert!(!seen.matches());
    assert!(
        seen.no_feedback.iter().any(|d| d == "left gripper"),
        "{seen:?}"
    );

    // The driver halted the arm, and the arm itself stands still.
    let left = sim.robot.drivers().arm("left").expect("left arm");
    assert!(left.client().halted().is_some(), "the left arm is halted");
    assert_all_safe(sim.robot.as_ref(), &sim.devices, Duration::from_millis(400));
}

/// Injects a fault the moment the first left-arm step starts, and keeps
/// every event.
struct SilenceLeftArm {
    devices: Arc<CobotMagic>,
    injected: bool,
    events: Vec<Event>,
}

impl EventSink for SilenceLeftArm {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        if let Event::StepStarted { node, .. } = event
            && node.starts_with("left-arm-")
            && !self.injected
        {
            self.devices.left_arm().inject(PiperFault::FeedbackLoss);
            self.injected = true;
        }
        self.events.push(event.clone());
        Ok(())
    }
}

#[test]
fn an_arm_falling_silent_mid_run_is_a_deviation_and_the_arm_is_halted() {
    let (builder, slot) = momastage_tests::simulated_session();
    let session = builder.open().expect("session");
    let sim = slot.get().expect("the simulation");
    let task = session.task("easy-plate-to-cupboard").expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    run.plan().expect("plan");
    let mut sink = SilenceLeftArm {
        devices: sim.devices.clone(),
        injected: false,
        events: Vec::new(),
    };
    let report = run.execute(&mut sink).expect("execute");
    assert!(sink.injected, "a left-arm step ran: {:?}", sink.events);

    // The step the arm fell silent in failed, and the monitor saw no
    // feedback from the left gripper: a deviation.
    let first = sink
        .events
        .iter()
        .find_map(|e| match e {
            Event::StepFinished { node, outcome, .. } if node.starts_with("left-arm-") => {
                Some(outcome.clone())
            }
            _ => None,
        })
        .expect("the left-arm step finished");
    assert!(!first.ok(), "{first:?}");
    let deviation = sink
        .events
        .iter()
        .find_map(|e| match e {
            Event::Deviation { mismatches, .. } => Some(mismatches.clone()),
            _ => None,
        })
        .expect("a deviation");
    assert!(
        deviation
            .iter()
            .any(|m| m.starts_with("left gripper: no feedback (")),
        "{deviation:?}"
    );
    assert_ne!(report.end, RunEnd::Succeeded, "{report:?}");

    // The run's own stop halted the silent arm, and the devices say so.
    let arm_left = report
        .safe_stop
        .devices
        .iter()
        .find(|d| d.device == "arm left")
        .expect("the left arm in the stop report");
    assert!(arm_left.action.starts_with("halted"), "{arm_left:?}");
    assert!(report.safe_stop.ok(), "{}", report.safe_stop);
    let left = sim.robot.drivers().arm("left").expect("left arm");
    assert!(left.client().halted().is_some());
    assert_all_safe(sim.robot.as_ref(), &sim.devices, Duration::from_millis(400));
}

/// `momastage-host run` of a long task on the simulated robot, recording
/// into `db`, with `stdout` as given.
fn spawn_run(db: &Path, stdout: Stdio) -> Child {
    Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(db)
        .args(["--task", "hard-rearrange-everything", "--method", "gt"])
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .stdout(stdout)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn momastage-host")
}

fn signal(child: &Child, sig: &str) {
    let sent = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success(), "kill {sig}");
}

#[test]
fn sigterm_cancels_the_run_makes_the_robot_safe_and_the_log_says_so() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let mut child = spawn_run(&db, Stdio::null());
    wait_for_events(&db, &mut child, 2);
    signal(&child, "-TERM");
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    // The handler's stop, device by device.
    let report = stderr
        .split("cancel: the robot is stopped; the run ends now (Ctrl-C again to exit at once)\n")
        .nth(1)
        .unwrap_or_else(|| panic!("no stop report: {stderr}"));
    let lines: Vec<&str> = report.lines().take(3).collect();
    assert_eq!(lines[0], "  base: stopped", "{stderr}");
    for (line, arm) in lines[1..].iter().zip(["left", "right"]) {
        assert!(
            line.starts_with(&format!("  arm {arm}: held at the pose measured")),
            "{stderr}"
        );
    }

    let log = newest_run(&db);
    assert_eq!(log.status, "cancelled");
    let (kind, end) = log.events.last().expect("events");
    assert_eq!(kind, "finished");
    assert_eq!(end["end"]["end"], "cancelled");
    // The run's own stop at its end, as the child recorded it.
    let summary = log.summary.expect("summary");
    let devices = summary["safe_stop"]["devices"]
        .as_array()
        .unwrap_or_else(|| panic!("no stop in the summary: {summary}"));
    let names: Vec<&str> = devices
        .iter()
        .map(|d| d["device"].as_str().unwrap_or_default())
        .collect();
    assert_eq!(names, ["base", "arm left", "arm right"], "{summary}");
    assert!(
        devices.iter().all(|d| d["error"].is_null()),
        "every device made safe: {summary}"
    );
}

/// Writes into the pipe that is the child's standard output until it is
/// full (nobody reads it), so the child blocks at its next line and stays
/// alive however quickly its run would end. Counts what it wrote.
fn fill(mut pipe: std::io::PipeWriter, written: Arc<AtomicUsize>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let chunk = [b'.'; 512];
        // Ends when the test drops the reading end.
        while pipe.write_all(&chunk).is_ok() {
            written.fetch_add(chunk.len(), Ordering::SeqCst);
        }
    })
}

/// Reads `from` into a shared string as it arrives.
fn collect(mut from: impl Read + Send + 'static) -> Arc<Mutex<String>> {
    let text = Arc::new(Mutex::new(String::new()));
    let into = text.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = from.read(&mut buf) {
            if n == 0 {
                break;
            }
            into.lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    });
    text
}

fn wait_for_text(text: &Mutex<String>, want: &str) {
    let deadline = Instant::now() + Duration::from_secs(600);
    while !text
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .contains(want)
    {
        assert!(
            Instant::now() < deadline,
            "{want:?} never appeared: {}",
            text.lock().unwrap_or_else(PoisonError::into_inner)
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_second_ctrl_c_makes_the_robot_safe_again_and_exits_130() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (reader, writer) = std::io::pipe().expect("pipe");
    let mut child = spawn_run(&db, Stdio::from(writer.try_clone().expect("pipe")));
    let stderr = collect(child.stderr.take().expect("stderr"));
    wait_for_events(&db, &mut child, 2);

    // Fill the child's standard output: its run thread blocks at its next
    // line, so only the signal handler can end the process.
    let written = Arc::new(AtomicUsize::new(0));
    let filler = fill(writer, written.clone());
    let mut last = (usize::MAX, Instant::now());
    loop {
        let now = written.load(Ordering::SeqCst);
        if now != last.0 {
            last = (now, Instant::now());
        } else if now > 0 && last.1.elapsed() > Duration::from_millis(300) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }

    signal(&child, "-INT");
    wait_for_text(
        &stderr,
        "cancel: the robot is stopped; the run ends now (Ctrl-C again to exit at once)\n",
    );
    assert!(
        child.try_wait().expect("try_wait").is_none(),
        "the blocked run outlives the first Ctrl-C"
    );
    signal(&child, "-INT");
    let status = child.wait().expect("wait");
    assert_eq!(status.code(), Some(130));
    let stderr = stderr
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .clone();
    let again = stderr
        .split("cancel: the robot is stopped again; exiting now\n")
        .nth(1)
        .unwrap_or_else(|| panic!("no second stop report: {stderr}"));
    assert!(
        again.starts_with("  base: stopped\n  arm left: "),
        "{stderr}"
    );
    drop(reader);
    filler.join().expect("filler");
    // The process ended before the run could: the log says so.
    assert_eq!(newest_run(&db).status, "interrupted");
}
