//! `[policies.<name>]`: the learned-policy back ends skills run through
//! the `policy` capability (`policy.run(name, obs)`); `kind` chooses the
//! back end. The backends check each table and run it
//! (`momastage_backend::policies`, which also describes the HTTP exchange).
//!
//! ```toml
//! [policies.act-pick]               # a policy server on the robot's network
//! kind = "http"
//! endpoint = "http://192.168.1.20:8000/act"
//! timeout-ms = 2000                 # default 5000
//! action-width = 14                 # optional check of every action
//!
//! [policies.reach]                  # simulation: scripted, deterministic
//! kind = "scripted"
//! target = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0]   # interpolate from the proprio ...
//! steps = 10                        # ... in this many actions (default 10)
//! period-ms = 50                    # default 50
//! # or: actions = [[…], …]          # a fixed chunk
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Default wait for a policy server's reply.
pub const DEFAULT_TIMEOUT_MS: u64 = 5_000;
/// Default period of a scripted chunk.
pub const DEFAULT_PERIOD_MS: u32 = 50;
/// Default number of interpolation steps of a scripted policy.
pub const DEFAULT_STEPS: u32 = 10;

/// The `[policies]` tables of the host configuration, by policy name.
pub type PoliciesConfig = BTreeMap<String, PolicyConfig>;

/// One `[policies.<name>]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum PolicyConfig {
    /// A policy server.
    Http(HttpPolicyConfig),
    /// A scripted, deterministic policy (simulation).
    Scripted(ScriptedPolicyConfig),
}

/// `kind = "http"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct HttpPolicyConfig {
    /// `http://host:port/path` the observation is POSTed to.
    pub endpoint: String,
    /// How long to wait for the whole reply, milliseconds.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// Values per action; any width (the same for every row) when absent.
    #[serde(default)]
    pub action_width: Option<usize>,
}

/// `kind = "scripted"`: either `actions` (a fixed chunk) or `target` (an
/// interpolation from the observation's proprio toward it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct ScriptedPolicyConfig {
    /// The chunk returned on every call.
    #[serde(default)]
    pub actions: Option<Vec<Vec<f64>>>,
    /// The values the interpolation ends at; the first `target.len()`
    /// proprio values are where it starts.
    #[serde(default)]
    pub target: Option<Vec<f64>>,
    /// Actions of an interpolation (the last is the target).
    #[serde(default = "default_steps")]
    pub steps: u32,
    /// Time between actions, milliseconds.
    #[serde(default = "default_period_ms")]
    pub period_ms: u32,
    /// Checked against the rows or the target when given.
    #[serde(default)]
    pub action_width: Option<usize>,
}

fn default_timeout_ms() -> u64 {
    DEFAULT_TIMEOUT_MS
}

fn default_period_ms() -> u32 {
    DEFAULT_PERIOD_MS
}

fn default_steps() -> u32 {
    DEFAULT_STEPS
}
