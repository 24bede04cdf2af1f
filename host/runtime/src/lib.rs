//! # momastage-runtime
//!
//! The wasmtime runtime that loads skill and vision-language-model adapter
//! components and runs them sandboxed: one engine with a compile cache,
//! manifests and capability grants, plugin loading and validation, hot
//! reload, the capability linker over a [`caps::Robot`] backend, the
//! outbound HTTP policy of adapters, and the calls into skills and
//! adapters with their limits.
//!
//! ```no_run
//! use momastage_runtime::{engine::{CompileCache, Runtime}, plugin::Loader};
//! use momastage_scene::Scene;
//! # fn main() -> anyhow::Result<()> {
//! let runtime = Runtime::new(Some(CompileCache::default_dir()))?;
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
//!
//! # Layers
//!
//! The modules build on each other in one direction; each uses only
//! modules of the layers before its own:
//!
//! 1. `bindings` (the code generated from the WIT contract, private to
//!    this crate) and [`http`] (the outbound HTTP policy);
//! 2. `convert` (between WIT and SSG types, private), [`limits`] (store and call
//!    limits, the bookkeeping of one call) and [`world`] (the two plugin
//!    kinds);
//! 3. [`caps`] (the [`caps::Robot`] backend over the host's own values,
//!    and the capability interfaces, which convert at the linker's edge), [`engine`] (the engine and compile cache) and
//!    [`grants`] (manifests and the granter);
//! 4. [`sandbox`]: the one linker builder and store constructor, and
//!    arming calls;
//! 5. [`plugin`]: loading and validating components;
//! 6. [`adapter`] (calls into adapters, over the host-owned
//!    [`adapter::contract`]) and [`update`] (a validated change
//!    of the plugin set);
//! 7. [`skills`]: calls into skills, and swapping in an update;
//! 8. [`reload`]: the reloader and the folder watcher that produce
//!    updates.

// The generated WIT bindings are private to this crate: no public
// signature may name one of their types.
#![warn(unnameable_types)]

pub mod adapter;
mod bindings;
pub mod caps;
mod convert;
pub mod engine;
mod errors;
pub mod grants;
pub mod http;
pub mod limits;
pub mod plugin;
pub mod reload;
pub mod sandbox;
pub mod skills;
pub mod update;
pub mod world;

pub use errors::error_chain;
