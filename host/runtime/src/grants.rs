//! Capability grants: what a plugin declares it needs, what the operator
//! grants it, and the granter that decides from both and from what the
//! component actually imports which interfaces its linker provides.
//!
//! # The manifest: what a plugin declares
//!
//! Every component `<stem>.wasm` has a manifest `<stem>.toml` beside it:
//!
//! ```toml
//! name = "momastage-skill-navigate"        # the plugin's name, as describe reports it
//! capabilities = ["base", "clock", "log"]  # the interfaces it needs
//! ```
//!
//! The capability names are the contract's interfaces by short name: for
//! skills `arm`, `gripper`, `base`, `perception`, `policy`, `clock`, `log`;
//! for adapters `http` (`wasi:http/*`), `log`, `clock`. `cargo xtask build`
//! writes the manifest of every Rust guest crate from its
//! `[package.metadata.momastage] capabilities = [...]` (the name is the
//! package name) and copies `plugin.toml` from the folder of each Python
//! and JavaScript example. A component without a manifest does not load.
//!
//! # The grants: what the operator allows
//!
//! The host configuration grants per plugin name:
//!
//! ```toml
//! [grants.momastage-skill-navigate]
//! allow = ["base", "clock", "log"]
//! ```
//!
//! The bundled plugins have built-in grants ([`Grants::bundled`], the file
//! `host/src/bundled-grants.toml`), so the demo works with no
//! configuration; a `[grants.<name>]` table in the configuration replaces
//! the built-in entry of that name, and `[sandbox] bundled-grants = false`
//! drops the built-in table altogether. Every other plugin is granted
//! nothing until the operator says otherwise.
//!
//! # The granter
//!
//! [`grant`] takes the plugin's declaration, its grant and the component's
//! imports, and returns the capabilities to link or a [`Refusal`] naming
//! the plugin and the interface. An import is linked only when it is
//! declared *and* granted. The type-only interfaces (`types`, `errors`) are
//! always linked. WASI 0.2 interfaces (`wasi:cli`, `wasi:clocks`,
//! `wasi:filesystem`, `wasi:io`, `wasi:random`, `wasi:sockets`) are linked
//! inert, because guest runtimes import them whether they use them or not:
//! no preopened directories, no sockets, no environment variables or
//! arguments, stdin empty, stdout and stderr discarded, and clocks that
//! read the robot's clock (see `crate::sandbox`). `wasi:http` is the `http`
//! capability, for adapters only. Anything else is refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::bindings;
pub use crate::capability::{Capability, CapabilitySet, Refusal, Why};
use crate::error::{Error, Result};
use crate::world::PluginKind;

/// What a plugin declares about itself in `<stem>.toml` beside its
/// component.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Manifest {
    /// The plugin's name: the key of its grant. The component must
    /// describe itself under the same name.
    pub name: String,
    /// The interfaces it needs.
    #[serde(default)]
    pub capabilities: CapabilitySet,
}

impl Manifest {
    /// Where the manifest of `component` is: `<stem>.toml` beside it.
    #[must_use]
    pub fn path_for(component: &Path) -> PathBuf {
        component.with_extension("toml")
    }

    /// Parse manifest text; `origin` names it in errors.
    ///
    /// # Errors
    /// [`Error::Manifest`]: invalid TOML, an unknown key or capability, an
    /// empty name.
    pub fn parse(text: &str, origin: &str) -> Result<Manifest> {
        let invalid = |problem: String| Error::Manifest {
            origin: origin.to_owned(),
            problem,
        };
        let m: Manifest =
            toml::from_str(text).map_err(|e| invalid(e.message().trim().to_owned()))?;
        if m.name.trim().is_empty() {
            return Err(invalid("name is empty".to_owned()));
        }
        Ok(m)
    }

    /// The manifest of `component`.
    ///
    /// # Errors
    /// [`Error::NoManifest`] when there is none beside it,
    /// [`Error::ReadManifest`] when it cannot be read, and
    /// [`Error::Manifest`] when it does not parse.
    pub fn for_component(component: &Path) -> Result<Manifest> {
        let path = Manifest::path_for(component);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(Error::NoManifest { path });
            }
            Err(source) => return Err(Error::ReadManifest { path, source }),
        };
        Manifest::parse(&text, &crate::error::file_name(&path))
    }
}

pub use momastage_config::capability::{GrantTable, GrantsConfig};

/// The built-in grants of the bundled plugins.
const BUNDLED: &str = include_str!("bundled-grants.toml");

/// What the operator grants, by plugin name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Grants {
    table: BTreeMap<String, CapabilitySet>,
    /// Grant every plugin what its manifest declares (the test harness).
    as_declared: bool,
}

impl Grants {
    /// Nothing granted to anyone.
    #[must_use]
    pub fn none() -> Grants {
        Grants::default()
    }

    /// The built-in grants of the bundled plugins, and nothing to anyone
    /// else.
    #[must_use]
    pub fn bundled() -> Grants {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            grants: GrantsConfig,
        }
        // The file is part of the host and checked by a unit test; should
        // it ever not parse, nothing is granted rather than everything.
        let table = toml::from_str::<File>(BUNDLED)
            .map(|f| f.grants)
            .unwrap_or_default();
        Grants::none().with_tables(&table)
    }

    /// Every plugin gets what its manifest declares. For the test harness,
    /// where the component under test is the developer's own.
    #[must_use]
    pub fn as_declared() -> Grants {
        Grants {
            table: BTreeMap::new(),
            as_declared: true,
        }
    }

    /// Grant `plugin` exactly `capabilities` (replacing any earlier grant).
    #[must_use]
    pub fn allow(
        mut self,
        plugin: impl Into<String>,
        capabilities: impl IntoIterator<Item = Capability>,
    ) -> Grants {
        self.table
            .insert(plugin.into(), capabilities.into_iter().collect());
        self
    }

    /// These grants with the configuration's tables on top: each table
    /// replaces the grant of its plugin.
    #[must_use]
    pub fn with_tables(mut self, tables: &GrantsConfig) -> Grants {
        for (name, t) in tables {
            self.table.insert(name.clone(), t.allow.clone());
        }
        self
    }

    /// What `plugin`, declaring `declared`, is granted.
    #[must_use]
    pub fn granted(&self, plugin: &str, declared: &CapabilitySet) -> CapabilitySet {
        if self.as_declared {
            return declared.clone();
        }
        self.table.get(plugin).cloned().unwrap_or_default()
    }

    /// The plugins with a grant.
    pub fn plugins(&self) -> impl Iterator<Item = &str> {
        self.table.keys().map(String::as_str)
    }
}

/// What a component imports, as the granter sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImportClass {
    /// A capability interface.
    Capability(Capability),
    /// `types` or `errors`: types only, always linked.
    Types,
    /// A WASI 0.2 interface linked inert.
    InertWasi,
}

/// The WASI 0.2 packages linked inert.
const INERT_WASI: [&str; 6] = [
    "wasi:cli/",
    "wasi:clocks/",
    "wasi:filesystem/",
    "wasi:io/",
    "wasi:random/",
    "wasi:sockets/",
];

/// How the host treats import `name` of a component of `kind`.
///
/// # Errors
/// [`Why::OutsideWorld`] or [`Why::OtherVersion`] for an import no
/// component of `kind` may have.
pub fn classify_import(kind: PluginKind, name: &str) -> Result<ImportClass, Why> {
    if let Some(rest) = name.strip_prefix("wasi:") {
        let version = rest.rsplit_once('@').map(|(_, v)| v);
        if !version.is_some_and(|v| v.starts_with("0.2.")) {
            return Err(Why::OutsideWorld(kind));
        }
        if name.starts_with("wasi:http/") {
            return if kind == PluginKind::Adapter {
                Ok(ImportClass::Capability(Capability::Http))
            } else {
                Err(Why::OutsideWorld(kind))
            };
        }
        if INERT_WASI.iter().any(|p| name.starts_with(p)) {
            return Ok(ImportClass::InertWasi);
        }
        return Err(Why::OutsideWorld(kind));
    }
    let Some(rest) = name.strip_prefix("momastage:platform/") else {
        return Err(Why::OutsideWorld(kind));
    };
    let Some((iface, version)) = rest.split_once('@') else {
        return Err(Why::OutsideWorld(kind));
    };
    if !bindings::SUPPORTED_VERSIONS.contains(&version) {
        return Err(Why::OtherVersion);
    }
    if iface == "types" || iface == "errors" {
        return Ok(ImportClass::Types);
    }
    match Capability::from_name(iface) {
        Some(c) if c != Capability::Http && crate::capability::of_world(kind).contains(&c) => {
            Ok(ImportClass::Capability(c))
        }
        _ => Err(Why::OutsideWorld(kind)),
    }
}

/// The granter: from what `plugin` (of `kind`) declares, what it is
/// granted and what its component imports, the capabilities its linker
/// provides — each imported capability, which must be declared and
/// granted. Declared capabilities it does not import are not linked.
///
/// # Errors
/// The first import (or declaration) that cannot be linked, naming the
/// plugin and the interface.
pub fn grant(
    plugin: &str,
    kind: PluginKind,
    declared: &CapabilitySet,
    granted: &CapabilitySet,
    imports: &[String],
) -> Result<CapabilitySet, Refusal> {
    let refuse = |interface: &str, why: Why| Refusal {
        plugin: plugin.to_owned(),
        interface: interface.to_owned(),
        why,
    };
    if let Some(c) = declared
        .iter()
        .find(|c| !crate::capability::of_world(kind).contains(c))
    {
        return Err(refuse(c.as_str(), Why::DeclaredOutsideWorld(kind)));
    }
    let mut linked = CapabilitySet::new();
    for name in imports {
        match classify_import(kind, name) {
            Err(why) => return Err(refuse(name, why)),
            Ok(ImportClass::Types | ImportClass::InertWasi) => {}
            Ok(ImportClass::Capability(c)) => {
                if !declared.contains(&c) {
                    return Err(refuse(
                        name,
                        Why::NotDeclared {
                            declared: declared.clone(),
                        },
                    ));
                }
                if !granted.contains(&c) {
                    return Err(refuse(
                        name,
                        Why::NotGranted {
                            granted: granted.intersection(declared).copied().collect(),
                        },
                    ));
                }
                linked.insert(c);
            }
        }
    }
    Ok(linked)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn set(caps: &[Capability]) -> CapabilitySet {
        caps.iter().copied().collect()
    }

    fn imports(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| (*s).to_owned()).collect()
    }

    const BASE: &str = "momastage:platform/base@0.1.0";
    const LOG: &str = "momastage:platform/log@0.1.0";
    const TYPES: &str = "momastage:platform/types@0.1.0";
    const ENV: &str = "wasi:cli/environment@0.2.6";

    #[test]
    fn imports_declared_and_granted_are_linked_and_nothing_more() {
        use Capability::*;
        let linked = grant(
            "nav",
            PluginKind::Skill,
            &set(&[Base, Log, Clock, Arm]),
            &set(&[Base, Log, Clock, Gripper]),
            &imports(&[BASE, LOG, TYPES, ENV, "wasi:filesystem/preopens@0.2.0"]),
        )
        .unwrap();
        // Clock is declared and granted but not imported; Arm is declared
        // only; Gripper granted only: none of them is linked.
        assert_eq!(linked, set(&[Base, Log]));
    }

    #[test]
    fn an_undeclared_import_is_refused_naming_plugin_and_interface() {
        use Capability::*;
        let r = grant(
            "sneaky",
            PluginKind::Skill,
            &set(&[Log]),
            &set(&[Log, Base]),
            &imports(&[LOG, BASE]),
        )
        .unwrap_err();
        assert_eq!(r.plugin, "sneaky");
        assert_eq!(r.interface, BASE);
        assert_eq!(
            r.to_string(),
            "plugin sneaky imports momastage:platform/base@0.1.0, which its manifest does not declare (it declares log)"
        );
    }

    #[test]
    fn an_ungranted_import_is_refused_naming_plugin_and_interface() {
        use Capability::*;
        let r = grant(
            "mover",
            PluginKind::Skill,
            &set(&[Log, Base]),
            &set(&[Log]),
            &imports(&[LOG, BASE]),
        )
        .unwrap_err();
        assert_eq!(
            r.why,
            Why::NotGranted {
                granted: set(&[Log])
            }
        );
        assert_eq!(
            r.to_string(),
            "plugin mover imports momastage:platform/base@0.1.0, which the host configuration does not grant it (granted: log; see [grants.mover])"
        );
        // Nothing granted at all.
        let r = grant(
            "mover",
            PluginKind::Skill,
            &set(&[Base]),
            &CapabilitySet::new(),
            &imports(&[BASE]),
        )
        .unwrap_err();
        assert!(r.to_string().contains("(granted: nothing;"), "{r}");
    }

    #[test]
    fn worlds_bound_what_may_be_imported_or_declared() {
        use Capability::*;
        let http = "wasi:http/outgoing-handler@0.2.12";
        // wasi:http is the adapters' `http` capability.
        assert_eq!(
            grant(
                "a",
                PluginKind::Adapter,
                &set(&[Http, Log]),
                &set(&[Http, Log]),
                &imports(&[http, "wasi:http/types@0.2.12", LOG, ENV])
            )
            .unwrap(),
            set(&[Http, Log])
        );
        // A skill may not import it even if declared and granted.
        let r = grant(
            "s",
            PluginKind::Skill,
            &CapabilitySet::new(),
            &set(&[Http]),
            &imports(&[http]),
        )
        .unwrap_err();
        assert_eq!(r.why, Why::OutsideWorld(PluginKind::Skill));
        // An adapter may not reach the robot.
        let r = grant(
            "a",
            PluginKind::Adapter,
            &CapabilitySet::new(),
            &set(&[Arm]),
            &imports(&["momastage:platform/arm@0.1.0"]),
        )
        .unwrap_err();
        assert_eq!(
            r.to_string(),
            "plugin a imports momastage:platform/arm@0.1.0, which a component of the vlm-adapter world may not import"
        );
        // Nor declare it.
        let r = grant(
            "a",
            PluginKind::Adapter,
            &set(&[Log, Arm]),
            &set(&[Log, Arm]),
            &imports(&[LOG]),
        )
        .unwrap_err();
        assert_eq!(r.interface, "arm");
        assert_eq!(r.why, Why::DeclaredOutsideWorld(PluginKind::Adapter));
    }

    #[test]
    fn unknown_interfaces_and_versions_are_refused() {
        let k = PluginKind::Skill;
        assert_eq!(
            classify_import(k, "momastage:platform/arm@0.3.0"),
            Err(Why::OtherVersion)
        );
        assert_eq!(
            classify_import(k, "momastage:platform/arm@0.1.0"),
            Ok(ImportClass::Capability(Capability::Arm))
        );
        assert_eq!(
            classify_import(k, "momastage:platform/laser@0.1.0"),
            Err(Why::OutsideWorld(k))
        );
        assert_eq!(
            classify_import(k, "acme:robot/laser"),
            Err(Why::OutsideWorld(k))
        );
        assert_eq!(
            classify_import(k, "wasi:cli/environment@0.3.0"),
            Err(Why::OutsideWorld(k))
        );
        assert_eq!(
            classify_import(k, "wasi:keyvalue/store@0.2.0"),
            Err(Why::OutsideWorld(k))
        );
        for inert in [
            "wasi:cli/environment@0.2.0",
            "wasi:sockets/tcp@0.2.3",
            "wasi:filesystem/types@0.2.6",
            "wasi:clocks/wall-clock@0.2.6",
            "wasi:random/random@0.2.6",
            "wasi:io/streams@0.2.6",
        ] {
            assert_eq!(classify_import(k, inert), Ok(ImportClass::InertWasi));
        }
        assert_eq!(classify_import(k, TYPES), Ok(ImportClass::Types));
        assert_eq!(
            classify_import(k, "momastage:platform/errors@0.1.0"),
            Ok(ImportClass::Types)
        );
    }

    #[test]
    fn grants_are_by_plugin_name_and_deny_by_default() {
        use Capability::*;
        let declared = set(&[Base, Log]);
        let g = Grants::bundled();
        assert_eq!(
            g.granted("momastage-skill-navigate", &declared),
            set(&[Base, Clock, Log])
        );
        assert!(g.granted("someone-else", &declared).is_empty());
        assert!(
            Grants::none()
                .granted("momastage-skill-navigate", &declared)
                .is_empty()
        );
        assert_eq!(Grants::as_declared().granted("x", &declared), declared);
        // A configuration table replaces the built-in entry.
        let mut tables = GrantsConfig::new();
        tables.insert(
            "momastage-skill-navigate".into(),
            GrantTable { allow: set(&[Log]) },
        );
        let g = Grants::bundled().with_tables(&tables);
        assert_eq!(
            g.granted("momastage-skill-navigate", &declared),
            set(&[Log])
        );
    }

    #[test]
    fn the_bundled_grants_parse_and_name_only_bundled_plugins() {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            grants: GrantsConfig,
        }
        let f: File = toml::from_str(BUNDLED).unwrap();
        let names: Vec<&str> = f.grants.keys().map(String::as_str).collect();
        assert_eq!(
            names,
            [
                "gemini",
                "momastage-skill-arm-actions",
                "momastage-skill-base-motion",
                "momastage-skill-grasp-check",
                "momastage-skill-navigate",
                "momastage-skill-pick-place",
                "momastage-skill-receptacles",
                "momastage-skill-wave",
                "offline",
                "openai-compatible",
            ]
        );
        assert_eq!(Grants::bundled().plugins().count(), names.len());
        // Skills never get the network; adapters never the robot.
        for (name, t) in &f.grants {
            let kind = if name.starts_with("momastage-skill-") {
                PluginKind::Skill
            } else {
                PluginKind::Adapter
            };
            for c in &t.allow {
                assert!(crate::capability::of_world(kind).contains(c), "{name}: {c}");
            }
        }
    }

    #[test]
    fn manifests_parse_with_clear_errors() {
        let m = Manifest::parse(
            "name = \"momastage-skill-navigate\"\ncapabilities = [\"base\", \"log\"]\n",
            "navigate.toml",
        )
        .unwrap();
        assert_eq!(m.name, "momastage-skill-navigate");
        assert_eq!(m.capabilities, set(&[Capability::Base, Capability::Log]));
        let e = Manifest::parse("name = \"x\"\ncapabilities = [\"laser\"]\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("manifest x.toml: unknown variant `laser`"),
            "{e}"
        );
        let e = Manifest::parse("name = \"x\"\nimports = []\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown field `imports`"), "{e}");
        let e = Manifest::parse("capabilities = []\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing field `name`"), "{e}");
        let e = Manifest::parse("name = \" \"\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "manifest x.toml: name is empty");
        assert_eq!(
            Manifest::path_for(Path::new("plugins/navigate.wasm")),
            Path::new("plugins/navigate.toml")
        );
        let dir = tempfile::tempdir().unwrap();
        let e = Manifest::for_component(&dir.path().join("ghost.wasm"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("no manifest: ghost.toml must sit beside"),
            "{e}"
        );
    }
}
