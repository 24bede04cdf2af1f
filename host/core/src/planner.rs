//! The plan–verify–repair loop.
//!
//! Topology extraction → the adapter's `plan` → SSG verification → on a
//! conflict, a repair request carrying the structured errors, up to a
//! configured number of attempts. Every attempt is recorded: prompt,
//! reply, token usage, latency, verdict.

use momastage_ssg as ssg;
use serde::Serialize;

use crate::observe::SceneObserver;
use crate::prompt::{self, PlanContext, RejectedProposal};
use momastage_runtime::adapter::contract::{
    CheckRequest, GraphForm, PlanRequest, Proposal, Verdict,
};
use momastage_runtime::adapter::{Adapter, AdapterInfo, Call};

/// The planning strategies, for the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Task-relevant topology only, SSG verification, repair from the
    /// structured errors; closed-loop execution.
    Momastage,
    /// The full SSG (every node's P and Δ) exposed, verify, repair.
    MomastageFull,
    /// A flat skill list, one proposal, no verification; open loop.
    VlmDirect,
    /// One fragment per subgoal, each planned and checked from the initial
    /// state on its own, concatenated without cumulative state checks;
    /// open loop.
    Deco,
    /// A scene-graph description of regions and objects, iterative
    /// replanning from a scene-graph simulator's feedback (which knows
    /// locations, not the embodiment); open loop.
    Sayplan,
    /// The task's ground-truth sequence.
    Gt,
}

impl Method {
    /// Every method, in the order the evaluation reports them.
    pub const ALL: [Method; 6] = [
        Method::Momastage,
        Method::MomastageFull,
        Method::VlmDirect,
        Method::Deco,
        Method::Sayplan,
        Method::Gt,
    ];

    /// The method's name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Momastage => "momastage",
            Method::MomastageFull => "momastage-full",
            Method::VlmDirect => "vlm-direct",
            Method::Deco => "deco",
            Method::Sayplan => "sayplan",
            Method::Gt => "gt",
        }
    }

    /// Whether the method's plans pass SSG verification before they run
    /// and its runs recover from deviations. The others run open loop.
    #[must_use]
    pub fn closed_loop(self) -> bool {
        matches!(self, Method::Momastage | Method::MomastageFull | Method::Gt)
    }

    fn form(self) -> GraphForm {
        match self {
            Method::Momastage | Method::Deco | Method::Gt => GraphForm::Topology,
            Method::MomastageFull => GraphForm::Full,
            Method::VlmDirect | Method::Sayplan => GraphForm::Flat,
        }
    }
}

/// What the planner asks: a model behind an adapter.
pub trait Model {
    fn info(&self) -> &AdapterInfo;
    /// # Errors
    /// As [`Adapter::plan`].
    fn plan(&mut self, request: &PlanRequest) -> anyhow::Result<Call<Proposal>>;
    /// # Errors
    /// As [`Adapter::check`].
    fn check(&mut self, request: &CheckRequest) -> anyhow::Result<Call<Verdict>>;
    /// Restart on `plugin`, a new version of this model's component;
    /// `false` when `plugin` is another model's (left alone).
    ///
    /// # Errors
    /// As [`Adapter::replace`]: the old version keeps serving.
    fn replace(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> anyhow::Result<bool> {
        let _ = plugin;
        Ok(false)
    }
}

impl Model for Adapter {
    fn info(&self) -> &AdapterInfo {
        Adapter::info(self)
    }
    fn plan(&mut self, request: &PlanRequest) -> anyhow::Result<Call<Proposal>> {
        Adapter::plan(self, request)
    }
    fn check(&mut self, request: &CheckRequest) -> anyhow::Result<Call<Verdict>> {
        Adapter::check(self, request)
    }
    fn replace(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> anyhow::Result<bool> {
        Adapter::replace(self, plugin)
    }
}

/// One call to the model — a plan, repair, replan or scene check — as
/// the run log records it.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Attempt {
    /// `plan`, `repair`, `replan` or `check`.
    pub purpose: String,
    pub prompt: String,
    pub reply: String,
    pub prompt_tokens: Option<u32>,
    pub completion_tokens: Option<u32>,
    pub reasoning_tokens: Option<u32>,
    pub latency_ms: f64,
    /// `accepted`, or the verification error / adapter error.
    pub verdict: String,
}

/// The outcome of a planning round.
#[derive(Debug, Clone, Serialize)]
pub struct Planned {
    /// The plan, or `None` when every attempt was rejected.
    pub plan: Option<Vec<ssg::PlanStep>>,
    /// Whether the plan passed SSG verification from the state it will
    /// run from (always, for the closed-loop methods).
    pub verified: bool,
    /// `c_0 … c_n` of a verified plan (empty otherwise).
    pub trace: Vec<ssg::RobotState>,
    pub attempts: Vec<Attempt>,
    /// The first proposal (for planning-validity metrics).
    pub first_proposal: Option<Vec<ssg::PlanStep>>,
}

impl Planned {
    fn none() -> Planned {
        Planned {
            plan: None,
            verified: false,
            trace: Vec::new(),
            attempts: Vec::new(),
            first_proposal: None,
        }
    }
}

/// The planner over one graph and adapter.
pub struct Planner<'p> {
    pub graph: std::sync::Arc<ssg::SkillGraph>,
    pub vocabulary: &'p ssg::SceneVocabulary,
    pub adapter: &'p mut dyn Model,
    pub method: Method,
    pub max_attempts: usize,
    /// The instruction the replans work toward.
    pub instruction: String,
    /// The task's ground-truth sequence (for [`Method::Gt`]).
    pub ground_truth: Option<Vec<ssg::PlanStep>>,
    /// The simulator's structured observation for scene checks.
    pub world: Option<&'p dyn SceneObserver>,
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

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Method, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.as_str()).collect();
                format!("unknown method {s:?} (methods: {})", names.join(", "))
            })
    }
}

/// "replace steps 1–k with …": the new opening leads to step k + 1.
fn replace_text(k: usize, list: &str) -> String {
    if k == 1 {
        format!("replace step 1 with {list}")
    } else {
        format!("replace steps 1-{k} with {list}")
    }
}

fn steps_text(steps: &[ssg::PlanStep]) -> String {
    steps
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(" ; ")
}

/// What a proposal is checked against within a round.
#[derive(Debug, Clone, Copy)]
enum Judge<'o> {
    /// SSG verification with these options: conflicts are repaired.
    Ssg(&'o ssg::VerifyOptions),
    /// The scene-graph simulator: its findings are fed back.
    SceneGraph,
    /// Nothing: the first well-formed proposal is taken.
    Nothing,
}

/// One round's request inputs.
struct Round<'a> {
    form: GraphForm,
    instruction: &'a str,
    goals: &'a [ssg::Goal],
    state: &'a ssg::RobotState,
    repair: bool,
    scene_graph: Option<&'a str>,
    purpose: &'a str,
    attempts: usize,
}

impl Planner<'_> {
    fn form(&self, method: Method) -> GraphForm {
        if self.adapter.info().wants_full_graph {
            // A symbolic planner cannot plan without P and Δ.
            GraphForm::Full
        } else {
            method.form()
        }
    }

    /// The task plan of the configured method from `state` toward `goals`.
    pub fn plan_task(&mut self, state: &ssg::RobotState, goals: &[ssg::Goal]) -> Planned {
        match self.method {
            Method::Momastage | Method::MomastageFull => {
                self.plan(state, goals, false, None, "plan")
            }
            Method::Gt => self.ground_truth(state),
            Method::VlmDirect => {
                let instruction = self.instruction.clone();
                let round = Round {
                    form: self.form(Method::VlmDirect),
                    instruction: &instruction,
                    goals,
                    state,
                    repair: false,
                    scene_graph: None,
                    purpose: "plan",
                    attempts: 1,
                };
                let out = self.round(&round, Judge::Nothing);
                self.finish_unverified(state, out)
            }
            Method::Sayplan => {
                let instruction = self.instruction.clone();
                let scene_graph = crate::strategies::scene_graph_text(self.vocabulary, state);
                let round = Round {
                    form: self.form(Method::Sayplan),
                    instruction: &instruction,
                    goals,
                    state,
                    repair: false,
                    scene_graph: Some(&scene_graph),
                    purpose: "plan",
                    attempts: self.max_attempts,
                };
                let out = self.round(&round, Judge::SceneGraph);
                self.finish_unverified(state, out)
            }
            Method::Deco => self.deco(state, goals),
        }
    }

    fn ground_truth(&self, state: &ssg::RobotState) -> Planned {
        let mut out = Planned::none();
        let Some(gt) = &self.ground_truth else {
            out.attempts.push(Attempt {
                purpose: "plan".into(),
                verdict: "the gt method needs a task with a ground truth".into(),
                ..Attempt::default()
            });
            return out;
        };
        let verdict = match self.graph.verify(state, gt) {
            Ok(v) => {
                out.plan = Some(gt.clone());
                out.verified = true;
                out.trace = v.trace;
                "accepted: the task's ground truth".to_owned()
            }
            Err(r) => format!("rejected: {r}"),
        };
        out.first_proposal = Some(gt.clone());
        out.attempts.push(Attempt {
            purpose: "plan".into(),
            verdict,
            ..Attempt::default()
        });
        out
    }

    /// One fragment per subgoal, each checked from the initial state on
    /// its own; the concatenation is not checked.
    fn deco(&mut self, state: &ssg::RobotState, goals: &[ssg::Goal]) -> Planned {
        let mut out = Planned::none();
        let mut plan = Vec::new();
        let opts = ssg::VerifyOptions::default().collect_all();
        let instruction = self.instruction.clone();
        for (text, sub) in crate::strategies::subgoals(&instruction, goals) {
            let round = Round {
                form: self.form(Method::Deco),
                instruction: &text,
                goals: &sub,
                state,
                repair: false,
                scene_graph: None,
                purpose: "plan fragment",
                attempts: self.max_attempts,
            };
            let fragment = self.round(&round, Judge::Ssg(&opts));
            out.attempts.extend(fragment.attempts);
            if out.first_proposal.is_none() {
                out.first_proposal = fragment.first_proposal;
            }
            match fragment.plan {
                Some(p) => plan.extend(p),
                None => return out,
            }
        }
        out.plan = Some(plan);
        self.finish_unverified(state, out)
    }

    /// Verify an open-loop method's plan for the record: the verdict goes
    /// into the last attempt, the plan runs either way.
    fn finish_unverified(&self, state: &ssg::RobotState, mut out: Planned) -> Planned {
        out.verified = false;
        out.trace = Vec::new();
        if let Some(plan) = &out.plan {
            let note = match self.graph.verify(state, plan) {
                Ok(v) => {
                    out.trace = v.trace;
                    "the SSG would accept it".to_owned()
                }
                Err(r) => format!("the SSG would reject it: {r}"),
            };
            if let Some(a) = out.attempts.last_mut() {
                a.verdict = format!("{}; the plan runs unverified: {note}", a.verdict);
            }
        }
        out
    }

    /// Propose, judge, feed back, up to the round's attempts.
    fn round(&mut self, r: &Round<'_>, judge: Judge<'_>) -> Planned {
        let mut rejected: Vec<RejectedProposal> = Vec::new();
        let mut out = Planned::none();
        for _ in 0..r.attempts.max(1) {
            let request = self.round_request(r, &rejected);
            let mut attempt = Attempt {
                purpose: r.purpose.to_owned(),
                prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
                ..Attempt::default()
            };
            let Some(proposal) = self.propose(&request, &mut attempt) else {
                out.attempts.push(attempt);
                break;
            };
            attempt.reply = proposal.reply.clone();
            let steps = match prompt::proposed_steps(&proposal.steps) {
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
            let conflicts = self.judge(r, judge, &steps, &mut attempt, &mut out);
            if conflicts.is_empty() {
                attempt.verdict = format!("accepted: {}", steps_text(&steps));
                out.attempts.push(attempt);
                out.plan = Some(steps);
                break;
            }
            let suggestion = match judge {
                Judge::Ssg(opts) => self.suggest(r, opts, &steps, &conflicts),
                _ => None,
            };
            out.attempts.push(attempt);
            rejected.push(RejectedProposal {
                steps,
                conflicts,
                suggestion,
            });
        }
        out
    }

    fn round_request(&self, r: &Round<'_>, rejected: &[RejectedProposal]) -> PlanRequest {
        prompt::plan_request(&PlanContext {
            graph: &self.graph,
            vocabulary: Some(self.vocabulary),
            form: r.form,
            instruction: r.instruction,
            goals: r.goals,
            state: r.state,
            rejected,
            repair: r.repair,
            images: &[],
            scene_graph: r.scene_graph,
        })
    }

    /// The adapter's proposal, with its latency and usage in `attempt`;
    /// `None`, with the verdict set, when the adapter failed or erred.
    fn propose(&mut self, request: &PlanRequest, attempt: &mut Attempt) -> Option<Proposal> {
        let call = match self.adapter.plan(request) {
            Ok(c) => c,
            Err(e) => {
                attempt.verdict = format!("adapter failed: {e:#}");
                return None;
            }
        };
        attempt.latency_ms = call.latency.as_secs_f64() * 1e3;
        if let Some(u) = call.usage {
            attempt.prompt_tokens = Some(u.prompt_tokens);
            attempt.completion_tokens = Some(u.completion_tokens);
            attempt.reasoning_tokens = u.reasoning_tokens;
        }
        match call.result {
            Ok(p) => Some(p),
            Err(e) => {
                attempt.verdict = format!("adapter error: {}", e);
                None
            }
        }
    }

    /// The proposal's conflicts under `judge`, with the rejection in
    /// `attempt`; a plan the SSG accepts leaves its trace in `out`.
    fn judge(
        &self,
        r: &Round<'_>,
        judge: Judge<'_>,
        steps: &[ssg::PlanStep],
        attempt: &mut Attempt,
        out: &mut Planned,
    ) -> Vec<ssg::Conflict> {
        match judge {
            Judge::Ssg(opts) => match self.graph.verify_with(r.state, steps, opts) {
                Ok(v) => {
                    out.trace = v.trace;
                    out.verified = true;
                    Vec::new()
                }
                Err(rej) => {
                    attempt.verdict = format!("rejected: {rej}");
                    rej.conflicts
                }
            },
            Judge::SceneGraph => {
                let found = crate::strategies::simulate_on_scene_graph(&self.graph, r.state, steps);
                if !found.is_empty() {
                    let text: Vec<&str> = found.iter().map(|c| c.message.as_str()).collect();
                    attempt.verdict =
                        format!("rejected by the scene-graph simulator: {}", text.join("; "));
                }
                found
            }
            Judge::Nothing => Vec::new(),
        }
    }

    /// A repair hint from the SSG search for the first conflict, at step
    /// k: the shorter of a bridge inserted before step k (from the state
    /// the plan reached there) and a new opening that replaces steps
    /// 1..k-1 (from the start). Bounded small: it only helps the model.
    fn suggest(
        &self,
        r: &Round<'_>,
        opts: &ssg::VerifyOptions,
        steps: &[ssg::PlanStep],
        conflicts: &[ssg::Conflict],
    ) -> Option<String> {
        let first = conflicts.iter().map(|c| c.step).min()?;
        let k = usize::try_from(first).ok()?.checked_sub(1)?;
        let target = steps.get(k)?;
        self.graph.node(target.node.as_str())?;
        let bridge = |from: &ssg::RobotState, after: Option<ssg::SkillId>| {
            let search = ssg::SearchOptions {
                max_depth: 6,
                max_expansions: 5_000,
                actions: r.repair,
                after,
                ..ssg::SearchOptions::default()
            };
            self.graph
                .bridge(from, target, &search)
                .ok()
                .map(|p| p.0)
                .filter(|p| !p.is_empty())
        };
        let from_start = bridge(r.state, opts.after.clone());
        let inserted = if k == 0 {
            None
        } else {
            let prefix = ssg::VerifyOptions {
                after: opts.after.clone(),
                ..ssg::VerifyOptions::default()
            }
            .without_trace();
            self.graph
                .verify_with(r.state, &steps[..k], &prefix)
                .ok()
                .and_then(|v| bridge(&v.final_state, Some(steps[k - 1].node.clone())))
        };
        let list = |p: &[ssg::PlanStep]| steps_text(p).replace(" ; ", ", ");
        match (inserted, from_start) {
            (Some(i), Some(s)) if s.len() < i.len() => Some(replace_text(k, &list(&s))),
            (Some(i), _) => Some(format!("insert {} before step {}", list(&i), k + 1)),
            (None, Some(s)) if k > 0 => Some(replace_text(k, &list(&s))),
            (None, Some(s)) => Some(format!("insert {} before step 1", list(&s))),
            (None, None) => None,
        }
    }

    /// One verified planning round (the `momastage` loop) from `state`
    /// toward `goals`.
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
        let method = if self.method == Method::MomastageFull {
            Method::MomastageFull
        } else {
            Method::Momastage
        };
        let opts = ssg::VerifyOptions {
            after: after.cloned(),
            ..ssg::VerifyOptions::default()
        }
        .collect_all();
        let instruction = self.instruction.clone();
        let round = Round {
            form: self.form(method),
            instruction: &instruction,
            goals,
            state,
            repair,
            scene_graph: None,
            purpose,
            attempts: self.max_attempts,
        };
        self.round(&round, Judge::Ssg(&opts))
    }
}

impl crate::executor::Replanner for Planner<'_> {
    fn set_graph(&mut self, graph: std::sync::Arc<ssg::SkillGraph>) {
        self.graph = graph;
    }

    fn set_adapter(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> Result<bool, String> {
        self.adapter
            .replace(plugin)
            .map_err(|e| momastage_runtime::error_chain(&e))
    }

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
        let observation = self.world.and_then(SceneObserver::observation);
        // The simulated cameras' frames (adapters that take no images
        // drop them).
        let images = self.world.map(SceneObserver::frames).unwrap_or_default();
        let request = prompt::check_request(
            &node.id,
            &question,
            expected,
            observation.as_deref(),
            &images,
        );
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
                    .map_err(|e| e.to_string())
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

#[cfg(test)]
mod tests;
