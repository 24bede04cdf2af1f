//! Hot reload of skills: a new version swapped in between steps of a run,
//! a broken one refused while the old keeps serving, a removed file's
//! nodes gone, and the folder watcher turning file changes into reloads;
//! and of the adapter a run plans with.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use momastage_backend::setup::{self, SimSetup};
use momastage_core::executor::{
    AskError, Event, EventSink, ExecOptions, Executor, Reloads, Replanner, RunEnd, Unrecorded,
};
use momastage_core::session;
use momastage_runtime::caps::Robot;
use momastage_runtime::engine::Runtime;
use momastage_runtime::grants::Grants;
use momastage_runtime::plugin::{LoadedPlugin, Loader};
use momastage_runtime::reload::{self, ReloadEvent, Reloader};
use momastage_runtime::skills::SkillRunner;
use momastage_scene::Scene;
use momastage_ssg as ssg;
use momastage_tests::{program, shared_cache};

fn runtime() -> Runtime {
    Runtime::new(Some(shared_cache())).expect("runtime")
}

/// A plugin folder holding version one as `versioned.wasm`, with its
/// manifest as `versioned.toml`.
fn folder() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("versioned.wasm");
    install(&file, "versioned-one");
    (dir, file)
}

/// The test programs are the developer's own: grant what they declare.
fn grants() -> Grants {
    Grants::as_declared()
}

fn load(runtime: &Runtime, file: &Path, scene: &Scene) -> Vec<LoadedPlugin> {
    let report = Loader::new(runtime)
        .expect("loader")
        .with_grants(grants())
        .load_files(&[file.to_path_buf()], Some(scene));
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    report.plugins
}

/// Replace `file` the way a build or a copy does: write a new file beside
/// it, then rename it over.
fn replace(file: &Path, bytes: &[u8]) {
    let tmp = file.with_extension("part");
    std::fs::write(&tmp, bytes).expect("write");
    std::fs::rename(&tmp, file).expect("rename");
}

/// Put test program `name` in place of `file`: its manifest first, then
/// the component.
fn install(file: &Path, name: &str) {
    let from = program(name);
    std::fs::copy(from.with_extension("toml"), file.with_extension("toml")).expect("manifest");
    replace(file, &std::fs::read(&from).expect("read"));
}

/// What happens at each step boundary of the run, in turn.
enum Change {
    Nothing,
    Install(&'static str),
    Corrupt,
}

/// Reloads that happen at chosen step boundaries: the reloader runs the
/// real checks on the real files, synchronously, so the test is exact.
struct Scripted<'r> {
    reloader: Reloader<'r>,
    file: PathBuf,
    plan: VecDeque<Change>,
}

impl Reloads for Scripted<'_> {
    fn poll(&mut self) -> Option<ReloadEvent> {
        match self.plan.pop_front()? {
            Change::Nothing => None,
            Change::Install(name) => {
                install(&self.file, name);
                self.reloader.apply(std::slice::from_ref(&self.file))
            }
            Change::Corrupt => {
                replace(&self.file, b"\0asm but not really a component");
                self.reloader.apply(std::slice::from_ref(&self.file))
            }
        }
    }
}

struct NoReplans;

impl Replanner for NoReplans {
    fn replan(
        &mut self,
        _state: &ssg::RobotState,
        _goals: &[ssg::Goal],
        _after: Option<&ssg::SkillId>,
    ) -> Result<Vec<ssg::PlanStep>, AskError> {
        Err(AskError::Failed("no replanning in this test".into()))
    }
    fn check(
        &mut self,
        _node: &ssg::SkillNode,
        _expected: &ssg::RobotState,
    ) -> Result<(bool, String), AskError> {
        Ok((true, "not asked".into()))
    }
}

#[derive(Default)]
struct Events(Vec<Event>);

impl EventSink for Events {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        self.0.push(event.clone());
        Ok(())
    }
}

#[test]
fn a_skill_reloaded_mid_run_serves_the_next_step_and_a_broken_reload_leaves_it_serving() {
    let runtime = runtime();
    let scene = Scene::load("cobot-magic-kitchen").expect("scene");
    let (_dir, file) = folder();
    let plugins = load(&runtime, &file, &scene);
    let graph = Arc::new(
        scene
            .graph_builder(plugins[0].nodes.clone())
            .expect("builder")
            .build()
            .expect("graph"),
    );
    let sim = setup::simulated(&scene, &SimSetup::default()).expect("simulated robot");
    let robot: Arc<dyn Robot> = sim.robot.clone();
    let c0 = session::initial_state(robot.as_ref(), &scene).expect("initial state");
    let mut runner =
        SkillRunner::new(&runtime, &plugins, robot.clone(), Some(&scene)).expect("runner");
    let mut reloads = Scripted {
        reloader: Reloader::new(&runtime, Some(&scene), &plugins)
            .expect("reloader")
            .with_grants(grants()),
        file: file.clone(),
        // Step 1 on version one; version two before step 2; a broken
        // file before step 3.
        plan: VecDeque::from([
            Change::Nothing,
            Change::Install("versioned-two"),
            Change::Nothing,
            Change::Corrupt,
            Change::Nothing,
        ]),
    };
    let step = ssg::PlanStep::new(ssg::SkillId::new("report-version").expect("id"));
    let mut events = Events::default();
    let report = Executor {
        runner: &mut runner,
        graph,
        scene: &scene,
        robot: robot.as_ref(),
        world: Some(&*sim.world),
        options: ExecOptions::default(),
        reloads: Some(&mut reloads),
    }
    .run(
        &c0,
        vec![step.clone(), step.clone(), step],
        &[],
        &mut NoReplans,
        &mut events,
    );
    assert_eq!(report.end, RunEnd::Succeeded, "{:?}", events.0);

    let messages: Vec<&str> = events
        .0
        .iter()
        .filter_map(|e| match e {
            Event::StepFinished { outcome, .. } => Some(outcome.message.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(messages, ["version 1", "version 2", "version 2"]);
    let reloaded = events
        .0
        .iter()
        .find_map(|e| match e {
            Event::Reloaded {
                index, added_nodes, ..
            } => Some((*index, added_nodes.clone())),
            _ => None,
        })
        .expect("a reload");
    assert_eq!(reloaded, (1, vec!["report-version-twice".to_owned()]));
    let (index, reason) = events
        .0
        .iter()
        .find_map(|e| match e {
            Event::ReloadRejected { index, reason, .. } => Some((*index, reason.clone())),
            _ => None,
        })
        .expect("the broken reload is reported");
    assert_eq!(index, 2);
    assert!(reason.contains("versioned.wasm"), "{reason}");
    assert!(
        reason.contains("not a valid WebAssembly component"),
        "{reason}"
    );
}

#[test]
fn a_reload_that_breaks_the_graph_is_refused_and_a_removed_file_takes_its_nodes() {
    let runtime = runtime();
    let scene = Scene::load("cobot-magic-kitchen").expect("scene");
    let (dir, file) = folder();
    let plugins = load(&runtime, &file, &scene);
    let mut reloader = Reloader::new(&runtime, Some(&scene), &plugins)
        .expect("reloader")
        .with_grants(grants());

    // A second file serving the same node: refused, nothing changes.
    let twin = dir.path().join("twin.wasm");
    install(&twin, "versioned-one");
    match reloader.apply(std::slice::from_ref(&twin)) {
        Some(ReloadEvent::Rejected { reason, .. }) => {
            assert!(
                reason.contains("node report-version is served by both"),
                "{reason}"
            );
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(reloader.plugins().len(), 1);
    std::fs::remove_file(&twin).expect("rm twin");
    assert!(
        reloader.apply(std::slice::from_ref(&twin)).is_none(),
        "the refused file was never served, so its removal changes nothing"
    );

    // Files that are not components are no reload at all.
    assert!(reloader.apply(&[dir.path().join("notes.txt")]).is_none());

    // Removing the served file removes its node.
    std::fs::remove_file(&file).expect("rm");
    match reloader.apply(std::slice::from_ref(&file)) {
        Some(ReloadEvent::Updated(u)) => {
            assert_eq!(u.removed, std::slice::from_ref(&file));
            assert_eq!(u.removed_nodes, ["report-version"]);
            assert!(u.graph.node("report-version").is_none());
        }
        other => panic!("expected an update, got {other:?}"),
    }
    assert!(reloader.plugins().is_empty());
}

struct StopOnDrop<'a>(&'a AtomicBool);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}

#[test]
fn the_watcher_turns_file_changes_into_reloads() {
    let runtime = runtime();
    let scene = Scene::load("cobot-magic-kitchen").expect("scene");
    let (dir, file) = folder();
    let plugins = load(&runtime, &file, &scene);
    // Warm the compile cache with version two, as a rebuilt plugin that
    // was loaded before would be.
    load(&runtime, &program("versioned-two"), &scene);
    let reloader = Reloader::new(&runtime, Some(&scene), &plugins)
        .expect("reloader")
        .with_grants(grants());
    let (tx, rx) = std::sync::mpsc::channel();
    let (watching_tx, watching_rx) = std::sync::mpsc::channel();
    let stop = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let watched = dir.path().to_path_buf();
        let stop = &stop;
        scope.spawn(move || {
            reload::watch_with(reloader, &watched, &tx, stop, move || {
                // The test may have given up waiting; nothing to report then.
                let _ = watching_tx.send(());
            })
            .expect("watch")
        });
        // Stop the watcher however this scope ends, so a failed assertion
        // fails the test instead of leaving the scope waiting for it.
        let _stop = StopOnDrop(stop);
        // The first change must come after the watch is registered.
        watching_rx
            .recv_timeout(Duration::from_secs(20))
            .expect("the folder watched within 20 s");
        let next = || {
            rx.recv_timeout(Duration::from_secs(20))
                .expect("a reload event within 20 s")
        };

        let written = Instant::now();
        install(&file, "versioned-two");
        match next() {
            ReloadEvent::Updated(u) => {
                assert_eq!(u.changed, std::slice::from_ref(&file));
                assert_eq!(u.added_nodes, ["report-version-twice"]);
                eprintln!(
                    "file change to validated new version: {:.0} ms",
                    written.elapsed().as_secs_f64() * 1e3
                );
            }
            other => panic!("expected an update, got {other:?}"),
        }

        replace(&file, b"not wasm");
        match next() {
            ReloadEvent::Rejected { files, reason } => {
                assert_eq!(files, std::slice::from_ref(&file));
                assert!(
                    reason.contains("not a valid WebAssembly component"),
                    "{reason}"
                );
            }
            other => panic!("expected a refusal, got {other:?}"),
        }

        std::fs::remove_file(&file).expect("rm");
        match next() {
            ReloadEvent::Updated(u) => {
                assert_eq!(u.removed_nodes, ["report-version", "report-version-twice"]);
            }
            other => panic!("expected the removal, got {other:?}"),
        }
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
    });
}

/// Reloads of the adapter's file at chosen step boundaries.
struct AdapterChanges<'r> {
    reloader: Reloader<'r>,
    file: PathBuf,
    plan: VecDeque<Option<&'static [u8]>>,
    fresh: Vec<u8>,
}

impl Reloads for AdapterChanges<'_> {
    fn poll(&mut self) -> Option<ReloadEvent> {
        let bytes = self.plan.pop_front()??;
        // An empty script entry stands for "a fresh build of the adapter".
        let bytes = if bytes.is_empty() {
            self.fresh.as_slice()
        } else {
            bytes
        };
        replace(&self.file, bytes);
        self.reloader.apply(std::slice::from_ref(&self.file))
    }
}

#[test]
fn an_adapter_changed_mid_run_answers_the_next_replan_and_a_broken_one_leaves_it_serving() {
    let runtime = runtime();
    let scene = Scene::load("cobot-magic-kitchen").expect("scene");
    let dir = tempfile::tempdir().expect("tempdir");
    for name in ["navigate", "arm-actions", "pick-place", "offline"] {
        let _ = momastage_tests::copy_component(&momastage_tests::plugin(name), dir.path());
    }
    let offline = dir.path().join("offline.wasm");
    let report = session::load_plugins(&runtime, dir.path(), &scene).expect("load");
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    let graph = Arc::new(session::graph(&report, &scene).expect("graph"));
    let vocabulary = scene.vocabulary().expect("vocabulary");
    let task = scene.task("easy-plate-to-cupboard").expect("task");
    let goals = task.goals().expect("goals");
    let loaded = report
        .plugins
        .iter()
        .find(|p| p.file == offline)
        .expect("the offline adapter");
    let mut adapter = momastage_runtime::adapter::Adapter::start(
        &runtime,
        loaded,
        "offline",
        &momastage_runtime::adapter::AdapterConfig::default(),
    )
    .expect("adapter");
    let sim = setup::simulated(&scene, &SimSetup::default()).expect("simulated robot");
    // The first pick closes on nothing: the run must replan.
    sim.world
        .force(vec![momastage_backend::world::Forced::GraspMiss {
            step: 0,
        }]);
    // The planner commits its attempts to a run log as it makes them.
    let logdir = tempfile::tempdir().expect("tempdir");
    let db = momastage_core::db::RunDb::open(&logdir.path().join("runs.sqlite")).expect("run db");
    let run_id = db
        .start_run(&momastage_core::db::RunInfo::default())
        .expect("run");
    let mut planner = momastage_core::planner::Planner {
        graph: graph.clone(),
        vocabulary: &vocabulary,
        adapter: &mut adapter,
        method: momastage_core::planner::Method::Momastage,
        max_attempts: 3,
        instruction: task.instruction.clone(),
        ground_truth: None,
        world: Some(&*sim.world),
        profile: momastage_core::prompt::PromptProfile::Paper,
        robot: None,
        backoff: std::time::Duration::ZERO,
        record: Some(db.recorder(run_id)),
        history: Vec::new(),
    };

    // Another adapter's component is not the one this run plans with.
    let other = load(
        &runtime,
        &momastage_tests::copy_component(&momastage_tests::plugin("openai-compatible"), dir.path()),
        &scene,
    );
    assert_eq!(planner.set_adapter(&other[0]), Ok(false));

    let robot: Arc<dyn Robot> = sim.robot.clone();
    let c0 = session::initial_state(robot.as_ref(), &scene).expect("initial state");
    let mut runner =
        SkillRunner::new(&runtime, &report.plugins, robot.clone(), Some(&scene)).expect("runner");
    let fresh = std::fs::read(&offline).expect("read");
    let mut reloads = AdapterChanges {
        reloader: Reloader::new(&runtime, Some(&scene), &report.plugins).expect("reloader"),
        file: offline.clone(),
        // A new build before step 1; a broken file before step 3.
        plan: VecDeque::from([Some(&b""[..]), None, Some(&b"\0asm, half written"[..])]),
        fresh,
    };
    let plan = task.ground_truth().expect("ground truth").0;
    let mut events = Events::default();
    let result = Executor {
        runner: &mut runner,
        graph,
        scene: &scene,
        robot: robot.as_ref(),
        world: Some(&*sim.world),
        options: ExecOptions::default(),
        reloads: Some(&mut reloads),
    }
    .run(&c0, plan, &goals, &mut planner, &mut events);
    assert_eq!(result.end, RunEnd::Succeeded, "{:?}", events.0);

    let kinds: Vec<&str> = events
        .0
        .iter()
        .filter_map(|e| match e {
            Event::AdapterReloaded { index, file, .. } => {
                assert_eq!(*index, 0);
                assert!(file.ends_with("offline.wasm"), "{file}");
                Some("adapter-reloaded")
            }
            Event::Deviation { .. } => Some("deviation"),
            Event::Replanned { .. } => Some("replanned"),
            Event::ReloadRejected { files, reason, .. } => {
                assert!(files[0].ends_with("offline.wasm"), "{files:?}");
                assert!(reason.contains("offline.wasm"), "{reason}");
                Some("rejected")
            }
            _ => None,
        })
        .collect();
    // The new version is in before the pick; the deviation's replan is
    // its answer; the broken file later is refused and the run goes on.
    assert_eq!(
        kinds,
        ["adapter-reloaded", "deviation", "replanned", "rejected"],
        "{:?}",
        events.0
    );
    let (_, _, attempts) = db.show(run_id).expect("show").expect("the run");
    assert!(
        attempts
            .iter()
            .any(|a| a.purpose == "replan" && a.verdict.starts_with("accepted")),
        "{:?}",
        attempts
            .iter()
            .map(|a| (&a.purpose, &a.verdict))
            .collect::<Vec<_>>()
    );
}
