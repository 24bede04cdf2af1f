//! The crate's error type, and [`NoPathReason`], which says why a search
//! found no plan.
//!
//! Low in the crate's module order, since nearly every module may fail
//! with it: it depends only on `finding`, the metadata findings that
//! [`Error::InvalidMetadata`] carries.

use serde::{Deserialize, Serialize};

use crate::finding::Finding;

/// Everything that can go wrong in this crate outside a verification verdict.
///
/// A plan that verification rejects is not an error of this kind: it is a
/// [`Rejection`](crate::Rejection), a normal outcome carrying the conflicts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A name is not lower-case kebab-case ASCII of at most 64 characters.
    #[error("invalid {what} name {name:?}: {reason}")]
    InvalidName {
        /// What the name names: `region`, `object`, `gripper`, `flag`, `skill`.
        what: &'static str,
        /// The offending text (cut to 80 characters).
        name: String,
        /// Why it was refused.
        reason: &'static str,
    },
    /// Node metadata failed validation; every finding is listed.
    #[error("invalid skill metadata: {}", summarise(.0))]
    InvalidMetadata(Vec<Finding>),
    /// Text could not be parsed (plan, precondition, delta).
    #[error("cannot parse {what} at byte {at}: {reason}")]
    Parse {
        /// What was being parsed.
        what: &'static str,
        /// Byte offset of the problem in the input.
        at: usize,
        /// What was wrong.
        reason: String,
    },
    /// JSON could not be read or written.
    #[error("json: {0}")]
    Json(String),
    /// A robot state is inconsistent (a gripper listed twice, an object both
    /// held and resting, one object in two grippers).
    #[error("invalid robot state: {0}")]
    InvalidState(String),
    /// A name the operation needs is not part of the graph or scene.
    #[error("unknown {what} {name}")]
    Unknown {
        /// What kind of name: `skill`, `region`, `object`, `gripper`, `flag`.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// A graph is too large for the compact index form (more than
    /// `u32::MAX - 1` entries of one kind).
    #[error("graph too large: {0}")]
    TooLarge(&'static str),
    /// A bounded search found no plan.
    #[error("no path: {reason} ({expanded} states expanded)")]
    NoPath {
        /// Why.
        reason: NoPathReason,
        /// How many states were expanded.
        expanded: usize,
    },
    /// The tokenizer could not be loaded.
    #[error("tokenizer: {0}")]
    Tokenizer(String),
}

/// Why a search found no plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoPathReason {
    /// Every reachable state was explored: there is no plan at all.
    Exhausted,
    /// No plan within the depth bound (a longer one may exist).
    DepthLimit,
    /// The expansion bound was hit first.
    ExpansionLimit,
}

impl std::fmt::Display for NoPathReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NoPathReason::Exhausted => "no plan exists from this state",
            NoPathReason::DepthLimit => "no plan within the depth bound",
            NoPathReason::ExpansionLimit => "the expansion bound was reached",
        })
    }
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

fn summarise(findings: &[Finding]) -> String {
    let mut out = String::new();
    for (i, f) in findings.iter().take(5).enumerate() {
        if i > 0 {
            out.push_str("; ");
        }
        out.push_str(&f.to_string());
    }
    if findings.len() > 5 {
        out.push_str(&format!("; and {} more", findings.len() - 5));
    }
    out
}

impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        Error::Json(e.to_string())
    }
}
