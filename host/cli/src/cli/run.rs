//! `momastage-host run`: plan a task, verify it and execute it in the
//! closed loop on the robot (the simulated Cobot Magic unless the
//! configuration names a real one), with a live view and everything
//! recorded in the run database.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Weak};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use momastage_backend::policies::Policies;
use momastage_backend::setup::{self, SimSetup};
use momastage_backend::world::{Forced, Noise};
use momastage_core::BoxError;
use momastage_core::db::{self, RunDb};
use momastage_core::executor::{Event, EventSink, RunEnd, RunReport, Unrecorded};
use momastage_core::monitor::state_text;
use momastage_core::session::{Backend, BackendInfo, CancelHandle, RunOptions, Session, Task};
use momastage_core::telemetry::Reading;
use momastage_runtime::caps::Robot;
use momastage_scene::Scene;

use super::task::{TaskArgs, plan_heading, print_attempts, print_plan, task_of};
use crate::config::{HostConfig, HostConfigExt as _};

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

/// The noise `text` (`off`, `on` or a TOML table) sets.
///
/// # Errors
/// Text that is none of these.
pub fn parse_noise(text: &str) -> Result<Noise> {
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

/// `kind name: could not be read: why`, for a reading that failed.
fn failed<T>(kind: &str, name: &str, reading: &Reading<T>) -> Option<String> {
    match reading {
        Reading::Ok(_) => None,
        Reading::Failed { error } if name.is_empty() => {
            Some(format!("{kind}: could not be read: {error}"))
        }
        Reading::Failed { error } => Some(format!("{kind} {name}: could not be read: {error}")),
    }
}

/// Prints the live view (the run log has the event already).
struct LiveSink {
    total: usize,
}

impl EventSink for LiveSink {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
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
            Event::Unconfirmed { reason, .. } => println!("        unconfirmed: {reason}"),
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
                println!(
                    "  ~ reloaded{}: {}",
                    after_change(*latency_ms),
                    reload_text(files, removed, added_nodes, removed_nodes)
                );
            }
            Event::AdapterReloaded {
                plugin,
                version,
                file,
                latency_ms,
                ..
            } => {
                println!(
                    "  ~ adapter reloaded{}: {plugin} {version} from {file}; the next plan request goes to it",
                    after_change(*latency_ms)
                );
            }
            Event::ReloadRejected { files, reason, .. } => {
                println!(
                    "  ! reload of {} refused, the old version keeps serving: {reason}",
                    files.join(", ")
                );
            }
            // Proprioception and frames are for the run log and the
            // viewers; the live view names only reads that failed.
            Event::Telemetry(t) => {
                let problems = t
                    .arms
                    .iter()
                    .filter_map(|a| failed("arm", &a.arm, &a.reading))
                    .chain(
                        t.grippers
                            .iter()
                            .filter_map(|g| failed("gripper", &g.gripper, &g.reading)),
                    )
                    .chain(failed("base", "", &t.base));
                for line in problems {
                    println!("        ! {line}");
                }
            }
            Event::Frame(_) => {}
            Event::Finished { end } => println!("run ended: {}", end_text(end)),
        }
        Ok(())
    }
}

/// " (N ms after the change)", or nothing when the latency is unknown.
fn after_change(latency_ms: Option<f64>) -> String {
    latency_ms
        .map(|l| format!(" ({l:.0} ms after the change)"))
        .unwrap_or_default()
}

/// What a plugin reload changed, in words.
fn reload_text(
    files: &[String],
    removed: &[String],
    added_nodes: &[String],
    removed_nodes: &[String],
) -> String {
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
    what.join("; ")
}

fn end_text(end: &RunEnd) -> String {
    match end {
        RunEnd::Succeeded => "succeeded".to_owned(),
        RunEnd::ForceLimit(m) => format!("force limit exceeded (FLE), nothing replanned: {m}"),
        RunEnd::Unrecoverable(m) => format!("unrecoverable: {m}"),
        RunEnd::GaveUp(m) => format!("gave up: {m}"),
        RunEnd::Cancelled => "cancelled: the robot was stopped".to_owned(),
        RunEnd::Failed(m) => format!("failed (no recovery with this method): {m}"),
        RunEnd::LogFailed(m) => {
            format!("the run log could not be written, the robot was stopped: {m}")
        }
    }
}

/// Ctrl-C (or SIGTERM, or SIGHUP) cancels the run at once: the robot is
/// made safe from the signal's thread and what was done to each device is
/// printed on standard error, the running skill is preempted at its next
/// capability call or within one epoch tick (10 ms), and the run ends
/// `cancelled` with its log complete. A second signal makes the robot safe
/// again, prints the report and exits at once with code 130.
///
/// The handler holds the robot weakly: it lives as long as the process,
/// and must not keep the robot (whose `Drop` makes it safe once more)
/// alive past the session.
fn install_cancel(cancel: CancelHandle, robot: Weak<dyn Robot>) {
    let result = ctrlc::set_handler(move || {
        let (text, exit) = signal_response(cancel.cancel(), &robot);
        eprintln!("\n{text}");
        if exit {
            std::process::exit(130);
        }
    });
    if let Err(e) = result {
        eprintln!("warning: Ctrl-C will not cancel the run: {e}");
    }
}

/// What a Ctrl-C or SIGTERM does once the run's cancel flag is set
/// (`again`: it was set already): make `robot` safe, and say so. Returns
/// the text for standard error and whether to exit now.
fn signal_response(again: bool, robot: &Weak<dyn Robot>) -> (String, bool) {
    let next = if again {
        "exiting now"
    } else {
        "the run ends now (Ctrl-C again to exit at once)"
    };
    let Some(robot) = robot.upgrade() else {
        let what = "the robot is already released (it was made safe as it was)";
        return (format!("cancel: {what}; {next}"), again);
    };
    let stop = robot.make_safe();
    let what = match (stop.ok(), again) {
        (true, false) => "the robot is stopped",
        (true, true) => "the robot is stopped again",
        (false, _) => "the robot could NOT be made safe everywhere",
    };
    let text = format!(
        "cancel: {what}; {next}\n{}",
        crate::safety::report_lines(&stop)
    );
    (text, again)
}

/// The robot `run` drives: the real one when the configuration has a
/// `[robot]` table, else the simulated Cobot Magic with `a`'s seed, noise
/// and forced outcomes. Either gets the configuration's policies.
fn backend(
    a: &RunArgs,
    config: &HostConfig,
) -> Result<impl FnOnce(&Scene) -> Result<Backend, BoxError> + 'static> {
    backend_with(a.seed, &a.noise, &a.forced, config)
}

/// The robot a run drives, as [`backend`], from the seed, the noise text
/// and the forced outcomes.
pub fn backend_with(
    seed: u64,
    noise_text: &str,
    forced: &[String],
    config: &HostConfig,
) -> Result<impl FnOnce(&Scene) -> Result<Backend, BoxError> + 'static> {
    let noise = parse_noise(noise_text)?;
    let forced = parse_forced(forced)?;
    let real = config.robot.clone();
    if real.is_some() && (noise_text != "off" || !forced.is_empty()) {
        bail!("--noise and --force apply to the simulated robot only");
    }
    let policies = Policies::from_config(&config.policies)?;
    let noise_text = noise_text.to_owned();
    Ok(move |scene: &Scene| -> Result<Backend, BoxError> {
        match real {
            Some(rc) => {
                println!("connecting to the real robot (Ctrl-C stops it)");
                let real = setup::real(scene, &rc)?;
                real.set_policies(policies);
                Ok(Backend {
                    robot: real,
                    world: None,
                    info: BackendInfo::real(real_robot_text(&rc)),
                })
            }
            None => {
                let sim = setup::simulated(scene, &SimSetup { seed, noise })?;
                sim.world.force(forced);
                sim.robot.set_policies(policies);
                Ok(Backend {
                    robot: sim.robot,
                    world: Some(sim.world),
                    info: BackendInfo::simulated(seed, noise_text),
                })
            }
        }
    })
}

/// The real robot as the run log records it: each device and where it is
/// connected.
fn real_robot_text(rc: &momastage_robot::RobotConfig) -> String {
    let at = |t: &momastage_robot::Transport| match t {
        momastage_robot::Transport::Socketcan(i) => i.clone(),
        momastage_robot::Transport::Simulated => "simulated".to_owned(),
    };
    let mut parts: Vec<String> = rc
        .arms
        .iter()
        .map(|a| format!("arm {} on {}", a.name, at(&a.transport)))
        .collect();
    parts.push(format!("base on {}", at(&rc.base.transport)));
    format!("real: {}", parts.join(", "))
}

/// `run`: plan, verify and execute on the simulated robot.
pub fn run(a: &RunArgs) -> Result<ExitCode> {
    let (session, task) = open_session(a)?;
    let mut run = session.start_run(
        &task,
        RunOptions {
            max_recoveries: a.max_recoveries,
            watch: a.watch,
            ..a.task.options()
        },
    )?;
    let robot = session
        .robot()
        .cloned()
        .ok_or_else(|| anyhow!("the session has no robot"))?;
    let id = run.id().unwrap_or_default();
    println!(
        "run {id} — scene {}, task {}",
        session.scene().name,
        task.id.as_deref().unwrap_or("(free instruction)")
    );
    println!("instruction: {}", task.instruction);
    println!(
        "observed initial state: {}",
        state_text(run.initial_state())
    );

    let p = run.plan()?;
    print_attempts(&p.attempts);
    let Some(plan) = &p.plan else {
        println!("no verified plan: nothing moved");
        return Ok(ExitCode::FAILURE);
    };
    println!("{} ({} steps):", plan_heading(p.verified), plan.len());
    print_plan(plan, &p.trace);
    let mut sink = LiveSink { total: plan.len() };

    let _registered = crate::safety::register(&robot);
    install_cancel(run.cancel_handle(), Arc::downgrade(&robot));
    if a.watch {
        println!(
            "watching {} for changed skills and adapters",
            a.task.plugins.display()
        );
    }
    let started = std::time::Instant::now();
    let t_robot = robot.now();
    let result = run.execute(&mut sink)?;
    if let Some(why) = &result.cassette_mismatch {
        eprintln!("error: the run did not go as recorded: {why}");
    }
    let status = db::status_of(&result.end);
    let robot_s = robot.now().saturating_sub(t_robot).as_secs_f64();
    print_summary(status, &result, &task, robot_s, started);
    if let Some(db) = session.run_log() {
        println!(
            "  run log: {} (momastage-host show {id})",
            db.path().display()
        );
    }
    Ok(
        if result.end == RunEnd::Succeeded && result.cassette_mismatch.is_none() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        },
    )
}

/// The session on `a`'s scene, adapter, plugins, robot and run log, and
/// the task to run.
fn open_session(a: &RunArgs) -> Result<(Session, Task)> {
    let scene = Scene::load(&a.task.scene)?;
    let task = task_of(&a.task, &scene)?;
    let config = HostConfig::load(a.task.config.as_deref())?;
    let start = backend(a, &config)?;
    let session = config
        .session(&a.task.adapter)?
        .scene_loaded(scene)
        .plugins(&a.task.plugins)
        .robot(start)
        .run_log(a.db.clone().unwrap_or_else(RunDb::default_path))
        .open()?;
    Ok((session, task))
}

fn print_summary(
    status: &str,
    result: &RunReport,
    task: &Task,
    robot_s: f64,
    started: std::time::Instant,
) {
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
    let met = task
        .goals
        .iter()
        .filter(|g| g.holds(&result.final_state))
        .count();
    println!("  goals met: {met} of {}", task.goals.len());
    if let Some(t) = result.terminal {
        println!("  terminal cause: {}", t.as_str());
    }
    println!(
        "  made safe at the end{}:",
        if result.safe_stop.ok() {
            ""
        } else {
            " — NOT EVERY DEVICE"
        }
    );
    println!("{}", crate::safety::report_lines(&result.safe_stop));
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;
    use momastage_runtime::caps::CallControl;

    #[test]
    fn a_signal_makes_the_robot_safe_and_a_second_one_exits() {
        let scene = Scene::load("cobot-magic-kitchen").expect("built-in scene");
        let sim = setup::simulated(&scene, &SimSetup::default()).expect("simulation");
        let robot: Arc<dyn Robot> = sim.robot.clone();
        let idle = CallControl::default();
        for _ in 0..20 {
            robot.base_set_velocity(0.4, 0.0).expect("drive");
            robot
                .sleep(Duration::from_millis(20), &idle)
                .expect("sleep");
        }
        robot
            .move_joints("left", &[1.0, 1.0, -1.0, 0.0, 0.0, 0.0], 0.5)
            .expect("move");
        robot
            .sleep(Duration::from_millis(100), &idle)
            .expect("sleep");
        assert!(sim.devices.base().truth().linear > 0.1, "the base drives");

        let weak = Arc::downgrade(&robot);
        let (text, exit) = signal_response(false, &weak);
        assert!(!exit, "the first signal lets the run end");
        assert!(
            text.starts_with("cancel: the robot is stopped; the run ends now"),
            "{text}"
        );
        assert!(text.contains("\n  base: stopped"), "{text}");
        assert!(
            text.contains("\n  arm left: held at the pose measured"),
            "{text}"
        );
        assert!(
            text.contains("\n  arm right: held at the pose measured"),
            "{text}"
        );
        // The devices themselves: the base has stopped, the arm holds
        // where it was, short of its target.
        robot
            .sleep(Duration::from_millis(400), &idle)
            .expect("sleep");
        let base = sim.devices.base().truth();
        assert_eq!(base.target, (0.0, 0.0));
        assert_eq!((base.linear, base.angular), (0.0, 0.0));
        let left = sim.devices.left_arm().truth();
        assert_eq!(left.joints, left.targets);
        assert!(left.joints[0] < 0.9, "{:?}", left.joints);

        let (text, exit) = signal_response(true, &weak);
        assert!(exit, "a second signal exits");
        assert!(
            text.starts_with("cancel: the robot is stopped again; exiting now\n  base: stopped"),
            "{text}"
        );

        // Once the session has let the robot go, a signal says so rather
        // than keeping it alive.
        drop((robot, sim));
        assert!(weak.upgrade().is_none(), "nothing else holds the robot");
        let (text, exit) = signal_response(true, &weak);
        assert!(exit);
        assert_eq!(
            text,
            "cancel: the robot is already released (it was made safe as it was); exiting now"
        );
    }
}
