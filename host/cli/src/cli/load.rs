//! `momastage-host load <dir>`: load and validate plugins, print their nodes.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Args, ValueEnum};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::config::{HostConfig, HostConfigExt as _};
use crate::report;
use momastage_runtime::engine::Runtime;
use momastage_runtime::plugin::Loader;
use momastage_runtime::reload::{self, ReloadEvent, Reloader};
use momastage_scene::{DEFAULT_SCENE, Scene};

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
    /// Keep running: watch the folder and validate every changed skill as
    /// the long-running host would swap it in (Ctrl-C to stop).
    #[arg(long)]
    pub watch: bool,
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
    let runtime = config.runtime(!args.no_cache)?;
    let loader = Loader::new(&runtime)?.with_grants(config.grants());
    let loaded = loader.load_dir(&args.dir, scene.as_ref())?;
    let summary = report::summarise(&loaded, scene.as_ref());
    match args.format {
        Format::Table => print!("{}", report::table(&summary)),
        Format::Json => println!("{}", serde_json::to_string_pretty(&summary)?),
    }
    if args.watch {
        watch(
            &runtime,
            args,
            scene.as_ref(),
            &loaded.plugins,
            config.grants(),
        )?;
    }
    Ok(if loaded.failures.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Report every reload outcome until Ctrl-C.
fn watch(
    runtime: &Runtime,
    args: &LoadArgs,
    scene: Option<&Scene>,
    plugins: &[momastage_runtime::plugin::LoadedPlugin],
    grants: momastage_runtime::grants::Grants,
) -> Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    let on_signal = stop.clone();
    ctrlc::set_handler(move || on_signal.store(true, Ordering::SeqCst))?;
    let reloader = Reloader::new(runtime, scene, plugins)?.with_grants(grants);
    let (tx, rx) = std::sync::mpsc::channel();
    println!("watching {} (Ctrl-C to stop)", args.dir.display());
    std::thread::scope(|scope| -> Result<()> {
        let watcher = scope.spawn(|| reload::watch(reloader, &args.dir, &tx, &stop));
        while !stop.load(Ordering::SeqCst) {
            let Ok(event) = rx.recv_timeout(Duration::from_millis(200)) else {
                if watcher.is_finished() {
                    break;
                }
                continue;
            };
            match event {
                ReloadEvent::Updated(u) => {
                    let ms = u.since.map(|t| t.elapsed().as_secs_f64() * 1e3);
                    println!(
                        "reloaded{}: {} plugins, {} nodes; changed: {}; removed: {}; nodes added: {}; nodes removed: {}",
                        ms.map(|m| format!(" in {m:.0} ms")).unwrap_or_default(),
                        u.plugins.len(),
                        u.graph.nodes().len(),
                        list(u.changed.iter().map(|p| p.display().to_string())),
                        list(u.removed.iter().map(|p| p.display().to_string())),
                        list(u.added_nodes.iter().cloned()),
                        list(u.removed_nodes.iter().cloned()),
                    );
                }
                ReloadEvent::Rejected { reason, .. } => {
                    println!("refused, the old version keeps serving: {reason}");
                }
                ReloadEvent::Adapters { plugins } => println!(
                    "new adapter version, valid: {}",
                    list(plugins.iter().map(|p| format!(
                        "{} {} ({})",
                        p.info.name,
                        p.info.version,
                        p.file.display()
                    )))
                ),
            }
        }
        stop.store(true, Ordering::SeqCst);
        Ok(watcher
            .join()
            .map_err(|_| anyhow::anyhow!("the watcher thread failed"))??)
    })
}

fn list(items: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = items.collect();
    if v.is_empty() {
        "-".to_owned()
    } else {
        v.join(", ")
    }
}
