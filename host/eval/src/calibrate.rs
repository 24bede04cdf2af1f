//! Outcome models fitted to the paper: per configuration and task, the
//! success probability of each skill type, from the open-loop GT rows of
//! Table 2, and the force-limit share of failures from Table 5.
//!
//! # The fit
//!
//! Open-loop GT executes the ground truth and stops at the first failure,
//! so with independent steps its survival at k is the product of the
//! first k steps' success probabilities: `-ln s_k = Σ_type n_type(k) x_type`
//! with `x_type = -ln p_type` and `n_type(k)` the number of steps of that
//! type among the first k. Each task gives one equation per milestone
//! (PG and ST three, TH four), solved by least squares for `x ≥ 0`, each
//! equation weighted by its survival (so a residual in the logarithm counts
//! as the error in survival it makes, and the tiny late milestones do not
//! dominate); where
//! the milestones cannot tell two types apart the smallest solution is
//! taken (a ridge of 1e-9), which spreads the failures over the types in
//! proportion to how often they occur. A default per configuration is
//! fitted over all three tasks at once, for tasks the paper has no row
//! for (the kitchen).
//!
//! Of every manipulation failure (pick, place, open, close), the share
//! that trips the force limit is Table 5's FLE share for the task and
//! configuration; navigation failures are all recoverable (a blocked
//! base). Table 5 counts *terminal* causes of the closed loop, so this
//! sets the per-failure split to the terminal one; the terminal split the
//! platform then produces is a prediction, reported beside the paper's.
//!
//! The paper's GT decay is faster than geometric: later repetitions of the
//! same skills fail more often, which steps of fixed probabilities cannot
//! follow (with them alone the fit overshoots early milestones and
//! undershoots late ones). So each task also gets stages of progress, one
//! per stretch between milestones: from the stretch's first step on, every
//! step's log-loss is scaled by a hazard factor chosen so the stretch
//! loses exactly what the paper's survival loses over it,
//! `hazard_j = ln(s_{j-1} / s_j) / Σ_{steps in stretch j} x_type`
//! (`s_0 = 1`). The types' probabilities then only share a stretch's
//! failures out among its steps, and the open-loop survival at every
//! milestone is the paper's mean. Steps past the last milestone keep the
//! last stretch's hazard. The stages count the episode's steps that have
//! succeeded, so in the closed loop a retried step is as hard as the step
//! it retries, and recovery moves no stage on (the outcome model decides
//! semantic steps only).
//!
//! [`residuals`] lists every milestone's fitted and published value.

use std::collections::BTreeMap;

use momastage_backend::outcomes::{OutcomeModel, SkillOutcome, SkillType, Stage};
use serde::Serialize;

use crate::paper;

/// The skill types of a paper task's ground truth, in order.
#[must_use]
pub fn pattern(task: &str) -> Vec<SkillType> {
    use SkillType::{Close, Navigate, Open, Pick, Place};
    let (unit, times): (&[SkillType], usize) = match task {
        "prepare-groceries" => (&[Navigate, Pick, Navigate, Place], 3),
        "tidy-house" => (&[Navigate, Pick, Navigate, Place], 5),
        "set-table" => (
            &[
                Navigate, Open, Navigate, Pick, Navigate, Place, Navigate, Close,
            ],
            2,
        ),
        _ => (&[], 0),
    };
    unit.repeat(times)
}

/// One equation: counts per type and `-ln s`.
struct Row {
    /// The milestone: the first `steps` steps of the task.
    steps: usize,
    counts: BTreeMap<SkillType, f64>,
    y: f64,
    /// The milestone's weight: its survival (a fraction), so an error in
    /// the logarithm counts as the error in survival it makes.
    w: f64,
}

fn rows(config: &str, task: &str) -> Vec<Row> {
    let types = pattern(task);
    paper::milestones(task)
        .iter()
        .filter_map(|&k| {
            let s = paper::survival(config, "gt", task, k)?;
            let mut counts = BTreeMap::new();
            for t in types.iter().take(k) {
                *counts.entry(*t).or_insert(0.0) += 1.0;
            }
            let frac = (s.mean / 100.0).max(1e-4);
            Some(Row {
                steps: k,
                counts,
                y: -frac.ln(),
                w: frac,
            })
        })
        .collect()
}

/// Least squares `x ≥ 0` over `rows` (ridge `1e-9`, active set).
fn solve(rows: &[Row]) -> BTreeMap<SkillType, f64> {
    let mut free: Vec<SkillType> = SkillType::ALL
        .into_iter()
        .filter(|t| rows.iter().any(|r| r.counts.contains_key(t)))
        .collect();
    loop {
        let n = free.len();
        if n == 0 {
            return BTreeMap::new();
        }
        // Normal equations (AᵀA + λI) x = Aᵀy.
        let mut m = vec![vec![0.0; n + 1]; n];
        for r in rows {
            let a: Vec<f64> = free
                .iter()
                .map(|t| r.w * r.counts.get(t).copied().unwrap_or(0.0))
                .collect();
            for i in 0..n {
                for j in 0..n {
                    m[i][j] += a[i] * a[j];
                }
                m[i][n] += a[i] * r.w * r.y;
            }
        }
        for (i, row) in m.iter_mut().enumerate() {
            row[i] += 1e-9;
        }
        let x = gauss(m);
        if let Some(neg) = x.iter().position(|v| *v < 0.0) {
            free.remove(neg);
            continue;
        }
        return free.into_iter().zip(x).collect();
    }
}

/// Gaussian elimination with partial pivoting on an augmented matrix.
fn gauss(mut m: Vec<Vec<f64>>) -> Vec<f64> {
    let n = m.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))
            .unwrap_or(c);
        m.swap(c, p);
        let d = m[c][c];
        if d.abs() < 1e-15 {
            continue;
        }
        let pivot = m[c].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / d;
                for (x, p) in row.iter_mut().zip(&pivot).skip(c) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..n)
        .map(|i| {
            if m[i][i].abs() < 1e-15 {
                0.0
            } else {
                m[i][n] / m[i][i]
            }
        })
        .collect()
}

fn outcomes(x: &BTreeMap<SkillType, f64>, force_share: f64) -> BTreeMap<SkillType, SkillOutcome> {
    x.iter()
        .map(|(t, v)| {
            let share = if *t == SkillType::Navigate {
                0.0
            } else {
                force_share
            };
            (
                *t,
                SkillOutcome {
                    success: (-v).exp(),
                    force_share: share,
                },
            )
        })
        .collect()
}

/// The stages that make the open-loop survival at each of `rows`'
/// milestones its published mean, given the types' log-losses `x` (see the
/// module's note on the fit): stretch by stretch, the log-loss the paper's
/// survival shows over the loss the types give it.
fn stages(rows: &[Row], x: &BTreeMap<SkillType, f64>) -> Vec<Stage> {
    let loss = |r: &Row| -> f64 {
        r.counts
            .iter()
            .map(|(t, n)| n * x.get(t).copied().unwrap_or(0.0))
            .sum()
    };
    let mut out = Vec::new();
    let (mut after, mut y, mut lost) = (0, 0.0, 0.0);
    for r in rows {
        let target = (r.y - y).max(0.0);
        let stretch = loss(r) - lost;
        // A stretch whose types never fail cannot be scaled: it keeps
        // factor 1, and its residual shows in [`residuals`].
        let hazard = if stretch > 0.0 { target / stretch } else { 1.0 };
        out.push(Stage { after, hazard });
        (after, y, lost) = (r.steps, r.y, loss(r));
    }
    out
}

/// The FLE share (0–1) of failures for `task` under `config`, or the mean
/// over the paper's tasks.
fn force_share(config: &str, task: Option<&str>) -> f64 {
    let of = |t: &str| paper::failure_split(t, config).map(|(fle, _)| fle.mean / 100.0);
    match task {
        Some(t) => of(t).unwrap_or(0.0),
        None => {
            let xs: Vec<f64> = paper::TASKS.iter().filter_map(|t| of(t)).collect();
            xs.iter().sum::<f64>() / xs.len().max(1) as f64
        }
    }
}

/// The outcome model fitted to the paper's configuration `config`.
///
/// # Errors
/// `config` is not one of the paper's configurations.
pub fn paper_model(config: &str) -> Result<OutcomeModel, String> {
    if !paper::CONFIGURATIONS.contains(&config) {
        return Err(format!(
            "{config:?} is not one of the paper's configurations ({}); name one with `paper:<configuration>`",
            paper::CONFIGURATIONS.join(", ")
        ));
    }
    let all: Vec<Row> = paper::TASKS.iter().flat_map(|t| rows(config, t)).collect();
    let mut tasks = BTreeMap::new();
    let mut staged = BTreeMap::new();
    for t in paper::TASKS {
        let rows = rows(config, t);
        let mut x = solve(&rows);
        // A type the fit lets never fail is named with success 1, so it
        // does not fall back to the default over all tasks.
        for ty in pattern(t) {
            x.entry(ty).or_insert(0.0);
        }
        staged.insert((*t).to_owned(), stages(&rows, &x));
        tasks.insert((*t).to_owned(), outcomes(&x, force_share(config, Some(t))));
    }
    Ok(OutcomeModel {
        name: format!("paper:{config}"),
        description: format!(
            "fitted to the open-loop GT survival of the paper's Table 2 ({config}), with stages of progress per task, and the FLE share of its Table 5"
        ),
        skills: outcomes(&solve(&all), force_share(config, None)),
        tasks,
        stages: staged,
    })
}

/// One milestone of the fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Residual {
    pub configuration: String,
    pub task: String,
    pub k: usize,
    /// The fitted model's open-loop survival, %.
    pub fitted: f64,
    pub paper: paper::Published,
}

impl Residual {
    /// Whether the fitted value lies within the paper's spread (mean ± std).
    #[must_use]
    pub fn within_spread(&self) -> bool {
        (self.fitted - self.paper.mean).abs() <= self.paper.std.unwrap_or(0.0) + 1e-9
    }
}

/// Every milestone's fitted and published open-loop survival.
#[must_use]
pub fn residuals() -> Vec<Residual> {
    let mut out = Vec::new();
    for config in paper::CONFIGURATIONS {
        let Ok(model) = paper_model(config) else {
            continue;
        };
        for task in paper::TASKS {
            let types = pattern(task);
            for &k in paper::milestones(task) {
                let Some(p) = paper::survival(config, "gt", task, k) else {
                    continue;
                };
                let s: f64 = types
                    .iter()
                    .take(k)
                    .enumerate()
                    .map(|(done, t)| model.success(Some(task), *t, done))
                    .product();
                out.push(Residual {
                    configuration: config.to_owned(),
                    task: task.to_owned(),
                    k,
                    fitted: 100.0 * s,
                    paper: p,
                });
            }
        }
    }
    out
}

/// Resolve a configuration's `outcomes` reference: `off`, `paper`
/// (fitted to the configuration named `config`), `paper:<configuration>`,
/// or an outcome model file.
///
/// # Errors
/// An unknown paper configuration, or a file that does not load or
/// validate, named.
pub fn resolve(reference: &str, config: &str) -> Result<Option<OutcomeModel>, String> {
    let model = match reference {
        "off" => return Ok(None),
        "paper" => paper_model(config)?,
        r if r.starts_with("paper:") => paper_model(&r["paper:".len()..])?,
        path => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("{path}: cannot be read: {e}"))?;
            toml::from_str(&text).map_err(|e| format!("{path}: {}", e.to_string().trim_end()))?
        }
    };
    model.validate()?;
    Ok(Some(model))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_solves_an_exact_system_exactly() {
        // Two types, two milestones: s2 = p_a p_b = 0.5, s3 = p_a^2 p_b = 0.25
        // -> p_a = 0.5, p_b = 1.
        let row = |a: f64, b: f64, s: f64| Row {
            steps: 0,
            counts: [(SkillType::Navigate, a), (SkillType::Pick, b)]
                .into_iter()
                .collect(),
            y: -f64::ln(s),
            w: 1.0,
        };
        let x = solve(&[row(1.0, 1.0, 0.5), row(2.0, 1.0, 0.25)]);
        assert!((x[&SkillType::Navigate] - std::f64::consts::LN_2).abs() < 1e-6);
        assert!(x[&SkillType::Pick].abs() < 1e-6);
        // A negative solution is clamped to zero (never a probability > 1).
        let x = solve(&[row(1.0, 1.0, 0.5), row(2.0, 1.0, 0.9)]);
        assert!(x.values().all(|v| *v >= 0.0), "{x:?}");
    }

    #[test]
    fn the_paper_models_are_probabilities_and_follow_the_gt_rows() {
        for c in paper::CONFIGURATIONS {
            let m = paper_model(c).expect("fits");
            m.validate().expect("valid");
            assert_eq!(m.tasks.len(), 3);
        }
        assert!(paper_model("RL:Mixed").is_err());
        let rs = residuals();
        assert_eq!(rs.len(), 3 * 10);
        // The first milestone of set_table is the easiest, tidy_house next,
        // prepare_groceries the hardest, as in the paper.
        let at = |c: &str, t: &str, k: usize| {
            rs.iter()
                .find(|r| r.configuration == c && r.task == t && r.k == k)
                .map(|r| r.fitted)
                .expect("milestone")
        };
        assert!(at("RL:Per_Obj", "set-table", 4) > at("RL:Per_Obj", "tidy-house", 4));
        assert!(at("RL:Per_Obj", "tidy-house", 4) > at("RL:Per_Obj", "prepare-groceries", 4));
        // Every milestone's open-loop survival is the paper's mean.
        let table: Vec<String> = rs
            .iter()
            .map(|r| {
                format!(
                    "{} {} s{} {:.3} vs {:.3}",
                    r.configuration, r.task, r.k, r.fitted, r.paper.mean
                )
            })
            .collect();
        assert!(
            rs.iter()
                .all(|r| (r.fitted - r.paper.mean).abs() < 1e-6 && r.within_spread()),
            "{}",
            table.join("\n")
        );
        // Later stretches are harder than the first (the paper's decay is
        // faster than geometric) in most tasks.
        let m = paper_model("RL:Per_Obj").expect("fits");
        let th = &m.stages["tidy-house"];
        assert_eq!(
            th.iter().map(|s| s.after).collect::<Vec<_>>(),
            [0, 4, 8, 12]
        );
        assert!(th[1].hazard > th[0].hazard, "{th:?}");
    }

    #[test]
    fn references_resolve_or_say_why_not() {
        assert_eq!(resolve("off", "x").expect("off"), None);
        let m = resolve("paper", "IL:All_Obj")
            .expect("paper")
            .expect("a model");
        assert_eq!(m.name, "paper:IL:All_Obj");
        let m = resolve("paper:RL:All_Obj", "kitchen")
            .expect("named")
            .expect("a model");
        assert_eq!(m.name, "paper:RL:All_Obj");
        let e = resolve("paper", "kitchen").expect_err("not a paper configuration");
        assert!(e.contains("not one of the paper's configurations"), "{e}");
        let e = resolve("/nonexistent/model.toml", "x").expect_err("no file");
        assert!(
            e.starts_with("/nonexistent/model.toml: cannot be read"),
            "{e}"
        );
    }
}
