//! The plan–verify–repair loop.
//!
//! Topology extraction → the adapter's `plan` → SSG verification → on a
//! conflict, a repair request carrying the structured errors, up to a
//! configured number of attempts. Every attempt is recorded: prompt,
//! reply, token usage, latency, verdict.

use std::time::Instant;

use momastage_ssg as ssg;
use serde::Serialize;

use crate::db::Attempt;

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

/// Which form of the graph a request carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraphForm {
    Topology,
    Full,
}

/// A planning request, independent of any adapter.
#[derive(Debug, Clone, Serialize)]
pub struct PlanQuery<'a> {
    pub instruction: &'a str,
    pub form: GraphForm,
    /// The nodes the plan may use.
    pub vocabulary: Vec<&'a ssg::SkillNode>,
    pub edges: Vec<(ssg::SkillId, ssg::SkillId)>,
    /// The serialised graph for the prompt.
    pub graph_text: String,
    pub state: &'a ssg::RobotState,
    pub goals: &'a [ssg::Goal],
    /// Earlier rejected proposals of this round with their conflicts.
    pub rejected: Vec<(Vec<ssg::PlanStep>, Vec<ssg::Conflict>)>,
}

/// What a back end answered.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PlanAnswer {
    pub steps: Vec<ssg::PlanStep>,
    pub prompt: String,
    pub reply: String,
    pub prompt_tokens: Option<u32>,
    pub completion_tokens: Option<u32>,
    pub reasoning_tokens: Option<u32>,
}

/// A model back end: in practice a VLM adapter component.
pub trait PlanBackend {
    /// Propose a plan.
    ///
    /// # Errors
    /// The adapter's error, as a message (recorded as the attempt's verdict).
    fn plan(&mut self, query: &PlanQuery<'_>) -> Result<PlanAnswer, String>;

    /// A semantic scene check of `node`'s expected outcome.
    ///
    /// # Errors
    /// The adapter's error, as a message.
    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), String>;

    /// Whether the back end wants the full graph (a symbolic planner).
    fn wants_full_graph(&self) -> bool {
        false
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
    /// Why the topology fell back to the whole graph, when it did.
    pub fallback: Option<String>,
}

/// The planner over one graph and back end.
pub struct Planner<'p> {
    pub graph: &'p ssg::SkillGraph,
    pub vocabulary: &'p ssg::SceneVocabulary,
    pub backend: &'p mut dyn PlanBackend,
    pub method: Method,
    pub max_attempts: usize,
    /// Attempts made by [`crate::executor::Replanner`] calls, drained by
    /// the caller into the run log.
    pub log: Vec<Attempt>,
    /// The instruction the replans work toward.
    pub instruction: String,
}

impl std::fmt::Debug for Planner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Planner")
            .field("method", &self.method)
            .finish_non_exhaustive()
    }
}

fn steps_text(steps: &[ssg::PlanStep]) -> String {
    steps.iter().map(ToString::to_string).collect::<Vec<_>>().join(" ; ")
}

impl Planner<'_> {
    /// One planning round from `state` toward `goals`.
    ///
    /// `actions` allows action skills (repair and recovery); `after` is
    /// the node that ran just before (for the edge check of step 1).
    pub fn plan(
        &mut self,
        instruction: &str,
        state: &ssg::RobotState,
        goals: &[ssg::Goal],
        actions: bool,
        after: Option<&ssg::SkillId>,
        purpose: &str,
    ) -> Planned {
        let full = self.method == Method::MomastageFull || self.backend.wants_full_graph();
        let (vocabulary, edges, graph_text, fallback) = if full {
            let nodes: Vec<&ssg::SkillNode> = self
                .graph
                .nodes()
                .iter()
                .filter(|n| actions || n.kind == ssg::SkillKind::Semantic)
                .collect();
            let edges = self
                .graph
                .edges()
                .filter(|(a, b, _)| {
                    nodes.iter().any(|n| &n.id == *a) && nodes.iter().any(|n| &n.id == *b)
                })
                .map(|(a, b, _)| (a.clone(), b.clone()))
                .collect();
            (nodes, edges, self.graph.render_full(), None)
        } else {
            let topo = self
                .graph
                .extract_topology(instruction, self.vocabulary, state.region.as_ref());
            let mut nodes: Vec<&ssg::SkillNode> = topo
                .nodes
                .iter()
                .filter_map(|id| self.graph.node(id.as_str()))
                .collect();
            if actions {
                nodes.extend(
                    self.graph
                        .nodes()
                        .iter()
                        .filter(|n| n.kind == ssg::SkillKind::Action),
                );
            }
            let edges = topo
                .edges
                .iter()
                .map(|e| (e.from.clone(), e.to.clone()))
                .collect();
            let text = self.graph.render_topology(&topo);
            (nodes, edges, text, topo.fallback.clone())
        };
        let mut query = PlanQuery {
            instruction,
            form: if full { GraphForm::Full } else { GraphForm::Topology },
            vocabulary,
            edges,
            graph_text,
            state,
            goals,
            rejected: Vec::new(),
        };
        let mut out = Planned {
            plan: None,
            trace: Vec::new(),
            attempts: Vec::new(),
            first_proposal: None,
            fallback,
        };
        let opts = ssg::VerifyOptions {
            after: after.cloned(),
            ..ssg::VerifyOptions::default()
        }
        .collect_all();
        for _ in 0..self.max_attempts.max(1) {
            let t0 = Instant::now();
            let answer = self.backend.plan(&query);
            let latency_ms = t0.elapsed().as_secs_f64() * 1e3;
            let mut attempt = Attempt {
                purpose: purpose.to_owned(),
                latency_ms,
                ..Attempt::default()
            };
            match answer {
                Err(e) => {
                    attempt.verdict = format!("adapter error: {e}");
                    out.attempts.push(attempt);
                    // An adapter error is not a conflict to repair; stop.
                    break;
                }
                Ok(a) => {
                    attempt.prompt = a.prompt;
                    attempt.reply = a.reply;
                    attempt.prompt_tokens = a.prompt_tokens;
                    attempt.completion_tokens = a.completion_tokens;
                    attempt.reasoning_tokens = a.reasoning_tokens;
                    if out.first_proposal.is_none() {
                        out.first_proposal = Some(a.steps.clone());
                    }
                    // Action skills outside the allowed vocabulary are
                    // caught by verification like any other step.
                    match self.graph.verify_with(state, &a.steps, &opts) {
                        Ok(v) => {
                            attempt.verdict = format!("accepted: {}", steps_text(&a.steps));
                            out.attempts.push(attempt);
                            out.plan = Some(a.steps);
                            out.trace = v.trace;
                            break;
                        }
                        Err(rej) => {
                            attempt.verdict = format!("rejected: {rej}");
                            out.attempts.push(attempt);
                            query.rejected.push((a.steps, rej.conflicts.clone()));
                        }
                    }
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
        let instruction = self.instruction.clone();
        let planned = self.plan(&instruction, state, goals, true, after, "replan");
        let last = planned.attempts.last().map(|a| a.verdict.clone());
        self.log.extend(planned.attempts);
        planned
            .plan
            .ok_or_else(|| last.unwrap_or_else(|| "no attempt was made".to_owned()))
    }

    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), String> {
        let t0 = Instant::now();
        let r = self.backend.check(node, expected);
        self.log.push(Attempt {
            purpose: "check".to_owned(),
            prompt: format!("does the scene show the outcome of {}?", node.id),
            reply: match &r {
                Ok((h, e)) => format!("{h}: {e}"),
                Err(e) => e.clone(),
            },
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            verdict: match &r {
                Ok((true, _)) => "holds".to_owned(),
                Ok((false, _)) => "does not hold".to_owned(),
                Err(e) => format!("adapter error: {e}"),
            },
            ..Attempt::default()
        });
        r
    }
}
