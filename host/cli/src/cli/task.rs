//! What `plan` and `run` share: the task arguments, and how plans and
//! attempts are printed.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use momastage_core::cassette::Cassette;
use momastage_core::monitor::state_text;
use momastage_core::planner::Attempt;
use momastage_core::planner::Method;
use momastage_core::prompt::PromptProfile;
use momastage_core::session::{RunOptions, Task};
use momastage_scene::{DEFAULT_SCENE, Scene};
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
    #[arg(long, default_value_t = Method::Momastage, value_parser = method_names())]
    pub method: Method,
    /// What the prompts carry beyond the method's skill representation:
    /// `paper` (instruction, camera frame, representation, structured
    /// errors) or `enriched` (also the symbolic state, the goals and a
    /// repair hint).
    #[arg(long, default_value_t = PromptProfile::Paper, value_parser = profile_names())]
    pub prompt_profile: PromptProfile,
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
    /// Record every model exchange (prompt and reply) to this cassette.
    #[arg(long, value_name = "FILE", conflicts_with = "replay")]
    pub record: Option<PathBuf>,
    /// Answer every model request from this cassette, as recorded: offline,
    /// no model is called; a request that differs from its recording ends
    /// the run naming it.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
}

impl TaskArgs {
    /// The run options these arguments set (the rest as default).
    #[must_use]
    pub fn options(&self) -> RunOptions {
        RunOptions {
            method: self.method,
            profile: self.prompt_profile,
            max_attempts: self.max_attempts,
            cassette: match (&self.record, &self.replay) {
                (Some(f), _) => Some(Cassette::Record(f.clone())),
                (None, Some(f)) => Some(Cassette::Replay(f.clone())),
                (None, None) => None,
            },
            ..RunOptions::default()
        }
    }
}

/// The task `a` names, of `scene`.
pub fn task_of(a: &TaskArgs, scene: &Scene) -> Result<Task> {
    match (&a.task, &a.instruction) {
        (Some(id), _) => Ok(Task::from_scene(scene, id)?),
        (None, Some(i)) => Ok(Task::instruction(i.clone())),
        (None, None) => bail!("give --task <id> or --instruction <text>"),
    }
}

pub fn print_plan(steps: &[ssg::PlanStep], trace: &[ssg::RobotState]) {
    for (i, s) in steps.iter().enumerate() {
        match trace.get(i + 1) {
            Some(c) => println!("  {:>2}. {:<44} -> {}", i + 1, s.to_string(), state_text(c)),
            None => println!("  {:>2}. {s}", i + 1),
        }
    }
}

pub fn plan_heading(verified: bool) -> &'static str {
    if verified {
        "verified plan"
    } else {
        "plan (not verified: this method runs it open loop)"
    }
}

pub fn print_attempts(attempts: &[Attempt]) {
    for (i, a) in attempts.iter().enumerate() {
        let tokens = match (a.prompt_tokens, a.completion_tokens) {
            (Some(p), Some(c)) => format!(", {p}+{c} tokens"),
            _ => String::new(),
        };
        let mut tags = vec![a.purpose.clone()];
        if let Some(p) = a.profile {
            tags.push(format!("{p} prompt"));
        }
        if a.oracle {
            tags.push("oracle".to_owned());
        }
        println!(
            "  attempt {} ({}, {:.1} ms{tokens}): {}",
            i + 1,
            tags.join(", "),
            a.latency_ms,
            a.verdict
        );
        for l in &a.logs {
            println!("      log {l}");
        }
        for h in &a.http {
            println!("      http {h}");
        }
    }
}

/// The `--prompt-profile` values, listed in `--help`.
fn profile_names() -> impl clap::builder::TypedValueParser<Value = PromptProfile> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(PromptProfile::ALL.map(PromptProfile::as_str))
        .try_map(|s: String| s.parse::<PromptProfile>())
}

/// The `--method` values, listed in `--help`.
fn method_names() -> impl clap::builder::TypedValueParser<Value = Method> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(Method::ALL.map(Method::as_str))
        .try_map(|s: String| s.parse::<Method>())
}
