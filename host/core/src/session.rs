//! Putting a session together: the loaded plugins, the graph over their
//! nodes, and the initial state read from the robot.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use crate::error::{BoxError, Error, Result};
use momastage_runtime::adapter::{self, Adapter, AdapterConfig};
use momastage_runtime::engine::{CompileCache, RuntimeOptions};
use momastage_runtime::reload::{self, Reloader};
use momastage_runtime::skills::SkillRunner;
use momastage_scene::DEFAULT_SCENE;
use momastage_ssg as ssg;

use crate::cassette::{Cassette, Recording, Replaying};
use crate::db::{PluginRecord, Recorder, RunDb, RunInfo};
use crate::events::Unrecorded;
use crate::executor::{Event, EventSink, ExecOptions, Executor, Reloads, RunReport};
use crate::observe::SceneObserver;
use crate::planner::{Method, Model, Planned, Planner};
use crate::prompt::PromptProfile;
use crate::ratelimit::{RateLimited, SharedLimiter};

use momastage_runtime::caps::Robot;
use momastage_runtime::engine::Runtime;
use momastage_runtime::grants::Grants;
use momastage_runtime::plugin::{LoadReport, Loader};
use momastage_scene::Scene;

pub use crate::monitor::initial_state;

/// Load the plugins in `dir` for `scene` with the built-in grants of the
/// bundled plugins, refusing to go on if any fails (a run must not start
/// with part of its skills missing).
///
/// # Errors
/// Any load failure, naming each file.
pub fn load_plugins(runtime: &Runtime, dir: &Path, scene: &Scene) -> Result<LoadReport> {
    load_plugins_granted(runtime, dir, scene, Grants::bundled())
}

/// [`load_plugins`] granting `grants` (the host configuration's, from
/// `HostConfigExt::grants` in the host binary).
///
/// # Errors
/// Any load failure, naming each file.
pub fn load_plugins_granted(
    runtime: &Runtime,
    dir: &Path,
    scene: &Scene,
    grants: Grants,
) -> Result<LoadReport> {
    let report = Loader::new(runtime)?
        .with_grants(grants)
        .load_dir(dir, Some(scene))?;
    if !report.failures.is_empty() {
        let lines: Vec<String> = report
            .failures
            .iter()
            .map(|f| format!("{}: {}", f.file.display(), f.reason))
            .collect();
        return Err(Error::PluginsFailed(lines));
    }
    Ok(report)
}

/// The SSG of the loaded nodes with the scene's vocabulary.
///
/// # Errors
/// When the graph cannot be built.
pub fn graph(report: &LoadReport, scene: &Scene) -> Result<ssg::SkillGraph> {
    scene
        .graph_builder(report.nodes())?
        .build()
        .map_err(|source| Error::Graph { source })
}

/// A robot backend for a session: the robot the capabilities drive and,
/// in simulation, the world that follows its steps.
pub struct Backend {
    pub robot: Arc<dyn Robot>,
    pub world: Option<Arc<dyn SceneObserver>>,
    /// What the run log records of it.
    pub info: BackendInfo,
}

/// What identifies a robot backend in the run log, so a run can be
/// reproduced from its record.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BackendInfo {
    /// `simulated`, or the real robot's description (e.g. its CAN
    /// interfaces).
    pub robot: String,
    /// The simulation's seed.
    pub seed: Option<u64>,
    /// The simulation's outcome noise, as given.
    pub noise: Option<String>,
}

impl BackendInfo {
    /// A simulated robot with `seed` and `noise`.
    #[must_use]
    pub fn simulated(seed: u64, noise: impl Into<String>) -> BackendInfo {
        BackendInfo {
            robot: "simulated".to_owned(),
            seed: Some(seed),
            noise: Some(noise.into()),
        }
    }

    /// A real robot, described by `what`.
    #[must_use]
    pub fn real(what: impl Into<String>) -> BackendInfo {
        BackendInfo {
            robot: what.into(),
            seed: None,
            noise: None,
        }
    }
}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Backend")
            .field("simulated", &self.world.is_some())
            .finish_non_exhaustive()
    }
}

type BackendFactory = Box<dyn FnOnce(&Scene) -> std::result::Result<Backend, BoxError>>;

/// Opens a [`Session`]: every part has a default but the robot, which
/// only [`Session::start_run`] needs (planning alone runs without one).
#[must_use = "a builder does nothing until `open`"]
pub struct SessionBuilder {
    scene: Option<Scene>,
    scene_name: String,
    plugins: PathBuf,
    runtime: RuntimeOptions,
    grants: Grants,
    adapter: (String, String, AdapterConfig),
    backend: Option<BackendFactory>,
    run_log: Option<PathBuf>,
    run_log_busy: std::time::Duration,
}

impl std::fmt::Debug for SessionBuilder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionBuilder")
            .field("scene", &self.scene_name)
            .field("plugins", &self.plugins)
            .field("adapter", &self.adapter.0)
            .finish_non_exhaustive()
    }
}

impl Default for SessionBuilder {
    fn default() -> Self {
        SessionBuilder {
            scene: None,
            scene_name: DEFAULT_SCENE.to_owned(),
            plugins: PathBuf::from("plugins"),
            runtime: RuntimeOptions {
                cache_dir: Some(CompileCache::default_dir()),
                ..RuntimeOptions::default()
            },
            grants: Grants::bundled(),
            adapter: ("offline".into(), "offline".into(), AdapterConfig::default()),
            backend: None,
            run_log: None,
            run_log_busy: crate::db::BUSY_TIMEOUT,
        }
    }
}

impl SessionBuilder {
    /// A built-in scene name or a scene file (default: the kitchen).
    pub fn scene(mut self, name: impl Into<String>) -> Self {
        self.scene_name = name.into();
        self.scene = None;
        self
    }

    /// A scene already loaded.
    pub fn scene_loaded(mut self, scene: Scene) -> Self {
        self.scene_name.clone_from(&scene.name);
        self.scene = Some(scene);
        self
    }

    /// The plugin folder (default: `plugins`).
    pub fn plugins(mut self, dir: impl Into<PathBuf>) -> Self {
        self.plugins = dir.into();
        self
    }

    /// Engine settings: the compile cache, sandbox limits, the pool.
    pub fn runtime(mut self, options: RuntimeOptions) -> Self {
        self.runtime = options;
        self
    }

    /// What each plugin is granted (default: the bundled plugins' grants).
    pub fn grants(mut self, grants: Grants) -> Self {
        self.grants = grants;
        self
    }

    /// The adapter that plans: `name` as the run log and errors call it,
    /// `plugin` the adapter component's name, `config` its settings.
    pub fn adapter(
        mut self,
        name: impl Into<String>,
        plugin: impl Into<String>,
        config: AdapterConfig,
    ) -> Self {
        self.adapter = (name.into(), plugin.into(), config);
        self
    }

    /// The robot, started once the plugins have loaded and the graph
    /// builds (so nothing connects to a robot for a session that cannot
    /// run).
    pub fn robot(
        mut self,
        start: impl FnOnce(&Scene) -> std::result::Result<Backend, BoxError> + 'static,
    ) -> Self {
        self.backend = Some(Box::new(start));
        self
    }

    /// Record runs in the run log at `path`.
    pub fn run_log(mut self, path: impl Into<PathBuf>) -> Self {
        self.run_log = Some(path.into());
        self
    }

    /// How long a run-log write waits for another writer of the same file
    /// (default [`crate::db::BUSY_TIMEOUT`]); past it the run ends
    /// `log-failed`.
    pub fn run_log_busy_timeout(mut self, wait: std::time::Duration) -> Self {
        self.run_log_busy = wait;
        self
    }

    /// Load the scene, start the engine, load the plugins (refusing to go
    /// on if any fails), build the graph, then start the robot.
    ///
    /// # Errors
    /// The first step that fails, naming what it was loading.
    pub fn open(self) -> Result<Session> {
        let scene = match self.scene {
            Some(s) => s,
            None => Scene::load(&self.scene_name)?,
        };
        let runtime = Runtime::with_options(self.runtime)?;
        let report = load_plugins_granted(&runtime, &self.plugins, &scene, self.grants.clone())?;
        let graph = Arc::new(graph(&report, &scene)?);
        let vocabulary = scene.vocabulary()?;
        let backend = match self.backend {
            Some(start) => Some(start(&scene).map_err(Error::Robot)?),
            None => None,
        };
        let busy = self.run_log_busy;
        let run_log = self
            .run_log
            .as_deref()
            .map(|p| RunDb::open_with(p, busy))
            .transpose()?;
        Ok(Session {
            runtime,
            scene,
            plugins_dir: self.plugins,
            plugins: report,
            graph,
            vocabulary,
            grants: self.grants,
            adapter: self.adapter,
            backend,
            run_log,
        })
    }
}

/// A task to plan and run: the instruction and, for a scene's task, its
/// structured goals and ground-truth sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub instruction: String,
    /// The scene's task id, or `None` for a free instruction.
    pub id: Option<String>,
    pub goals: Vec<ssg::Goal>,
    pub ground_truth: Option<Vec<ssg::PlanStep>>,
}

impl Task {
    /// The task `id` of `scene`.
    ///
    /// # Errors
    /// No such task (the error lists the scene's tasks), or goals or a
    /// ground truth that do not parse.
    pub fn from_scene(scene: &Scene, id: &str) -> Result<Task> {
        let Some(task) = scene.task(id) else {
            let ids: Vec<&str> = scene.tasks().iter().map(|t| t.id.as_str()).collect();
            return Err(Error::NoTask {
                scene: scene.name.clone(),
                id: id.to_owned(),
                tasks: ids.join(", "),
            });
        };
        Ok(Task {
            instruction: task.instruction.clone(),
            id: Some(task.id.clone()),
            goals: task.goals()?,
            ground_truth: Some(task.ground_truth()?.0),
        })
    }

    /// A free instruction, with no structured goals.
    #[must_use]
    pub fn instruction(text: impl Into<String>) -> Task {
        Task {
            instruction: text.into(),
            id: None,
            goals: Vec::new(),
            ground_truth: None,
        }
    }
}

/// How a run plans and recovers.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    pub method: Method,
    /// What the prompts carry beyond the method's representation.
    pub profile: PromptProfile,
    /// Proposals verified per planning round before giving up.
    pub max_attempts: usize,
    /// Deviations recovered before giving up.
    pub max_recoveries: usize,
    /// The first wait after a transient adapter failure (429, 5xx, a
    /// timeout); it doubles with each failure in a row.
    pub retry_backoff: std::time::Duration,
    /// Watch the plugin folder and swap changed skills and the adapter in
    /// between steps.
    pub watch: bool,
    /// Record every model exchange to a cassette, or answer from one
    /// instead of calling the model.
    pub cassette: Option<Cassette>,
    /// Record each camera's image at the run's start and after each step
    /// ([`Event::Frame`]). The robot's telemetry is recorded in every run.
    pub frames: bool,
    /// Request and token limits shared with every other run calling the
    /// same back end (an evaluation's episodes in flight); `None` calls the
    /// model as fast as the run asks. A replayed cassette is never limited.
    pub rate_limit: Option<SharedLimiter>,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            method: Method::Momastage,
            profile: PromptProfile::Paper,
            max_attempts: 3,
            max_recoveries: ExecOptions::default().max_recoveries,
            retry_backoff: std::time::Duration::from_secs(1),
            watch: false,
            cassette: None,
            frames: true,
            rate_limit: None,
        }
    }
}

/// The scene, the loaded plugins and their graph, the robot and the
/// adapter configuration: everything a run needs, opened once by
/// [`Session::builder`].
pub struct Session {
    runtime: Runtime,
    scene: Scene,
    plugins_dir: PathBuf,
    plugins: LoadReport,
    graph: Arc<ssg::SkillGraph>,
    vocabulary: ssg::SceneVocabulary,
    grants: Grants,
    adapter: (String, String, AdapterConfig),
    backend: Option<Backend>,
    run_log: Option<RunDb>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("scene", &self.scene.name)
            .field("plugins", &self.plugins_dir)
            .field("adapter", &self.adapter.0)
            .field("backend", &self.backend)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// A builder with the embedded defaults: the kitchen scene, the
    /// `plugins` folder, the offline adapter, the bundled grants.
    pub fn builder() -> SessionBuilder {
        SessionBuilder::default()
    }

    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    #[must_use]
    pub fn runtime(&self) -> &Runtime {
        &self.runtime
    }

    #[must_use]
    pub fn plugins(&self) -> &LoadReport {
        &self.plugins
    }

    #[must_use]
    pub fn graph(&self) -> &Arc<ssg::SkillGraph> {
        &self.graph
    }

    /// The robot, when the session has one.
    #[must_use]
    pub fn robot(&self) -> Option<&Arc<dyn Robot>> {
        self.backend.as_ref().map(|b| &b.robot)
    }

    /// The simulated world following the robot, in simulation.
    #[must_use]
    pub fn world(&self) -> Option<&Arc<dyn SceneObserver>> {
        self.backend.as_ref().and_then(|b| b.world.as_ref())
    }

    /// The run log, when the session records runs.
    #[must_use]
    pub fn run_log(&self) -> Option<&RunDb> {
        self.run_log.as_ref()
    }

    /// The scene's task `id`.
    ///
    /// # Errors
    /// As [`Task::from_scene`].
    pub fn task(&self, id: &str) -> Result<Task> {
        Task::from_scene(&self.scene, id)
    }

    /// The model a planning round asks: the adapter, recording to a
    /// cassette when asked, or a cassette's replay (no adapter starts);
    /// with the replay's mismatch handle.
    fn model(&self, options: &RunOptions) -> Result<(Box<dyn Model>, Option<Mismatch>)> {
        let limited = |a: Adapter| -> Box<dyn Model> {
            match &options.rate_limit {
                Some(l) => Box::new(RateLimited::new(a, l.limiter())),
                None => Box::new(a),
            }
        };
        Ok(match &options.cassette {
            None => (limited(self.start_adapter()?), None),
            Some(Cassette::Record(path)) => (
                match &options.rate_limit {
                    Some(l) => Box::new(Recording::create(
                        RateLimited::new(self.start_adapter()?, l.limiter()),
                        path,
                    )?),
                    None => Box::new(Recording::create(self.start_adapter()?, path)?),
                },
                None,
            ),
            Some(Cassette::Replay(path)) => {
                let replay = Replaying::open(path)?;
                let mismatch = replay.mismatch();
                (Box::new(replay), Some(mismatch))
            }
        })
    }

    fn start_adapter(&self) -> Result<Adapter> {
        let (name, plugin, config) = &self.adapter;
        let loaded = adapter::find(&self.plugins, plugin).ok_or_else(|| Error::NoAdapter {
            adapter: name.clone(),
            plugin: plugin.clone(),
            dir: self.plugins_dir.clone(),
        })?;
        Ok(Adapter::start(&self.runtime, loaded, name, config)?)
    }

    /// The planner over this session's graph for `task`, asking `adapter`;
    /// `backend` gives its camera frames and scene observations.
    fn planner<'a>(
        &'a self,
        adapter: &'a mut dyn Model,
        task: &Task,
        options: &RunOptions,
        backend: Option<&'a Backend>,
        record: Option<Recorder<'a>>,
    ) -> Planner<'a> {
        Planner {
            graph: self.graph.clone(),
            vocabulary: &self.vocabulary,
            adapter,
            method: options.method,
            max_attempts: options.max_attempts,
            instruction: task.instruction.clone(),
            ground_truth: task.ground_truth.clone(),
            world: backend.and_then(|b| b.world.as_deref()),
            profile: options.profile,
            backoff: options.retry_backoff,
            robot: backend.map(|b| b.robot.as_ref() as &dyn momastage_runtime::caps::Robot),
            record,
            history: Vec::new(),
        }
    }

    /// Plan `task` from the scene's initial state without a robot:
    /// propose, verify, repair.
    ///
    /// # Errors
    /// The adapter does not start, or the scene's initial state does not
    /// build. A round that finds no plan is not an error: its
    /// [`Planned::plan`] is `None`.
    pub fn plan(&self, task: &Task, options: &RunOptions) -> Result<PlanOutcome> {
        let c0 = self.scene.initial_state()?;
        let (mut model, mismatch) = self.model(options)?;
        let planned = self
            .planner(model.as_mut(), task, options, None, None)
            .plan_task(&c0, &task.goals);
        if let Some(why) = mismatch.and_then(|m| take_mismatch(&m)) {
            return Err(Error::CassetteMismatch(why));
        }
        Ok(PlanOutcome {
            initial: c0,
            planned,
        })
    }

    /// Start a run of `task` on the session's robot: the initial state is
    /// read from proprioception, the adapter started, and the run
    /// recorded in the run log (if any). Nothing moves until
    /// [`Run::execute`].
    ///
    /// # Errors
    /// The session has no robot, the adapter does not start, or the run
    /// log cannot be written.
    pub fn start_run(&self, task: &Task, options: RunOptions) -> Result<Run<'_>> {
        let Some(backend) = &self.backend else {
            return Err(Error::NoRobot);
        };
        let c0 = first_state(backend.robot.as_ref(), &self.scene)?;
        let log = match &self.run_log {
            Some(db) => {
                let id = db.start_run(&self.run_info(task, &options, backend))?;
                db.snapshot(id, "initial (observed)", &c0)?;
                Some((db, id))
            }
            None => None,
        };
        let (model, mismatch) = self.model(&options)?;
        let runner = SkillRunner::new(
            &self.runtime,
            &self.plugins.plugins,
            backend.robot.clone(),
            Some(&self.scene),
        )?;
        Ok(Run {
            session: self,
            backend,
            task: task.clone(),
            options,
            initial: c0,
            model,
            mismatch,
            runner,
            log,
            planned: None,
        })
    }
}

impl Session {
    /// What reproduces a run of `task` with `options` on `backend`.
    fn run_info(&self, task: &Task, options: &RunOptions, backend: &Backend) -> RunInfo {
        let (name, _, config) = &self.adapter;
        RunInfo {
            scene: self.scene.name.clone(),
            task: task.id.clone(),
            instruction: task.instruction.clone(),
            method: options.method.as_str().to_owned(),
            profile: options.profile.as_str().to_owned(),
            adapter: name.clone(),
            model: config.model.clone(),
            seed: backend.info.seed,
            noise: backend.info.noise.clone(),
            robot: backend.info.robot.clone(),
            plugins: self
                .plugins
                .plugins
                .iter()
                .map(|p| PluginRecord {
                    name: p.info.name.clone(),
                    version: p.info.version.clone(),
                    kind: p.kind.world().to_owned(),
                    file: p.file.display().to_string(),
                    digest: p.digest.clone(),
                })
                .collect(),
        }
    }
}

/// Where a replayed cassette keeps its first mismatch.
type Mismatch = Arc<Mutex<Option<String>>>;

fn take_mismatch(m: &Mismatch) -> Option<String> {
    m.lock().unwrap_or_else(PoisonError::into_inner).clone()
}

/// How long a run waits for the robot's first fresh readings (robot
/// time): a robot just connected may not have reported yet.
const FIRST_READINGS: std::time::Duration = std::time::Duration::from_secs(2);

/// The initial state, once the robot has reported: read again every 20 ms
/// of robot time for up to [`FIRST_READINGS`].
fn first_state(
    robot: &dyn momastage_runtime::caps::Robot,
    scene: &Scene,
) -> Result<ssg::RobotState> {
    let start = robot.now();
    let control = momastage_runtime::caps::CallControl::default();
    loop {
        match initial_state(robot, scene) {
            Ok(c0) => return Ok(c0),
            Err(e) if robot.now().saturating_sub(start) >= FIRST_READINGS => {
                return Err(Error::InitialState(format!(
                    "{e} (waited {} s for the robot to report)",
                    FIRST_READINGS.as_secs()
                )));
            }
            Err(_) => {
                let _ = robot.sleep(std::time::Duration::from_millis(20), &control);
            }
        }
    }
}

/// What [`Session::plan`] found, and from where.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    pub initial: ssg::RobotState,
    pub planned: Planned,
}

/// Cancels a run from any thread: the running skill is preempted at its
/// next capability call or within one epoch tick, and the run ends
/// [`RunEnd::Cancelled`](crate::executor::RunEnd::Cancelled).
#[derive(Debug, Clone)]
pub struct CancelHandle(Arc<AtomicBool>);

impl CancelHandle {
    /// Cancel; returns whether the run had been cancelled already.
    pub fn cancel(&self) -> bool {
        self.0.swap(true, Ordering::SeqCst)
    }

    #[must_use]
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }

    /// Whether `other` cancels the same run.
    #[must_use]
    pub fn same(&self, other: &CancelHandle) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// One run of a task: [`Run::plan`] proposes, verifies and repairs,
/// [`Run::execute`] runs the plan in the closed loop, each step's events
/// going to an [`EventSink`] (and the run log) before the run acts on
/// them.
pub struct Run<'s> {
    session: &'s Session,
    backend: &'s Backend,
    task: Task,
    options: RunOptions,
    initial: ssg::RobotState,
    model: Box<dyn Model>,
    /// A replayed cassette's first mismatch.
    mismatch: Option<Mismatch>,
    runner: SkillRunner<'s>,
    log: Option<(&'s RunDb, i64)>,
    planned: Option<Planned>,
}

impl std::fmt::Debug for Run<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("task", &self.task.id)
            .field("method", &self.options.method)
            .field("log", &self.log.map(|(_, id)| id))
            .finish_non_exhaustive()
    }
}

impl<'s> Run<'s> {
    /// The run's id in the run log, if the session records runs.
    #[must_use]
    pub fn id(&self) -> Option<i64> {
        self.log.map(|(_, id)| id)
    }

    /// The first request a replayed cassette could not answer (another
    /// kind or prompt than recorded, or past its end); `None` when the
    /// run replays no cassette or every request matched so far.
    #[must_use]
    pub fn cassette_mismatch(&self) -> Option<String> {
        self.mismatch
            .as_ref()
            .and_then(|m| m.lock().unwrap_or_else(PoisonError::into_inner).clone())
    }

    /// The state observed before anything moved.
    #[must_use]
    pub fn initial_state(&self) -> &ssg::RobotState {
        &self.initial
    }

    #[must_use]
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// Cancels this run from another thread (a signal handler, a stop
    /// button).
    #[must_use]
    pub fn cancel_handle(&self) -> CancelHandle {
        CancelHandle(self.runner.cancel_flag())
    }

    fn planner(&mut self) -> Planner<'_> {
        let record = self.log.map(|(db, id)| db.recorder(id));
        self.session.planner(
            self.model.as_mut(),
            &self.task,
            &self.options,
            Some(self.backend),
            record,
        )
    }

    /// Propose, verify and repair a plan from the observed initial state;
    /// every attempt is committed to the run log as it is made, before the
    /// next one builds on it. When no plan is found the run ends here
    /// (`no-plan` in the log) and nothing moves.
    ///
    /// # Errors
    /// The run log cannot be written: the run ends `log-failed` and no
    /// plan is kept.
    pub fn plan(&mut self) -> Result<&Planned> {
        let initial = self.initial.clone();
        let goals = self.task.goals.clone();
        let planned = self.planner().plan_task(&initial, &goals);
        if let Some(why) = self.cassette_mismatch() {
            if let Some((db, id)) = self.log {
                let _ = db.end_run(id, "no-plan", &planned.attempts);
            }
            return Err(Error::CassetteMismatch(why));
        }
        if let Some((db, id)) = self.log {
            if let Some(e) = &planned.unrecorded {
                // Best effort: the log already failed once.
                let _ = db.end_run(id, "log-failed", &planned.attempts);
                return Err(Error::Unrecorded(e.clone()));
            }
            if planned.plan.is_none() {
                db.end_run(id, "no-plan", &planned.attempts)?;
            }
        }
        Ok(self.planned.insert(planned))
    }

    /// Execute the plan [`Run::plan`] found, in the closed loop for the
    /// closed-loop methods and open loop for the others, sending every
    /// event to `sink` (after the run log). The robot is made safe when
    /// the run ends, however it ends.
    ///
    /// # Errors
    /// No plan was found (or [`Run::plan`] was not called), the plugin
    /// watcher cannot start, or the run log cannot be written.
    pub fn execute(mut self, sink: &mut dyn EventSink) -> Result<RunReport> {
        let Some(plan) = self.planned.as_ref().and_then(|p| p.plan.clone()) else {
            return Err(Error::NoPlan);
        };
        let options = self.exec_options();
        let session = self.session;
        let backend = self.backend;
        let log = self.log;
        let mut logged = LoggedSink {
            log: log.map(|(db, run)| db.recorder(run).timed(backend.robot.as_ref())),
            failed: None,
            sink,
        };
        // Whatever happens from here — an error, a panic on this thread —
        // the robot is made safe before this returns or unwinds.
        let guard = SafeOnExit {
            robot: Some(backend.robot.as_ref()),
            log,
        };
        let stop_watching = AtomicBool::new(false);
        let watch = self.options.watch;
        let result = std::thread::scope(|scope| -> Result<_> {
            // The watcher ends with the run, also when the run panics: the
            // scope waits for it before the panic goes on.
            let _stop_watcher = SetOnDrop(&stop_watching);
            let mut events = if watch {
                Some(spawn_watcher(scope, session, &stop_watching)?)
            } else {
                None
            };
            let reloads = events.as_mut().map(|e| e as &mut dyn Reloads);
            Ok(self.run_plan(plan, options, reloads, &mut logged))
        });
        // Stopped before anything else, whatever the run's outcome.
        let stop = guard.stop_now();
        let mut result = result?;
        result.safe_stop = stop;
        result.cassette_mismatch = self.cassette_mismatch();
        if let Some((db, id)) = log {
            db.end_run(id, result.end.status(), &result)?;
        }
        Ok(result)
    }

    /// Closed loop for the closed-loop methods, open loop for the others.
    fn exec_options(&self) -> ExecOptions {
        let o = ExecOptions {
            max_recoveries: self.options.max_recoveries,
            telemetry: true,
            frames: self.options.frames,
            ..ExecOptions::default()
        };
        if self.options.method.closed_loop() {
            o
        } else {
            o.open_loop()
        }
    }

    /// Runs `plan` from the initial state; its replans and checks commit
    /// their attempts to the run log as they make them.
    fn run_plan<'a>(
        &'a mut self,
        plan: Vec<ssg::PlanStep>,
        options: ExecOptions,
        reloads: Option<&'a mut dyn Reloads>,
        sink: &mut dyn EventSink,
    ) -> RunReport {
        // Field by field, so the executor can borrow the runner beside it.
        let record = self.log.map(|(db, id)| db.recorder(id));
        let mut planner = self.session.planner(
            self.model.as_mut(),
            &self.task,
            &self.options,
            Some(self.backend),
            record,
        );
        let mut exec = Executor {
            runner: &mut self.runner,
            graph: self.session.graph.clone(),
            scene: &self.session.scene,
            robot: self.backend.robot.as_ref(),
            world: self.backend.world.as_deref(),
            options,
            reloads,
        };
        let mut report = exec.run(&self.initial, plan, &self.task.goals, &mut planner, sink);
        report.attempts = std::mem::take(&mut planner.history);
        report
    }
}

/// Watches the plugins directory on a thread of `scope` until `stop` is
/// set; the reload outcomes arrive on the returned channel.
fn spawn_watcher<'scope, 'env>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    session: &'env Session,
    stop: &'env AtomicBool,
) -> Result<std::sync::mpsc::Receiver<reload::ReloadEvent>> {
    let reloader = Reloader::new(
        &session.runtime,
        Some(&session.scene),
        &session.plugins.plugins,
    )?
    .with_grants(session.grants.clone());
    let (tx, rx) = std::sync::mpsc::channel();
    let dir = session.plugins_dir.clone();
    scope.spawn(move || {
        if let Err(e) = reload::watch(reloader, &dir, &tx, stop) {
            tracing::warn!(error = %momastage_runtime::error_chain(&e), "no hot reload");
        }
    });
    Ok(rx)
}

/// Makes the robot safe when a run's execution ends, by
/// [`SafeOnExit::stop_now`] or, if that is never reached (a panic), on
/// drop; a run the host panicked in is recorded `interrupted`.
struct SafeOnExit<'a> {
    robot: Option<&'a dyn Robot>,
    log: Option<(&'a RunDb, i64)>,
}

impl SafeOnExit<'_> {
    fn stop(robot: &dyn Robot) -> momastage_runtime::caps::SafeStop {
        let stop = robot.make_safe();
        if !stop.ok() {
            tracing::error!(report = %stop, "the robot could not be made safe at the end of the run");
        }
        stop
    }

    /// Make the robot safe now; returns what was done.
    fn stop_now(mut self) -> momastage_runtime::caps::SafeStop {
        self.robot.take().map(Self::stop).unwrap_or_default()
    }
}

impl Drop for SafeOnExit<'_> {
    fn drop(&mut self) {
        let Some(robot) = self.robot.take() else {
            return;
        };
        let stop = Self::stop(robot);
        if std::thread::panicking()
            && let Some((db, id)) = self.log
        {
            tracing::error!(
                run = id,
                "the host panicked during the run; the robot was made safe"
            );
            let _ = db.end_run(
                id,
                "interrupted",
                &serde_json::json!({ "reason": "the host panicked", "safe_stop": stop }),
            );
        }
    }
}

/// Sets its flag when dropped, also while unwinding.
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// Sends each event to the run log first, then to the caller's sink.
///
/// Once the run log has failed it is not written again (the run is
/// ending `log-failed`), but the caller still sees every event.
struct LoggedSink<'a> {
    log: Option<Recorder<'a>>,
    failed: Option<Unrecorded>,
    sink: &'a mut dyn EventSink,
}

impl EventSink for LoggedSink<'_> {
    fn event(&mut self, event: &Event) -> std::result::Result<(), Unrecorded> {
        let logged = match (&self.failed, &mut self.log) {
            (Some(e), _) => Err(e.clone()),
            (None, Some(log)) => log.event(event),
            (None, None) => Ok(()),
        };
        if let Err(e) = &logged {
            self.failed.get_or_insert_with(|| e.clone());
        }
        // A live view's failure is its own; the run does not depend on it.
        if let Err(e) = self.sink.event(event) {
            tracing::warn!(error = %e, "a run event did not reach its viewer");
        }
        logged
    }
}

impl EventSink for std::sync::mpsc::Sender<Event> {
    fn event(&mut self, event: &Event) -> std::result::Result<(), Unrecorded> {
        // A receiver that hung up no longer watches; the run goes on.
        let _ = self.send(event.clone());
        Ok(())
    }
}
