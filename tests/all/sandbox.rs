//! The hostile-plugin corpus (`tests/programs/`) against the sandbox: each
//! program gives a clear error — a load failure naming the file and the
//! reason, or a step outcome of the right failure kind — the robot is made
//! safe, and a well-behaved plugin beside it keeps serving.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use momastage_harness::{MockRobot, RobotSetup};
use momastage_runtime::caps::{
    ActionChunk, ArmState, CallControl, CapabilityError, GripperReading, Image, Observation,
    OdometryReading, Pose, Pose2d, Robot,
};
use momastage_runtime::engine::{PoolSize, Runtime, RuntimeOptions};
use momastage_runtime::grants::{Capability, Grants};
use momastage_runtime::plugin::{LoadReport, LoadedPlugin, Loader};
use momastage_runtime::sandbox::Limits;
use momastage_runtime::skills::{FailureKind, SkillRunner, StepOutcome};
use momastage_scene::Scene;
use momastage_ssg as ssg;
use momastage_tests::{copy_component, plugin, program, shared_cache};

const ONE_CALL: &str = "momastage-test-one-call";

/// Limits short enough for tests: describe and the wall guard in
/// hundreds of milliseconds, 64 MiB of memory.
fn quick() -> Limits {
    Limits {
        describe_deadline: Duration::from_millis(300),
        execute_wall_min: Duration::from_millis(50),
        memory: 64 << 20,
        ..Limits::default()
    }
}

fn runtime_with(limits: Limits, pool: Option<PoolSize>) -> Runtime {
    Runtime::with_options(RuntimeOptions {
        cache_dir: Some(shared_cache()),
        limits,
        pool,
        ..RuntimeOptions::default()
    })
    .expect("runtime")
}

fn runtime() -> Runtime {
    runtime_with(quick(), Some(PoolSize::default()))
}

fn kitchen() -> Scene {
    Scene::load("cobot-magic-kitchen").expect("built-in scene")
}

/// The built-in grants and what the test programs need.
fn grants() -> Grants {
    use Capability::*;
    Grants::bundled()
        .allow(ONE_CALL, [Gripper])
        .allow("momastage-test-after-cancel", [Base, Clock, Log])
        .allow("momastage-test-ungranted-import", [Log])
}

fn folder(programs: &[&str], plugins: &[&str]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    for p in programs {
        let _ = copy_component(&program(p), dir.path());
    }
    for p in plugins {
        let _ = copy_component(&plugin(p), dir.path());
    }
    dir
}

fn load(runtime: &Runtime, dir: &Path, grants: Grants) -> LoadReport {
    Loader::new(runtime)
        .expect("loader")
        .with_grants(grants)
        .load_dir(dir, Some(&kitchen()))
        .expect("folder readable")
}

fn reason(report: &LoadReport, file: &str) -> String {
    report
        .failures
        .iter()
        .find(|f| f.file.file_name().is_some_and(|n| n == file))
        .map(|f| f.reason.clone())
        .unwrap_or_else(|| panic!("{file} did not fail: {:?}", report.failures))
}

fn node<'a>(plugins: &'a [LoadedPlugin], id: &str) -> &'a ssg::SkillNode {
    plugins
        .iter()
        .flat_map(|p| &p.nodes)
        .find(|n| n.id.as_str() == id)
        .unwrap_or_else(|| panic!("no node {id}"))
}

fn assert_failure(out: &StepOutcome, kind: FailureKind, message: &str) {
    assert_eq!(out.failure, Some(kind), "{out:?}");
    assert!(
        out.message.starts_with(message),
        "{:?} does not start with {message:?}",
        out.message
    );
    assert!(!out.message.contains('\n'), "one line: {:?}", out.message);
}

#[test]
fn load_time_hostiles_fail_one_line_each_and_the_others_load() {
    let dir = folder(
        &[
            "describe-loop",
            "slow-describe",
            "ungranted-import",
            "invalid-metadata",
            ONE_CALL.trim_start_matches("momastage-test-"),
        ],
        &["navigate"],
    );
    let rt = runtime();
    let started = Instant::now();
    let report = load(&rt, dir.path(), grants());
    // Two deadlines of 300 ms, not an hour of sleep nor a loop forever.
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{:?}",
        started.elapsed()
    );

    let loaded: BTreeSet<&str> = report
        .plugins
        .iter()
        .map(|p| p.info.name.as_str())
        .collect();
    assert_eq!(
        loaded,
        [ONE_CALL, "momastage-skill-navigate"].into_iter().collect(),
        "{:?}",
        report.failures
    );
    assert_eq!(report.failures.len(), 4, "{:?}", report.failures);
    assert_eq!(
        reason(&report, "describe-loop.wasm"),
        "describe did not return within 300 ms of wall time"
    );
    assert_eq!(
        reason(&report, "slow-describe.wasm"),
        "describe waited past its deadline of 300 ms"
    );
    assert_eq!(
        reason(&report, "ungranted-import.wasm"),
        "plugin momastage-test-ungranted-import imports momastage:platform/base@0.2.0, \
         which the host configuration does not grant it (granted: log; see \
         [grants.momastage-test-ungranted-import])"
    );
    assert!(reason(&report, "invalid-metadata.wasm").starts_with("invalid metadata: "));

    // The good plugin loaded beside them serves.
    let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, Arc::new(robot.clone()), None).expect("runner");
    let out = runner.execute(node(&report.plugins, "read-left-gripper"), &[]);
    assert!(out.ok(), "{out:?}");
}

#[test]
fn a_describe_returning_too_much_is_refused() {
    // The default describe deadline: building and reading 20 000 nodes
    // takes a while in a debug build of the host.
    let rt = runtime_with(Limits::default(), Some(PoolSize::default()));
    let dir = folder(&["huge-describe", "one-call"], &[]);
    let report = load(&rt, dir.path(), grants());
    assert_eq!(
        reason(&report, "huge-describe.wasm"),
        "describe returned 20000 nodes; a plugin may serve at most 10000"
    );
    assert_eq!(report.plugins.len(), 1, "{:?}", report.failures);
}

#[test]
fn a_component_larger_than_the_memory_limit_does_not_instantiate() {
    let rt = runtime_with(
        Limits {
            memory: 1 << 20,
            ..quick()
        },
        None,
    );
    let dir = folder(&["one-call"], &[]);
    let report = load(&rt, dir.path(), grants());
    let r = reason(&report, "one-call.wasm");
    assert!(
        r.starts_with("instantiation exceeded the memory limit of 1 MiB (asked for "),
        "{r}"
    );
}

#[test]
fn a_slow_describe_within_its_deadline_loads() {
    let dir = folder(&["slow-describe"], &[]);
    let mut scene = kitchen();
    scene
        .plugins
        .entry("slow-describe".to_owned())
        .or_default()
        .insert("sleep-ms".to_owned(), toml::Value::String("50".to_owned()));
    let rt = runtime();
    let report = Loader::new(&rt)
        .expect("loader")
        .load_dir(dir.path(), Some(&scene))
        .expect("readable");
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    assert_eq!(report.nodes().len(), 1);
}

#[test]
fn undeclared_imports_missing_manifests_and_misnamed_plugins_are_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let c = copy_component(&program("ungranted-import"), dir.path());
    let manifest = c.with_extension("toml");
    std::fs::write(
        &manifest,
        "name = \"momastage-test-ungranted-import\"\ncapabilities = [\"log\"]\n",
    )
    .expect("write");
    let rt = runtime();
    // Granted everything it declares: still refused, it imports more.
    let report = load(&rt, dir.path(), Grants::as_declared());
    assert_eq!(
        reason(&report, "ungranted-import.wasm"),
        "plugin momastage-test-ungranted-import imports momastage:platform/base@0.2.0, \
         which its manifest does not declare (it declares log)"
    );

    std::fs::write(
        &manifest,
        "name = \"someone-else\"\ncapabilities = [\"base\", \"log\"]\n",
    )
    .expect("write");
    let report = load(&rt, dir.path(), Grants::as_declared());
    assert_eq!(
        reason(&report, "ungranted-import.wasm"),
        "manifest ungranted-import.toml names plugin someone-else but the component \
         describes itself as momastage-test-ungranted-import"
    );

    std::fs::write(&manifest, "name = \"x\"\ncapabilities = [\"lidar\"]\n").expect("write");
    let report = load(&rt, dir.path(), Grants::as_declared());
    let r = reason(&report, "ungranted-import.wasm");
    assert!(
        r.starts_with("manifest ungranted-import.toml: unknown variant `lidar`"),
        "{r}"
    );

    std::fs::remove_file(&manifest).expect("remove");
    let report = load(&rt, dir.path(), Grants::as_declared());
    assert!(
        reason(&report, "ungranted-import.wasm")
            .starts_with("no manifest: ungranted-import.toml must sit beside the component")
    );
}

#[test]
fn declared_and_granted_imports_are_linked_and_work() {
    use Capability::*;
    let dir = folder(&["ungranted-import"], &[]);
    let rt = runtime();
    let report = load(
        &rt,
        dir.path(),
        Grants::none().allow("momastage-test-ungranted-import", [Base, Log, Arm]),
    );
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    let p = &report.plugins[0];
    // Arm is granted but neither declared nor imported: not linked.
    assert_eq!(p.capabilities, [Base, Log].into_iter().collect());
    let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, Arc::new(robot.clone()), None).expect("runner");
    let out = runner.execute(node(&report.plugins, "nudge-base"), &[]);
    assert!(out.ok(), "{out:?}");
    assert_eq!(robot.calls_to("base.stop").len(), 1);
}

/// Loads `programs` and the one-call neighbour and returns them with a
/// runner over a mock robot.
fn runner_for<'r>(
    rt: &'r Runtime,
    programs: &[&str],
) -> (tempfile::TempDir, LoadReport, SkillRunner<'r>, MockRobot) {
    let mut all = programs.to_vec();
    all.push("one-call");
    let dir = folder(&all, &[]);
    let report = load(rt, dir.path(), grants());
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
    let runner =
        SkillRunner::new(rt, &report.plugins, Arc::new(robot.clone()), None).expect("runner");
    (dir, report, runner, robot)
}

#[test]
fn execute_time_hostiles_fail_with_their_kind_and_the_neighbour_keeps_serving() {
    let rt = runtime();
    let (_dir, report, mut runner, robot) = runner_for(
        &rt,
        &[
            "execute-loop",
            "memory-bomb",
            "deep-recursion",
            "trap",
            "huge-output",
        ],
    );
    let good = node(&report.plugins, "read-left-gripper").clone();
    let cases = [
        (
            "spin-forever",
            FailureKind::Timeout,
            "spin-forever did not return within 800 ms of wall time",
        ),
        (
            "eat-memory",
            FailureKind::Limit,
            "eat-memory exceeded the memory limit of 64 MiB",
        ),
        (
            "recurse",
            FailureKind::Trap,
            "recurse trapped: call stack exhausted",
        ),
        (
            "recurse-with-frames",
            FailureKind::Trap,
            "recurse-with-frames trapped: ",
        ),
        (
            "trap-panic",
            FailureKind::Trap,
            "trap-panic trapped: wasm `unreachable` instruction executed",
        ),
        (
            "trap-unreachable",
            FailureKind::Trap,
            "trap-unreachable trapped: wasm `unreachable` instruction executed",
        ),
        (
            "huge-message",
            FailureKind::Limit,
            "huge-message returned a 16777216-byte message (at most 65536 bytes)",
        ),
        (
            "huge-list",
            FailureKind::Limit,
            "huge-list returned 200000 measurements (at most 1024)",
        ),
    ];
    for (id, kind, message) in cases {
        // Twice: the second call runs on a fresh instance.
        for _ in 0..2 {
            let safe_before = robot.safe_stops();
            let started = Instant::now();
            let out = runner.execute(node(&report.plugins, id), &[]);
            assert_failure(&out, kind, message);
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "{id}: {:?}",
                started.elapsed()
            );
            assert_eq!(
                robot.safe_stops(),
                safe_before + 1,
                "{id}: the robot was made safe"
            );
            let ok = runner.execute(&good, &[]);
            assert!(ok.ok(), "after {id}: {ok:?}");
        }
        // A trap or limit discards the instance; an oversized but
        // well-formed return does not need to.
        if kind != FailureKind::Limit || id == "eat-memory" {
            assert!(!runner.is_live(id), "{id}: the dead instance was dropped");
        }
    }
}

#[test]
fn a_cancel_preempts_a_component_that_never_returns() {
    let rt = runtime_with(
        Limits {
            execute_wall_min: Duration::from_secs(30),
            ..quick()
        },
        Some(PoolSize::default()),
    );
    let (_dir, report, mut runner, robot) = runner_for(&rt, &["execute-loop"]);
    let cancel = runner.cancel_flag();
    let trip = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        cancel.store(true, Ordering::SeqCst);
    });
    let started = Instant::now();
    let out = runner.execute(node(&report.plugins, "spin-forever"), &[]);
    trip.join().expect("thread");
    assert_failure(
        &out,
        FailureKind::Cancelled,
        "spin-forever was preempted by the cancel",
    );
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    assert_eq!(robot.safe_stops(), 1);
    // Once cancelled, nothing else starts.
    let next = runner.execute(node(&report.plugins, "read-left-gripper"), &[]);
    assert_failure(
        &next,
        FailureKind::Cancelled,
        "read-left-gripper was not started",
    );
}

/// A robot that cancels the run on the fifth base command and counts the
/// commands that still reach it afterwards.
struct Tripwire {
    inner: MockRobot,
    cancel: Mutex<Option<Arc<AtomicBool>>>,
    commands: AtomicU32,
    after_cancel: AtomicU32,
}

impl Tripwire {
    fn cancelled(&self) -> bool {
        self.cancel
            .lock()
            .map(|c| c.as_ref().is_some_and(|c| c.load(Ordering::SeqCst)))
            .unwrap_or(false)
    }
}

impl Robot for Tripwire {
    fn arms(&self) -> Vec<String> {
        self.inner.arms()
    }
    fn move_joints(&self, arm: &str, p: &[f64], speed: f64) -> Result<(), CapabilityError> {
        self.inner.move_joints(arm, p, speed)
    }
    fn move_pose(&self, arm: &str, target: Pose, speed: f64) -> Result<(), CapabilityError> {
        self.inner.move_pose(arm, target, speed)
    }
    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError> {
        self.inner.move_home(arm, speed)
    }
    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<ArmState, CapabilityError> {
        self.inner.arm_wait(arm, timeout, control)
    }
    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError> {
        self.inner.arm_halt(arm)
    }
    fn arm_state(&self, arm: &str) -> Result<ArmState, CapabilityError> {
        self.inner.arm_state(arm)
    }
    fn grippers(&self) -> Vec<String> {
        self.inner.grippers()
    }
    fn gripper_command(&self, g: &str, width: f64, effort: f64) -> Result<(), CapabilityError> {
        self.inner.gripper_command(g, width, effort)
    }
    fn gripper_wait(
        &self,
        g: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        self.inner.gripper_wait(g, timeout, control)
    }
    fn gripper_state(&self, g: &str) -> Result<GripperReading, CapabilityError> {
        self.inner.gripper_state(g)
    }
    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError> {
        if self.cancelled() {
            self.after_cancel.fetch_add(1, Ordering::SeqCst);
        }
        if self.commands.fetch_add(1, Ordering::SeqCst) + 1 == 5
            && let Ok(c) = self.cancel.lock()
            && let Some(c) = c.as_ref()
        {
            c.store(true, Ordering::SeqCst);
        }
        self.inner.base_set_velocity(linear, angular)
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        self.inner.base_stop()
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        self.inner.base_odometry()
    }
    fn region_goal(&self, region: &str) -> Result<Pose2d, CapabilityError> {
        self.inner.region_goal(region)
    }
    fn cameras(&self) -> Vec<String> {
        self.inner.cameras()
    }
    fn capture(&self, camera: &str) -> Result<Image, CapabilityError> {
        self.inner.capture(camera)
    }
    fn run_policy(&self, name: &str, obs: Observation) -> Result<ActionChunk, CapabilityError> {
        self.inner.run_policy(name, obs)
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        self.inner.sleep(d, control)
    }
    fn virtual_clock(&self) -> bool {
        true
    }
    fn make_safe(&self) -> momastage_runtime::caps::SafeStop {
        self.inner.make_safe()
    }
}

#[test]
fn capability_calls_after_a_cancel_are_refused_and_the_call_is_preempted() {
    let rt = runtime();
    let dir = folder(&["after-cancel"], &[]);
    let report = load(&rt, dir.path(), grants());
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    let mock = MockRobot::new(&kitchen(), &RobotSetup::default());
    let wire = Arc::new(Tripwire {
        inner: mock.clone(),
        cancel: Mutex::new(None),
        commands: AtomicU32::new(0),
        after_cancel: AtomicU32::new(0),
    });
    let mut runner = SkillRunner::new(&rt, &report.plugins, wire.clone(), None).expect("runner");
    *wire.cancel.lock().expect("lock") = Some(runner.cancel_flag());
    let started = Instant::now();
    let out = runner.execute(node(&report.plugins, "keep-driving"), &[]);
    assert_failure(
        &out,
        FailureKind::Cancelled,
        "keep-driving was preempted by the cancel",
    );
    assert!(
        started.elapsed() < Duration::from_secs(2),
        "{:?}",
        started.elapsed()
    );
    // Five commands reached the robot, the fifth tripping the cancel; none
    // after it, though the component kept trying and was told so.
    assert_eq!(wire.commands.load(Ordering::SeqCst), 5);
    assert_eq!(wire.after_cancel.load(Ordering::SeqCst), 0);
    assert!(
        out.logs
            .iter()
            .any(|l| l == "warn: set-velocity refused: CapabilityError::Cancelled"),
        "{:?}",
        out.logs
    );
    assert_eq!(mock.safe_stops(), 1);
    assert_eq!(
        mock.calls().last().map(|c| c.name),
        Some("robot.make-safe"),
        "the robot was made safe last"
    );
}

#[test]
fn fuel_bounds_every_call_when_it_is_on() {
    let rt = runtime_with(
        Limits {
            fuel: Some(20_000_000),
            execute_wall_min: Duration::from_secs(30),
            ..quick()
        },
        Some(PoolSize::default()),
    );
    let (_dir, report, mut runner, _robot) = runner_for(&rt, &["execute-loop"]);
    let started = Instant::now();
    let out = runner.execute(node(&report.plugins, "spin-forever"), &[]);
    assert_failure(
        &out,
        FailureKind::Limit,
        "spin-forever ran out of fuel (20000000 units per call)",
    );
    // Long before the 120 s wall guard.
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
    // Fuel is per call: the neighbour has plenty, and so does the next
    // call of the same plugin on its fresh instance.
    let good = node(&report.plugins, "read-left-gripper").clone();
    assert!(runner.execute(&good, &[]).ok());
    assert!(runner.execute(&good, &[]).ok());
    assert_eq!(
        runner
            .execute(node(&report.plugins, "spin-forever"), &[])
            .failure,
        Some(FailureKind::Limit)
    );
}

#[test]
fn traps_and_limit_hits_give_their_instances_back() {
    // A pool of four component instances: a leak would exhaust it at once.
    let small = PoolSize {
        components: 4,
        core_instances: 64,
        memories: 8,
        tables: 32,
    };
    let rt = runtime_with(quick(), Some(small));
    assert!(rt.pooling());
    let (_dir, report, mut runner, _robot) = runner_for(&rt, &["trap", "memory-bomb"]);
    let good = node(&report.plugins, "read-left-gripper").clone();
    for i in 0..40 {
        let id = if i % 4 == 0 {
            "eat-memory"
        } else {
            "trap-panic"
        };
        let out = runner.execute(node(&report.plugins, id), &[]);
        let kind = if id == "eat-memory" {
            FailureKind::Limit
        } else {
            FailureKind::Trap
        };
        assert_eq!(out.failure, Some(kind), "round {i}: {out:?}");
        assert!(runner.execute(&good, &[]).ok(), "round {i}");
    }
}

#[test]
fn wasi_gives_nothing_but_the_robot_clock() {
    let rt = runtime();
    let dir = folder(&["wasi-probe"], &[]);
    let report = load(&rt, dir.path(), Grants::none());
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    assert!(report.plugins[0].capabilities.is_empty());
    let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, Arc::new(robot.clone()), None).expect("runner");
    let before = robot.now_ms();
    let started = Instant::now();
    let out = runner.execute(node(&report.plugins, "probe"), &[]);
    assert!(out.ok(), "{out:?}");
    let seen = |name: &str| {
        out.observed
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, v, _)| *v)
            .unwrap_or_else(|| panic!("no {name} in {:?}", out.observed))
    };
    for name in [
        "env-vars",
        "args",
        "read-root",
        "read-dot",
        "open-file",
        "write-file",
        "tcp-connect",
        "tcp-bind",
    ] {
        assert_eq!(seen(name), 0.0, "{name}: {:?}", out.observed);
    }
    // The wall clock is the robot's clock from the epoch: no date leaks.
    assert!(seen("wall-clock") < 3600.0, "{}", seen("wall-clock"));
    // The sleep ran on the robot's (virtual) clock: 250 ms of robot time,
    // at no cost in wall time.
    assert!((seen("slept") - 250.0).abs() < 1.0, "{}", seen("slept"));
    assert!(robot.now_ms() - before >= 250);
    assert!(started.elapsed() < Duration::from_secs(5));

    // A WASI sleep past the budget ends at the budget, as a timeout.
    let started = Instant::now();
    let out = runner.execute(node(&report.plugins, "oversleep"), &[]);
    assert_failure(
        &out,
        FailureKind::Timeout,
        "oversleep waited past its time budget of 100 ms",
    );
    assert!(started.elapsed() < Duration::from_secs(5));
}

#[test]
fn the_host_caps_every_skill_budget_and_warns_of_the_nodes_it_caps() {
    let rt = runtime_with(
        Limits {
            max_skill_budget: Duration::from_millis(100),
            ..quick()
        },
        Some(PoolSize::default()),
    );
    let dir = folder(&["wasi-probe"], &[]);
    let report = load(&rt, dir.path(), Grants::none());
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    // `probe` declares 5 s; `oversleep` 100 ms, within the cap.
    let warned: Vec<&str> = report.warnings.iter().map(|w| w.message.as_str()).collect();
    assert_eq!(
        warned,
        [
            "node probe declares a time budget of 5 s, above the host's cap of 100 ms \
             (sandbox.max-skill-budget-s); its calls run under 100 ms"
        ]
    );
    assert!(report.warnings[0].file.ends_with("wasi-probe.wasm"));
    let probe = node(&report.plugins, "probe");
    assert_eq!(probe.time_budget_ms, 5_000, "the declared budget is kept");

    let robot = MockRobot::new(&kitchen(), &RobotSetup::default());
    let mut runner =
        SkillRunner::new(&rt, &report.plugins, Arc::new(robot.clone()), None).expect("runner");
    assert_eq!(runner.budget_of(probe), Duration::from_millis(100));
    // The probe's 250 ms sleep is within its own budget but not the cap:
    // it ends at the cap, on the robot's virtual clock.
    let before = robot.now_ms();
    let out = runner.execute(probe, &[]);
    assert_failure(
        &out,
        FailureKind::Timeout,
        "probe waited past its time budget of 100 ms",
    );
    assert_eq!(robot.now_ms() - before, 100, "{out:?}");
    assert_eq!(robot.safe_stops(), 1);
}
