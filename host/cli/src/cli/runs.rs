//! `momastage-host runs`: the recorded runs, newest first.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use momastage_core::db::RunDb;

#[derive(Debug, Args)]
pub struct RunsArgs {
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
}

/// `runs`: list the runs, newest first.
pub fn run(a: &RunsArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    println!(
        "{:>5}  {:<14}  {:<20}  {:<30}  METHOD",
        "RUN", "STATUS", "SCENE", "TASK"
    );
    for r in db.runs()? {
        println!(
            "{:>5}  {:<14}  {:<20}  {:<30}  {}",
            r.id,
            r.status,
            r.scene,
            r.task.as_deref().unwrap_or("-"),
            r.method
        );
    }
    Ok(ExitCode::SUCCESS)
}
