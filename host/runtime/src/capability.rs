//! The interfaces a plugin may be granted, and why the granter refuses
//! one. These sit below the error type of the crate (a refusal is one of
//! its errors) and below the granter that uses them ([`crate::grants`]).

use std::fmt;

use crate::bindings;
use crate::world::PluginKind;

pub use momastage_config::capability::{Capability, CapabilitySet};

/// The capabilities a component of `kind` may have.
#[must_use]
pub fn of_world(kind: PluginKind) -> &'static [Capability] {
    match kind {
        // Every capability but HTTP, the last: a skill reaches the world
        // through the robot's interfaces only. (Should HTTP ever not be
        // last, skills get nothing, and a unit test says why.)
        PluginKind::Skill => match Capability::ALL.split_last() {
            Some((Capability::Http, rest)) => rest,
            _ => &[],
        },
        PluginKind::Adapter => &[Capability::Http, Capability::Log, Capability::Clock],
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skill_may_have_every_capability_but_http() {
        let skill: Vec<_> = of_world(PluginKind::Skill).to_vec();
        let all_but_http: Vec<_> = Capability::ALL
            .into_iter()
            .filter(|c| *c != Capability::Http)
            .collect();
        assert_eq!(skill, all_but_http);
    }
}
