//! The two worlds a plugin component can implement, and which one a
//! component implements, told from its exports.
//!
//! The kind of a plugin decides what it may be granted (see
//! [`crate::grants`]) and how it is loaded and called, so it sits below
//! both the granter and the loader.

use serde::Serialize;

use crate::bindings;

/// Which world a component implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PluginKind {
    Skill,
    Adapter,
}

impl PluginKind {
    /// The world's name.
    #[must_use]
    pub fn world(self) -> &'static str {
        match self {
            PluginKind::Skill => "skill",
            PluginKind::Adapter => "vlm-adapter",
        }
    }
}

/// Why a component's exports name no world of this contract.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unclassified {
    /// It exports neither world's interface.
    #[error(
        "wrong world: exports {}; a skill exports {} and an adapter {}",
        nothing_or(exports),
        bindings::SKILL_EXPORT,
        bindings::ADAPTER_EXPORT
    )]
    WrongWorld { exports: Vec<String> },
    /// It exports a world's interface of another contract version.
    #[error(
        "built for another contract version: exports {export}, this host implements momastage:platform@{} (and loads {})",
        bindings::CONTRACT_VERSION,
        bindings::SUPPORTED_VERSIONS.join(", ")
    )]
    OtherContract { export: String },
}

fn nothing_or(exports: &[String]) -> String {
    if exports.is_empty() {
        "nothing".to_owned()
    } else {
        exports.join(", ")
    }
}

/// The world of a component that exports `exports`.
///
/// # Errors
/// [`Unclassified::WrongWorld`] when it exports neither world's interface,
/// naming what it exports; [`Unclassified::OtherContract`] for the
/// interface of another contract version.
pub fn classify(exports: &[String]) -> Result<PluginKind, Unclassified> {
    // Any release the host loads (see `crate::compat`).
    let supported = |prefix: &str| {
        exports.iter().any(|e| {
            e.strip_prefix(prefix)
                .is_some_and(|v| bindings::SUPPORTED_VERSIONS.contains(&v))
        })
    };
    if supported("momastage:platform/skill-plugin@") {
        return Ok(PluginKind::Skill);
    }
    if supported("momastage:platform/adapter@") {
        return Ok(PluginKind::Adapter);
    }
    let other_version = exports.iter().find(|e| {
        e.starts_with("momastage:platform/skill-plugin@")
            || e.starts_with("momastage:platform/adapter@")
    });
    if let Some(e) = other_version {
        return Err(Unclassified::OtherContract { export: e.clone() });
    }
    Err(Unclassified::WrongWorld {
        exports: exports.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_world_names_the_exports() {
        let err = classify(&["wasi:cli/run@0.2.6".to_owned()]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "wrong world: exports wasi:cli/run@0.2.6; a skill exports momastage:platform/skill-plugin@0.2.0 and an adapter momastage:platform/adapter@0.2.0"
        );
        let old = ["momastage:platform/skill-plugin@0.1.0".to_owned()];
        assert_eq!(classify(&old), Ok(PluginKind::Skill));
        let err = classify(&["momastage:platform/skill-plugin@0.9.0".to_owned()]).unwrap_err();
        assert!(err.to_string().contains("another contract version"));
        let err = classify(&[]).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("wrong world: exports nothing; "),
            "{err}"
        );
    }
}
