//! The host configuration file (TOML).
//!
//! Every field has a default, so the embedded default needs no file. The
//! file is `--config <path>`, else `$MOMASTAGE_CONFIG`, else
//! `momastage.toml` in the working directory when it exists.
//!
//! ```toml
//! [adapters.local]                  # see `adapter` for every key
//! plugin = "openai-compatible"
//! endpoint = "http://127.0.0.1:8080/v1"
//! model = "qwen2.5-vl-7b-instruct"
//! ```
//!
//! Then `momastage-host run --adapter local …` plans with that server.
//!
//! Learned policies a skill runs through the `policy` capability
//! (`policy.run(name, obs)`) are `[policies.<name>]` tables; `kind`
//! chooses the back end (see `policies` for every key and the HTTP
//! exchange; `Policies::from_config` checks the tables):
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
//! Plugins are granted capabilities by name (see [`momastage_runtime::grants`]); the
//! bundled plugins have built-in grants, everything else gets nothing
//! until granted here:
//!
//! ```toml
//! [grants.my-skill]                 # the name in the plugin's manifest
//! allow = ["arm", "gripper", "log"]
//!
//! [sandbox]                         # every key optional
//! bundled-grants = true             # false: no built-in grants at all
//! fuel = 2_000_000_000              # fuel per call (default: off)
//! memory-mib = 256                  # linear memory per plugin store
//! describe-timeout-ms = 5000
//! max-skill-budget-s = 120          # cap on every skill call's time budget
//! pooling = true                    # instantiate from a pool
//! cache-mib = 2048                  # compile cache budget (LRU)
//! ```

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use momastage_backend::policies::PoliciesConfig;
use momastage_core::session::{Session, SessionBuilder};
use momastage_runtime::adapter::{AdapterConfig, AdaptersConfig};
use momastage_runtime::engine::{CompileCache, PoolSize, Runtime, RuntimeOptions};
use momastage_runtime::grants::{Grants, GrantsConfig};
use momastage_runtime::sandbox::Limits;

/// The `[sandbox]` table.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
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
const MAX_SKILL_BUDGET_S: u64 = 24 * 3600;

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

/// The whole host configuration.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct HostConfig {
    /// Model back ends by the name the planner uses.
    #[serde(default)]
    pub adapters: AdaptersConfig,
    /// The real robot. Without this table `run` drives the simulated
    /// Cobot Magic; with it, the hardware on the named SocketCAN
    /// interfaces, e.g.
    ///
    /// ```toml
    /// [[robot.arms]]
    /// name = "left"
    /// transport = { socketcan = "can_left" }
    /// [[robot.arms]]
    /// name = "right"
    /// transport = { socketcan = "can_right" }
    /// [robot.base]
    /// transport = { socketcan = "can_base" }
    /// ```
    #[serde(default)]
    pub robot: Option<momastage_robot::RobotConfig>,
    /// Learned-policy back ends by the name skills run them by.
    #[serde(default)]
    pub policies: PoliciesConfig,
    /// Capability grants by plugin name, on top of the built-in ones.
    #[serde(default)]
    pub grants: GrantsConfig,
    /// The sandbox's limits.
    #[serde(default)]
    pub sandbox: SandboxConfig,
    /// The HTTP server of `serve`.
    #[serde(default)]
    pub serve: ServeSection,
}

/// `[serve]`: what `momastage-host serve` takes from the configuration.
#[derive(Clone, Default, PartialEq, Deserialize)]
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

impl HostConfig {
    /// Parse configuration text; `origin` names it in errors.
    ///
    /// # Errors
    /// A TOML error naming the file, the line and the field.
    pub fn parse(text: &str, origin: &str) -> Result<HostConfig> {
        toml::from_str(text).with_context(|| format!("configuration {origin}"))
    }

    /// Load `path`, or the default file when `path` is `None` (none at all
    /// gives the defaults).
    ///
    /// # Errors
    /// An unreadable or invalid file.
    pub fn load(path: Option<&Path>) -> Result<HostConfig> {
        let path: Option<PathBuf> = path
            .map(Path::to_path_buf)
            .or_else(|| std::env::var_os("MOMASTAGE_CONFIG").map(PathBuf::from))
            .or_else(|| {
                let p = PathBuf::from("momastage.toml");
                p.exists().then_some(p)
            });
        match path {
            None => Ok(HostConfig::default()),
            Some(p) => {
                let text = std::fs::read_to_string(&p)
                    .with_context(|| format!("reading configuration {}", p.display()))?;
                HostConfig::parse(&text, &p.display().to_string())
            }
        }
    }

    /// What plugins are granted: the built-in grants of the bundled
    /// plugins (unless `[sandbox] bundled-grants = false`) with every
    /// `[grants.<name>]` table replacing the entry of its name.
    #[must_use]
    pub fn grants(&self) -> Grants {
        let base = if self.sandbox.bundled_grants {
            Grants::bundled()
        } else {
            Grants::none()
        };
        base.with_tables(&self.grants)
    }

    /// The runtime for this configuration, compiling through `cache_dir`.
    ///
    /// # Errors
    /// A limit out of range (a memory cap of zero or beyond 4 GiB, a zero
    /// timeout, fuel or budget cap, a budget cap beyond a day).
    pub fn runtime_options(&self, cache_dir: Option<PathBuf>) -> Result<RuntimeOptions> {
        let s = &self.sandbox;
        let mut limits = Limits::default();
        if let Some(mib) = s.memory_mib {
            if mib == 0 || mib > 4096 {
                bail!("sandbox.memory-mib = {mib}: must be between 1 and 4096");
            }
            limits.memory = usize::try_from(mib << 20).context("sandbox.memory-mib")?;
        }
        if let Some(ms) = s.describe_timeout_ms {
            if ms == 0 {
                bail!("sandbox.describe-timeout-ms must be above 0");
            }
            limits.describe_deadline = Duration::from_millis(ms);
        }
        if let Some(secs) = s.max_skill_budget_s {
            if secs == 0 || secs > MAX_SKILL_BUDGET_S {
                bail!(
                    "sandbox.max-skill-budget-s = {secs}: must be between 1 and {MAX_SKILL_BUDGET_S} (a day)"
                );
            }
            limits.max_skill_budget = Duration::from_secs(secs);
        }
        if let Some(f) = s.fuel {
            if f == 0 {
                bail!("sandbox.fuel must be above 0 (leave it out to turn fuel off)");
            }
            limits.fuel = Some(f);
        }
        let cache_budget = match s.cache_mib {
            Some(0) => {
                bail!("sandbox.cache-mib must be above 0 (run without a cache dir to turn it off)")
            }
            Some(mib) => mib
                .checked_mul(1 << 20)
                .context("sandbox.cache-mib is too large")?,
            None => CompileCache::DEFAULT_BUDGET,
        };
        Ok(RuntimeOptions {
            cache_dir,
            cache_budget,
            limits,
            pool: (s.pooling != Some(false)).then(PoolSize::default),
            ..RuntimeOptions::default()
        })
    }

    /// The configuration of adapter `name` (the defaults when it has no
    /// table) and the plugin that serves it.
    #[must_use]
    pub fn adapter(&self, name: &str) -> (AdapterConfig, String) {
        let cfg = self.adapters.get(name).cloned().unwrap_or_default();
        let plugin = cfg.plugin_name(name).to_owned();
        (cfg, plugin)
    }

    /// The engine with this configuration's settings, compiling through
    /// the default compile cache unless `cache` is false.
    ///
    /// # Errors
    /// Invalid sandbox settings, or an engine that does not start.
    pub fn runtime(&self, cache: bool) -> Result<Runtime> {
        Ok(Runtime::with_options(
            self.runtime_options(cache.then(CompileCache::default_dir))?,
        )?)
    }

    /// A session builder with this configuration's engine settings,
    /// grants and the adapter `adapter` (a table of `[adapters]`, or an
    /// adapter plugin by name).
    ///
    /// # Errors
    /// Invalid sandbox settings.
    pub fn session(&self, adapter: &str) -> Result<SessionBuilder> {
        let (cfg, plugin) = self.adapter(adapter);
        Ok(Session::builder()
            .runtime(self.runtime_options(Some(CompileCache::default_dir()))?)
            .grants(self.grants())
            .adapter(adapter, plugin, cfg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adapters_parse_and_unknown_sections_are_refused() {
        let c = HostConfig::parse(
            "[adapters.local]\nplugin = \"openai-compatible\"\nendpoint = \"http://127.0.0.1:8080/v1\"\n",
            "t.toml",
        )
        .expect("parses");
        let (cfg, plugin) = c.adapter("local");
        assert_eq!(plugin, "openai-compatible");
        assert_eq!(cfg.endpoint.as_deref(), Some("http://127.0.0.1:8080/v1"));
        assert_eq!(c.adapter("offline").1, "offline");
        let err = format!(
            "{:#}",
            HostConfig::parse("[robots]\n", "t.toml").unwrap_err()
        );
        assert!(err.contains("t.toml") && err.contains("robots"), "{err}");
    }

    #[test]
    fn grants_and_sandbox_limits_parse() {
        use momastage_runtime::grants::Capability;
        let c = HostConfig::parse(
            "[grants.my-skill]\nallow = [\"arm\", \"log\"]\n\
             [grants.momastage-skill-navigate]\nallow = []\n\
             [sandbox]\nfuel = 1000\nmemory-mib = 64\ndescribe-timeout-ms = 300\npooling = false\n\
             max-skill-budget-s = 45\n",
            "t.toml",
        )
        .expect("parses");
        let g = c.grants();
        let all = Capability::ALL.into_iter().collect();
        assert_eq!(
            g.granted("my-skill", &all),
            [Capability::Arm, Capability::Log].into_iter().collect()
        );
        // The table replaced the built-in grant; others keep theirs.
        assert!(g.granted("momastage-skill-navigate", &all).is_empty());
        assert!(!g.granted("momastage-skill-arm-actions", &all).is_empty());
        assert!(g.granted("stranger", &all).is_empty());
        let o = c.runtime_options(None).expect("valid");
        assert_eq!(o.limits.fuel, Some(1000));
        assert_eq!(o.limits.memory, 64 << 20);
        assert_eq!(o.limits.describe_deadline, Duration::from_millis(300));
        assert_eq!(o.limits.max_skill_budget, Duration::from_secs(45));
        assert_eq!(o.pool, None);

        let none =
            HostConfig::parse("[sandbox]\nbundled-grants = false\n", "t.toml").expect("parses");
        assert!(
            none.grants()
                .granted("momastage-skill-arm-actions", &all)
                .is_empty()
        );
        let d = HostConfig::default();
        let o = d.runtime_options(None).expect("valid");
        assert_eq!(o.pool, Some(PoolSize::default()));
        assert_eq!(
            o.limits.max_skill_budget,
            momastage_runtime::sandbox::MAX_SKILL_BUDGET
        );

        let err = format!(
            "{:#}",
            HostConfig::parse("[grants.x]\nallow = [\"laser\"]\n", "t.toml").unwrap_err()
        );
        assert!(err.contains("t.toml") && err.contains("laser"), "{err}");
        let bad = HostConfig::parse("[sandbox]\nmemory-mib = 0\n", "t.toml").expect("parses");
        assert_eq!(
            bad.runtime_options(None).unwrap_err().to_string(),
            "sandbox.memory-mib = 0: must be between 1 and 4096"
        );
        for (text, err) in [
            (
                "[sandbox]\nmax-skill-budget-s = 0\n",
                "sandbox.max-skill-budget-s = 0: must be between 1 and 86400 (a day)",
            ),
            (
                "[sandbox]\nmax-skill-budget-s = 86401\n",
                "sandbox.max-skill-budget-s = 86401: must be between 1 and 86400 (a day)",
            ),
        ] {
            let bad = HostConfig::parse(text, "t.toml").expect("parses");
            assert_eq!(bad.runtime_options(None).unwrap_err().to_string(), err);
        }
    }

    #[test]
    fn a_robot_table_names_the_interfaces() {
        let c = HostConfig::parse(
            "[[robot.arms]]\nname = \"left\"\ntransport = { socketcan = \"can_left\" }\n\
             [robot.base]\ntransport = { socketcan = \"can_base\" }\n",
            "t.toml",
        )
        .expect("parses");
        let r = c.robot.expect("a robot");
        assert_eq!(r.arms.len(), 1);
        assert_eq!(
            r.base.transport,
            momastage_robot::Transport::Socketcan("can_base".into())
        );
        assert!(
            HostConfig::parse("", "t.toml")
                .expect("empty")
                .robot
                .is_none()
        );
    }

    #[test]
    fn the_host_configuration_carries_policy_tables() {
        let c = HostConfig::parse(
            "[policies.reach]\nkind = \"scripted\"\ntarget = [0.5]\n\
             [policies.act]\nkind = \"http\"\nendpoint = \"http://10.0.0.2:8000/act\"\n",
            "t.toml",
        )
        .expect("parses");
        let p = momastage_backend::policies::Policies::from_config(&c.policies).expect("valid");
        assert_eq!(p.names(), ["act", "reach"]);
        let err = format!(
            "{:#}",
            HostConfig::parse("[policies.act]\nkind = \"telepathy\"\n", "t.toml").unwrap_err()
        );
        assert!(err.contains("t.toml") && err.contains("telepathy"), "{err}");
    }
}
