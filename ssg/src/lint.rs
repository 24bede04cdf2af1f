//! Lints: advice about a built graph — declared edges that can never be
//! taken, preconditions no state satisfies, and nodes no plan from the
//! scene's initial states runs.
//!
//! Kept apart from `graph` because the reachability lint is a search: this
//! module sits above `search`, which itself runs on the graph.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::derive::derives;
use crate::graph::{EdgeOrigin, SkillGraph};
use crate::id::SkillId;
use crate::search::reachable_nodes;
use crate::state::RobotState;

/// What a [`Lint`] reports. Lints are advice, not errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum LintKind {
    /// A declared edge that no state allows: after the source runs, the
    /// target's precondition can never hold.
    EdgeNeverTaken,
    /// No state at all satisfies the node's precondition (with what its
    /// delta implies).
    UnsatisfiablePrecondition,
    /// No plan from the initial states ever runs the node.
    Unreachable,
    /// Reachability was not decided: the state space exceeded the bound.
    ReachabilityIncomplete,
}

/// One lint finding.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Lint {
    /// The kind of finding.
    pub kind: LintKind,
    /// The node concerned (the source, for edges).
    pub node: SkillId,
    /// The edge's target, for edge findings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<SkillId>,
    /// The finding in words.
    pub message: String,
}

impl fmt::Display for Lint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl SkillGraph {
    /// Lint findings: declared edges derivation shows can never be taken,
    /// nodes whose precondition no state satisfies, and — when the graph
    /// has a vocabulary — nodes no plan from the scene's initial states
    /// (starting in each region, every gripper free, objects at their
    /// initial regions) ever runs.
    #[must_use]
    pub fn lint(&self) -> Vec<Lint> {
        let initial: Vec<RobotState> = match self.vocabulary() {
            Some(v) if !v.regions.is_empty() => v
                .regions
                .iter()
                .map(|r| v.initial_state(Some(r.id.clone())))
                .collect(),
            _ => Vec::new(),
        };
        self.lint_from(&initial, 200_000)
    }

    /// [`lint`](Self::lint) with explicit initial states; reachability
    /// explores at most `max_states` states (skipped with no states).
    #[must_use]
    pub fn lint_from(&self, initial: &[RobotState], max_states: usize) -> Vec<Lint> {
        let mut out = Vec::new();
        for e in self.petgraph().raw_edges() {
            if e.weight != EdgeOrigin::Declared {
                continue;
            }
            let (a, b) = (e.source().index() as u32, e.target().index() as u32);
            if !derives(&self.compiled, a, Some(b)) {
                let (from, to) = (&self.nodes()[a as usize].id, &self.nodes()[b as usize].id);
                out.push(Lint {
                    kind: LintKind::EdgeNeverTaken,
                    node: from.clone(),
                    to: Some(to.clone()),
                    message: format!(
                        "declared edge {from} -> {to} can never be taken: after {from} the precondition of {to} cannot hold"
                    ),
                });
            }
        }
        let mut satisfiable = vec![true; self.nodes().len()];
        for (i, n) in self.nodes().iter().enumerate() {
            if !derives(&self.compiled, i as u32, None) {
                satisfiable[i] = false;
                out.push(Lint {
                    kind: LintKind::UnsatisfiablePrecondition,
                    node: n.id.clone(),
                    to: None,
                    message: format!("no state satisfies the precondition of {}", n.id),
                });
            }
        }
        let Some(first) = self.nodes().first() else {
            return out;
        };
        if !initial.is_empty() {
            match reachable_nodes(self, initial, max_states) {
                Some(reached) => {
                    for (i, n) in self.nodes().iter().enumerate() {
                        if !reached[i] && satisfiable[i] {
                            out.push(Lint {
                                kind: LintKind::Unreachable,
                                node: n.id.clone(),
                                to: None,
                                message: format!("no plan from the initial states runs {}", n.id),
                            });
                        }
                    }
                }
                None => out.push(Lint {
                    kind: LintKind::ReachabilityIncomplete,
                    node: first.id.clone(),
                    to: None,
                    message: format!("reachability not decided: more than {max_states} states"),
                }),
            }
        }
        out
    }
}
