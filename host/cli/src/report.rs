//! Rendering a [`LoadReport`] as a table or as JSON, and errors as one
//! line.

use momastage_ssg as ssg;
use serde::Serialize;

use momastage_runtime::plugin::{LoadFailure, LoadReport, PluginKind};

/// The summary of a load, also the JSON form.
#[derive(Debug, Serialize)]
pub struct LoadSummary<'a> {
    pub scene: Option<&'a str>,
    pub plugins: Vec<PluginRow<'a>>,
    pub failures: &'a [LoadFailure],
    pub graph: Option<ssg::GraphStats>,
    /// Why the graph could not be built, when it could not.
    pub graph_error: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct PluginRow<'a> {
    pub file: String,
    pub name: &'a str,
    pub version: &'a str,
    pub kind: PluginKind,
    pub cached: bool,
    pub imports: &'a [String],
    /// The capabilities its linker provides (declared and granted).
    pub capabilities: &'a momastage_runtime::grants::CapabilitySet,
    pub nodes: &'a [ssg::SkillNode],
}

/// Summarise a report, building the graph of every loaded node.
#[must_use]
pub fn summarise<'a>(
    report: &'a LoadReport,
    scene: Option<&'a momastage_scene::Scene>,
) -> LoadSummary<'a> {
    let nodes = report.nodes();
    let built = match scene {
        Some(s) => s.graph_builder(nodes).and_then(|b| Ok(b.build()?)),
        None => ssg::SkillGraph::builder()
            .nodes(nodes)
            .build()
            .map_err(Into::into),
    };
    let (graph, graph_error) = match built {
        Ok(g) => (Some(g.stats()), None),
        Err(e) => (None, Some(e.to_string())),
    };
    LoadSummary {
        scene: scene.map(|s| s.name.as_str()),
        plugins: report
            .plugins
            .iter()
            .map(|p| PluginRow {
                file: p.file.display().to_string(),
                name: &p.info.name,
                version: &p.info.version,
                kind: p.kind,
                cached: p.cached,
                imports: &p.imports,
                capabilities: &p.capabilities,
                nodes: &p.nodes,
            })
            .collect(),
        failures: &report.failures,
        graph,
        graph_error,
    }
}

/// The human table: one row per node (an adapter or a plugin with no
/// nodes gets one row), then the failures, then one summary line.
#[must_use]
pub fn table(summary: &LoadSummary<'_>) -> String {
    let header = ["PLUGIN", "VERSION", "NODE", "KIND", "PRECONDITION", "DELTA"];
    let mut rows: Vec<[String; 6]> = Vec::new();
    for p in &summary.plugins {
        if p.nodes.is_empty() {
            let what = match p.kind {
                PluginKind::Adapter => "(vlm adapter)",
                PluginKind::Skill => "(no nodes for this scene)",
            };
            rows.push([
                p.name.to_owned(),
                p.version.to_owned(),
                what.to_owned(),
                String::new(),
                String::new(),
                String::new(),
            ]);
        }
        for n in p.nodes {
            rows.push([
                p.name.to_owned(),
                p.version.to_owned(),
                n.id.to_string(),
                n.kind.as_str().to_owned(),
                n.precondition.to_string(),
                n.delta.to_string(),
            ]);
        }
    }
    let mut widths = header.map(str::len);
    for r in &rows {
        for (w, c) in widths.iter_mut().zip(r.iter()) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut out = String::new();
    let line = |cells: &[&str], out: &mut String| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            if i + 1 == cells.len() {
                s.push_str(c);
            } else {
                s.push_str(c);
                s.push_str(&" ".repeat(widths[i] - c.chars().count() + 2));
            }
        }
        out.push_str(s.trim_end());
        out.push('\n');
    };
    line(&header, &mut out);
    for r in &rows {
        let cells: Vec<&str> = r.iter().map(String::as_str).collect();
        line(&cells, &mut out);
    }
    for f in summary.failures {
        out.push_str(&format!("error: {}: {}\n", f.file.display(), f.reason));
    }
    let nodes: usize = summary.plugins.iter().map(|p| p.nodes.len()).sum();
    let scene = summary
        .scene
        .map(|s| format!(" for scene {s}"))
        .unwrap_or_default();
    match (&summary.graph, &summary.graph_error) {
        (Some(g), _) => out.push_str(&format!(
            "{} plugins loaded, {} failed{scene}: {nodes} nodes ({} semantic, {} action), {} edges ({} between semantic nodes)\n",
            summary.plugins.len(),
            summary.failures.len(),
            g.semantic_nodes,
            g.action_nodes,
            g.edges,
            g.semantic_edges
        )),
        (None, err) => out.push_str(&format!(
            "{} plugins loaded, {} failed{scene}: {nodes} nodes; graph not built: {}\n",
            summary.plugins.len(),
            summary.failures.len(),
            err.as_deref().unwrap_or("unknown error")
        )),
    }
    out
}

pub use momastage_runtime::error_chain;
