//! Findings: problems in node metadata, one per node and field.
//!
//! Metadata validation (`validate`) reports them, and the error type
//! carries them (`Error::InvalidMetadata`) when a graph refuses its nodes;
//! they sit below both.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::id::SkillId;

/// What kind of problem a [`Finding`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum FindingKind {
    /// Two nodes share an id.
    DuplicateId,
    /// A name is not kebab-case (terms, parameter names).
    MalformedName,
    /// A description has a newline or is longer than 200 characters.
    BadDescription,
    /// A parameter is declared twice.
    DuplicateParameter,
    /// A `Param` term names no declared parameter.
    UndeclaredParameter,
    /// A `Param` term names a parameter of the wrong kind.
    ParameterKind,
    /// The node contradicts itself (a delta its own precondition rules out,
    /// two demands on one gripper that cannot both hold, …).
    Contradiction,
    /// A name the scene vocabulary does not know.
    UnknownName,
    /// A declared successor that is no node.
    UnknownSuccessor,
}

/// One problem in node metadata, naming the node and the field.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Finding {
    /// The node.
    pub node: SkillId,
    /// The field, as a path such as `precondition.grippers[0].condition`.
    pub field: String,
    /// The kind of problem.
    pub kind: FindingKind,
    /// What is wrong, in words.
    pub message: String,
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}: {}", self.node, self.field, self.message)
    }
}
