//! `momastage-host verify`: replay a plan from a file against the graph,
//! from the scene's initial state; print the trace, or the structured
//! error of the first conflict. Exit code 1 when the plan is refused.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow};
use clap::{Args, ValueEnum};
use momastage_scene::{DEFAULT_SCENE, Scene};

use crate::config::{HostConfig, HostConfigExt as _};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VerifyFormat {
    Text,
    Json,
}

#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// The plan: one step a line (or separated by `;` or `->`), or a JSON
    /// array of steps; `-` reads standard input.
    #[arg(long)]
    pub plan: PathBuf,
    /// Text for people, JSON (as `POST /verify` answers) for scripts.
    #[arg(long, value_enum, default_value_t = VerifyFormat::Text)]
    pub format: VerifyFormat,
    /// A built-in scene name or a scene file.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// The plugin folder.
    #[arg(long, default_value = "plugins")]
    pub plugins: PathBuf,
    /// The host configuration file, for its grants and sandbox limits.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

fn read_plan(path: &std::path::Path) -> Result<String> {
    if path.as_os_str() == "-" {
        return std::io::read_to_string(std::io::stdin())
            .context("reading the plan from standard input");
    }
    std::fs::read_to_string(path).with_context(|| format!("reading the plan {}", path.display()))
}

/// `verify`: the verdict on the plan.
pub fn run(a: &VerifyArgs) -> Result<ExitCode> {
    let text = read_plan(&a.plan)?;
    let config = HostConfig::load(a.config.as_deref())?;
    let scene = Scene::load(&a.scene)?;
    let initial = scene.initial_state()?;
    let session = config
        .session("offline")?
        .scene_loaded(scene)
        .plugins(&a.plugins)
        .open()?;
    let verdict = momastage_serve::verify_plan(session.graph(), &initial, &text)
        .map_err(|e| anyhow!("{}: not a plan: {e}", a.plan.display()))?;
    match a.format {
        VerifyFormat::Json => println!("{}", serde_json::to_string_pretty(&verdict)?),
        VerifyFormat::Text => print_verdict(&verdict),
    }
    Ok(if verdict.ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn print_verdict(v: &momastage_serve::VerifyResponse) {
    if v.ok {
        println!("verified ({} steps):", v.plan.len());
        for (i, step) in v.plan.iter().enumerate() {
            let after = v
                .trace
                .get(i + 1)
                .and_then(|s| serde_json::from_value::<momastage_ssg::RobotState>(s.clone()).ok())
                .map(|s| momastage_core::monitor::state_text(&s))
                .unwrap_or_default();
            println!("  {:>2}. {step:<44} -> {after}", i + 1);
        }
    } else {
        println!(
            "refused: {}",
            v.message.as_deref().unwrap_or("the plan does not verify")
        );
    }
}
