//! `momastage-host runs`: the recorded runs, newest first, filtered by
//! what they ran with.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use momastage_core::db::{RunDb, RunFilter};

#[derive(Debug, Args)]
pub struct RunsArgs {
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Only runs that ended so (`succeeded`, `failed`, `interrupted`,
    /// `log-failed`, …).
    #[arg(long)]
    pub status: Option<String>,
    #[arg(long)]
    pub scene: Option<String>,
    #[arg(long)]
    pub task: Option<String>,
    #[arg(long)]
    pub method: Option<String>,
    /// The prompt profile (`paper`, `enriched`).
    #[arg(long)]
    pub profile: Option<String>,
    /// The adapter, as configured.
    #[arg(long)]
    pub adapter: Option<String>,
    #[arg(long)]
    pub model: Option<String>,
    /// The simulation's seed.
    #[arg(long)]
    pub seed: Option<i64>,
    /// At most this many (the newest).
    #[arg(long)]
    pub limit: Option<usize>,
    /// One JSON object per run instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `runs`: list the runs, newest first.
pub fn run(a: &RunsArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    let rows = db.runs_where(&RunFilter {
        status: a.status.clone(),
        scene: a.scene.clone(),
        task: a.task.clone(),
        method: a.method.clone(),
        profile: a.profile.clone(),
        adapter: a.adapter.clone(),
        model: a.model.clone(),
        seed: a.seed,
        limit: a.limit,
    })?;
    if a.json {
        for r in &rows {
            println!("{}", serde_json::to_string(r)?);
        }
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:>5}  {:<14}  {:<20}  {:<24}  {:<16}  {:<9}  {:<18}  {:>5}  {:>8}",
        "RUN", "STATUS", "SCENE", "TASK", "METHOD", "PROFILE", "ADAPTER/MODEL", "SEED", "TOKENS"
    );
    for r in &rows {
        let adapter = match (&r.adapter, &r.model) {
            (Some(a), Some(m)) => format!("{a}/{m}"),
            (Some(a), None) => a.clone(),
            (None, _) => "-".to_owned(),
        };
        println!(
            "{:>5}  {:<14}  {:<20}  {:<24}  {:<16}  {:<9}  {:<18}  {:>5}  {:>8}",
            r.id,
            r.status,
            r.scene,
            r.task.as_deref().unwrap_or("-"),
            r.method,
            r.profile.as_deref().unwrap_or("-"),
            adapter,
            r.seed.map_or_else(|| "-".to_owned(), |s| s.to_string()),
            r.totals
                .map_or_else(|| "-".to_owned(), |t| t.total_tokens().to_string())
        );
    }
    Ok(ExitCode::SUCCESS)
}
