//! # momastage-eval
//!
//! The paper's experiments as protocols: many simulated episodes run in
//! parallel on the platform's real components, drivers and simulated
//! devices, scored exactly as the paper scores them and reported beside
//! the paper's published numbers.
//!
//! ```no_run
//! use std::sync::Arc;
//! use momastage_core::session::Session;
//! use momastage_eval::{Protocol, Results, RunnerOptions, Shard, Stop, report, runner};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let protocol = Protocol::load("smoke")?;
//! let results = Results::open("eval/smoke.sqlite".as_ref())?;
//! let options = RunnerOptions {
//!     plugins: "plugins".into(),
//!     workers: 2,
//!     shard: Shard::ALL,
//!     stop: Arc::new(Stop::default()),
//!     limit: None,
//!     cassettes: None,
//!     limits: Default::default(),
//! };
//! let factory = Arc::new(|adapter: &str| Ok(Session::builder().adapter(adapter, adapter, Default::default())));
//! let summary = runner::run(&protocol, &results, &options, factory, &mut |p| eprintln!("{}", p.line()))?;
//! println!("{} episodes finished", summary.finished);
//! report::write_all(&results, "eval/smoke".as_ref())?; // tables.md, .csv, .json, report.html
//! # Ok(()) }
//! ```
//!
//! - [`protocol`]: the protocol file and its episodes, seeds and shards;
//! - [`runner`]: workers, the results database as episodes end, progress,
//!   stopping;
//! - [`record`] and [`metrics`]: what an episode leaves and the paper's
//!   metrics over groups;
//! - [`calibrate`]: outcome models fitted to the paper's open-loop GT rows;
//! - [`paper`]: the paper's numbers; [`report`]: its tables beside ours.

pub mod calibrate;
mod error;
pub mod metrics;
pub mod paper;
pub mod protocol;
pub mod record;
pub mod report;
pub mod results;
pub mod runner;
pub mod slot;

pub use error::{Error, Result};
pub use protocol::{Protocol, Shard};
pub use results::Results;
pub use runner::{RunnerOptions, Stop};
