//! `momastage-host load <dir>`: load and validate plugins, print their nodes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, ValueEnum};
use momastage_host::config::HostConfig;
use momastage_host::plugin::Loader;
use momastage_host::report;
use momastage_host::runtime::{CompileCache, Runtime};
use momastage_host::scene::{DEFAULT_SCENE, Scene};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
}

#[derive(Debug, Args)]
pub struct LoadArgs {
    /// The folder holding the plugin components (`*.wasm`).
    pub dir: PathBuf,
    /// A built-in scene name or a scene file; `none` describes the plugins
    /// without a scene.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// Compile every component afresh, without the compile cache.
    #[arg(long)]
    pub no_cache: bool,
    /// The host configuration file, for its grants and sandbox limits
    /// (default: `$MOMASTAGE_CONFIG`, else `momastage.toml` when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Exit code 0 when every component loaded, 1 otherwise.
pub fn run(args: &LoadArgs) -> Result<ExitCode> {
    let scene = if args.scene == "none" {
        None
    } else {
        Some(Scene::load(&args.scene)?)
    };
    let config = HostConfig::load(args.config.as_deref())?;
    let cache = (!args.no_cache).then(CompileCache::default_dir);
    let runtime = Runtime::with_options(config.runtime_options(cache)?)?;
    let loader = Loader::new(&runtime)?.with_grants(config.grants());
    let loaded = loader.load_dir(&args.dir, scene.as_ref())?;
    let summary = report::summarise(&loaded, scene.as_ref());
    match args.format {
        Format::Table => print!("{}", report::table(&summary)),
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
    }
    Ok(if loaded.failures.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
