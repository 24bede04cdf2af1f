//! `momastage-host eval`: run an evaluation protocol (many simulated
//! episodes in parallel, resumable and shardable), merge shards, and write
//! the paper's tables and plots beside the paper's numbers.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use momastage_core::ratelimit::RateLimit;
use momastage_eval::runner::{self, Progress, RunnerOptions, Stop};
use momastage_eval::{Protocol, Results, Shard, calibrate, protocol, report};

use crate::config::{HostConfig, HostConfigExt as _};

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    #[command(flatten)]
    pub run: RunEvalArgs,
}

#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Run a protocol (the same as `eval <protocol>`).
    Run(Box<RunEvalArgs>),
    /// Regenerate the tables and plots from a results database.
    Report(ReportArgs),
    /// Combine the results of shards of one protocol.
    Merge(MergeArgs),
    /// Print the outcome models fitted to the paper and their residuals.
    Calibrate,
    /// List the bundled protocols.
    List,
}

#[derive(Debug, Args)]
pub struct RunEvalArgs {
    /// A bundled protocol (`smoke`, `paper-main`, `paper-cost`,
    /// `paper-validity`, `kitchen-tiers`) or a protocol file.
    #[arg(required = true)]
    pub protocol: Option<String>,
    /// The results database (default `eval/<protocol>.sqlite`, or
    /// `eval/<protocol>.shard-K-of-N.sqlite` for a shard). A rerun skips
    /// the episodes it holds.
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Where the reports go (default `eval/<protocol>/`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run only shard K of N (1-based), e.g. `--shard $SLURM_ARRAY_TASK_ID/8`.
    #[arg(long, default_value = "1/1")]
    pub shard: Shard,
    /// Episodes in flight (default: one per core for the offline planner,
    /// the protocol's `concurrency` for a model back end).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Plan with these adapters instead of the protocol's (repeatable): the
    /// configuration's `[adapters]` tables, or adapter plugins by name.
    #[arg(long = "adapter")]
    pub adapters: Vec<String>,
    /// The host configuration file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The plugin folder.
    #[arg(long, default_value = "plugins")]
    pub plugins: PathBuf,
    /// Stop after this many episodes (the rest run next time).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Requests a minute to each adapter, over every episode in flight
    /// (default: the adapter table's `requests-per-minute`, else none).
    #[arg(long, value_name = "N")]
    pub requests_per_minute: Option<u32>,
    /// Model tokens a minute to each adapter (default: the adapter table's
    /// `tokens-per-minute`, else none).
    #[arg(long, value_name = "N")]
    pub tokens_per_minute: Option<u32>,
    /// Record every episode's model exchanges to a cassette in this folder
    /// (one file per episode).
    #[arg(long, value_name = "DIR", conflicts_with = "replay")]
    pub record: Option<PathBuf>,
    /// Answer every model request from the cassettes in this folder, as
    /// recorded: offline, no model called; a request that differs from its
    /// recording stops the evaluation naming it.
    #[arg(long, value_name = "DIR")]
    pub replay: Option<PathBuf>,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The results database.
    pub results: PathBuf,
    /// Where the reports go (default: beside the database, in a folder
    /// named after it).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The merged database (created if missing).
    pub into: PathBuf,
    /// The shards' databases.
    #[arg(required = true)]
    pub from: Vec<PathBuf>,
}

/// `eval`.
pub fn run(a: &EvalArgs) -> Result<ExitCode> {
    match &a.command {
        Some(EvalCommand::Run(r)) => run_protocol(r),
        None => run_protocol(&a.run),
        Some(EvalCommand::Report(r)) => {
            let out = r
                .out
                .clone()
                .unwrap_or_else(|| r.results.with_extension(""));
            write_reports(&Results::open(&r.results)?, &out)?;
            Ok(ExitCode::SUCCESS)
        }
        Some(EvalCommand::Merge(m)) => {
            let into = Results::open(&m.into)?;
            let added = into.merge(&m.from)?;
            println!(
                "merged {} files into {}: {added} episodes added, {} in all",
                m.from.len(),
                m.into.display(),
                into.done()?.len()
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(EvalCommand::Calibrate) => {
            print_calibration()?;
            Ok(ExitCode::SUCCESS)
        }
        Some(EvalCommand::List) => {
            for (name, _) in protocol::BUNDLED {
                let p = Protocol::load(name)?;
                let n = p.episodes()?.len();
                println!("{name:<16} {n:>6} episodes  {}", p.description);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn write_reports(results: &Results, out: &Path) -> Result<()> {
    let files = report::write_all(results, out)?;
    println!("reports in {}:", out.display());
    for f in files {
        println!("  {}", f.display());
    }
    Ok(())
}

/// The protocol `a` names, with `--adapter` replacing its adapters.
fn protocol_of(a: &RunEvalArgs) -> Result<Protocol> {
    let name = a
        .protocol
        .as_deref()
        .context("name a protocol: momastage-host eval <protocol>")?;
    let mut p = Protocol::load(name)?;
    if !a.adapters.is_empty() {
        p.adapters.clone_from(&a.adapters);
    }
    Ok(p)
}

/// Planning-method comparisons are refused with an oracle planner: a
/// protocol that only plans has nothing else to report.
fn refuse_oracle(p: &Protocol, config: &HostConfig) -> Result<()> {
    let oracles: Vec<&String> = p
        .adapters
        .iter()
        .filter(|a| config.adapter(a).1 == "offline")
        .collect();
    if oracles.is_empty() {
        return Ok(());
    }
    if p.methods.is_empty() {
        bail!(
            "protocol {} compares planning methods only, and adapter {} is the offline oracle \
             planner (it reads the full skill-state graph): its plans say nothing about a model's. \
             Give a model back end with --adapter <name> (an [adapters.<name>] table of the host \
             configuration)",
            p.name,
            oracles
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    eprintln!(
        "note: adapter {} is the offline oracle planner: planning validity and cost are not \
         reported for its episodes (execution metrics are)",
        oracles
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

fn run_protocol(a: &RunEvalArgs) -> Result<ExitCode> {
    let protocol = protocol_of(a)?;
    let config = HostConfig::load(a.config.as_deref())?;
    refuse_oracle(&protocol, &config)?;
    let stem = if a.shard == Shard::ALL {
        protocol.name.clone()
    } else {
        format!(
            "{}.shard-{}-of-{}",
            protocol.name, a.shard.index, a.shard.count
        )
    };
    let results_path = a
        .results
        .clone()
        .unwrap_or_else(|| PathBuf::from("eval").join(format!("{stem}.sqlite")));
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("eval").join(&stem));
    let results = Results::open(&results_path)?;
    let all_offline = protocol
        .adapters
        .iter()
        .all(|n| config.adapter(n).1 == "offline");
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let workers = a.jobs.unwrap_or(if all_offline {
        cores
    } else {
        protocol.concurrency
    });
    let details: Vec<String> = protocol
        .adapters
        .iter()
        .map(|n| {
            let (cfg, plugin) = config.adapter(n);
            format!(
                "{n}: plugin {plugin}, model {}, endpoint {}",
                cfg.model.as_deref().unwrap_or("-"),
                cfg.endpoint.as_deref().unwrap_or("-")
            )
        })
        .collect();
    results.bind(&protocol)?;
    results.set_meta("adapters", &details.join("\n"))?;

    let stop = Arc::new(Stop::default());
    install_stop(stop.clone());
    let options = RunnerOptions {
        plugins: a.plugins.clone(),
        workers,
        shard: a.shard,
        stop: stop.clone(),
        limit: a.limit,
        cassettes: match (&a.record, &a.replay) {
            (Some(dir), _) => Some(runner::Cassettes::Record(dir.clone())),
            (None, Some(dir)) => Some(runner::Cassettes::Replay(dir.clone())),
            (None, None) => None,
        },
        limits: protocol
            .adapters
            .iter()
            .map(|n| {
                let (cfg, _) = config.adapter(n);
                let limit = RateLimit {
                    requests_per_minute: a
                        .requests_per_minute
                        .or(cfg.requests_per_minute)
                        .map(f64::from),
                    tokens_per_minute: a.tokens_per_minute.or(cfg.tokens_per_minute).map(f64::from),
                };
                (n.clone(), limit)
            })
            .collect(),
    };
    for (n, l) in &options.limits {
        l.validate(&format!("adapter {n}"))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if l.is_limited() {
            eprintln!(
                "{n}: at most {} requests and {} tokens a minute",
                l.requests_per_minute
                    .map_or_else(|| "any".to_owned(), |v| v.to_string()),
                l.tokens_per_minute
                    .map_or_else(|| "any".to_owned(), |v| v.to_string())
            );
        }
    }
    let config = Arc::new(config);
    let factory: Arc<runner::SessionFactory> = Arc::new(move |adapter: &str| {
        config
            .session(adapter)
            .map_err(|e| format!("adapter {adapter}: {e:#}"))
    });
    eprintln!(
        "{}: {} workers, results in {}",
        protocol.name,
        workers,
        results_path.display()
    );
    let quiet = a.quiet;
    let mut last = std::time::Instant::now();
    let summary = runner::run(
        &protocol,
        &results,
        &options,
        factory,
        &mut |p: Progress| {
            if !quiet && (last.elapsed().as_millis() >= 200 || p.done == p.total) {
                last = std::time::Instant::now();
                eprint!("\r{}   ", p.line());
                let _ = std::io::stderr().flush();
            }
        },
    )?;
    if !quiet {
        eprintln!();
    }
    println!(
        "{} of {} episodes done ({} this run, {} skipped as already done)",
        summary.skipped + summary.finished,
        summary.total,
        summary.finished,
        summary.skipped
    );
    for (id, why) in summary.failed.iter().take(10) {
        println!("  not run: {id}: {why}");
    }
    if summary.failed.len() > 10 {
        println!("  … and {} more not run", summary.failed.len() - 10);
    }
    for (name, s) in &summary.limited {
        println!(
            "  {name}: {} calls, {} tokens; {} calls waited {:.1} s in all for the rate limits",
            s.calls,
            s.tokens,
            s.waited_calls,
            s.waited.as_secs_f64()
        );
    }
    write_reports(&results, &out)?;
    if summary.cancelled {
        println!("stopped: every finished episode is kept; run the same command to go on");
        return Ok(ExitCode::from(130));
    }
    Ok(if summary.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Ctrl-C (or SIGTERM) stops the evaluation: runs in flight are cancelled
/// (their robots made safe) and not recorded; a second one exits at once.
fn install_stop(stop: Arc<Stop>) {
    let result = ctrlc::set_handler(move || {
        if stop.stop() {
            std::process::exit(130);
        }
        eprintln!("\nstopping: finished episodes are kept (Ctrl-C again to exit at once)");
    });
    if let Err(e) = result {
        eprintln!("warning: Ctrl-C will not stop the evaluation cleanly: {e}");
    }
}

fn print_calibration() -> Result<()> {
    for c in momastage_eval::paper::CONFIGURATIONS {
        let m = calibrate::paper_model(c).map_err(anyhow::Error::msg)?;
        println!("{}", m.name);
        let line = |what: &str,
                    o: &std::collections::BTreeMap<
            _,
            momastage_backend::outcomes::SkillOutcome,
        >| {
            let parts: Vec<String> = o
                .iter()
                .map(|(k, v): (&momastage_backend::outcomes::SkillType, _)| {
                    format!(
                        "{} {:.3} (FLE {:.0} %)",
                        k.as_str(),
                        v.success,
                        100.0 * v.force_share
                    )
                })
                .collect();
            println!("  {what:<18} {}", parts.join(", "));
        };
        line("default", &m.skills);
        for (t, o) in &m.tasks {
            line(t, o);
            if let Some(stages) = m.stages.get(t) {
                let parts: Vec<String> = stages
                    .iter()
                    .map(|s| format!("from step {} × {:.2}", s.after + 1, s.hazard))
                    .collect();
                println!("  {:<18} hazard {}", "", parts.join(", "));
            }
        }
    }
    println!("\nresiduals (open-loop GT survival, %):");
    for r in calibrate::residuals() {
        println!(
            "  {:<11} {:<18} s{:<3} fitted {:>5.1}  paper {:>5.1} ± {:<4.1} {}",
            r.configuration,
            r.task,
            r.k,
            r.fitted,
            r.paper.mean,
            r.paper.std.unwrap_or(0.0),
            if r.within_spread() {
                "within"
            } else {
                "outside"
            }
        );
    }
    Ok(())
}
