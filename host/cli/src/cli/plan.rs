//! `momastage-host plan`: propose, verify and repair a plan for a task,
//! without a robot; print the plan, its state trace and its cost.

use std::process::ExitCode;

use anyhow::Result;
use momastage_core::monitor::state_text;
use momastage_core::session::PlanOutcome;
use momastage_scene::Scene;

use super::task::{TaskArgs, plan_heading, print_attempts, print_plan, task_of};
use crate::config::{HostConfig, HostConfigExt as _};

/// `plan`: propose, verify, repair; print the plan, the trace and the cost.
pub fn run(a: &TaskArgs) -> Result<ExitCode> {
    let scene = Scene::load(&a.scene)?;
    let task = task_of(a, &scene)?;
    let config = HostConfig::load(a.config.as_deref())?;
    let session = config
        .session(&a.adapter)?
        .scene_loaded(scene)
        .plugins(&a.plugins)
        .open()?;
    let PlanOutcome {
        initial: c0,
        planned: p,
    } = session.plan(&task, &a.options())?;
    println!("instruction: {}", task.instruction);
    println!("from: {}", state_text(&c0));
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
                let met = task.goals.iter().filter(|g| g.holds(last)).count();
                println!("goals met at the end: {met} of {}", task.goals.len());
            }
            println!(
                "cost: {} model calls, {tokens} tokens, {latency:.1} ms",
                p.attempts.iter().filter(|x| x.purpose != "bridge").count()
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
