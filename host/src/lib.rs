//! # momastage-host
//!
//! The MoMaStage host: the wasmtime runtime that loads skill and
//! vision-language-model adapter components, the capabilities it gives
//! them over the robot, and the command-line interface (`momastage-host`).
//!
//! ```no_run
//! use momastage_host::{plugin::Loader, runtime::Runtime, scene::Scene};
//! # fn main() -> anyhow::Result<()> {
//! let runtime = Runtime::new(Some(momastage_host::runtime::CompileCache::default_dir()))?;
//! let scene = Scene::load("cobot-magic-kitchen")?;
//! let report = Loader::new(&runtime)?.load_dir("plugins".as_ref(), Some(&scene))?;
//! for p in &report.plugins {
//!     println!("{} {}: {} nodes", p.info.name, p.info.version, p.nodes.len());
//! }
//! for f in &report.failures {
//!     eprintln!("{}: {}", f.file.display(), f.reason);
//! }
//! # Ok(()) }
//! ```

pub mod adapter;
pub mod bindings;
pub mod caps;
pub mod config;
pub mod convert;
pub mod db;
pub mod executor;
pub mod grants;
pub mod http;
pub mod monitor;
pub mod planner;
pub mod plugin;
pub mod policies;
pub mod prompt;
pub mod reload;
pub mod render;
pub mod report;
pub mod robot;
pub mod runtime;
pub mod sandbox;
pub mod scene;
pub mod session;
pub mod skills;
pub mod strategies;
pub mod testkit;
pub mod world;
