//! The interfaces a plugin may be granted, and why the granter refuses
//! one. These sit below the error type of the crate (a refusal is one of
//! its errors) and below the granter that uses them ([`crate::grants`]).

use std::collections::BTreeSet;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::bindings;
use crate::world::PluginKind;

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

    /// The capabilities a component of `kind` may have.
    #[must_use]
    pub fn of_world(kind: PluginKind) -> &'static [Capability] {
        match kind {
            PluginKind::Skill => &[
                Capability::Arm,
                Capability::Gripper,
                Capability::Base,
                Capability::Perception,
                Capability::Policy,
                Capability::Clock,
                Capability::Log,
            ],
            PluginKind::Adapter => &[Capability::Http, Capability::Log, Capability::Clock],
        }
    }
}

impl fmt::Display for Capability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A set of capabilities, in order.
pub type CapabilitySet = BTreeSet<Capability>;

pub(crate) fn list(set: &CapabilitySet) -> String {
    if set.is_empty() {
        "nothing".to_owned()
    } else {
        set.iter()
            .map(|c| c.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Why an import cannot be linked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Why {
    /// Not an interface a component of this world may import.
    OutsideWorld(PluginKind),
    /// A contract interface of another version.
    OtherVersion,
    /// The manifest does not declare it.
    NotDeclared { declared: CapabilitySet },
    /// Declared, but the operator did not grant it.
    NotGranted { granted: CapabilitySet },
    /// The manifest declares a capability the world does not have.
    DeclaredOutsideWorld(PluginKind),
}

/// A plugin the granter refuses, naming the plugin and the interface.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    pub plugin: String,
    /// The import's full name (`momastage:platform/base@0.1.0`), or the
    /// capability's short name for a declaration.
    pub interface: String,
    pub why: Why,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (p, i) = (&self.plugin, &self.interface);
        match &self.why {
            Why::OutsideWorld(kind) => write!(
                f,
                "plugin {p} imports {i}, which a component of the {} world may not import",
                kind.world()
            ),
            Why::OtherVersion => write!(
                f,
                "plugin {p} imports {i}, but this host implements momastage:platform@{} (and loads {})",
                bindings::CONTRACT_VERSION,
                bindings::SUPPORTED_VERSIONS.join(", ")
            ),
            Why::NotDeclared { declared } => write!(
                f,
                "plugin {p} imports {i}, which its manifest does not declare (it declares {})",
                list(declared)
            ),
            Why::NotGranted { granted } => write!(
                f,
                "plugin {p} imports {i}, which the host configuration does not grant it (granted: {}; see [grants.{p}])",
                list(granted)
            ),
            Why::DeclaredOutsideWorld(kind) => write!(
                f,
                "plugin {p} declares {i}, which a component of the {} world cannot have",
                kind.world()
            ),
        }
    }
}

impl std::error::Error for Refusal {}
