//! Serialisation: compact topology text for prompts, the full SSG text with
//! P and Δ, a flat skill list, JSON and Graphviz DOT.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::graph::{Edge, EdgeOrigin, SkillGraph};
use crate::node::{SkillKind, SkillNode};
use crate::topology::Topology;
use crate::vocab::SceneVocabulary;

/// The JSON form of a graph. `edges` lists every edge with its origin for
/// readers; it is recomputed, not read, by [`SkillGraph::from_json`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct GraphDocument {
    /// The scene vocabulary, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vocabulary: Option<SceneVocabulary>,
    /// Edges the scene declared, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_edges: Option<Vec<Edge>>,
    /// The nodes.
    pub nodes: Vec<SkillNode>,
    /// Every edge (informational).
    #[serde(default)]
    pub edges: Vec<DocumentEdge>,
}

/// An edge with its origin, in [`GraphDocument`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct DocumentEdge {
    /// Source.
    pub from: String,
    /// Target.
    pub to: String,
    /// Declared or derived.
    pub origin: EdgeOrigin,
}

fn signature(n: &SkillNode) -> String {
    if n.parameters.is_empty() {
        n.id.to_string()
    } else {
        let ps: Vec<&str> = n.parameters.iter().map(|p| p.name.as_str()).collect();
        format!("{}({})", n.id, ps.join(", "))
    }
}

fn dot_id(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

impl SkillGraph {
    /// The compact prompt form: node names (with parameters) and adjacency,
    /// no P and no Δ.
    #[must_use]
    pub fn render_topology(&self, topology: &Topology) -> String {
        let mut out =
            String::with_capacity(64 + topology.nodes.len() * 40 + topology.edges.len() * 30);
        out.push_str("skills:\n");
        for id in &topology.nodes {
            match self.node(id.as_str()) {
                Some(n) => out.push_str(&signature(n)),
                None => out.push_str(id.as_str()),
            }
            out.push('\n');
        }
        out.push_str("edges:\n");
        let mut i = 0;
        while i < topology.edges.len() {
            let from = &topology.edges[i].from;
            out.push_str(from.as_str());
            out.push_str(" -> ");
            let mut first = true;
            while i < topology.edges.len() && &topology.edges[i].from == from {
                if !first {
                    out.push_str(", ");
                }
                out.push_str(topology.edges[i].to.as_str());
                first = false;
                i += 1;
            }
            out.push('\n');
        }
        out
    }

    /// A flat skill list (id and description), no adjacency: the
    /// VLM-Direct baseline's prompt form.
    #[must_use]
    pub fn render_flat(&self) -> String {
        let mut out = String::from("skills:\n");
        for n in self
            .nodes()
            .iter()
            .filter(|n| n.kind == SkillKind::Semantic)
        {
            let _ = writeln!(out, "{}: {}", signature(n), n.description);
        }
        out
    }

    /// The full SSG text: every node with kind, description, P, Δ and —
    /// for semantic nodes — semantic successors (the full-graph ablation's
    /// prompt form). P and Δ use the notation of [`crate::text`]. Action
    /// skills list no successors: they may run between skills whenever
    /// their precondition holds, under the edge rules of
    /// [`crate::verify`], which the text's second line states.
    #[must_use]
    pub fn render_full(&self) -> String {
        let s = self.stats();
        let mut out = format!(
            "skill-state graph: {} semantic skills, {} semantic edges, {} action skills\n",
            s.semantic_nodes, s.semantic_edges, s.action_nodes
        );
        if s.action_nodes > 0 {
            out.push_str(concat!(
                "action skills may run between skills whenever their P holds; ",
                "the semantic skills before and after them must still be joined by an edge, ",
                "and an action skill that moves the robot may only open a recovery plan\n",
            ));
        }
        for n in self.nodes() {
            let _ = writeln!(
                out,
                "{} [{}]: {}",
                signature(n),
                n.kind.as_str(),
                n.description
            );
            let _ = writeln!(out, "  P: {}", n.precondition);
            let _ = writeln!(out, "  \u{394}: {}", n.delta);
            if n.kind == SkillKind::Semantic {
                let next: Vec<&str> = self
                    .successors(n.id.as_str())
                    .into_iter()
                    .filter(|s| {
                        self.node(s.as_str())
                            .is_some_and(|m| m.kind == SkillKind::Semantic)
                    })
                    .map(|s| s.as_str())
                    .collect();
                if next.is_empty() {
                    out.push_str("  next: none\n");
                } else {
                    let _ = writeln!(out, "  next: {}", next.join(", "));
                }
            }
        }
        out
    }

    /// The graph as a [`GraphDocument`].
    #[must_use]
    pub fn document(&self) -> GraphDocument {
        GraphDocument {
            vocabulary: self.vocabulary().cloned(),
            scene_edges: self.scene_edges().map(<[Edge]>::to_vec),
            nodes: self.nodes().to_vec(),
            edges: self
                .edges()
                .map(|(a, b, origin)| DocumentEdge {
                    from: a.to_string(),
                    to: b.to_string(),
                    origin,
                })
                .collect(),
        }
    }

    /// Pretty JSON of [`document`](Self::document).
    ///
    /// # Errors
    /// [`crate::Error::Json`] if serialisation fails (it does not for
    /// graphs this crate built).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(&self.document())?)
    }

    /// Reads a graph from the JSON of [`to_json`](Self::to_json) and builds
    /// it (edges are recomputed).
    ///
    /// # Errors
    /// [`crate::Error::Json`] for malformed JSON, then as
    /// [`GraphBuilder::build`](crate::GraphBuilder::build).
    pub fn from_json(json: &str) -> Result<SkillGraph> {
        let doc: GraphDocument = serde_json::from_str(json)?;
        Self::from_document(doc)
    }

    /// Builds a graph from a [`GraphDocument`].
    ///
    /// # Errors
    /// As [`GraphBuilder::build`](crate::GraphBuilder::build).
    pub fn from_document(doc: GraphDocument) -> Result<SkillGraph> {
        let mut b = SkillGraph::builder().nodes(doc.nodes);
        if let Some(v) = doc.vocabulary {
            b = b.vocabulary(v);
        }
        if let Some(e) = doc.scene_edges {
            b = b.scene_edges(e);
        }
        b.build()
    }

    /// Graphviz DOT of the whole graph, or of a topology's nodes and edges.
    /// Semantic nodes are boxes, action nodes ellipses; derived edges are
    /// dashed.
    #[must_use]
    pub fn to_dot(&self, topology: Option<&Topology>) -> String {
        let mut out =
            String::from("digraph ssg {\n  rankdir=LR;\n  node [fontname=\"Helvetica\"];\n");
        let keep = |id: &str| topology.is_none_or(|t| t.nodes.iter().any(|n| n.as_str() == id));
        for n in self.nodes() {
            if !keep(n.id.as_str()) {
                continue;
            }
            let shape = match n.kind {
                SkillKind::Semantic => "box",
                SkillKind::Action => "ellipse",
            };
            let _ = writeln!(
                out,
                "  {} [shape={shape}, tooltip={}];",
                dot_id(n.id.as_str()),
                dot_id(&n.description)
            );
        }
        match topology {
            Some(t) => {
                for e in &t.edges {
                    let _ = writeln!(
                        out,
                        "  {} -> {};",
                        dot_id(e.from.as_str()),
                        dot_id(e.to.as_str())
                    );
                }
            }
            None => {
                for (a, b, origin) in self.edges() {
                    let style = match origin {
                        EdgeOrigin::Declared => "",
                        EdgeOrigin::Derived => " [style=dashed]",
                    };
                    let _ = writeln!(
                        out,
                        "  {} -> {}{style};",
                        dot_id(a.as_str()),
                        dot_id(b.as_str())
                    );
                }
            }
        }
        out.push_str("}\n");
        out
    }
}
