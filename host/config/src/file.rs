//! The whole file.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};

use crate::{
    AdapterConfig, AdaptersConfig, GrantsConfig, PoliciesConfig, SandboxConfig, ServeSection,
};

/// The whole host configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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
    fn the_file_prints_back_to_what_was_read() {
        let text = "[adapters.local]\nplugin = \"openai-compatible\"\nendpoint = \"http://127.0.0.1:8080/v1\"\n\
                    [policies.reach]\nkind = \"scripted\"\ntarget = [0.5]\n\
                    [grants.my-skill]\nallow = [\"arm\", \"log\"]\n\
                    [[robot.arms]]\nname = \"left\"\ntransport = { socketcan = \"can_left\" }\n\
                    [robot.base]\ntransport = \"simulated\"\n\
                    [sandbox]\nmemory-mib = 64\n[serve]\ntoken = \"t\"\n";
        let c = HostConfig::parse(text, "t.toml").unwrap();
        assert_eq!(c.adapter("local").1, "openai-compatible");
        assert_eq!(c.adapter("offline").1, "offline");
        let printed = toml::to_string(&c).unwrap();
        assert_eq!(HostConfig::parse(&printed, "printed").unwrap(), c);
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        for (text, what) in [
            ("[robots]\n", "robots"),
            ("[grants.x]\nallow = [\"laser\"]\n", "laser"),
            ("[policies.act]\nkind = \"telepathy\"\n", "telepathy"),
            ("[adapters.x]\napi-key = \"k\"\n", "api-key"),
        ] {
            let err = format!("{:#}", HostConfig::parse(text, "t.toml").unwrap_err());
            assert!(err.contains("t.toml") && err.contains(what), "{err}");
        }
    }
}
