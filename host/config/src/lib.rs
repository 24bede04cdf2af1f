//! The host configuration file (TOML), and every check of it that needs
//! neither the engine nor the robot.
//!
//! Every field has a default, so the embedded default needs no file. The
//! file is `--config <path>`, else `$MOMASTAGE_CONFIG`, else
//! `momastage.toml` in the working directory when it exists. Its tables:
//!
//! - `[adapters.<name>]`: model back ends ([`adapter`]);
//! - `[policies.<name>]`: learned-policy back ends ([`policies`]);
//! - `[grants.<plugin>]`: capabilities granted by plugin name
//!   ([`capability`]); the bundled plugins have built-in grants,
//!   everything else gets nothing until granted here;
//! - `[sandbox]`: the limits plugins run under ([`sandbox`]);
//! - `[serve]`: the HTTP server's token;
//! - `[robot]`: the real robot (with the `file` feature, [`HostConfig`]).
//!
//! ```toml
//! [adapters.local]
//! plugin = "openai-compatible"
//! endpoint = "http://127.0.0.1:8080/v1"
//! model = "qwen2.5-vl-7b-instruct"
//!
//! [policies.reach]                  # simulation: scripted, deterministic
//! kind = "scripted"
//! target = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0]
//!
//! [grants.my-skill]                 # the name in the plugin's manifest
//! allow = ["arm", "gripper", "log"]
//!
//! [sandbox]
//! memory-mib = 256
//! ```
//!
//! The crate depends on no engine, so the whole file can be parsed and
//! checked where wasmtime is not built (the configuration fuzz target).

pub mod adapter;
pub mod capability;
pub mod policies;
pub mod sandbox;

pub use adapter::{AdapterConfig, AdaptersConfig, AuthScheme};
pub use capability::{Capability, CapabilitySet, GrantTable, GrantsConfig};
pub use policies::{PoliciesConfig, PolicyConfig};
pub use sandbox::{SandboxConfig, SandboxLimits, ServeSection};

#[cfg(feature = "file")]
mod file;
#[cfg(feature = "file")]
pub use file::HostConfig;
