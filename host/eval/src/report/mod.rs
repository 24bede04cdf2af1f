//! Reports in the paper's layout: its Tables 1–5 and the kitchen tiers,
//! each cell the platform's value beside the paper's and the difference,
//! as Markdown, CSV and JSON, and an HTML page with SVG plots.
//!
//! Every report opens with what produced it: the protocol, the adapters
//! and models, the prompt profile, the outcome models, the seeds, the
//! plugin digests and the platform version. Cells planned by an oracle
//! (the offline planner reads the full SSG) print no planning metric: an
//! oracle's validity and cost say nothing about a model's.

mod html;
mod tables;

use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::metrics::{self, CellMetrics};
use crate::protocol::Protocol;
use crate::results::Results;

pub use html::{page, plots};
pub use tables::{Row, Table, tables};

/// What produced a report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Provenance {
    pub protocol: String,
    pub description: String,
    pub adapters: Vec<String>,
    pub prompt_profile: String,
    /// `configuration: outcome model` per configuration.
    pub outcome_models: Vec<String>,
    pub seed: u64,
    pub groups: usize,
    pub episodes_per_group: usize,
    /// `name version digest` per plugin.
    pub plugins: Vec<String>,
    /// Adapter details (`name: plugin model`), when recorded.
    pub adapter_details: Vec<String>,
    pub platform: String,
    pub episodes_recorded: usize,
    /// Whether any cell was planned by an oracle.
    pub oracle: bool,
}

/// Everything a report shows.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub provenance: Provenance,
    pub cells: Vec<CellMetrics>,
    pub tables: Vec<Table>,
}

impl Report {
    /// The report of the episodes in `results`.
    ///
    /// # Errors
    /// The database holds no protocol, or cannot be read.
    pub fn of(results: &Results) -> Result<Report> {
        let protocol = results.protocol()?;
        let records = results.records()?;
        let mut cells = metrics::cells(&records);
        cells.extend(metrics::cells(&by_tier(&records)));
        let lines = |key: &str| -> Result<Vec<String>> {
            Ok(results
                .meta(key)?
                .map(|v| v.lines().map(str::to_owned).collect())
                .unwrap_or_default())
        };
        let provenance = Provenance {
            protocol: protocol.name.clone(),
            description: protocol.description.clone(),
            adapters: protocol.adapters.clone(),
            prompt_profile: protocol.prompt_profile.clone(),
            outcome_models: protocol
                .configurations
                .iter()
                .map(|c| format!("{}: {}", c.name, c.outcomes))
                .collect(),
            seed: protocol.seed,
            groups: protocol.groups,
            episodes_per_group: protocol.episodes,
            plugins: lines("plugins")?,
            adapter_details: lines("adapters")?,
            platform: results
                .meta("platform")?
                .unwrap_or_else(|| "unknown".to_owned()),
            episodes_recorded: records.len(),
            oracle: cells.iter().any(|c| c.oracle),
        };
        let tables = tables(&protocol, &cells);
        Ok(Report {
            provenance,
            cells,
            tables,
        })
    }

    /// The protocol this report is of, as it was written.
    ///
    /// # Errors
    /// As [`Results::protocol`].
    pub fn protocol(results: &Results) -> Result<Protocol> {
        results.protocol()
    }

    /// The whole report as Markdown.
    #[must_use]
    pub fn markdown(&self) -> String {
        let p = &self.provenance;
        let mut out = format!("# Evaluation: {}\n\n", p.protocol);
        if !p.description.is_empty() {
            out.push_str(&format!("{}\n\n", p.description));
        }
        out.push_str(&provenance_lines(p).join("\n"));
        out.push_str("\n\n");
        if p.oracle {
            out.push_str(ORACLE_NOTE);
            out.push_str("\n\n");
        }
        for t in &self.tables {
            out.push_str(&t.markdown());
            out.push('\n');
        }
        out
    }

    /// Every table as CSV, one block per table with its id in the first
    /// column.
    #[must_use]
    pub fn csv(&self) -> String {
        let mut out = String::from("table,row,column,value,std,paper,paper_std,difference\n");
        for t in &self.tables {
            out.push_str(&t.csv());
        }
        out
    }
}

/// What an oracle-planned report says about its planning metrics.
pub const ORACLE_NOTE: &str = "**Planned by an oracle.** The offline planner reads the full \
skill-state graph (P and Δ), so its plans say nothing about how well a model plans: planning \
validity, planning time and tokens are not reported for its cells. Execution metrics \
(survival, completion, terminal causes) are valid: monitoring, recovery, the drivers and the \
skills ran as with any plan.";

fn provenance_lines(p: &Provenance) -> Vec<String> {
    let mut lines = vec![
        format!("- adapters: {}", p.adapters.join(", ")),
        format!("- prompt profile: {}", p.prompt_profile),
        format!("- outcome models: {}", p.outcome_models.join("; ")),
        format!(
            "- seed {}; {} groups × {} episodes per cell; {} episodes recorded",
            p.seed, p.groups, p.episodes_per_group, p.episodes_recorded
        ),
        format!("- platform: momastage {}", p.platform),
    ];
    for a in &p.adapter_details {
        lines.push(format!("- adapter {a}"));
    }
    if !p.plugins.is_empty() {
        lines.push("- plugins (name version blake3):".to_owned());
        lines.extend(p.plugins.iter().map(|x| format!("  - {x}")));
    }
    lines
}

/// The episodes of scenes outside the paper's simulation scenes, keyed by
/// their scene's tier (`tier:easy`) instead of their task, so a tier's
/// tasks are scored together.
fn by_tier(
    records: &[(crate::record::EpisodeRecord, crate::record::Timing)],
) -> Vec<(crate::record::EpisodeRecord, crate::record::Timing)> {
    let mut scenes = std::collections::BTreeMap::new();
    let mut out = Vec::new();
    for (r, t) in records {
        // The paper's simulation scenes have their own tables.
        if crate::paper::TASKS
            .iter()
            .any(|t| r.key.scene.starts_with(t))
        {
            continue;
        }
        let scene = scenes
            .entry(r.key.scene.clone())
            .or_insert_with(|| momastage_scene::Scene::load(&r.key.scene).ok());
        let Some(tier) = scene
            .as_ref()
            .and_then(|s| s.task(&r.key.task))
            .map(|t| t.tier.as_str())
        else {
            continue;
        };
        let mut r = r.clone();
        r.key.task = format!("tier:{tier}");
        out.push((r, *t));
    }
    out
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::Report {
        path: path.display().to_string(),
        what: e.to_string(),
    })
}

/// Write `tables.md`, `tables.csv`, `report.json` and `report.html` (with
/// its SVG plots) into `dir`; returns the files written.
///
/// # Errors
/// The results cannot be read or a file cannot be written.
pub fn write_all(results: &Results, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let report = Report::of(results)?;
    std::fs::create_dir_all(dir).map_err(|e| Error::Report {
        path: dir.display().to_string(),
        what: e.to_string(),
    })?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::Report {
        path: dir.join("report.json").display().to_string(),
        what: e.to_string(),
    })?;
    let files = [
        ("tables.md", report.markdown()),
        ("tables.csv", report.csv()),
        ("report.json", json),
        ("report.html", html::page(&report)),
    ];
    let mut out = Vec::new();
    for (name, text) in files {
        let path = dir.join(name);
        write(&path, &text)?;
        out.push(path);
    }
    for (name, svg) in html::plots(&report) {
        let path = dir.join(name);
        write(&path, &svg)?;
        out.push(path);
    }
    Ok(out)
}
