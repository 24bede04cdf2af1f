//! `momastage-host load <dir>`: load and validate plugins, print their nodes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, ValueEnum};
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
}

/// Exit code 0 when every component loaded, 1 otherwise.
pub fn run(args: &LoadArgs) -> Result<ExitCode> {
    let scene = if args.scene == "none" {
        None
    } else {
        Some(Scene::load(&args.scene)?)
    };
    let cache = (!args.no_cache).then(CompileCache::default_dir);
    let runtime = Runtime::new(cache)?;
    let loader = Loader::new(&runtime)?;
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
