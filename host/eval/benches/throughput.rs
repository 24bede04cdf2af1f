//! Episodes per second on `paper-main` with the offline planner: an
//! evenly spread sample of the protocol (one shard of `MOMASTAGE_BENCH_SHARDS`,
//! default 20, i.e. 675 of its 13,500 episodes; a smaller sample opens a
//! session for nearly every episode, which the whole protocol does not)
//! through the real runner —
//! sessions, skill components, drivers and simulated devices — on as many
//! workers as cores (`MOMASTAGE_BENCH_WORKERS`).
//!
//! `cargo bench -p momastage-eval --bench throughput` (after `cargo xtask
//! build`) prints the rate, the projected time of the whole protocol, and
//! the share of episode time spent planning.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use momastage_core::session::Session;
use momastage_eval::runner::{self, RunnerOptions, SessionFactory, Stop};
use momastage_eval::{Protocol, Results, Shard};
use momastage_runtime::engine::RuntimeOptions;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // `--test` (from `cargo test --benches -- --test`): about two episodes,
    // to check the bench runs them.
    let quick = std::env::args().any(|a| a == "--test");
    let shards = env_usize("MOMASTAGE_BENCH_SHARDS", if quick { 5400 } else { 20 });
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let workers = env_usize("MOMASTAGE_BENCH_WORKERS", cores);
    let protocol = Protocol::load("paper-main")?;
    let dir = tempfile::tempdir()?;
    let results = Results::open(&dir.path().join("bench.sqlite"))?;
    let cache = root.join("target/test-compile-cache");
    let factory: Arc<SessionFactory> = Arc::new(move |adapter: &str| {
        Ok(Session::builder()
            .runtime(RuntimeOptions {
                cache_dir: Some(cache.clone()),
                ..RuntimeOptions::default()
            })
            .adapter(adapter, adapter, Default::default()))
    });
    let options = RunnerOptions {
        plugins: root.join("plugins"),
        workers,
        shard: Shard {
            index: 1,
            count: shards,
        },
        stop: Arc::new(Stop::default()),
        limit: None,
        cassettes: None,
        limits: Default::default(),
    };
    let started = Instant::now();
    let summary = runner::run(&protocol, &results, &options, factory, &mut |_| {})?;
    let wall = started.elapsed().as_secs_f64();
    let records = results.records()?;
    let episode_s: f64 = records.iter().map(|(_, t)| t.wall_s).sum();
    let planning_s: f64 = records.iter().map(|(_, t)| t.planning_s).sum();
    let robot_s: f64 = records.iter().map(|(_, t)| t.robot_s).sum();
    let rate = summary.finished as f64 / wall;
    println!(
        "paper-main, shard 1/{shards}: {} episodes on {workers} workers in {wall:.1} s: {rate:.2} episodes/s",
        summary.finished
    );
    println!(
        "  projected for all {} episodes: {:.1} min",
        protocol.episodes()?.len(),
        protocol.episodes()?.len() as f64 / rate / 60.0
    );
    println!(
        "  per episode: {:.3} s of wall time ({:.1} % of it in the planning round), {:.1} s of robot time",
        episode_s / summary.finished.max(1) as f64,
        100.0 * planning_s / episode_s.max(1e-9),
        robot_s / summary.finished.max(1) as f64
    );
    for (id, why) in summary.failed.iter().take(5) {
        println!("  not run: {id}: {why}");
    }
    if quick {
        assert!(summary.finished > 0, "no episode ran");
        assert!(summary.failed.is_empty(), "{:?}", summary.failed);
    }
    Ok(())
}
