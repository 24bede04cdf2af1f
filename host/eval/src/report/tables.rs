//! The paper's tables, filled from the cells' metrics.

use serde::Serialize;

use crate::metrics::{CellMetrics, Stat};
use crate::paper::{self, Published};
use crate::protocol::Protocol;

/// One cell: the platform's value, the paper's, and whether the value is
/// withheld (planning metrics of an oracle).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cell {
    pub ours: Option<Stat>,
    pub paper: Option<Published>,
    pub withheld: bool,
}

impl Cell {
    /// Ours minus the paper's, when both are there.
    #[must_use]
    pub fn difference(&self) -> Option<f64> {
        match (self.ours, self.paper, self.withheld) {
            (Some(o), Some(p), false) => Some(o.mean - p.mean),
            _ => None,
        }
    }

    fn text(&self) -> String {
        let ours = if self.withheld {
            "oracle".to_owned()
        } else {
            self.ours.map_or_else(|| "—".to_owned(), stat_text)
        };
        match (self.paper, self.difference()) {
            (Some(p), Some(d)) => format!("{ours} (paper {}, Δ {d:+.1})", published_text(p)),
            (Some(p), None) => format!("{ours} (paper {})", published_text(p)),
            (None, _) => ours,
        }
    }
}

fn stat_text(s: Stat) -> String {
    match s.std {
        Some(sd) => format!("{:.1} ± {sd:.1}", s.mean),
        None => format!("{:.1}", s.mean),
    }
}

fn published_text(p: Published) -> String {
    match p.std {
        Some(sd) => format!("{:.1} ± {sd:.1}", p.mean),
        None => format!("{:.1}", p.mean),
    }
}

/// A row of a table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub label: String,
    pub cells: Vec<Cell>,
}

/// One of the paper's tables.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// `table1` … `table5`, `kitchen-tiers`, `cells`.
    pub id: String,
    pub title: String,
    pub note: String,
    pub columns: Vec<String>,
    pub rows: Vec<Row>,
}

impl Table {
    /// The table as Markdown.
    #[must_use]
    pub fn markdown(&self) -> String {
        let mut out = format!("## {}\n\n", self.title);
        if !self.note.is_empty() {
            out.push_str(&format!("{}\n\n", self.note));
        }
        out.push_str(&format!("| | {} |\n", self.columns.join(" | ")));
        out.push_str(&format!("|---|{}\n", "---|".repeat(self.columns.len())));
        for r in &self.rows {
            let cells: Vec<String> = r.cells.iter().map(Cell::text).collect();
            out.push_str(&format!("| {} | {} |\n", r.label, cells.join(" | ")));
        }
        out
    }

    /// The table's rows as CSV lines (see [`super::Report::csv`]).
    #[must_use]
    pub fn csv(&self) -> String {
        let mut out = String::new();
        let num = |x: Option<f64>| x.map(|v| format!("{v:.4}")).unwrap_or_default();
        for r in &self.rows {
            for (c, cell) in self.columns.iter().zip(&r.cells) {
                let ours = if cell.withheld { None } else { cell.ours };
                out.push_str(&format!(
                    "{},{},{},{},{},{},{},{}\n",
                    self.id,
                    quote(&r.label),
                    quote(c),
                    num(ours.map(|s| s.mean)),
                    num(ours.and_then(|s| s.std)),
                    num(cell.paper.map(|p| p.mean)),
                    num(cell.paper.and_then(|p| p.std)),
                    num(cell.difference()),
                ));
            }
        }
        out
    }
}

fn quote(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// The paper's method names.
fn method_label(m: &str) -> String {
    match m {
        "vlm-direct" => "VLM-Direct",
        "deco" => "DeCo*",
        "sayplan" => "SayPlan*",
        "momastage" => "MoMaStage",
        "momastage-full" => "MoMaStage* (full SSG)",
        "momastage-bridge" => "MoMaStage + bridge",
        "gt" => "GT (open loop)",
        "gt-closed" => "GT (closed loop)",
        other => other,
    }
    .to_owned()
}

/// The cells of `method` on `task` under `config` (one per adapter).
fn find<'a>(
    cells: &'a [CellMetrics],
    config: &str,
    task: &str,
    method: &str,
) -> Vec<&'a CellMetrics> {
    cells
        .iter()
        .filter(|c| {
            c.cell.configuration == config && c.cell.task == task && c.cell.method == method
        })
        .collect()
}

/// A cell from the first matching cell's `stat`; planning metrics of an
/// oracle are withheld.
fn cell(
    found: &[&CellMetrics],
    stat: impl Fn(&CellMetrics) -> Option<Stat>,
    paper: Option<Published>,
    planning: bool,
) -> Cell {
    let c = found.first();
    Cell {
        ours: c.and_then(|c| stat(c)),
        paper,
        withheld: planning && c.is_some_and(|c| c.oracle),
    }
}

/// Every table, in the paper's order, then the kitchen tiers and the list
/// of every cell.
#[must_use]
pub fn tables(protocol: &Protocol, cells: &[CellMetrics]) -> Vec<Table> {
    vec![
        table1(cells),
        table2(cells),
        table3(cells),
        table4(cells),
        table5(cells),
        kitchen(cells),
        every_cell(protocol, cells),
    ]
}

fn table1(cells: &[CellMetrics]) -> Table {
    let mut columns = Vec::new();
    for t in paper::TASKS {
        for c in paper::CONFIGURATIONS {
            columns.push(format!("{} {c}", paper::short(t)));
        }
    }
    let rows = ["vlm-direct", "deco", "sayplan", "momastage"]
        .iter()
        .map(|m| Row {
            label: method_label(m),
            cells: paper::TASKS
                .iter()
                .flat_map(|t| {
                    paper::CONFIGURATIONS.iter().map(move |c| {
                        cell(
                            &find(cells, c, t, m),
                            |x| x.validity_final,
                            paper::validity(m, t, c),
                            true,
                        )
                    })
                })
                .collect(),
        })
        .collect();
    Table {
        id: "table1".into(),
        title: "Table 1 — planning validity (%)".into(),
        note: "Share of pre-execution plans equal to the ground truth (ids, arguments, order). \
               The paper's backbone: Qwen3.6 Flash."
            .into(),
        columns,
        rows,
    }
}

fn table2(cells: &[CellMetrics]) -> Table {
    let mut columns = Vec::new();
    for t in paper::TASKS {
        for k in paper::milestones(t) {
            columns.push(format!("{} s{k}", paper::short(t)));
        }
    }
    let mut rows = Vec::new();
    for c in paper::CONFIGURATIONS {
        for m in ["gt", "deco", "sayplan", "momastage"] {
            rows.push(Row {
                label: format!("{c} {}", method_label(m)),
                cells: paper::TASKS
                    .iter()
                    .flat_map(|t| {
                        paper::milestones(t).iter().map(move |k| {
                            cell(
                                &find(cells, c, t, m),
                                |x| x.survival_at(*k),
                                paper::survival(c, m, t, *k),
                                false,
                            )
                        })
                    })
                    .collect(),
            });
        }
    }
    Table {
        id: "table2".into(),
        title: "Table 2 — survival@k (%)".into(),
        note: "Share of executed episodes that completed the first k task subtasks (recovery and \
               action steps do not count)."
            .into(),
        columns,
        rows,
    }
}

fn table3(cells: &[CellMetrics]) -> Table {
    let columns = vec![
        "time (s)".to_owned(),
        "tokens".to_owned(),
        "reasoning tokens".to_owned(),
        "model calls".to_owned(),
    ];
    let rows = [
        "vlm-direct",
        "deco",
        "sayplan",
        "momastage-full",
        "momastage",
    ]
    .iter()
    .map(|m| {
        let found = find(cells, "RL:Per_Obj", "prepare-groceries", m);
        let p = paper::cost(m);
        Row {
            label: method_label(m),
            cells: vec![
                cell(&found, |x| x.planning_s, p.map(|p| p.qwen_time_s), true),
                cell(&found, |x| x.total_tokens, p.map(|p| p.qwen_tokens), true),
                cell(
                    &found,
                    |x| x.reasoning_tokens,
                    p.map(|p| p.qwen_reasoning),
                    true,
                ),
                cell(&found, |x| x.calls, None, true),
            ],
        }
    })
    .collect();
    Table {
        id: "table3".into(),
        title: "Table 3 — planning cost, prepare_groceries, RL:Per_Obj".into(),
        note: "Per episode: the planning round's model latency (every repair call included), \
               total and reasoning tokens, model calls. The paper's values are Qwen3.6 Flash's; \
               compare within one backbone."
            .into(),
        columns,
        rows,
    }
}

fn table4(cells: &[CellMetrics]) -> Table {
    let mut columns = Vec::new();
    for c in paper::CONFIGURATIONS {
        columns.push(format!("{c} initial"));
        columns.push(format!("{c} final"));
    }
    let rows = ["sayplan", "momastage-full", "momastage"]
        .iter()
        .map(|m| Row {
            label: method_label(m),
            cells: paper::CONFIGURATIONS
                .iter()
                .flat_map(|c| {
                    let found = find(cells, c, "prepare-groceries", m);
                    let p = paper::validity_initial_final(m, c);
                    [
                        cell(&found, |x| x.validity_first, p.map(|p| p.0), true),
                        cell(&found, |x| x.validity_final, p.map(|p| p.1), true),
                    ]
                })
                .collect(),
        })
        .collect();
    Table {
        id: "table4".into(),
        title: "Table 4 — initial / final planning validity, prepare_groceries (%)".into(),
        note: "Initial: the first proposal; final: the plan accepted after SSG verification and \
               repair. The paper's backbone: GPT-5.4 nano."
            .into(),
        columns,
        rows,
    }
}

fn table5(cells: &[CellMetrics]) -> Table {
    let mut columns = Vec::new();
    for c in paper::CONFIGURATIONS {
        for cause in ["FLE", "TLE", "PTF"] {
            columns.push(format!("{c} {cause}"));
        }
    }
    let rows = paper::TASKS
        .iter()
        .map(|t| Row {
            label: paper::short(t).to_owned(),
            cells: paper::CONFIGURATIONS
                .iter()
                .flat_map(|c| {
                    let found = find(cells, c, t, "momastage");
                    let p = paper::failure_split(t, c);
                    let ptf = Published {
                        mean: 0.0,
                        std: None,
                    };
                    [
                        ("FLE", p.map(|p| p.0)),
                        ("TLE", p.map(|p| p.1)),
                        ("PTF", Some(ptf)),
                    ]
                    .map(|(cause, pp)| cell(&found, |x| x.terminal.get(cause).copied(), pp, false))
                })
                .collect(),
        })
        .collect();
    Table {
        id: "table5".into(),
        title: "Table 5 — terminal failure modes of failed MoMaStage episodes (%)".into(),
        note: "FLE: force limit exceeded (terminal at once); TLE: a skill did not reach its \
               outcome in its budget and recovery could not restore an executable state; PTF: a \
               step blocked by an earlier failure."
            .into(),
        columns,
        rows,
    }
}

fn kitchen(cells: &[CellMetrics]) -> Table {
    let tiers = ["easy", "medium", "hard"];
    let methods = ["momastage", "gt", "deco"];
    let mut columns = Vec::new();
    for m in methods {
        columns.push(format!("{} validity", method_label(m)));
        columns.push(format!("{} completion", method_label(m)));
    }
    let rows = tiers
        .iter()
        .map(|tier| {
            let label = format!("tier:{tier}");
            Row {
                label: (*tier).to_owned(),
                cells: methods
                    .iter()
                    .flat_map(|m| {
                        let found: Vec<&CellMetrics> = cells
                            .iter()
                            .filter(|c| c.cell.task == label && c.cell.method == *m)
                            .collect();
                        let p = (*m == "momastage")
                            .then(|| paper::kitchen_tier(tier))
                            .flatten();
                        let pub_of = |v: f64| Published { mean: v, std: None };
                        [
                            cell(&found, |x| x.validity_final, p.map(|p| pub_of(p.0)), true),
                            cell(&found, |x| x.completion, p.map(|p| pub_of(p.1)), false),
                        ]
                    })
                    .collect(),
            }
        })
        .collect();
    Table {
        id: "kitchen-tiers".into(),
        title: "Kitchen tiers — the real robot's difficulty tiers on the simulated Cobot Magic (%)"
            .into(),
        note: "Every task of a tier pooled. The paper's values are from the real robot (MoMaStage \
               only; 20, 10 and 10 trials per task)."
            .into(),
        columns,
        rows,
    }
}

fn every_cell(protocol: &Protocol, cells: &[CellMetrics]) -> Table {
    let columns: Vec<String> = [
        "episodes",
        "validity (first)",
        "validity (final)",
        "completion",
        "survival@half",
        "planning (s)",
        "tokens",
        "model calls",
        "failed: FLE",
        "failed: TLE",
        "failed: PTF",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    let rows = cells
        .iter()
        .map(|c| {
            let horizon = c.survival.last().map_or(0, |(k, _)| *k);
            let own = |s: Option<Stat>, planning: bool| Cell {
                ours: s,
                paper: None,
                withheld: planning && c.oracle,
            };
            let n = Stat {
                mean: c.episodes as f64,
                std: None,
                groups: 1,
            };
            Row {
                label: format!(
                    "{} {} {} {} [{}]",
                    c.cell.configuration, c.cell.scene, c.cell.task, c.cell.method, c.cell.adapter
                ),
                cells: vec![
                    own(Some(n), false),
                    own(c.validity_first, true),
                    own(c.validity_final, true),
                    own(c.completion, false),
                    own(c.survival_at(horizon.div_ceil(2)), false),
                    own(c.planning_s, true),
                    own(c.total_tokens, true),
                    own(c.calls, true),
                    own(c.terminal.get("FLE").copied(), false),
                    own(c.terminal.get("TLE").copied(), false),
                    own(c.terminal.get("PTF").copied(), false),
                ],
            }
        })
        .collect();
    Table {
        id: "cells".into(),
        title: format!("Every cell of {}", protocol.name),
        note: "mean ± sample std over groups; shares in %.".into(),
        columns,
        rows,
    }
}
