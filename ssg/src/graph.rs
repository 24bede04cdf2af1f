//! The Skill-State Graph `G = (V, E, P, Δ)`: nodes, edges (declared or
//! derived) and statistics.
//!
//! # Edges and action skills
//!
//! Between two **semantic** nodes the edges are the declared ones when the
//! source node declares `successors` or the scene declares edges, and the
//! derived ones otherwise. Every transition that **involves an action
//! node** (into or out of it) is derived — action skills are the repair
//! vocabulary and may be spliced between any two semantic skills whose
//! states they bridge. Declared edges into action nodes are kept as well.
//!
//! Verification checks semantic edges only (see [`crate::verify`]): each
//! semantic step against the last semantic step before it, across any
//! action steps between them, so an action skill can bridge mismatched
//! states but never a missing semantic edge. Action steps themselves are
//! judged by their precondition alone (the derivation test on the actual
//! state), and one that moves the robot only in a recovery prefix.

use petgraph::graph::{DiGraph, NodeIndex};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

use crate::compile::Compiled;
use crate::derive::derives;
use crate::error::{Error, Result};
use crate::finding::{Finding, FindingKind};
use crate::id::SkillId;
use crate::node::{SkillKind, SkillNode};
use crate::replay::Fast;
use crate::validate::validate_nodes;
use crate::vocab::SceneVocabulary;

/// A directed edge between two nodes.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Edge {
    /// The node that runs first.
    pub from: SkillId,
    /// The node that may follow.
    pub to: SkillId,
}

impl Edge {
    /// `from → to`.
    #[must_use]
    pub fn new(from: SkillId, to: SkillId) -> Self {
        Edge { from, to }
    }
}

/// Why an edge exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EdgeOrigin {
    /// A node's `successors` or the scene declared it.
    Declared,
    /// Derived from preconditions and deltas.
    Derived,
}

/// Counts of nodes and edges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct GraphStats {
    /// All nodes.
    pub nodes: usize,
    /// Semantic nodes.
    pub semantic_nodes: usize,
    /// Action nodes.
    pub action_nodes: usize,
    /// All edges.
    pub edges: usize,
    /// Edges between two semantic nodes (the planning topology).
    pub semantic_edges: usize,
    /// Edges into or out of an action node.
    pub action_edges: usize,
    /// Edges that were declared.
    pub declared_edges: usize,
    /// Edges that were derived.
    pub derived_edges: usize,
}

/// Builds a [`SkillGraph`].
#[derive(Debug, Clone, Default)]
pub struct GraphBuilder {
    nodes: Vec<SkillNode>,
    vocabulary: Option<SceneVocabulary>,
    scene_edges: Option<Vec<Edge>>,
}

impl GraphBuilder {
    /// Adds a node.
    #[must_use]
    pub fn node(mut self, node: SkillNode) -> Self {
        self.nodes.push(node);
        self
    }

    /// Adds nodes.
    #[must_use]
    pub fn nodes(mut self, nodes: impl IntoIterator<Item = SkillNode>) -> Self {
        self.nodes.extend(nodes);
        self
    }

    /// The scene vocabulary: names are validated against it, object-agnostic
    /// nodes are grounded over it in search, and plan arguments must name
    /// its objects and regions.
    #[must_use]
    pub fn vocabulary(mut self, vocabulary: SceneVocabulary) -> Self {
        self.vocabulary = Some(vocabulary);
        self
    }

    /// Edges the scene declares. With them every semantic node's semantic
    /// edges are declared (the node's own `successors` are added).
    #[must_use]
    pub fn scene_edges(mut self, edges: Vec<Edge>) -> Self {
        self.scene_edges = Some(edges);
        self
    }

    /// Validates, compiles and connects the graph.
    ///
    /// # Errors
    /// [`Error::InvalidMetadata`] with every finding of
    /// [`validate_nodes`](crate::validate_nodes) and every scene edge that
    /// names no node; [`Error::TooLarge`] past 2^31 names of one kind.
    pub fn build(self) -> Result<SkillGraph> {
        SkillGraph::assemble(self.nodes, self.vocabulary, self.scene_edges)
    }
}

/// The Skill-State Graph.
#[derive(Debug, Clone)]
pub struct SkillGraph {
    nodes: Vec<SkillNode>,
    pub(crate) index: FxHashMap<SkillId, u32>,
    graph: DiGraph<SkillId, EdgeOrigin>,
    vocabulary: Option<SceneVocabulary>,
    scene_edges: Option<Vec<Edge>>,
    pub(crate) compiled: Compiled,
    /// The verification fast path's records, by node index.
    pub(crate) fast: Vec<Fast>,
}

impl SkillGraph {
    /// Starts a [`GraphBuilder`].
    #[must_use]
    pub fn builder() -> GraphBuilder {
        GraphBuilder::default()
    }

    /// Builds a graph from nodes alone (no vocabulary, no scene edges).
    ///
    /// # Errors
    /// As [`GraphBuilder::build`].
    pub fn new(nodes: Vec<SkillNode>) -> Result<Self> {
        Self::assemble(nodes, None, None)
    }

    fn assemble(
        nodes: Vec<SkillNode>,
        vocabulary: Option<SceneVocabulary>,
        scene_edges: Option<Vec<Edge>>,
    ) -> Result<Self> {
        let mut findings = validate_nodes(&nodes, vocabulary.as_ref());
        let mut index = FxHashMap::default();
        for (i, n) in nodes.iter().enumerate() {
            let i = u32::try_from(i).map_err(|_| Error::TooLarge("more than 2^32 nodes"))?;
            index.entry(n.id.clone()).or_insert(i);
        }
        if let Some(edges) = &scene_edges {
            for (i, e) in edges.iter().enumerate() {
                for end in [&e.from, &e.to] {
                    if !index.contains_key(end) {
                        findings.push(Finding {
                            node: end.clone(),
                            field: format!("scene-edges[{i}]"),
                            kind: FindingKind::UnknownSuccessor,
                            message: format!(
                                "scene edge {} -> {} names no node {end}",
                                e.from, e.to
                            ),
                        });
                    }
                }
            }
        }
        if !findings.is_empty() {
            return Err(Error::InvalidMetadata(findings));
        }
        let mut compiled = Compiled::new(&nodes, vocabulary.as_ref())?;
        let n = nodes.len();
        // Declared edges.
        let mut declared: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut declares = vec![scene_edges.is_some(); n];
        for (i, node) in nodes.iter().enumerate() {
            if let Some(succ) = &node.successors {
                declares[i] = true;
                for s in succ {
                    if let Some(&j) = index.get(s) {
                        declared[i].push(j);
                    }
                }
            }
        }
        if let Some(edges) = &scene_edges {
            for e in edges {
                if let (Some(&a), Some(&b)) = (index.get(&e.from), index.get(&e.to)) {
                    declared[a as usize].push(b);
                }
            }
        }
        for d in &mut declared {
            d.sort_unstable();
            d.dedup();
        }
        // Derived edges: every pair with an action node, and semantic pairs
        // whose source declares nothing.
        let kinds: Vec<SkillKind> = nodes.iter().map(|n| n.kind).collect();
        let mut succ: Vec<Vec<(u32, EdgeOrigin)>> = vec![Vec::new(); n];
        for a in 0..n {
            for &b in &declared[a] {
                succ[a].push((b, EdgeOrigin::Declared));
            }
            let a_action = kinds[a] == SkillKind::Action;
            for (b, &kind_b) in kinds.iter().enumerate() {
                let b_action = kind_b == SkillKind::Action;
                let derive = a_action || b_action || !declares[a];
                if !derive || declared[a].binary_search(&(b as u32)).is_ok() {
                    continue;
                }
                if derives(&compiled, a as u32, Some(b as u32)) {
                    succ[a].push((b as u32, EdgeOrigin::Derived));
                }
            }
            succ[a].sort_unstable_by_key(|e| e.0);
        }
        let mut graph = DiGraph::with_capacity(n, succ.iter().map(Vec::len).sum());
        for node in &nodes {
            graph.add_node(node.id.clone());
        }
        for (a, s) in succ.iter().enumerate() {
            for &(b, origin) in s {
                graph.add_edge(NodeIndex::new(a), NodeIndex::new(b as usize), origin);
            }
        }
        compiled.set_adjacency(
            succ.into_iter()
                .map(|s| s.into_iter().map(|e| e.0).collect())
                .collect(),
        );
        let fast = Fast::table(&compiled);
        Ok(SkillGraph {
            nodes,
            index,
            graph,
            vocabulary,
            scene_edges,
            compiled,
            fast,
        })
    }

    /// The nodes, in declaration order.
    #[must_use]
    pub fn nodes(&self) -> &[SkillNode] {
        &self.nodes
    }

    /// The node with this id.
    #[must_use]
    pub fn node(&self, id: &str) -> Option<&SkillNode> {
        self.index.get(id).map(|&i| &self.nodes[i as usize])
    }

    /// The scene vocabulary, if one was given.
    #[must_use]
    pub fn vocabulary(&self) -> Option<&SceneVocabulary> {
        self.vocabulary.as_ref()
    }

    /// The edges the scene declared, if any.
    #[must_use]
    pub fn scene_edges(&self) -> Option<&[Edge]> {
        self.scene_edges.as_deref()
    }

    /// The underlying petgraph graph; node `i` is `nodes()[i]`.
    #[must_use]
    pub fn petgraph(&self) -> &DiGraph<SkillId, EdgeOrigin> {
        &self.graph
    }

    /// Every edge with its origin, grouped by source in node order.
    pub fn edges(&self) -> impl Iterator<Item = (&SkillId, &SkillId, EdgeOrigin)> + '_ {
        self.graph
            .raw_edges()
            .iter()
            .map(|e| (&self.graph[e.source()], &self.graph[e.target()], e.weight))
    }

    /// True when `from → to` is an edge.
    #[must_use]
    pub fn has_edge(&self, from: &str, to: &str) -> bool {
        match (self.index.get(from), self.index.get(to)) {
            (Some(&a), Some(&b)) => self.compiled.has_edge(a, b),
            _ => false,
        }
    }

    /// The successors of a node, in node order.
    #[must_use]
    pub fn successors(&self, id: &str) -> Vec<&SkillId> {
        let Some(&a) = self.index.get(id) else {
            return Vec::new();
        };
        let n = &self.compiled.nodes[a as usize];
        self.compiled.succ[n.succ_start as usize..(n.succ_start + n.succ_len) as usize]
            .iter()
            .map(|&b| &self.nodes[b as usize].id)
            .collect()
    }

    /// Node and edge counts.
    #[must_use]
    pub fn stats(&self) -> GraphStats {
        let mut s = GraphStats {
            nodes: self.nodes.len(),
            ..GraphStats::default()
        };
        for n in &self.nodes {
            match n.kind {
                SkillKind::Semantic => s.semantic_nodes += 1,
                SkillKind::Action => s.action_nodes += 1,
            }
        }
        for e in self.graph.raw_edges() {
            s.edges += 1;
            let both = self.nodes[e.source().index()].kind == SkillKind::Semantic
                && self.nodes[e.target().index()].kind == SkillKind::Semantic;
            if both {
                s.semantic_edges += 1;
            } else {
                s.action_edges += 1;
            }
            match e.weight {
                EdgeOrigin::Declared => s.declared_edges += 1,
                EdgeOrigin::Derived => s.derived_edges += 1,
            }
        }
        s
    }

    /// The index of a node.
    pub(crate) fn index_of(&self, id: &str) -> Option<u32> {
        self.index.get(id).copied()
    }
}
