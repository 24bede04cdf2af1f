//! The plan–verify–repair loop.
//!
//! Topology extraction → the adapter's `plan` → SSG verification → on a
//! conflict, a repair request carrying the structured errors, up to a
//! configured number of attempts. Every attempt is recorded: prompt,
//! reply, token usage, latency, verdict.

use momastage_ssg as ssg;
use serde::Serialize;

use crate::adapter::contract::GraphForm;
use crate::adapter::{Adapter, describe_error};
use crate::db::Attempt;
use crate::prompt::{self, PlanContext, RejectedProposal};
use crate::world::SimWorld;

/// The planning strategies, for the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Topology only, verify, repair.
    Momastage,
    /// The full SSG (P and Δ) exposed, verify, repair.
    MomastageFull,
    /// The task's ground-truth sequence.
    Gt,
}

impl Method {
    /// The method's name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Momastage => "momastage",
            Method::MomastageFull => "momastage-full",
            Method::Gt => "gt",
        }
    }
}

/// The outcome of a planning round.
#[derive(Debug, Clone, Serialize)]
pub struct Planned {
    /// The verified plan, or `None` when every attempt was rejected.
    pub plan: Option<Vec<ssg::PlanStep>>,
    /// `c_0 … c_n` of the verified plan.
    pub trace: Vec<ssg::RobotState>,
    pub attempts: Vec<Attempt>,
    /// The first proposal (for planning-validity metrics).
    pub first_proposal: Option<Vec<ssg::PlanStep>>,
}

/// The planner over one graph and adapter.
pub struct Planner<'p> {
    pub graph: &'p ssg::SkillGraph,
    pub vocabulary: &'p ssg::SceneVocabulary,
    pub adapter: &'p mut Adapter,
    pub method: Method,
    pub max_attempts: usize,
    /// The instruction the replans work toward.
    pub instruction: String,
    /// The simulator's structured observation for scene checks.
    pub world: Option<&'p SimWorld>,
    /// Attempts made through [`crate::executor::Replanner`], drained by the
    /// caller into the run log.
    pub log: Vec<Attempt>,
}

impl std::fmt::Debug for Planner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Planner")
            .field("method", &self.method)
            .finish_non_exhaustive()
    }
}

fn steps_text(steps: &[ssg::PlanStep]) -> String {
    steps
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(" ; ")
}

impl Planner<'_> {
    /// One planning round from `state` toward `goals`.
    ///
    /// `repair` allows action skills (recovery); `after` is the node that
    /// ran just before step 1 (for its edge check).
    pub fn plan(
        &mut self,
        state: &ssg::RobotState,
        goals: &[ssg::Goal],
        repair: bool,
        after: Option<&ssg::SkillId>,
        purpose: &str,
    ) -> Planned {
        let form = if self.method == Method::MomastageFull || self.adapter.info().wants_full_graph {
            GraphForm::Full
        } else {
            GraphForm::Topology
        };
        let mut rejected: Vec<RejectedProposal> = Vec::new();
        let mut out = Planned {
            plan: None,
            trace: Vec::new(),
            attempts: Vec::new(),
            first_proposal: None,
        };
        let opts = ssg::VerifyOptions {
            after: after.cloned(),
            ..ssg::VerifyOptions::default()
        }
        .collect_all();
        let instruction = self.instruction.clone();
        for _ in 0..self.max_attempts.max(1) {
            let request = prompt::plan_request(&PlanContext {
                graph: self.graph,
                vocabulary: Some(self.vocabulary),
                form,
                instruction: &instruction,
                goals,
                state,
                rejected: &rejected,
                repair,
                images: &[],
            });
            let mut attempt = Attempt {
                purpose: purpose.to_owned(),
                prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
                ..Attempt::default()
            };
            let call = match self.adapter.plan(&request) {
                Ok(c) => c,
                Err(e) => {
                    attempt.verdict = format!("adapter failed: {e:#}");
                    out.attempts.push(attempt);
                    break;
                }
            };
            attempt.latency_ms = call.latency.as_secs_f64() * 1e3;
            if let Some(u) = call.usage {
                attempt.prompt_tokens = Some(u.prompt_tokens);
                attempt.completion_tokens = Some(u.completion_tokens);
                attempt.reasoning_tokens = u.reasoning_tokens;
            }
            let proposal = match call.result {
                Ok(p) => p,
                Err(e) => {
                    attempt.verdict = format!("adapter error: {}", describe_error(&e));
                    out.attempts.push(attempt);
                    break;
                }
            };
            attempt.reply = proposal.reply.clone();
            let steps = match prompt::steps_from_wit(&proposal.steps) {
                Ok(s) => s,
                Err(e) => {
                    attempt.verdict = format!("rejected: malformed steps: {e:#}");
                    out.attempts.push(attempt);
                    continue;
                }
            };
            if out.first_proposal.is_none() {
                out.first_proposal = Some(steps.clone());
            }
            match self.graph.verify_with(state, &steps, &opts) {
                Ok(v) => {
                    attempt.verdict = format!("accepted: {}", steps_text(&steps));
                    out.attempts.push(attempt);
                    out.plan = Some(steps);
                    out.trace = v.trace;
                    break;
                }
                Err(rej) => {
                    attempt.verdict = format!("rejected: {rej}");
                    out.attempts.push(attempt);
                    rejected.push(RejectedProposal {
                        steps,
                        conflicts: rej.conflicts,
                    });
                }
            }
        }
        out
    }
}

impl crate::executor::Replanner for Planner<'_> {
    fn replan(
        &mut self,
        state: &ssg::RobotState,
        goals: &[ssg::Goal],
        after: Option<&ssg::SkillId>,
    ) -> Result<Vec<ssg::PlanStep>, String> {
        // The semantic vocabulary first, so recovered plans read like the
        // task; action skills join only when it has no plan.
        let mut last = None;
        for repair in [false, true] {
            let planned = self.plan(state, goals, repair, after, "replan");
            last = planned.attempts.last().map(|a| a.verdict.clone());
            self.log.extend(planned.attempts);
            if let Some(p) = planned.plan {
                return Ok(p);
            }
        }
        Err(last.unwrap_or_else(|| "no attempt was made".to_owned()))
    }

    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), String> {
        let question = format!(
            "Does the scene show what {} should have achieved ({})?",
            node.id, node.delta
        );
        let observation = self.world.map(SimWorld::observation_json);
        let request =
            prompt::check_request(&node.id, &question, expected, observation.as_deref(), &[]);
        let mut attempt = Attempt {
            purpose: "check".to_owned(),
            prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
            ..Attempt::default()
        };
        let result = match self.adapter.check(&request) {
            Err(e) => Err(format!("{e:#}")),
            Ok(call) => {
                attempt.latency_ms = call.latency.as_secs_f64() * 1e3;
                if let Some(u) = call.usage {
                    attempt.prompt_tokens = Some(u.prompt_tokens);
                    attempt.completion_tokens = Some(u.completion_tokens);
                    attempt.reasoning_tokens = u.reasoning_tokens;
                }
                call.result
                    .map(|v| (v.holds, v.explanation))
                    .map_err(|e| describe_error(&e))
            }
        };
        attempt.reply = match &result {
            Ok((h, e)) => format!("holds: {h}; {e}"),
            Err(e) => e.clone(),
        };
        attempt.verdict = match &result {
            Ok((true, _)) => "holds".to_owned(),
            Ok((false, _)) => "does not hold".to_owned(),
            Err(e) => format!("adapter error: {e}"),
        };
        self.log.push(attempt);
        result
    }
}
