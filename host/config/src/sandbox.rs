//! `[sandbox]`: the limits plugins run under, and `[serve]`.
//!
//! ```toml
//! [sandbox]                         # every key optional
//! bundled-grants = true             # false: no built-in grants at all
//! fuel = 2_000_000_000              # fuel per call (default: off)
//! memory-mib = 256                  # linear memory per plugin store
//! describe-timeout-ms = 5000
//! max-skill-budget-s = 120          # cap on every skill call's time budget
//! pooling = true                    # instantiate from a pool
//! cache-mib = 2048                  # compile cache budget (LRU)
//! ```

use std::time::Duration;

use anyhow::{Context as _, Result, bail};
use serde::{Deserialize, Serialize};

/// The `[sandbox]` table.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct SandboxConfig {
    /// Keep the built-in grants of the bundled plugins.
    #[serde(default = "yes")]
    pub bundled_grants: bool,
    /// Fuel per call; none: fuel off.
    pub fuel: Option<u64>,
    /// Linear memory per plugin store, MiB.
    pub memory_mib: Option<u64>,
    /// How long `describe` may take.
    pub describe_timeout_ms: Option<u64>,
    /// The longest time budget a skill call runs under, seconds: a node
    /// declaring more loads with a warning and runs under this.
    pub max_skill_budget_s: Option<u64>,
    /// Instantiate from a pool (default) or on demand.
    pub pooling: Option<bool>,
    /// The compile cache's budget, MiB: least recently used entries go
    /// beyond it.
    pub cache_mib: Option<u64>,
}

/// The largest `sandbox.max-skill-budget-s`: a day. A node's declared
/// budget is a `u32` of milliseconds (under 50 days) anyway.
pub const MAX_SKILL_BUDGET_S: u64 = 24 * 3600;

/// The largest `sandbox.memory-mib`: the 32-bit address space.
pub const MAX_MEMORY_MIB: u64 = 4096;

fn yes() -> bool {
    true
}

impl Default for SandboxConfig {
    fn default() -> Self {
        SandboxConfig {
            bundled_grants: true,
            fuel: None,
            memory_mib: None,
            describe_timeout_ms: None,
            max_skill_budget_s: None,
            pooling: None,
            cache_mib: None,
        }
    }
}

/// A checked `[sandbox]` table in the runtime's units; `None` keeps the
/// runtime's default.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SandboxLimits {
    /// Linear memory per store, bytes.
    pub memory: Option<usize>,
    pub describe_deadline: Option<Duration>,
    pub max_skill_budget: Option<Duration>,
    /// Fuel per call; `None`: off.
    pub fuel: Option<u64>,
    /// The compile cache's budget, bytes.
    pub cache_budget: Option<u64>,
    /// Instantiate from a pool.
    pub pooling: bool,
}

impl SandboxConfig {
    /// The limits, checked.
    ///
    /// # Errors
    /// A limit out of range, named by its key: a memory cap of zero or
    /// beyond 4 GiB, a zero timeout, fuel, cache or budget cap, a budget
    /// cap beyond a day, a cache budget beyond `u64` bytes.
    pub fn limits(&self) -> Result<SandboxLimits> {
        let memory = match self.memory_mib {
            Some(mib) if mib == 0 || mib > MAX_MEMORY_MIB => {
                bail!("sandbox.memory-mib = {mib}: must be between 1 and {MAX_MEMORY_MIB}")
            }
            Some(mib) => Some(usize::try_from(mib << 20).context("sandbox.memory-mib")?),
            None => None,
        };
        let describe_deadline = match self.describe_timeout_ms {
            Some(0) => bail!("sandbox.describe-timeout-ms must be above 0"),
            ms => ms.map(Duration::from_millis),
        };
        let max_skill_budget = match self.max_skill_budget_s {
            Some(secs) if secs == 0 || secs > MAX_SKILL_BUDGET_S => bail!(
                "sandbox.max-skill-budget-s = {secs}: must be between 1 and {MAX_SKILL_BUDGET_S} (a day)"
            ),
            secs => secs.map(Duration::from_secs),
        };
        let fuel = match self.fuel {
            Some(0) => bail!("sandbox.fuel must be above 0 (leave it out to turn fuel off)"),
            f => f,
        };
        let cache_budget = match self.cache_mib {
            Some(0) => {
                bail!("sandbox.cache-mib must be above 0 (run without a cache dir to turn it off)")
            }
            Some(mib) => Some(
                mib.checked_mul(1 << 20)
                    .context("sandbox.cache-mib is too large")?,
            ),
            None => None,
        };
        Ok(SandboxLimits {
            memory,
            describe_deadline,
            max_skill_budget,
            fuel,
            cache_budget,
            pooling: self.pooling != Some(false),
        })
    }
}

/// `[serve]`: what `momastage-host serve` takes from the configuration.
#[derive(Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct ServeSection {
    /// The bearer token every request must carry (`MOMASTAGE_SERVE_TOKEN`
    /// overrides it); required to bind beyond loopback.
    pub token: Option<String>,
}

impl std::fmt::Debug for ServeSection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServeSection")
            .field("token", &self.token.as_ref().map(|_| ".."))
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> SandboxConfig {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn limits_convert_to_the_runtimes_units() {
        let l = parse(
            "fuel = 1000\nmemory-mib = 64\ndescribe-timeout-ms = 300\npooling = false\n\
             max-skill-budget-s = 45\ncache-mib = 3\n",
        )
        .limits()
        .unwrap();
        assert_eq!(
            l,
            SandboxLimits {
                memory: Some(64 << 20),
                describe_deadline: Some(Duration::from_millis(300)),
                max_skill_budget: Some(Duration::from_secs(45)),
                fuel: Some(1000),
                cache_budget: Some(3 << 20),
                pooling: false,
            }
        );
        let d = SandboxConfig::default().limits().unwrap();
        assert!(d.pooling && d.memory.is_none() && d.fuel.is_none());
    }

    #[test]
    fn a_limit_out_of_range_is_named() {
        for (text, err) in [
            (
                "memory-mib = 0",
                "sandbox.memory-mib = 0: must be between 1 and 4096",
            ),
            (
                "memory-mib = 4097",
                "sandbox.memory-mib = 4097: must be between 1 and 4096",
            ),
            (
                "describe-timeout-ms = 0",
                "sandbox.describe-timeout-ms must be above 0",
            ),
            (
                "max-skill-budget-s = 86401",
                "sandbox.max-skill-budget-s = 86401: must be between 1 and 86400 (a day)",
            ),
            (
                "fuel = 0",
                "sandbox.fuel must be above 0 (leave it out to turn fuel off)",
            ),
            (
                "cache-mib = 0",
                "sandbox.cache-mib must be above 0 (run without a cache dir to turn it off)",
            ),
            (
                "cache-mib = 9223372036854775807",
                "sandbox.cache-mib is too large",
            ),
        ] {
            assert_eq!(parse(text).limits().unwrap_err().to_string(), err, "{text}");
        }
        assert!(toml::from_str::<SandboxConfig>("memory = 1").is_err());
    }

    #[test]
    fn the_token_is_not_printed_in_debug() {
        let s = ServeSection {
            token: Some("secret-token".into()),
        };
        assert!(!format!("{s:?}").contains("secret-token"));
    }
}
