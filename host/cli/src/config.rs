//! The host configuration file (TOML), as the host uses it.
//!
//! The file's model, every table and key, and every check that needs no
//! engine are `momastage_config` (see its documentation); this module turns
//! a [`HostConfig`] into the grants, the engine and a session.
//!
//! ```toml
//! [adapters.local]                  # see `momastage_config::adapter`
//! plugin = "openai-compatible"
//! endpoint = "http://127.0.0.1:8080/v1"
//! model = "qwen2.5-vl-7b-instruct"
//! ```
//!
//! Then `momastage-host run --adapter local …` plans with that server.

use std::path::PathBuf;

use anyhow::Result;

use momastage_core::session::{Session, SessionBuilder};
use momastage_runtime::engine::{CompileCache, PoolSize, Runtime, RuntimeOptions};
use momastage_runtime::grants::Grants;
use momastage_runtime::sandbox::Limits;

pub use momastage_config::HostConfig;

/// What the host makes of a [`HostConfig`]: the grants, the engine, a
/// session.
pub trait HostConfigExt {
    /// What plugins are granted: the built-in grants of the bundled
    /// plugins (unless `[sandbox] bundled-grants = false`) with every
    /// `[grants.<name>]` table replacing the entry of its name.
    fn grants(&self) -> Grants;

    /// The runtime options for this configuration, compiling through
    /// `cache_dir`.
    ///
    /// # Errors
    /// A limit out of range (see [`momastage_config::SandboxConfig::limits`]).
    fn runtime_options(&self, cache_dir: Option<PathBuf>) -> Result<RuntimeOptions>;

    /// The engine with this configuration's settings, compiling through
    /// the default compile cache unless `cache` is false.
    ///
    /// # Errors
    /// Invalid sandbox settings, or an engine that does not start.
    fn runtime(&self, cache: bool) -> Result<Runtime>;

    /// A session builder with this configuration's engine settings,
    /// grants and the adapter `adapter` (a table of `[adapters]`, or an
    /// adapter plugin by name).
    ///
    /// # Errors
    /// Invalid sandbox settings.
    fn session(&self, adapter: &str) -> Result<SessionBuilder>;
}

impl HostConfigExt for HostConfig {
    fn grants(&self) -> Grants {
        let base = if self.sandbox.bundled_grants {
            Grants::bundled()
        } else {
            Grants::none()
        };
        base.with_tables(&self.grants)
    }

    fn runtime_options(&self, cache_dir: Option<PathBuf>) -> Result<RuntimeOptions> {
        let s = self.sandbox.limits()?;
        let mut limits = Limits::default();
        if let Some(bytes) = s.memory {
            limits.memory = bytes;
        }
        if let Some(d) = s.describe_deadline {
            limits.describe_deadline = d;
        }
        if let Some(d) = s.max_skill_budget {
            limits.max_skill_budget = d;
        }
        limits.fuel = s.fuel;
        Ok(RuntimeOptions {
            cache_dir,
            cache_budget: s.cache_budget.unwrap_or(CompileCache::DEFAULT_BUDGET),
            limits,
            pool: s.pooling.then(PoolSize::default),
            ..RuntimeOptions::default()
        })
    }

    fn runtime(&self, cache: bool) -> Result<Runtime> {
        Ok(Runtime::with_options(
            self.runtime_options(cache.then(CompileCache::default_dir))?,
        )?)
    }

    fn session(&self, adapter: &str) -> Result<SessionBuilder> {
        let (cfg, plugin) = self.adapter(adapter);
        Ok(Session::builder()
            .runtime(self.runtime_options(Some(CompileCache::default_dir()))?)
            .grants(self.grants())
            .adapter(adapter, plugin, cfg))
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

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
