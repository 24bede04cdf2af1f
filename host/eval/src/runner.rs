//! Running a protocol: workers that each keep a loaded session and give
//! every episode a fresh simulated robot, a results database that takes
//! each episode as it ends, and a progress report.
//!
//! Episodes are handed out in runs of the same adapter and scene, so a
//! worker opens a session (plugins loaded, graph built, adapter started
//! per run) once per run of episodes rather than once per episode. Each
//! episode is planned and executed exactly as `momastage-host run` does
//! it — the same components, drivers and simulated devices on their
//! virtual clock — with its own seed. Finished episodes go to the results
//! database from one thread; one that did not finish (cancelled, or its
//! session failed) is not recorded and runs again next time.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use momastage_backend::outcomes::OutcomeModel;
use momastage_backend::setup::SimSetup;
use momastage_core::cassette::Cassette;
use momastage_core::events::Unrecorded;
use momastage_core::executor::{Event, EventSink, RunEnd};
use momastage_core::prompt::PromptProfile;
use momastage_core::ratelimit::{Limiter, LimiterStats, RateLimit, SharedLimiter};
use momastage_core::session::{
    Backend, BackendInfo, CancelHandle, RunOptions, Session, SessionBuilder,
};
use momastage_scene::Scene;

use crate::calibrate;
use crate::error::{Error, Result};
use crate::protocol::{Episode, Protocol, Shard};
use crate::record::{EpisodeRecord, Execution, Timing};
use crate::results::Results;
use crate::slot::Slot;

/// Builds the session builder for an adapter name (the host
/// configuration's adapter table, grants and sandbox settings).
pub type SessionFactory = dyn Fn(&str) -> std::result::Result<SessionBuilder, String> + Send + Sync;

/// How to run.
#[derive(Debug, Clone)]
pub struct RunnerOptions {
    pub plugins: PathBuf,
    /// Episodes in flight at once.
    pub workers: usize,
    pub shard: Shard,
    /// Stops the evaluation.
    pub stop: Arc<Stop>,
    /// Stop after this many episodes (for benchmarks and tests).
    pub limit: Option<usize>,
    /// Record each episode's model exchanges to a cassette in this folder,
    /// or replay them from one (see [`Cassettes`]).
    pub cassettes: Option<Cassettes>,
    /// Request and token limits by adapter name, each kept over every
    /// episode in flight that calls the adapter.
    pub limits: BTreeMap<String, RateLimit>,
}

/// A folder of cassettes, one per episode (`<episode id with / as ~>.jsonl`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Cassettes {
    /// Call the model and record every exchange.
    Record(PathBuf),
    /// Answer from the recorded exchanges; no model is called.
    Replay(PathBuf),
}

impl Cassettes {
    /// The cassette of `key`.
    fn of(&self, key: &crate::protocol::EpisodeKey) -> Cassette {
        let file = format!("{}.jsonl", key.id().replace('/', "~"));
        match self {
            Cassettes::Record(dir) => Cassette::Record(dir.join(file)),
            Cassettes::Replay(dir) => Cassette::Replay(dir.join(file)),
        }
    }
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Episodes of this shard finished, including earlier runs.
    pub done: usize,
    pub total: usize,
    /// Finished in this run.
    pub this_run: usize,
    pub elapsed: Duration,
}

impl Progress {
    /// Episodes per second in this run.
    #[must_use]
    pub fn rate(&self) -> f64 {
        self.this_run as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// The estimated time left.
    #[must_use]
    pub fn eta(&self) -> Option<Duration> {
        let r = self.rate();
        (self.this_run > 0 && r > 0.0)
            .then(|| Duration::from_secs_f64((self.total - self.done) as f64 / r))
    }

    /// `412/10800 episodes  37.1/s  ETA 4m 35s`.
    #[must_use]
    pub fn line(&self) -> String {
        let eta = self.eta().map_or_else(
            || "ETA --".to_owned(),
            |d| {
                let s = d.as_secs();
                format!("ETA {}m {:02}s", s / 60, s % 60)
            },
        );
        format!(
            "{}/{} episodes  {:.1}/s  {eta}",
            self.done,
            self.total,
            self.rate()
        )
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    pub total: usize,
    pub skipped: usize,
    pub finished: usize,
    /// Episodes that could not run, with why (they stay to do).
    pub failed: Vec<(String, String)>,
    pub cancelled: bool,
    /// What each adapter's rate limiter did (adapters with limits only).
    pub limited: Vec<(String, LimiterStats)>,
}

/// Outcome models by configuration name.
fn outcome_models(protocol: &Protocol) -> Result<BTreeMap<String, Option<Arc<OutcomeModel>>>> {
    protocol
        .configurations
        .iter()
        .map(|c| {
            calibrate::resolve(&c.outcomes, &c.name)
                .map(|m| (c.name.clone(), m.map(Arc::new)))
                .map_err(|e| Error::Outcomes(format!("configuration {:?}: {e}", c.name)))
        })
        .collect()
}

/// Run `protocol` into `results`.
///
/// # Errors
/// The protocol's episodes or outcome models do not resolve, or the
/// results database cannot be written. Episodes that fail to run are
/// reported in the summary, not as an error.
pub fn run(
    protocol: &Protocol,
    results: &Results,
    options: &RunnerOptions,
    factory: Arc<SessionFactory>,
    progress: &mut dyn FnMut(Progress),
) -> Result<Summary> {
    results.bind(protocol)?;
    let models = outcome_models(protocol)?;
    let all: Vec<Episode> = protocol
        .episodes()?
        .into_iter()
        .enumerate()
        .filter(|(i, _)| options.shard.takes(*i))
        .map(|(_, e)| e)
        .collect();
    let done = results.done()?;
    let total = all.len();
    let mut todo: Vec<Episode> = all
        .into_iter()
        .filter(|e| !done.contains(&e.key.id()))
        .collect();
    let skipped = total - todo.len();
    if let Some(limit) = options.limit {
        todo.truncate(limit);
    }
    let queue = Arc::new(Mutex::new(batches(todo)));
    let (tx, rx) = mpsc::channel::<Finished>();
    let started = Instant::now();
    let mut summary = Summary {
        total,
        skipped,
        ..Summary::default()
    };
    let profile: PromptProfile = protocol
        .prompt_profile
        .parse()
        .map_err(|e: String| Error::Protocol(e))?;
    let settings = Settings {
        profile,
        max_attempts: protocol.max_attempts,
        max_recoveries: protocol.max_recoveries,
        plugins: options.plugins.clone(),
        models,
        cassettes: options.cassettes.clone(),
        limiters: options
            .limits
            .iter()
            .filter(|(_, l)| l.is_limited())
            .map(|(name, l)| {
                l.validate(&format!("adapter {name}"))
                    .map(|()| (name.clone(), SharedLimiter::new(Limiter::new(*l))))
                    .map_err(Error::Protocol)
            })
            .collect::<Result<_>>()?,
    };
    std::thread::scope(|scope| -> Result<()> {
        for _ in 0..options.workers.max(1) {
            let tx = tx.clone();
            let queue = queue.clone();
            let factory = factory.clone();
            let settings = &settings;
            let stop = options.stop.clone();
            scope.spawn(move || worker(&queue, &tx, factory.as_ref(), settings, &stop));
        }
        drop(tx);
        let mut first_meta = true;
        for f in rx {
            match f {
                Finished::Done(done) => {
                    let (record, timing, meta) = *done;
                    if first_meta {
                        results.set_meta("plugins", &meta.plugins)?;
                        results.set_meta("platform", env!("CARGO_PKG_VERSION"))?;
                        first_meta = false;
                    }
                    results.put(&record, &timing)?;
                    summary.finished += 1;
                    progress(Progress {
                        done: skipped + summary.finished,
                        total,
                        this_run: summary.finished,
                        elapsed: started.elapsed(),
                    });
                }
                Finished::Failed(id, why) => summary.failed.push((id, why)),
            }
        }
        Ok(())
    })?;
    summary.cancelled = options.stop.stopped();
    summary.limited = settings
        .limiters
        .iter()
        .map(|(name, l)| (name.clone(), l.limiter().stats()))
        .collect();
    Ok(summary)
}

/// What a worker hands back.
enum Finished {
    Done(Box<(EpisodeRecord, Timing, Meta)>),
    Failed(String, String),
}

/// What identifies the session that ran an episode.
struct Meta {
    /// `name version digest` per plugin, one a line.
    plugins: String,
}

struct Settings {
    profile: PromptProfile,
    max_attempts: usize,
    max_recoveries: usize,
    plugins: PathBuf,
    models: BTreeMap<String, Option<Arc<OutcomeModel>>>,
    cassettes: Option<Cassettes>,
    limiters: BTreeMap<String, SharedLimiter>,
}

/// Runs of at most 64 episodes sharing an adapter and a scene.
fn batches(mut todo: Vec<Episode>) -> VecDeque<Vec<Episode>> {
    todo.sort_by(|a, b| {
        (
            &a.key.adapter,
            &a.key.scene,
            &a.key.task,
            &a.key.group,
            &a.key.episode,
        )
            .cmp(&(
                &b.key.adapter,
                &b.key.scene,
                &b.key.task,
                &b.key.group,
                &b.key.episode,
            ))
    });
    let mut out: VecDeque<Vec<Episode>> = VecDeque::new();
    for e in todo {
        match out.back_mut() {
            Some(b)
                if b.len() < 64
                    && b[0].key.adapter == e.key.adapter
                    && b[0].key.scene == e.key.scene =>
            {
                b.push(e);
            }
            _ => out.push_back(vec![e]),
        }
    }
    out
}

/// A session open on one adapter and scene, with its robot slot.
struct Open {
    adapter: String,
    scene: Scene,
    session: Session,
    slot: Slot,
    plugins: String,
}

fn open(
    factory: &SessionFactory,
    settings: &Settings,
    e: &Episode,
) -> std::result::Result<Open, String> {
    let scene = Scene::load(&e.key.scene).map_err(|err| format!("scene {}: {err}", e.key.scene))?;
    let slot = Slot::new(&scene, &SimSetup::default()).map_err(|err| err.to_string())?;
    let backend_slot = slot.clone();
    let session = factory(&e.key.adapter)?
        .scene_loaded(scene.clone())
        .plugins(&settings.plugins)
        .robot(move |_| {
            Ok(Backend {
                robot: backend_slot.robot(),
                world: Some(backend_slot.observer()),
                info: BackendInfo::simulated(0, "outcome model"),
            })
        })
        .open()
        .map_err(|err| momastage_runtime::error_chain(&err))?;
    let plugins = session
        .plugins()
        .plugins
        .iter()
        .map(|p| format!("{} {} {}", p.info.name, p.info.version, p.digest))
        .collect::<Vec<_>>()
        .join("\n");
    Ok(Open {
        adapter: e.key.adapter.clone(),
        scene,
        session,
        slot,
        plugins,
    })
}

fn worker(
    queue: &Mutex<VecDeque<Vec<Episode>>>,
    tx: &mpsc::Sender<Finished>,
    factory: &SessionFactory,
    settings: &Settings,
    stop: &Stop,
) {
    let mut current: Option<Open> = None;
    loop {
        let Some(batch) = queue
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .pop_front()
        else {
            return;
        };
        for e in batch {
            if stop.stopped() {
                return;
            }
            let reuse = current
                .as_ref()
                .is_some_and(|o| o.adapter == e.key.adapter && o.scene.name == e.key.scene);
            if !reuse {
                current = None;
                match open(factory, settings, &e) {
                    Ok(o) => current = Some(o),
                    Err(why) => {
                        let _ = tx.send(Finished::Failed(e.key.id(), why));
                        continue;
                    }
                }
            }
            let Some(o) = &current else { continue };
            let sent = match episode(o, settings, &e, stop) {
                Ok(Some((r, t))) => tx.send(Finished::Done(Box::new((
                    r,
                    t,
                    Meta {
                        plugins: o.plugins.clone(),
                    },
                )))),
                Ok(None) => return,
                Err(why) => tx.send(Finished::Failed(e.key.id(), why)),
            };
            if sent.is_err() {
                return;
            }
        }
    }
}

/// Discards events: the record is built from the run's report.
struct Discard;

impl EventSink for Discard {
    fn event(&mut self, _: &Event) -> std::result::Result<(), Unrecorded> {
        Ok(())
    }
}

/// Run one episode; `None` when it was cancelled.
fn episode(
    o: &Open,
    settings: &Settings,
    e: &Episode,
    stop: &Stop,
) -> std::result::Result<Option<(EpisodeRecord, Timing)>, String> {
    let chain = |err: &momastage_core::Error| momastage_runtime::error_chain(err);
    let started = Instant::now();
    let task = o.session.task(&e.key.task).map_err(|err| chain(&err))?;
    let model = settings.models.get(&e.key.configuration).cloned().flatten();
    o.slot
        .load(
            &o.scene,
            e.seed,
            model.map(|m| (m, Some(e.key.task.clone()))),
        )
        .map_err(|err| format!("the simulated robot did not start: {err}"))?;
    let mut run = o
        .session
        .start_run(
            &task,
            RunOptions {
                method: e.method,
                profile: settings.profile,
                max_attempts: settings.max_attempts,
                max_recoveries: settings.max_recoveries,
                retry_backoff: Duration::from_secs(1),
                watch: false,
                cassette: settings.cassettes.as_ref().map(|c| c.of(&e.key)),
                // Episodes keep telemetry but not camera frames: they are
                // many, and frames are for watching one run.
                frames: false,
                rate_limit: settings.limiters.get(&e.key.adapter).cloned(),
            },
        )
        .map_err(|err| chain(&err))?;
    let watched = stop.watch(run.cancel_handle());
    let gt = task.ground_truth.clone().unwrap_or_default();
    let planned = run.plan().map_err(|err| chain(&err))?.clone();
    let (mut record, mut timing) = EpisodeRecord::planned(e.key.clone(), e.seed, &gt, &planned);
    if !e.plan_only {
        if planned.plan.is_none() {
            record.execution = Some(Execution::no_plan());
        } else {
            let robot = o.session.robot().cloned();
            let t0 = robot.as_ref().map(|r| r.now());
            let report = run.execute(&mut Discard).map_err(|err| chain(&err))?;
            if report.end == RunEnd::Cancelled {
                return Ok(None);
            }
            if let Some(why) = &report.cassette_mismatch {
                return Err(format!("episode {}: {why}", e.key.id()));
            }
            if let (Some(r), Some(t0)) = (robot, t0) {
                timing.robot_s = r.now().saturating_sub(t0).as_secs_f64();
            }
            let graph = o.session.graph();
            let semantic = |id: &str| {
                graph
                    .node(id)
                    .is_some_and(|n| n.kind == momastage_ssg::SkillKind::Semantic)
            };
            let succeeded = report.end == RunEnd::Succeeded;
            record.execution = Some(Execution::of(&report, &gt, semantic, succeeded));
        }
    }
    drop(watched);
    if stop.stopped() {
        return Ok(None);
    }
    timing.wall_s = started.elapsed().as_secs_f64();
    Ok(Some((record, timing)))
}

/// Stops an evaluation from any thread (a Ctrl-C handler): no episode
/// starts after [`Stop::stop`], and the runs in flight are cancelled (the
/// robot made safe) and not recorded.
#[derive(Debug, Default)]
pub struct Stop {
    flag: AtomicBool,
    runs: Mutex<(u64, BTreeMap<u64, CancelHandle>)>,
}

impl Stop {
    /// Stop; returns whether it was stopped already.
    pub fn stop(&self) -> bool {
        let again = self.flag.swap(true, Ordering::SeqCst);
        for r in self
            .runs
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .1
            .values()
        {
            r.cancel();
        }
        again
    }

    #[must_use]
    pub fn stopped(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Cancel `run` when the evaluation stops, until the guard drops.
    fn watch(&self, run: CancelHandle) -> Watched<'_> {
        let mut runs = self.runs.lock().unwrap_or_else(PoisonError::into_inner);
        if self.stopped() {
            run.cancel();
        }
        runs.0 += 1;
        let id = runs.0;
        runs.1.insert(id, run);
        Watched { stop: self, id }
    }
}

/// A run [`Stop`] cancels while this lives.
struct Watched<'a> {
    stop: &'a Stop,
    id: u64,
}

impl Drop for Watched<'_> {
    fn drop(&mut self) {
        self.stop
            .runs
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .1
            .remove(&self.id);
    }
}
