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
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Deserialize;

use crate::adapter::{AdapterConfig, AdaptersConfig};
use crate::policies::PoliciesConfig;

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

    /// The configuration of adapter `name` (the defaults when it has no
    /// table) and the plugin that serves it.
    #[must_use]
    pub fn adapter(&self, name: &str) -> (AdapterConfig, String) {
        let cfg = self.adapters.get(name).cloned().unwrap_or_default();
        let plugin = cfg.plugin_name(name).to_owned();
        (cfg, plugin)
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
}
