//! Components of older contract releases, converted to the newest at the
//! edge.
//!
//! The host implements the newest contract (`momastage:platform@0.2.0`)
//! and keeps loading components built against 0.1.0. Each released WIT is
//! frozen in `wit/since_v<version>/` with its generated host bindings
//! (`bindings::v0_1`); a component's release is told from the version of
//! the world interface it exports ([`Contract::of_exports`]). Everything
//! above this module sees only the newest types:
//!
//! - a plugin's linker carries both releases' capability interfaces
//!   (`caps`), the 0.1 ones forwarding to the same implementation;
//! - [`skill`] and [`adapter`] wrap both releases' bindings behind the
//!   newest generated API, converting arguments down and results up
//!   (`conv`, `types`).
//!
//! What 0.2.0 changed: a flag requirement names a [flag
//! reference](crate::bindings::wit::FlagRef) (a flag, or the flag of a
//! receptacle resolved from an object or the robot's region); a plan
//! request carries the scene's receptacles; adapters gained `decompose`.
//! A 0.1 node's flag requirements become named references; a 0.1 adapter
//! sees only named requirements and is refused `decompose`.
//!
//! Version policy: a release that changes any type or function is a new
//! minor version (`0.x.0`) while the contract is below 1.0; the previous
//! release is frozen, and the host keeps loading it for at least one
//! further release.

mod caps;
mod conv;
mod types;

pub(crate) mod adapter;
pub(crate) mod skill;

pub(crate) use caps::add_to_linker;

/// `Debug` for the wrappers over generated bindings, which have none.
macro_rules! opaque_debug {
    ($($t:ident $(<$g:ident>)?),* $(,)?) => {
        $(impl $(<$g: 'static>)? std::fmt::Debug for $t $(<$g>)? {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct(stringify!($t)).finish_non_exhaustive()
            }
        })*
    };
}
use opaque_debug;

use wasmtime::component::Component;

/// A contract release the host loads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub enum Contract {
    /// `momastage:platform@0.1.0`, frozen.
    #[serde(rename = "0.1.0")]
    V0_1,
    /// `momastage:platform@0.2.0`, the newest.
    #[serde(rename = "0.2.0")]
    V0_2,
}

impl Contract {
    /// The newest release.
    pub const NEWEST: Contract = Contract::V0_2;

    /// `0.1.0` or `0.2.0`.
    #[must_use]
    pub fn version(self) -> &'static str {
        match self {
            Contract::V0_1 => "0.1.0",
            Contract::V0_2 => "0.2.0",
        }
    }

    /// The release named by a version, e.g. `0.1.0`.
    #[must_use]
    pub fn from_version(v: &str) -> Option<Contract> {
        match v {
            "0.1.0" => Some(Contract::V0_1),
            "0.2.0" => Some(Contract::V0_2),
            _ => None,
        }
    }

    /// The release of a component exporting `exports`: the version of its
    /// `skill-plugin` or `adapter` export, when the host supports it.
    #[must_use]
    pub fn of_exports<S: AsRef<str>>(exports: &[S]) -> Option<Contract> {
        exports.iter().find_map(|e| {
            let e = e.as_ref();
            let v = e
                .strip_prefix("momastage:platform/skill-plugin@")
                .or_else(|| e.strip_prefix("momastage:platform/adapter@"))?;
            Contract::from_version(v)
        })
    }

    /// The release of `component`.
    #[must_use]
    pub fn of_component(component: &Component) -> Option<Contract> {
        let engine = component.engine();
        let exports: Vec<String> = component
            .component_type()
            .exports(engine)
            .map(|(n, _)| n.to_owned())
            .collect();
        Contract::of_exports(&exports)
    }
}

impl std::fmt::Display for Contract {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.version())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_release_is_read_from_the_world_export() {
        let old = [
            "wasi:cli/run@0.2.6",
            "momastage:platform/skill-plugin@0.1.0",
        ];
        assert_eq!(Contract::of_exports(&old), Some(Contract::V0_1));
        let new = ["momastage:platform/adapter@0.2.0"];
        assert_eq!(Contract::of_exports(&new), Some(Contract::V0_2));
        assert_eq!(
            Contract::of_exports(&["momastage:platform/adapter@0.9.0"]),
            None
        );
        assert_eq!(
            Contract::NEWEST.version(),
            crate::bindings::CONTRACT_VERSION
        );
    }
}
