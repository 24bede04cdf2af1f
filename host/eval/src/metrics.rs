//! The paper's metrics over episode records, as mean ± sample standard
//! deviation over groups.
//!
//! Each metric is first computed per group (a share of the group's
//! episodes, in %, or a mean per episode), then summarised over the groups:
//! the mean and the sample standard deviation (n − 1; none for one group).
//!
//! - planning validity: the share of episodes whose first proposal, and
//!   whose accepted plan, equals the ground truth exactly (ids, arguments,
//!   order);
//! - survival@k: the share of executed episodes that completed the first
//!   k task subtasks;
//! - task completion: the share whose goals all held at the end;
//! - planning time, tokens and model calls: means per episode of the
//!   planning round (the first proposal and every repair call);
//! - terminal causes: of the group's failed episodes, the share ending in
//!   FLE, TLE, PTF (and with none of them).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::protocol::CellKey;
use crate::record::{EpisodeRecord, Timing};

/// Mean and sample standard deviation over groups.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    pub mean: f64,
    /// `None` with fewer than two groups.
    pub std: Option<f64>,
    pub groups: usize,
}

impl Stat {
    /// Over per-group values `xs`; `None` when there are none.
    #[must_use]
    pub fn of(xs: &[f64]) -> Option<Stat> {
        if xs.is_empty() {
            return None;
        }
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.len() > 1)
            .then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
        Some(Stat {
            mean,
            std,
            groups: xs.len(),
        })
    }
}

/// Every metric of one cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellMetrics {
    pub cell: CellKey,
    pub episodes: usize,
    /// Any episode planned by an oracle: planning metrics are not reported.
    pub oracle: bool,
    pub validity_first: Option<Stat>,
    pub validity_final: Option<Stat>,
    /// (k, survival@k %) for k = 1 … the ground truth's length.
    pub survival: Vec<(usize, Stat)>,
    pub completion: Option<Stat>,
    pub planning_s: Option<Stat>,
    pub calls: Option<Stat>,
    pub prompt_tokens: Option<Stat>,
    pub completion_tokens: Option<Stat>,
    pub total_tokens: Option<Stat>,
    /// `None` when the back end reported no reasoning tokens.
    pub reasoning_tokens: Option<Stat>,
    /// Shares (%) of failed episodes by terminal cause: `FLE`, `TLE`,
    /// `PTF`, `none`.
    pub terminal: BTreeMap<String, Stat>,
    /// Failed episodes per group, on average.
    pub failed: Option<Stat>,
}

impl CellMetrics {
    /// Survival@`k`, if `k` is within the task.
    #[must_use]
    pub fn survival_at(&self, k: usize) -> Option<Stat> {
        self.survival.iter().find(|(x, _)| *x == k).map(|(_, s)| *s)
    }
}

fn pct(hits: usize, of: usize) -> f64 {
    if of == 0 {
        0.0
    } else {
        100.0 * hits as f64 / of as f64
    }
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// Per-group values of `f` over the groups in `by_group`, skipping groups
/// where `f` has nothing to say.
fn per_group<'a>(
    by_group: &BTreeMap<usize, Vec<&'a (EpisodeRecord, Timing)>>,
    f: impl Fn(&[&'a (EpisodeRecord, Timing)]) -> Option<f64>,
) -> Option<Stat> {
    let xs: Vec<f64> = by_group.values().filter_map(|g| f(g)).collect();
    Stat::of(&xs)
}

/// The metrics of every cell in `records`.
#[must_use]
pub fn cells(records: &[(EpisodeRecord, Timing)]) -> Vec<CellMetrics> {
    let mut by_cell: BTreeMap<CellKey, Vec<&(EpisodeRecord, Timing)>> = BTreeMap::new();
    for r in records {
        by_cell.entry(r.0.key.cell()).or_default().push(r);
    }
    by_cell
        .into_iter()
        .map(|(cell, rs)| cell_metrics(cell, &rs))
        .collect()
}

fn executed<'a>(g: &[&'a (EpisodeRecord, Timing)]) -> Vec<&'a crate::record::Execution> {
    g.iter().filter_map(|r| r.0.execution.as_ref()).collect()
}

fn cell_metrics(cell: CellKey, rs: &[&(EpisodeRecord, Timing)]) -> CellMetrics {
    let mut by_group: BTreeMap<usize, Vec<&(EpisodeRecord, Timing)>> = BTreeMap::new();
    for r in rs {
        by_group.entry(r.0.key.group).or_default().push(r);
    }
    let share = |pred: &dyn Fn(&EpisodeRecord) -> bool| {
        per_group(&by_group, |g| {
            Some(pct(g.iter().filter(|r| pred(&r.0)).count(), g.len()))
        })
    };
    let horizon = rs.iter().map(|r| r.0.ground_truth.len()).max().unwrap_or(0);
    let survival = (1..=horizon)
        .filter_map(|k| {
            per_group(&by_group, |g| {
                let ex = executed(g);
                (!ex.is_empty())
                    .then(|| pct(ex.iter().filter(|e| e.subtasks >= k).count(), ex.len()))
            })
            .map(|s| (k, s))
        })
        .collect();
    let completion = per_group(&by_group, |g| {
        let ex = executed(g);
        (!ex.is_empty()).then(|| pct(ex.iter().filter(|e| e.succeeded).count(), ex.len()))
    });
    let failed_of = |g: &[&(EpisodeRecord, Timing)]| -> Vec<Option<String>> {
        executed(g)
            .into_iter()
            .filter(|e| !e.succeeded)
            .map(|e| e.terminal.clone())
            .collect()
    };
    let mut terminal = BTreeMap::new();
    for cause in ["FLE", "TLE", "PTF", "none"] {
        let s = per_group(&by_group, |g| {
            let failed = failed_of(g);
            (!failed.is_empty()).then(|| {
                pct(
                    failed
                        .iter()
                        .filter(|t| t.as_deref().unwrap_or("none") == cause)
                        .count(),
                    failed.len(),
                )
            })
        });
        if let Some(s) = s {
            terminal.insert(cause.to_owned(), s);
        }
    }
    let usage = |f: &dyn Fn(&crate::record::Usage) -> f64| {
        per_group(&by_group, |g| Some(mean(g.iter().map(|r| f(&r.0.usage)))))
    };
    let reported_reasoning = rs.iter().any(|r| r.0.usage.reasoning_tokens.is_some());
    CellMetrics {
        episodes: rs.len(),
        oracle: rs.iter().any(|r| r.0.oracle),
        validity_first: share(&EpisodeRecord::first_valid),
        validity_final: share(&EpisodeRecord::final_valid),
        survival,
        completion,
        planning_s: per_group(&by_group, |g| Some(mean(g.iter().map(|r| r.1.planning_s)))),
        calls: usage(&|u| u.calls as f64),
        prompt_tokens: usage(&|u| u.prompt_tokens as f64),
        completion_tokens: usage(&|u| u.completion_tokens as f64),
        total_tokens: usage(&|u| u.total_tokens() as f64),
        reasoning_tokens: if reported_reasoning {
            usage(&|u| u.reasoning_tokens.unwrap_or(0) as f64)
        } else {
            None
        },
        terminal,
        failed: per_group(&by_group, |g| {
            let ex = executed(g);
            (!ex.is_empty()).then(|| failed_of(g).len() as f64)
        }),
        cell,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::EpisodeKey;
    use crate::record::{Execution, Usage};

    fn gt() -> Vec<String> {
        ["nav", "pick", "nav2", "place"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect()
    }

    /// An episode of group `group` that completed `subtasks` and ended
    /// with `terminal`, whose first proposal was right when `first`.
    fn ep(
        group: usize,
        n: usize,
        first: bool,
        subtasks: usize,
        terminal: Option<&str>,
    ) -> (EpisodeRecord, Timing) {
        let mut wrong = gt();
        wrong.remove(1);
        (
            EpisodeRecord {
                key: EpisodeKey {
                    configuration: "C".into(),
                    scene: "s".into(),
                    task: "t".into(),
                    method: "momastage".into(),
                    adapter: "a".into(),
                    group,
                    episode: n,
                },
                seed: 0,
                oracle: false,
                ground_truth: gt(),
                first_proposal: Some(if first { gt() } else { wrong }),
                accepted: Some(gt()),
                verified: true,
                usage: Usage {
                    calls: if first { 1 } else { 2 },
                    prompt_tokens: 100,
                    completion_tokens: 20,
                    reasoning_tokens: None,
                },
                execution: Some(Execution {
                    end: if subtasks == 4 { "succeeded" } else { "failed" }.into(),
                    terminal: terminal.map(str::to_owned),
                    succeeded: subtasks == 4,
                    subtasks,
                    ..Execution::default()
                }),
            },
            Timing {
                planning_s: if first { 1.0 } else { 3.0 },
                ..Timing::default()
            },
        )
    }

    #[test]
    fn metrics_match_values_worked_out_by_hand() {
        // Group 0: 4 episodes; first proposals right in 3 (75 %); subtasks
        // 4, 4, 2, 0 -> survival@1 = 75 %, @2 = 75 %, @3 = @4 = 50 %;
        // failures: FLE and TLE -> 50 % / 50 %.
        // Group 1: 2 episodes; first proposals right in 1 (50 %); subtasks
        // 4, 1 -> @1 = 100 %, @2 = 50 %, @4 = 50 %; the failure is FLE.
        let records = vec![
            ep(0, 0, true, 4, None),
            ep(0, 1, true, 4, None),
            ep(0, 2, true, 2, Some("FLE")),
            ep(0, 3, false, 0, Some("TLE")),
            ep(1, 0, false, 4, None),
            ep(1, 1, true, 1, Some("FLE")),
        ];
        let cells = cells(&records);
        assert_eq!(cells.len(), 1);
        let c = &cells[0];
        assert_eq!(c.episodes, 6);
        // Validity: groups 75 and 50 -> mean 62.5, sample std
        // sqrt(((12.5)^2 + (12.5)^2) / 1) = 17.677…
        let v = c.validity_first.expect("validity");
        assert_eq!(v.mean, 62.5);
        assert!((v.std.expect("two groups") - 17.677_669_5).abs() < 1e-6);
        assert_eq!(c.validity_final.expect("final").mean, 100.0);
        assert_eq!(c.validity_final.expect("final").std, Some(0.0));
        // survival@1: 75 and 100 -> 87.5; @2: 75, 50 -> 62.5; @4: 50, 50.
        assert_eq!(c.survival_at(1).expect("s1").mean, 87.5);
        assert_eq!(c.survival_at(2).expect("s2").mean, 62.5);
        assert_eq!(c.survival_at(4).expect("s4").mean, 50.0);
        assert_eq!(c.survival_at(4).expect("s4").std, Some(0.0));
        assert_eq!(c.survival_at(5), None);
        assert_eq!(c.completion.expect("completion").mean, 50.0);
        // Terminal causes of failed episodes: FLE 50 % and 100 % -> 75;
        // TLE 50 % and 0 % -> 25, std sqrt(2 * 25^2) = 35.355…
        assert_eq!(c.terminal["FLE"].mean, 75.0);
        let tle = c.terminal["TLE"];
        assert_eq!(tle.mean, 25.0);
        assert!((tle.std.expect("std") - 35.355_339).abs() < 1e-5);
        assert_eq!(c.terminal["PTF"].mean, 0.0);
        // Planning time: group 0 (1+1+1+3)/4 = 1.5, group 1 (3+1)/2 = 2.
        assert_eq!(c.planning_s.expect("time").mean, 1.75);
        // Calls: 1.25 and 1.5; tokens 120 everywhere.
        assert_eq!(c.calls.expect("calls").mean, 1.375);
        assert_eq!(c.total_tokens.expect("tokens").mean, 120.0);
        assert_eq!(c.reasoning_tokens, None, "nothing reported them");
    }

    #[test]
    fn one_group_has_no_spread_and_none_has_no_stat() {
        assert_eq!(
            Stat::of(&[40.0]),
            Some(Stat {
                mean: 40.0,
                std: None,
                groups: 1
            })
        );
        assert_eq!(Stat::of(&[]), None);
        let s = Stat::of(&[20.0, 12.0, 2.0]).expect("stat");
        // mean 11.333…, deviations 8.667, 0.667, -9.333; sum of squares
        // 75.11 + 0.444 + 87.11 = 162.667; / 2 = 81.333; sqrt = 9.0185
        assert!((s.mean - 11.333_333).abs() < 1e-5);
        assert!((s.std.expect("std") - 9.018_499).abs() < 1e-5);
    }
}
