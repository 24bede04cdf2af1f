//! `momastage-host run-skill <node>`: execute one node on the simulated
//! robot and print the capability calls, the observed state and the outcome.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, anyhow, bail};
use clap::Args;
use momastage_backend::policies::Policies;
use momastage_backend::setup::{self, SimSetup};
use momastage_core::monitor::{self, Observation, state_text};
use momastage_core::session::{self, Backend, BackendInfo, Session};
use momastage_harness::collapse;
use momastage_runtime::skills::{SkillRunner, StepOutcome};
use momastage_scene::{DEFAULT_SCENE, Scene};
use momastage_ssg as ssg;

use crate::config::{HostConfig, HostConfigExt as _};

#[derive(Debug, Args)]
pub struct RunSkillArgs {
    /// The node to execute, e.g. `navigate-from-dining-table-to-pantry`.
    pub node: String,
    /// A built-in scene name or a scene file.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// The plugin folder.
    #[arg(long, default_value = "plugins")]
    pub plugins: PathBuf,
    /// A node argument, `name=value` (repeatable).
    #[arg(long = "arg", value_name = "NAME=VALUE")]
    pub args: Vec<String>,
    /// The simulation's seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The host configuration file, for its grants and sandbox limits
    /// (default: `$MOMASTAGE_CONFIG`, else `momastage.toml` when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn run(a: &RunSkillArgs) -> Result<ExitCode> {
    let session = open_session(a)?;
    let (scene, graph) = (session.scene(), session.graph());
    let (node, step) = plan_step(graph, a)?;
    let robot = session
        .robot()
        .cloned()
        .ok_or_else(|| anyhow!("the session has no robot"))?;
    let world = session.world();
    let before = session::initial_state(robot.as_ref(), scene).map_err(|e| anyhow!(e))?;
    println!("state before: {}", state_text(&before));
    let expected = match graph.verify(&before, std::slice::from_ref(&step)) {
        Ok(v) => v.final_state,
        Err(rej) => {
            println!("refused before anything moved: {rej}");
            return Ok(ExitCode::FAILURE);
        }
    };
    println!("expected:     {}", state_text(&expected));
    let mut runner = SkillRunner::new(
        session.runtime(),
        &session.plugins().plugins,
        robot.clone(),
        Some(scene),
    )?;
    runner.set_trace(true);
    if let Some(w) = world {
        w.begin_step(&node, &step.args);
    }
    let outcome = runner.execute(&node, &step.args);
    if let Some(w) = world {
        w.end_step(outcome.ok());
    }
    print_calls(&outcome);
    let obs = monitor::observe(robot.as_ref(), scene, &before, &expected);
    print_observation(&obs);
    print_outcome(&outcome);
    for m in &obs.mismatches {
        println!("deviation: {m}");
    }
    Ok(if outcome.ok() && obs.matches() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// An offline session on `a`'s scene and plugins, driving the simulated
/// robot with `a`'s seed and the configuration's policies.
fn open_session(a: &RunSkillArgs) -> Result<Session> {
    let scene = Scene::load(&a.scene)?;
    let config = HostConfig::load(a.config.as_deref())?;
    let policies = Policies::from_config(&config.policies)?;
    let seed = a.seed;
    Ok(config
        .session("offline")?
        .scene_loaded(scene)
        .plugins(&a.plugins)
        .robot(move |scene| {
            let sim = setup::simulated(
                scene,
                &SimSetup {
                    seed,
                    ..SimSetup::default()
                },
            )?;
            sim.robot.set_policies(policies);
            Ok(Backend {
                robot: sim.robot,
                world: Some(sim.world),
                info: BackendInfo::simulated(seed, "off"),
            })
        })
        .open()?)
}

/// The node `a` names, and the step running it with `a`'s arguments.
fn plan_step(graph: &ssg::SkillGraph, a: &RunSkillArgs) -> Result<(ssg::SkillNode, ssg::PlanStep)> {
    let Some(node) = graph.node(&a.node).cloned() else {
        let near: Vec<String> = graph
            .nearest(&a.node, 3)
            .iter()
            .map(ToString::to_string)
            .collect();
        bail!("no node named {:?}; nearest: {}", a.node, near.join(", "));
    };
    let mut step = ssg::PlanStep::new(node.id.clone());
    for kv in &a.args {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--arg {kv:?}: expected name=value");
        };
        step = step.with_arg(k, v);
    }
    Ok((node, step))
}

fn print_calls(outcome: &StepOutcome) {
    println!("capability calls:");
    for c in collapse(&outcome.calls) {
        println!("  {c}");
    }
    for l in &outcome.logs {
        println!("log: {l}");
    }
}

fn print_observation(obs: &Observation) {
    println!("observed:     {}", state_text(&obs.state));
    for g in &obs.grippers {
        println!(
            "  {} gripper: width {:.4} m, effort {:.2}, {}",
            g.gripper,
            g.width,
            g.effort,
            if g.loaded { "loaded" } else { "empty" }
        );
    }
    if let Some((x, y, th)) = obs.base {
        println!("  base: ({x:.3}, {y:.3}) m, {th:.3} rad");
    }
}

fn print_outcome(outcome: &StepOutcome) {
    match &outcome.failure {
        None => println!(
            "outcome: success in {} ms: {}",
            outcome.duration_ms, outcome.message
        ),
        Some(k) => println!(
            "outcome: {} after {} ms: {}",
            k.as_str(),
            outcome.duration_ms,
            outcome.message
        ),
    }
}
