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
//! 2. `convert` (between WIT and SSG types, private), [`limits`] (store
//!    and call limits, the bookkeeping of one call) and [`world`] (the two
//!    plugin kinds);
//! 3. [`caps`] (the [`caps::Robot`] backend over the host's own values,
//!    and the capability interfaces, which convert at the linker's edge)
//!    and [`capability`] (the interfaces a plugin may be granted, and
//!    refusals);
//! 4. [`contract`] (the adapter interface as host-owned types) and the
//!    crate's [`Error`] (module `error`), which names every failure of the
//!    layers above it;
//! 5. [`engine`] (the engine and compile cache) and [`grants`] (manifests
//!    and the granter);
//! 6. [`sandbox`]: the one linker builder and store constructor, and
//!    arming calls;
//! 7. [`plugin`]: loading and validating components;
//! 8. [`adapter`] (calls into adapters) and [`update`] (a validated change
//!    of the plugin set);
//! 9. [`skills`]: calls into skills, and swapping in an update;
//! 10. [`reload`]: the reloader and the folder watcher that produce
//!     updates.
//!
//! # Errors
//!
//! Every fallible function returns [`Result`], whose [`Error`] names what
//! failed and where — the file, the plugin, the adapter — with its causes
//! as a chain of sources. `{:#}` prints the error and its causes, as
//! anyhow does; [`error_chain`] prints it, or any error, on one line
//! without a cause its parent already said:
//!
//! ```
//! use momastage_runtime::{adapter::{AdapterConfig, http_policy}, error_chain};
//! let config = AdapterConfig {
//!     endpoint: Some("http://127.0.0.1:8080/v1".into()),
//!     api_key_env: Some("LOCAL_LLM_KEY".into()),
//!     ..AdapterConfig::default()
//! };
//! let err = http_policy(&config, "local", "openai-compatible", &|_| None).unwrap_err();
//! let line = "the environment variable LOCAL_LLM_KEY (adapters.local.api-key-env) is not set";
//! assert_eq!(format!("{err:#}"), line);
//! assert_eq!(error_chain(&err), line);
//! ```

// The generated WIT bindings are private to this crate: no public
// signature may name one of their types.
#![warn(unnameable_types)]

pub mod adapter;
mod bindings;
pub mod capability;
pub mod caps;
pub mod compat;
pub mod contract;
mod convert;
pub mod engine;
mod error;
pub mod grants;
pub mod http;
pub mod limits;
pub mod plugin;
pub mod reload;
pub mod sandbox;
pub mod skills;
pub mod update;
pub mod world;

pub use error::{Error, Result, error_chain};
