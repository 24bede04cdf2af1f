//! The HTML report and its SVG plots, drawn with `plotters`.

use std::collections::BTreeMap;

use plotters::prelude::*;

use super::{ORACLE_NOTE, Report, provenance_lines};
use crate::metrics::CellMetrics;
use crate::paper;

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn colour(i: usize) -> RGBColor {
    COLOURS[i % COLOURS.len()]
}

/// A file name from a label.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// Survival@k curves of every method on one task and configuration, with
/// the paper's milestones as points.
fn survival_plot(config: &str, task: &str, cells: &[&CellMetrics]) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 400)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let horizon = cells
            .iter()
            .filter_map(|c| c.survival.last().map(|(k, _)| *k))
            .max()
            .unwrap_or(1);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("survival@k — {task}, {config} (× the paper's)"),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0usize..horizon, 0f64..100f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("k (task subtasks completed)")
            .y_desc("episodes (%)")
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, c) in cells.iter().enumerate() {
            let col = colour(i);
            let mut pts = vec![(0usize, 100.0)];
            pts.extend(c.survival.iter().map(|(k, s)| (*k, s.mean)));
            chart
                .draw_series(LineSeries::new(pts, col.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(format!("{} [{}]", c.cell.method, c.cell.adapter))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], col));
            let published: Vec<(usize, f64)> = paper::milestones(task)
                .iter()
                .filter_map(|k| {
                    paper::survival(config, &c.cell.method, task, *k).map(|p| (*k, p.mean))
                })
                .collect();
            chart
                .draw_series(
                    published
                        .into_iter()
                        .map(|p| Cross::new(p, 5, col.stroke_width(2))),
                )
                .map_err(|e| e.to_string())?;
        }
        // Curves fall from 100 % at k = 0: the lower left is the emptiest
        // corner.
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// Bars of one value per cell (labels beside), e.g. validity or tokens.
fn bars(title: &str, unit: &str, values: &[(String, f64)]) -> Result<String, String> {
    let mut svg = String::new();
    {
        let height = 80 + 26 * values.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (720, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let top = values.iter().map(|(_, v)| *v).fold(0.0, f64::max).max(1e-9) * 1.1;
        let n = values.len();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(300)
            .build_cartesian_2d(0f64..top, (0..n).into_segmented())
            .map_err(|e| e.to_string())?;
        let labels: Vec<String> = values.iter().map(|(l, _)| l.clone()).collect();
        chart
            .configure_mesh()
            .x_desc(unit)
            .y_label_formatter(&|v: &SegmentValue<usize>| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                    labels.get(*i).cloned().unwrap_or_default()
                }
                SegmentValue::Last => String::new(),
            })
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(values.iter().enumerate().map(|(i, (_, v))| {
                Rectangle::new(
                    [
                        (0.0, SegmentValue::Exact(i)),
                        (*v, SegmentValue::Exact(i + 1)),
                    ],
                    colour(i).filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

fn label(c: &CellMetrics) -> String {
    format!(
        "{} {} {} [{}]",
        c.cell.configuration, c.cell.task, c.cell.method, c.cell.adapter
    )
}

/// A bar plot: file name, title, unit, labelled values.
type BarPlot = (&'static str, &'static str, &'static str, Vec<(String, f64)>);

/// Every plot: (file name, SVG). A plot that cannot be drawn is left out.
#[must_use]
pub fn plots(report: &Report) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut by_task: BTreeMap<(String, String), Vec<&CellMetrics>> = BTreeMap::new();
    for c in report.cells.iter().filter(|c| !c.survival.is_empty()) {
        by_task
            .entry((c.cell.configuration.clone(), c.cell.task.clone()))
            .or_default()
            .push(c);
    }
    for ((config, task), cells) in &by_task {
        match survival_plot(config, task, cells) {
            Ok(svg) => out.push((format!("survival-{}-{}.svg", slug(task), slug(config)), svg)),
            Err(e) => tracing::warn!(error = %e, task, config, "survival plot not drawn"),
        }
    }
    let planning: Vec<&CellMetrics> = report.cells.iter().filter(|c| !c.oracle).collect();
    let series = |f: &dyn Fn(&CellMetrics) -> Option<f64>| -> Vec<(String, f64)> {
        planning
            .iter()
            .filter_map(|c| f(c).map(|v| (label(c), v)))
            .collect()
    };
    let bar_plots: [BarPlot; 3] = [
        (
            "validity.svg",
            "planning validity (final plan)",
            "%",
            series(&|c| c.validity_final.map(|s| s.mean)),
        ),
        (
            "tokens.svg",
            "tokens per episode (planning)",
            "tokens",
            series(&|c| c.total_tokens.map(|s| s.mean)),
        ),
        (
            "latency.svg",
            "planning time per episode",
            "s",
            series(&|c| c.planning_s.map(|s| s.mean)),
        ),
    ];
    for (name, title, unit, values) in bar_plots {
        if values.is_empty() {
            continue;
        }
        match bars(title, unit, &values) {
            Ok(svg) => out.push((name.to_owned(), svg)),
            Err(e) => tracing::warn!(error = %e, plot = name, "bar plot not drawn"),
        }
    }
    out
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The HTML page: provenance, every table, every plot inline.
#[must_use]
pub fn page(report: &Report) -> String {
    let p = &report.provenance;
    let mut out = format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>Evaluation: {0}</title>\n\
         <style>body{{font-family:sans-serif;max-width:1200px;margin:auto}}table{{border-collapse:collapse;font-size:12px}}\
         td,th{{border:1px solid #ccc;padding:3px 6px}}</style></head><body>\n<h1>Evaluation: {0}</h1>\n<p>{1}</p>\n<ul>\n",
        escape(&p.protocol),
        escape(&p.description)
    );
    for l in provenance_lines(p) {
        out.push_str(&format!(
            "<li>{}</li>\n",
            escape(l.trim_start_matches("- "))
        ));
    }
    out.push_str("</ul>\n");
    if p.oracle {
        out.push_str(&format!(
            "<p>{}</p>\n",
            escape(&ORACLE_NOTE.replace("**", ""))
        ));
    }
    for t in &report.tables {
        out.push_str(&format!(
            "<h2>{}</h2>\n<p>{}</p>\n<table><tr><th></th>",
            escape(&t.title),
            escape(&t.note)
        ));
        for c in &t.columns {
            out.push_str(&format!("<th>{}</th>", escape(c)));
        }
        out.push_str("</tr>\n");
        let md = t.markdown();
        for line in md.lines().skip_while(|l| !l.starts_with("|---")).skip(1) {
            out.push_str("<tr>");
            for cell in line.trim_matches('|').split(" | ") {
                out.push_str(&format!("<td>{}</td>", escape(cell.trim())));
            }
            out.push_str("</tr>\n");
        }
        out.push_str("</table>\n");
    }
    out.push_str("<h2>Plots</h2>\n");
    for (_, svg) in plots(report) {
        out.push_str(&svg);
        out.push('\n');
    }
    out.push_str("</body></html>\n");
    out
}
