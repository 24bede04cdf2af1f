//! What one episode leaves behind: the plans it proposed and accepted,
//! what its planning cost, and how far its execution got.
//!
//! [`EpisodeRecord`] holds only what the episode's seed and the model's
//! replies decide, so the same episode run twice (or in another shard)
//! gives the same record; wall-clock measurements are kept apart in
//! [`Timing`].

use momastage_core::executor::RunReport;
use momastage_core::planner::{Attempt, Planned};
use momastage_ssg as ssg;
use serde::{Deserialize, Serialize};

use crate::protocol::EpisodeKey;

/// Model usage of the planning round (the first plan and every repair
/// call before execution).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Usage {
    /// Calls to the model (symbolic bridges and the ground truth are not).
    pub calls: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    /// `None` when no call reported reasoning tokens.
    pub reasoning_tokens: Option<u64>,
}

impl Usage {
    /// Prompt plus completion tokens (reasoning tokens are part of the
    /// completion).
    #[must_use]
    pub fn total_tokens(&self) -> u64 {
        self.prompt_tokens + self.completion_tokens
    }

    fn of(attempts: &[Attempt]) -> Usage {
        let mut u = Usage::default();
        // A symbolic bridge and the ground truth's stand-in attempt carry no
        // request to a model.
        for a in attempts
            .iter()
            .filter(|a| a.purpose != "bridge" && !a.prompt.is_empty())
        {
            u.calls += 1;
            u.prompt_tokens += u64::from(a.prompt_tokens.unwrap_or(0));
            u.completion_tokens += u64::from(a.completion_tokens.unwrap_or(0));
            if let Some(r) = a.reasoning_tokens {
                *u.reasoning_tokens.get_or_insert(0) += u64::from(r);
            }
        }
        u
    }
}

/// How an executed episode ended.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Execution {
    /// The run's end (`succeeded`, `failed`, `force-limit`, …), or
    /// `no-plan` when nothing was executed.
    pub end: String,
    /// `FLE`, `TLE` or `PTF` for a failed run that has one.
    pub terminal: Option<String>,
    /// Every goal of the task held at the end.
    pub succeeded: bool,
    /// Task subtasks completed: the longest prefix of the ground truth
    /// found, in order, among the completed semantic steps (recovery and
    /// action steps do not count).
    pub subtasks: usize,
    pub executed: usize,
    pub deviations: usize,
    pub replans: usize,
    pub semantic_checks: usize,
    /// Model usage during execution: replans and scene checks (the paper
    /// leaves open whether these count in its cost table; they are kept
    /// apart from the planning round's).
    #[serde(default)]
    pub usage: Usage,
}

/// One episode's outcome.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub key: EpisodeKey,
    pub seed: u64,
    /// The planner read the full SSG (an oracle): its plans say nothing
    /// about a model's planning.
    pub oracle: bool,
    pub ground_truth: Vec<String>,
    pub first_proposal: Option<Vec<String>>,
    /// The plan execution started from (verified or not, as the method
    /// goes).
    pub accepted: Option<Vec<String>>,
    pub verified: bool,
    pub usage: Usage,
    /// `None` for a planned-only episode.
    pub execution: Option<Execution>,
}

/// Wall-clock measurements of one episode (not reproducible).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// The planning round's model latency, every repair call included, s.
    pub planning_s: f64,
    /// The whole episode, s.
    pub wall_s: f64,
    /// Robot time the execution took, s.
    pub robot_s: f64,
}

fn texts(steps: &[ssg::PlanStep]) -> Vec<String> {
    steps.iter().map(ToString::to_string).collect()
}

impl EpisodeRecord {
    /// The record of a planning round for `key`.
    #[must_use]
    pub fn planned(
        key: EpisodeKey,
        seed: u64,
        ground_truth: &[ssg::PlanStep],
        planned: &Planned,
    ) -> (EpisodeRecord, Timing) {
        let timing = Timing {
            planning_s: planned.attempts.iter().map(|a| a.latency_ms).sum::<f64>() / 1e3,
            ..Timing::default()
        };
        let record = EpisodeRecord {
            key,
            seed,
            oracle: planned.attempts.iter().any(|a| a.oracle),
            ground_truth: texts(ground_truth),
            first_proposal: planned.first_proposal.as_deref().map(texts),
            accepted: planned.plan.as_deref().map(texts),
            verified: planned.verified,
            usage: Usage::of(&planned.attempts),
            execution: None,
        };
        (record, timing)
    }

    /// Whether the first proposal is the ground truth (ids, arguments,
    /// order).
    #[must_use]
    pub fn first_valid(&self) -> bool {
        self.first_proposal.as_ref() == Some(&self.ground_truth)
    }

    /// Whether the accepted plan is the ground truth.
    #[must_use]
    pub fn final_valid(&self) -> bool {
        self.accepted.as_ref() == Some(&self.ground_truth)
    }
}

impl Execution {
    /// The execution of a run that reported `report`, against the task's
    /// `ground_truth`; `semantic` says which node ids are semantic skills.
    #[must_use]
    pub fn of(
        report: &RunReport,
        ground_truth: &[ssg::PlanStep],
        semantic: impl Fn(&str) -> bool,
        succeeded: bool,
    ) -> Execution {
        let gt = texts(ground_truth);
        let done: Vec<&String> = report
            .completed
            .iter()
            .filter(|s| semantic(node_of(s)))
            .collect();
        Execution {
            end: report.end.status().to_owned(),
            terminal: report.terminal.map(|t| t.as_str().to_owned()),
            succeeded,
            subtasks: prefix_in_order(&gt, &done),
            executed: report.executed.len(),
            deviations: report.deviations,
            replans: report.replans,
            semantic_checks: report.semantic_checks,
            usage: Usage::of(&report.attempts),
        }
    }

    /// Nothing ran: no plan was found.
    #[must_use]
    pub fn no_plan() -> Execution {
        Execution {
            end: "no-plan".to_owned(),
            ..Execution::default()
        }
    }
}

/// The node id of a step's text (`pick(object=milk)` → `pick`).
fn node_of(step: &str) -> &str {
    step.split_once('(').map_or(step, |(n, _)| n)
}

/// How many of `gt`'s first steps occur in `done`, in order.
#[must_use]
pub fn prefix_in_order(gt: &[String], done: &[&String]) -> usize {
    let mut k = 0;
    for s in done {
        if gt.get(k) == Some(*s) {
            k += 1;
        }
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| (*x).to_owned()).collect()
    }

    #[test]
    fn subtasks_are_the_ground_truth_prefix_met_in_order() {
        let gt = s(&["nav-a", "pick", "nav-b", "place"]);
        // A retried pick and a detour still complete the first three.
        let done = s(&["nav-a", "pick", "nav-c", "nav-b"]);
        let refs: Vec<&String> = done.iter().collect();
        assert_eq!(
            prefix_in_order(&gt, &refs),
            3,
            "nav-c is no subtask; nav-b still follows pick"
        );
        let done = s(&["nav-a", "nav-a", "pick", "nav-b", "place"]);
        let refs: Vec<&String> = done.iter().collect();
        assert_eq!(prefix_in_order(&gt, &refs), 4);
        let done = s(&["pick", "nav-a"]);
        let refs: Vec<&String> = done.iter().collect();
        assert_eq!(
            prefix_in_order(&gt, &refs),
            1,
            "out of order counts only nav-a"
        );
        assert_eq!(node_of("pick(object=milk)"), "pick");
        assert_eq!(node_of("pick-milk"), "pick-milk");
    }
}
