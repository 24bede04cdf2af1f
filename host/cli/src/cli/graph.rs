//! `momastage-host graph`: the Skill-State Graph of the loaded plugins in
//! the scene, as Graphviz DOT or as its JSON document.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, ValueEnum};
use momastage_scene::{DEFAULT_SCENE, Scene};

use crate::config::{HostConfig, HostConfigExt as _};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GraphFormat {
    Dot,
    Json,
}

#[derive(Debug, Args)]
pub struct GraphArgs {
    /// Graphviz DOT or the graph's JSON document.
    #[arg(long, value_enum, default_value_t = GraphFormat::Dot)]
    pub format: GraphFormat,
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

/// `graph`: print the graph.
pub fn run(a: &GraphArgs) -> Result<ExitCode> {
    let config = HostConfig::load(a.config.as_deref())?;
    let session = config
        .session("offline")?
        .scene_loaded(Scene::load(&a.scene)?)
        .plugins(&a.plugins)
        .open()?;
    let graph = session.graph();
    match a.format {
        GraphFormat::Dot => print!("{}", graph.to_dot(None)),
        GraphFormat::Json => println!("{}", serde_json::to_string_pretty(&graph.document())?),
    }
    Ok(ExitCode::SUCCESS)
}
