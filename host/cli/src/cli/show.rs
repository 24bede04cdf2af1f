//! `momastage-host show <run>`: one recorded run with its attempts and
//! events.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Args;
use momastage_core::db::RunDb;

use super::task::print_attempts;

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The run id.
    pub run: i64,
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
}

/// `show <run>`: one run with its attempts and events.
pub fn run(a: &ShowArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    let Some((row, events, attempts)) = db.show(a.run)? else {
        bail!("no run {} in {}", a.run, db.path().display());
    };
    println!(
        "run {}: {} — {} / {}",
        row.id,
        row.status,
        row.scene,
        row.task.as_deref().unwrap_or("-")
    );
    println!("instruction: {}", row.instruction);
    println!("method: {}", row.method);
    println!("attempts:");
    print_attempts(&attempts);
    println!("events:");
    for (kind, body) in events {
        println!("  {kind}: {body}");
    }
    Ok(ExitCode::SUCCESS)
}
