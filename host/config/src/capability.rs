//! The interfaces a plugin may be granted, by the short names manifests
//! and `[grants]` tables use.

use std::collections::BTreeSet;
use std::fmt;

use serde::{Deserialize, Serialize};

/// An interface a plugin may be granted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Capability {
    Arm,
    Gripper,
    Base,
    Perception,
    Policy,
    Clock,
    Log,
    /// `wasi:http/outgoing-handler` and `wasi:http/types` (adapters).
    Http,
}

impl Capability {
    /// Every capability, in order.
    pub const ALL: [Capability; 8] = [
        Capability::Arm,
        Capability::Gripper,
        Capability::Base,
        Capability::Perception,
        Capability::Policy,
        Capability::Clock,
        Capability::Log,
        Capability::Http,
    ];

    /// The short name used in manifests and grants.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Capability::Arm => "arm",
            Capability::Gripper => "gripper",
            Capability::Base => "base",
            Capability::Perception => "perception",
            Capability::Policy => "policy",
            Capability::Clock => "clock",
            Capability::Log => "log",
            Capability::Http => "http",
        }
    }

    /// The capability with short name `name`.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Capability> {
        Capability::ALL.into_iter().find(|c| c.as_str() == name)
    }
}

impl fmt::Display for Capability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A set of capabilities, in order.
pub type CapabilitySet = BTreeSet<Capability>;

/// One `[grants.<plugin>]` table of the host configuration.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct GrantTable {
    /// The interfaces the plugin may have.
    #[serde(default)]
    pub allow: CapabilitySet,
}

/// The `[grants]` tables: grants by plugin name.
pub type GrantsConfig = std::collections::BTreeMap<String, GrantTable>;
