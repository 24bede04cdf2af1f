//! Where the host's and the drivers' diagnostics go: `tracing` events on
//! standard error, so a refused real-time priority, an arm that fell
//! silent or a failed stop reaches the operator beside the live view on
//! standard output.
//!
//! The level comes from `--log` (default `warn`); `RUST_LOG`, when set,
//! replaces it with a full filter (`momastage_piper=debug,info`).
//! `--log-format json` writes one JSON object per line instead, for
//! collecting logs from a robot.

use clap::ValueEnum;
use tracing_subscriber::EnvFilter;

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// One readable line per event.
    Text,
    /// One JSON object per event, with the spans it happened in.
    Json,
}

/// Install the process's subscriber. A `RUST_LOG` that does not parse is
/// reported and the `--log` level used instead.
pub fn init(level: &str, format: LogFormat) {
    let filter = match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.trim().is_empty() => EnvFilter::try_new(&spec).unwrap_or_else(|e| {
            eprintln!("warning: RUST_LOG={spec:?} is not a log filter ({e}); using --log {level}");
            EnvFilter::new(level)
        }),
        _ => EnvFilter::new(level),
    };
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let installed = match format {
        LogFormat::Text => builder.with_target(true).try_init(),
        LogFormat::Json => builder.json().with_current_span(true).try_init(),
    };
    if let Err(e) = installed {
        eprintln!("warning: no log output: {e}");
    }
}
