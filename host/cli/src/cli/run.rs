//! `momastage-host plan` and `momastage-host run`: plan a task, verify it,
//! and (for `run`) execute it in the closed loop on the simulated robot,
//! with a live view and everything recorded in the run database.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use momastage_host::adapter::{self, Adapter};
use momastage_host::caps::Robot;
use momastage_host::config::HostConfig;
use momastage_host::db::{self, Attempt, DbSink, RunDb};
use momastage_host::executor::{Event, EventSink, ExecOptions, Executor, Reloads, RunEnd};
use momastage_host::monitor::state_text;
use momastage_host::planner::{Method, Planner};
use momastage_host::policies::Policies;
use momastage_host::reload::{self, Reloader};
use momastage_host::runtime::{CompileCache, Runtime};
use momastage_host::scene::{DEFAULT_SCENE, Scene};
use momastage_host::session::{self, SimSetup};
use momastage_host::skills::SkillRunner;
use momastage_host::world::{Forced, Noise, SimWorld};
use momastage_ssg as ssg;

/// What `plan` and `run` share.
#[derive(Debug, Args)]
pub struct TaskArgs {
    /// A built-in scene name or a scene file.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// A task of the scene, by id.
    #[arg(long, conflicts_with = "instruction")]
    pub task: Option<String>,
    /// A free instruction instead of a task (needs an adapter that reads
    /// language; the offline planner reads simple patterns only).
    #[arg(long)]
    pub instruction: Option<String>,
    /// The planning strategy.
    #[arg(long, value_enum, default_value_t = Method::Momastage)]
    pub method: Method,
    /// The adapter that plans: a table of the configuration's `[adapters]`
    /// or, without one, an adapter plugin by name.
    #[arg(long, default_value = "offline")]
    pub adapter: String,
    /// The host configuration file (default: `$MOMASTAGE_CONFIG`, else
    /// `momastage.toml` when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The plugin folder.
    #[arg(long, default_value = "plugins")]
    pub plugins: PathBuf,
    /// Proposals verified per planning round before giving up.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: usize,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub task: TaskArgs,
    /// The simulation's seed: the same seed gives the same run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Outcome noise: `off`, `on` (the default levels) or a TOML table,
    /// e.g. `grasp-miss = 0.2`.
    #[arg(long, default_value = "off")]
    pub noise: String,
    /// Force an outcome at a step (0-based), repeatable:
    /// `grasp-miss@3`, `force-limit@5`, `nav-blocked@0`.
    #[arg(long = "force", value_name = "KIND@STEP")]
    pub forced: Vec<String>,
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Deviations recovered before giving up.
    #[arg(long, default_value_t = 6)]
    pub max_recoveries: usize,
    /// Watch the plugin folder and swap in changed skills (and the adapter)
    /// between steps (a broken new version is refused and the old one
    /// keeps serving).
    #[arg(long)]
    pub watch: bool,
}

/// Default noise levels for `--noise on`.
pub const DEFAULT_NOISE: Noise = Noise {
    grasp_miss: 0.15,
    place_slip: 0.0,
    nav_blocked: 0.05,
    force_limit: 0.0,
};

fn parse_noise(text: &str) -> Result<Noise> {
    match text {
        "off" => Ok(Noise::OFF),
        "on" => Ok(DEFAULT_NOISE),
        t => toml::from_str(t)
            .with_context(|| format!("--noise {t:?}: not `off`, `on` or a noise table")),
    }
}

fn parse_forced(items: &[String]) -> Result<Vec<Forced>> {
    items
        .iter()
        .map(|f| {
            let (kind, step) = f
                .split_once('@')
                .ok_or_else(|| anyhow!("--force {f:?}: expected KIND@STEP"))?;
            let step: usize = step
                .parse()
                .with_context(|| format!("--force {f:?}: the step must be a number"))?;
            Ok(match kind {
                "grasp-miss" => Forced::GraspMiss { step },
                "force-limit" => Forced::ForceLimit { step },
                "nav-blocked" => Forced::NavBlocked { step },
                k => bail!(
                    "--force {f:?}: unknown kind {k:?} (grasp-miss, force-limit, nav-blocked)"
                ),
            })
        })
        .collect()
}

fn start_adapter(
    runtime: &Runtime,
    report: &momastage_host::plugin::LoadReport,
    a: &TaskArgs,
    config: &HostConfig,
) -> Result<Adapter> {
    let (cfg, plugin) = config.adapter(&a.adapter);
    let loaded = adapter::find(report, &plugin).ok_or_else(|| {
        anyhow!(
            "adapter {:?}: no adapter plugin named {plugin:?} in {}",
            a.adapter,
            a.plugins.display()
        )
    })?;
    Adapter::start(runtime, loaded, &a.adapter, &cfg)
}

struct Setup {
    scene: Scene,
    instruction: String,
    task_id: Option<String>,
    goals: Vec<ssg::Goal>,
    ground_truth: Option<Vec<ssg::PlanStep>>,
}

fn setup(a: &TaskArgs) -> Result<Setup> {
    let scene = Scene::load(&a.scene)?;
    let (instruction, task_id, goals, gt) = match (&a.task, &a.instruction) {
        (Some(id), _) => {
            let Some(task) = scene.task(id) else {
                let ids: Vec<&str> = scene.tasks().iter().map(|t| t.id.as_str()).collect();
                bail!(
                    "scene {} has no task {id:?}; its tasks: {}",
                    scene.name,
                    ids.join(", ")
                );
            };
            (
                task.instruction.clone(),
                Some(task.id.clone()),
                task.goals()?,
                Some(task.ground_truth()?.0),
            )
        }
        (None, Some(i)) => (i.clone(), None, Vec::new(), None),
        (None, None) => bail!("give --task <id> or --instruction <text>"),
    };
    Ok(Setup {
        scene,
        instruction,
        task_id,
        goals,
        ground_truth: gt,
    })
}

fn print_plan(steps: &[ssg::PlanStep], trace: &[ssg::RobotState]) {
    for (i, s) in steps.iter().enumerate() {
        match trace.get(i + 1) {
            Some(c) => println!("  {:>2}. {:<44} -> {}", i + 1, s.to_string(), state_text(c)),
            None => println!("  {:>2}. {s}", i + 1),
        }
    }
}

fn plan_heading(verified: bool) -> &'static str {
    if verified {
        "verified plan"
    } else {
        "plan (not verified: this method runs it open loop)"
    }
}

fn print_attempts(attempts: &[Attempt]) {
    for (i, a) in attempts.iter().enumerate() {
        let tokens = match (a.prompt_tokens, a.completion_tokens) {
            (Some(p), Some(c)) => format!(", {p}+{c} tokens"),
            _ => String::new(),
        };
        println!(
            "  attempt {} ({}, {:.1} ms{tokens}): {}",
            i + 1,
            a.purpose,
            a.latency_ms,
            a.verdict
        );
    }
}

/// `plan`: propose, verify, repair; print the plan, the trace and the cost.
pub fn plan(a: &TaskArgs) -> Result<ExitCode> {
    let s = setup(a)?;
    let config = HostConfig::load(a.config.as_deref())?;
    let runtime =
        Runtime::with_options(config.runtime_options(Some(CompileCache::default_dir()))?)?;
    let report = session::load_plugins_granted(&runtime, &a.plugins, &s.scene, config.grants())?;
    let graph = Arc::new(session::graph(&report, &s.scene)?);
    let vocabulary = s.scene.vocabulary()?;
    let c0 = s.scene.initial_state()?;
    let mut adapter = start_adapter(&runtime, &report, a, &config)?;
    let mut planner = Planner {
        graph: graph.clone(),
        vocabulary: &vocabulary,
        adapter: &mut adapter,
        method: a.method,
        max_attempts: a.max_attempts,
        instruction: s.instruction.clone(),
        ground_truth: s.ground_truth.clone(),
        world: None,
        log: Vec::new(),
    };
    println!("instruction: {}", s.instruction);
    println!("from: {}", state_text(&c0));
    let p = planner.plan_task(&c0, &s.goals);
    print_attempts(&p.attempts);
    let tokens: u32 = p
        .attempts
        .iter()
        .map(|x| x.prompt_tokens.unwrap_or(0) + x.completion_tokens.unwrap_or(0))
        .sum();
    let latency: f64 = p.attempts.iter().map(|x| x.latency_ms).sum();
    match p.plan {
        Some(plan) => {
            println!("{} ({} steps):", plan_heading(p.verified), plan.len());
            print_plan(&plan, &p.trace);
            if let Some(last) = p.trace.last() {
                let met = s.goals.iter().filter(|g| g.holds(last)).count();
                println!("goals met at the end: {met} of {}", s.goals.len());
            }
            println!(
                "cost: {} model calls, {tokens} tokens, {latency:.1} ms",
                p.attempts.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        None => {
            println!(
                "{}",
                if a.method.closed_loop() {
                    "no verified plan"
                } else {
                    "no plan"
                }
            );
            Ok(ExitCode::FAILURE)
        }
    }
}

/// Prints the live view and records every event before the run goes on.
struct LiveSink<'a> {
    db: DbSink<'a>,
    total: usize,
}

impl EventSink for LiveSink<'_> {
    fn event(&mut self, event: &Event) {
        self.db.event(event);
        match event {
            Event::StepStarted {
                position,
                total,
                node,
                plugin,
                ..
            } => {
                self.total = *total;
                println!(
                    "[{position}/{total}] {node}  ({})",
                    plugin.as_deref().unwrap_or("?")
                );
            }
            Event::StepFinished {
                outcome, observed, ..
            } => {
                let what = match outcome.failure {
                    None => format!("ok in {:.1} s", outcome.duration_ms as f64 / 1e3),
                    Some(k) => format!(
                        "FAILED ({}) after {:.1} s: {}",
                        k.as_str(),
                        outcome.duration_ms as f64 / 1e3,
                        outcome.message
                    ),
                };
                println!("        {what}");
                println!("        state: {}", state_text(observed));
            }
            Event::SemanticCheck {
                holds, explanation, ..
            } => {
                println!(
                    "        semantic check: {} — {explanation}",
                    if *holds { "holds" } else { "does not hold" }
                );
            }
            Event::Deviation {
                mismatches,
                failure,
                ..
            } => {
                println!(
                    "  ! deviation{}: {}",
                    failure
                        .map(|f| format!(" ({})", f.as_str()))
                        .unwrap_or_default(),
                    mismatches.join("; ")
                );
            }
            Event::Retry { reason, .. } => println!("  ~ retry: {reason}"),
            Event::Replanned { prefix, plan, .. } => {
                if !prefix.is_empty() {
                    println!("  ~ recovery: {}", prefix.join(" ; "));
                }
                println!("  ~ replanned ({} steps): {}", plan.len(), plan.join(" ; "));
            }
            Event::Reloaded {
                files,
                removed,
                added_nodes,
                removed_nodes,
                latency_ms,
                ..
            } => {
                let mut what = Vec::new();
                if !files.is_empty() {
                    what.push(format!("new version of {}", files.join(", ")));
                }
                if !removed.is_empty() {
                    what.push(format!("removed {}", removed.join(", ")));
                }
                if !added_nodes.is_empty() {
                    what.push(format!("nodes added: {}", added_nodes.join(", ")));
                }
                if !removed_nodes.is_empty() {
                    what.push(format!("nodes removed: {}", removed_nodes.join(", ")));
                }
                let after = latency_ms.map(|l| format!(" ({l:.0} ms after the change)"));
                println!(
                    "  ~ reloaded{}: {}",
                    after.unwrap_or_default(),
                    what.join("; ")
                );
            }
            Event::AdapterReloaded {
                plugin,
                version,
                file,
                latency_ms,
                ..
            } => {
                let after = latency_ms.map(|l| format!(" ({l:.0} ms after the change)"));
                println!(
                    "  ~ adapter reloaded{}: {plugin} {version} from {file}; the next plan request goes to it",
                    after.unwrap_or_default()
                );
            }
            Event::ReloadRejected { files, reason, .. } => {
                println!(
                    "  ! reload of {} refused, the old version keeps serving: {reason}",
                    files.join(", ")
                );
            }
            Event::Finished { end } => println!("run ended: {}", end_text(end)),
        }
    }
}

fn end_text(end: &RunEnd) -> String {
    match end {
        RunEnd::Succeeded => "succeeded".to_owned(),
        RunEnd::ForceLimit(m) => format!("force limit exceeded (FLE), nothing replanned: {m}"),
        RunEnd::Unrecoverable(m) => format!("unrecoverable: {m}"),
        RunEnd::GaveUp(m) => format!("gave up: {m}"),
        RunEnd::Cancelled => "cancelled: the robot was stopped".to_owned(),
        RunEnd::Failed(m) => format!("failed (no recovery with this method): {m}"),
    }
}

/// Ctrl-C (or SIGTERM) cancels the run at once: the robot is stopped from
/// the signal's thread, the running skill is preempted at its next
/// capability call or within one epoch tick (10 ms), and the run ends
/// `cancelled` with its log complete. A second Ctrl-C exits at once, the
/// robot stopped again first.
fn install_cancel(cancel: Arc<AtomicBool>, robot: Arc<dyn Robot>) {
    let result = ctrlc::set_handler(move || {
        let again = cancel.swap(true, Ordering::SeqCst);
        robot.make_safe();
        if again {
            eprintln!("\nstopped; exiting now");
            std::process::exit(130);
        }
        eprintln!(
            "\ncancel: the robot is stopped; the run ends now (Ctrl-C again to exit at once)"
        );
    });
    if let Err(e) = result {
        eprintln!("warning: Ctrl-C will not cancel the run: {e}");
    }
}

/// `run`: plan, verify and execute on the simulated robot.
pub fn run(a: &RunArgs) -> Result<ExitCode> {
    let s = setup(&a.task)?;
    let noise = parse_noise(&a.noise)?;
    let forced = parse_forced(&a.forced)?;
    let config = HostConfig::load(a.task.config.as_deref())?;
    let runtime =
        Runtime::with_options(config.runtime_options(Some(CompileCache::default_dir()))?)?;
    let report =
        session::load_plugins_granted(&runtime, &a.task.plugins, &s.scene, config.grants())?;
    let graph = Arc::new(session::graph(&report, &s.scene)?);
    let vocabulary = s.scene.vocabulary()?;
    let policies = Policies::from_config(&config.policies)?;
    let (robot, world): (Arc<dyn Robot>, Option<Arc<SimWorld>>) = match &config.robot {
        Some(rc) => {
            if a.noise != "off" || !forced.is_empty() {
                bail!("--noise and --force apply to the simulated robot only");
            }
            println!("connecting to the real robot (Ctrl-C stops it)");
            let real = session::real(&s.scene, rc)?;
            real.set_policies(policies);
            (real, None)
        }
        None => {
            let sim = session::simulated(
                &s.scene,
                &SimSetup {
                    seed: a.seed,
                    noise,
                },
            )?;
            sim.world.force(forced);
            sim.robot.set_policies(policies);
            (sim.robot, Some(sim.world))
        }
    };
    let c0 = session::initial_state(robot.as_ref(), &s.scene);

    let db_path = a.db.clone().unwrap_or_else(RunDb::default_path);
    let db = RunDb::open(&db_path)?;
    let run = db.start_run(
        &s.scene.name,
        s.task_id.as_deref(),
        &s.instruction,
        a.task.method.as_str(),
    )?;
    db.snapshot(run, "initial (observed)", &c0)?;
    println!(
        "run {run} — scene {}, task {}",
        s.scene.name,
        s.task_id.as_deref().unwrap_or("(free instruction)")
    );
    println!("instruction: {}", s.instruction);
    println!("observed initial state: {}", state_text(&c0));

    let mut adapter = start_adapter(&runtime, &report, &a.task, &config)?;
    let mut planner = Planner {
        graph: graph.clone(),
        vocabulary: &vocabulary,
        adapter: &mut adapter,
        method: a.task.method,
        max_attempts: a.task.max_attempts,
        instruction: s.instruction.clone(),
        ground_truth: s.ground_truth.clone(),
        world: world.as_deref(),
        log: Vec::new(),
    };
    let p = planner.plan_task(&c0, &s.goals);
    for at in &p.attempts {
        db.attempt(run, at)?;
    }
    print_attempts(&p.attempts);
    let Some(plan) = p.plan else {
        db.end_run(run, "no-plan", &p.attempts)?;
        println!("no verified plan: nothing moved");
        return Ok(ExitCode::FAILURE);
    };
    println!("{} ({} steps):", plan_heading(p.verified), plan.len());
    print_plan(&plan, &p.trace);

    let mut runner = SkillRunner::new(&runtime, &report.plugins, robot.clone(), Some(&s.scene))?;
    let options = {
        let o = ExecOptions {
            max_recoveries: a.max_recoveries,
            ..ExecOptions::default()
        };
        if a.task.method.closed_loop() {
            o
        } else {
            o.open_loop()
        }
    };
    let mut sink = LiveSink {
        db: DbSink {
            db: &db,
            run,
            error: None,
        },
        total: plan.len(),
    };
    install_cancel(runner.cancel_flag(), robot.clone());
    let started = std::time::Instant::now();
    let t_robot = robot.now();
    let stop_watching = AtomicBool::new(false);
    let result = std::thread::scope(|scope| -> Result<_> {
        let mut events;
        let reloads: Option<&mut dyn Reloads> = if a.watch {
            let reloader = Reloader::new(&runtime, Some(&s.scene), &report.plugins)?
                .with_grants(config.grants());
            let (tx, rx) = std::sync::mpsc::channel();
            let dir = a.task.plugins.clone();
            let stop = &stop_watching;
            scope.spawn(move || {
                if let Err(e) = reload::watch(reloader, &dir, &tx, stop) {
                    eprintln!("warning: no hot reload: {e:#}");
                }
            });
            println!(
                "watching {} for changed skills and adapters",
                a.task.plugins.display()
            );
            events = rx;
            Some(&mut events)
        } else {
            None
        };
        let mut exec = Executor {
            runner: &mut runner,
            graph: graph.clone(),
            scene: &s.scene,
            robot: robot.as_ref(),
            world: world.as_deref(),
            options,
            reloads,
        };
        let result = exec.run(&c0, plan, &s.goals, &mut planner, &mut sink);
        stop_watching.store(true, Ordering::SeqCst);
        Ok(result)
    })?;
    robot.make_safe();
    for at in planner.log.drain(..) {
        db.attempt(run, &at)?;
    }
    if let Some(e) = &sink.db.error {
        eprintln!("warning: the run log could not be written completely: {e}");
    }
    let status = db::status_of(&result.end);
    db.end_run(run, status, &result)?;
    let robot_s = robot.now().saturating_sub(t_robot).as_secs_f64();
    println!();
    println!("summary: {status}");
    println!(
        "  {} steps executed, {} completed, {} deviations, {} replans, {} semantic checks",
        result.executed.len(),
        result.completed.len(),
        result.deviations,
        result.replans,
        result.semantic_checks
    );
    println!(
        "  {robot_s:.1} s of robot time in {:.2} s of wall time",
        started.elapsed().as_secs_f64()
    );
    println!("  final state: {}", state_text(&result.final_state));
    let met = s
        .goals
        .iter()
        .filter(|g| g.holds(&result.final_state))
        .count();
    println!("  goals met: {met} of {}", s.goals.len());
    println!(
        "  run log: {} (momastage-host show {run})",
        db.path().display()
    );
    Ok(if result.end == RunEnd::Succeeded {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

#[derive(Debug, Args)]
pub struct RunsArgs {
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
}

/// `runs`: list the runs, newest first.
pub fn runs(a: &RunsArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    println!(
        "{:>5}  {:<14}  {:<20}  {:<30}  METHOD",
        "RUN", "STATUS", "SCENE", "TASK"
    );
    for r in db.runs()? {
        println!(
            "{:>5}  {:<14}  {:<20}  {:<30}  {}",
            r.id,
            r.status,
            r.scene,
            r.task.as_deref().unwrap_or("-"),
            r.method
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The run id.
    pub run: i64,
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
}

/// `show <run>`: one run with its attempts and events.
pub fn show(a: &ShowArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    let Some((row, events, attempts)) = db.show(a.run)? else {
        bail!("no run {} in {}", a.run, db.path().display());
    };
    println!(
        "run {}: {} — {} / {}",
        row.id,
        row.status,
        row.scene,
        row.task.as_deref().unwrap_or("-")
    );
    println!("instruction: {}", row.instruction);
    println!("method: {}", row.method);
    println!("attempts:");
    print_attempts(&attempts);
    println!("events:");
    for (kind, body) in events {
        println!("  {kind}: {body}");
    }
    Ok(ExitCode::SUCCESS)
}
