//! The plan–verify–repair loop.
//!
//! Topology extraction → the adapter's `plan` → SSG verification → on a
//! conflict, a repair request carrying the structured errors, up to a
//! configured number of attempts. Every attempt is recorded: prompt,
//! reply, token usage, latency, verdict.

use momastage_ssg as ssg;
use serde::Serialize;

use crate::db::Recorder;
use crate::events::Unrecorded;
use crate::executor::AskError;
use crate::observe::SceneObserver;
use crate::prompt::{self, PlanContext, PromptProfile, RejectedProposal};
use momastage_runtime::adapter::contract::{
    AdapterError, CheckRequest, DecomposeRequest, Decomposition, GraphForm, PlanRequest, Proposal,
    Verdict,
};
use momastage_runtime::adapter::{Adapter, AdapterInfo, Call};

/// The planning strategies, for the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The paper's method: the task-relevant topology only, SSG
    /// verification, repair from the structured errors; closed-loop
    /// execution.
    Momastage,
    /// `momastage` with a symbolic bridge: before asking the model to
    /// repair a rejected plan, the host tries the SSG search's bridge and
    /// accepts a bridged plan that verifies, with no model call.
    MomastageBridge,
    /// The full SSG (every node's P and Δ) exposed, verify, repair
    /// (MoMaStage* of the paper's ablation).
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
    /// The task's ground-truth sequence, open loop: the paper's
    /// human-authored reference, which stops at its first deviation.
    Gt,
    /// The ground-truth sequence in the closed loop, replanning with the
    /// `momastage` planner after a deviation.
    GtClosed,
}

impl Method {
    /// Every method, in the order the evaluation reports them.
    pub const ALL: [Method; 8] = [
        Method::Momastage,
        Method::MomastageBridge,
        Method::MomastageFull,
        Method::VlmDirect,
        Method::Deco,
        Method::Sayplan,
        Method::Gt,
        Method::GtClosed,
    ];

    /// The method's name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Momastage => "momastage",
            Method::MomastageBridge => "momastage-bridge",
            Method::MomastageFull => "momastage-full",
            Method::VlmDirect => "vlm-direct",
            Method::Deco => "deco",
            Method::Sayplan => "sayplan",
            Method::Gt => "gt",
            Method::GtClosed => "gt-closed",
        }
    }

    /// Whether the method's plans pass SSG verification before they run
    /// and its runs recover from deviations. The others run open loop.
    #[must_use]
    pub fn closed_loop(self) -> bool {
        matches!(
            self,
            Method::Momastage | Method::MomastageBridge | Method::MomastageFull | Method::GtClosed
        )
    }

    /// The skill representation the method's prompts carry.
    #[must_use]
    pub fn form(self) -> GraphForm {
        match self {
            Method::Momastage
            | Method::MomastageBridge
            | Method::Deco
            | Method::Gt
            | Method::GtClosed => GraphForm::Topology,
            Method::MomastageFull => GraphForm::Full,
            Method::VlmDirect | Method::Sayplan => GraphForm::Flat,
        }
    }

    /// The verified method the closed loop replans with.
    fn replanning(self) -> Method {
        match self {
            Method::MomastageFull | Method::MomastageBridge => self,
            _ => Method::Momastage,
        }
    }
}

/// What the planner asks: a model behind an adapter.
pub trait Model {
    fn info(&self) -> &AdapterInfo;
    /// # Errors
    /// As [`Adapter::plan`].
    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>>;
    /// # Errors
    /// As [`Adapter::check`].
    fn check(&mut self, request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>>;
    /// Restart on `plugin`, a new version of this model's component;
    /// `false` when `plugin` is another model's (left alone).
    ///
    /// # Errors
    /// As [`Adapter::replace`]: the old version keeps serving.
    fn replace(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> momastage_runtime::Result<bool> {
        let _ = plugin;
        Ok(false)
    }
    /// Whether the model can decompose an instruction into subgoals (an
    /// adapter of contract 0.2 or later).
    fn can_decompose(&self) -> bool {
        false
    }
    /// # Errors
    /// As [`Adapter::decompose`].
    fn decompose(
        &mut self,
        request: &DecomposeRequest,
    ) -> momastage_runtime::Result<Call<Decomposition>> {
        let _ = request;
        Err(momastage_runtime::Error::Config(
            "this model does not decompose instructions".into(),
        ))
    }
}

impl Model for Adapter {
    fn info(&self) -> &AdapterInfo {
        Adapter::info(self)
    }
    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        Adapter::plan(self, request)
    }
    fn check(&mut self, request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        Adapter::check(self, request)
    }
    fn replace(
        &mut self,
        plugin: &momastage_runtime::plugin::LoadedPlugin,
    ) -> momastage_runtime::Result<bool> {
        Adapter::replace(self, plugin)
    }
    fn can_decompose(&self) -> bool {
        Adapter::can_decompose(self)
    }
    fn decompose(
        &mut self,
        request: &DecomposeRequest,
    ) -> momastage_runtime::Result<Call<Decomposition>> {
        Adapter::decompose(self, request)
    }
}

pub use crate::events::Attempt;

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
    /// The run log could not take an attempt: the round stopped there and
    /// its plan, if any, is withheld.
    pub unrecorded: Option<Unrecorded>,
    /// Attempts already in the run log (the first `recorded`), and the
    /// run log's number of the last one.
    #[serde(skip)]
    recorded: usize,
    #[serde(skip)]
    last_seq: Option<i64>,
}

impl Planned {
    fn none() -> Planned {
        Planned {
            plan: None,
            verified: false,
            trace: Vec::new(),
            attempts: Vec::new(),
            first_proposal: None,
            unrecorded: None,
            recorded: 0,
            last_seq: None,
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
    /// What the prompts carry beyond the method's representation.
    pub profile: PromptProfile,
    /// The robot whose head camera frame goes with planning requests, for
    /// adapters that take images.
    pub robot: Option<&'p dyn momastage_runtime::caps::Robot>,
    /// The first wait after a transient adapter failure (it doubles with
    /// each failure in a row, up to ten times this).
    pub backoff: std::time::Duration,
    /// The run log every attempt is committed to before its result is
    /// used (none: attempts are only returned).
    pub record: Option<Recorder<'p>>,
    /// Every attempt made through [`crate::executor::Replanner`] (replans,
    /// scene checks), in order, for the run's report.
    pub history: Vec<Attempt>,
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

/// Why a call gave no proposal, and what the round does next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NoProposal {
    /// A transient failure (a trap, a timeout, the network, 429, 5xx):
    /// back off, then the next attempt; `Retry-After` when given.
    Retry(Option<std::time::Duration>),
    /// A reply that was no plan: the next attempt at once.
    Again,
    /// The adapter cannot plan this at all: the round ends.
    Stop,
}

/// A call's latency, usage, logs and HTTP exchanges, into `attempt`.
fn record_call<T>(attempt: &mut Attempt, call: &Call<T>) {
    attempt.latency_ms = call.latency.as_secs_f64() * 1e3;
    if let Some(u) = call.usage {
        attempt.prompt_tokens = Some(u.prompt_tokens);
        attempt.completion_tokens = Some(u.completion_tokens);
        attempt.reasoning_tokens = u.reasoning_tokens;
    }
    attempt.logs = call
        .logs
        .iter()
        .map(|l| format!("{}: {}", l.level, l.message))
        .collect();
    attempt.http = call.http.iter().map(ToString::to_string).collect();
}

/// A repair the SSG search found for a rejected plan's first conflict.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Fix {
    /// Insert `steps` before step `at + 1`.
    Insert {
        at: usize,
        steps: Vec<ssg::PlanStep>,
    },
    /// Replace steps 1..=`upto` with `steps`.
    Replace {
        upto: usize,
        steps: Vec<ssg::PlanStep>,
    },
}

impl Fix {
    /// The fix in words, e.g. "insert navigate-to-pantry before step 2".
    fn text(&self) -> String {
        let list = |p: &[ssg::PlanStep]| steps_text(p).replace(" ; ", ", ");
        match self {
            Fix::Insert { at, steps } => format!("insert {} before step {}", list(steps), at + 1),
            Fix::Replace { upto, steps } => replace_text(*upto, &list(steps)),
        }
    }

    /// The plan with the fix applied.
    fn apply(&self, plan: &[ssg::PlanStep]) -> Vec<ssg::PlanStep> {
        match self {
            Fix::Insert { at, steps } => {
                let at = (*at).min(plan.len());
                let mut out = plan[..at].to_vec();
                out.extend(steps.iter().cloned());
                out.extend(plan[at..].iter().cloned());
                out
            }
            Fix::Replace { upto, steps } => {
                let upto = (*upto).min(plan.len());
                let mut out = steps.clone();
                out.extend(plan[upto..].iter().cloned());
                out
            }
        }
    }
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
    /// Commit `out`'s attempts not yet in the run log. When one cannot be
    /// written the round must stop: the plan is withheld and `false`
    /// returned.
    fn flush(&self, out: &mut Planned) -> bool {
        if out.unrecorded.is_some() {
            return false;
        }
        if let Some(rec) = &self.record {
            while let Some(a) = out.attempts.get(out.recorded) {
                match rec.attempt(a) {
                    Ok(seq) => {
                        out.last_seq = Some(seq);
                        out.recorded += 1;
                    }
                    Err(e) => {
                        out.unrecorded = Some(e);
                        out.plan = None;
                        out.verified = false;
                        return false;
                    }
                }
            }
        }
        out.recorded = out.attempts.len();
        true
    }

    /// Whether the adapter is an oracle (a symbolic planner that reads the
    /// full SSG).
    fn oracle(&self) -> bool {
        self.adapter.info().wants_full_graph
    }

    /// The visual observation of a planning request: the head camera's
    /// frame (else the first camera's), when the adapter takes images.
    fn observation(&self) -> Vec<momastage_runtime::caps::Image> {
        let Some(robot) = self.robot.filter(|_| self.adapter.info().accepts_images) else {
            return Vec::new();
        };
        let cameras = robot.cameras();
        let camera = cameras
            .iter()
            .find(|c| c.as_str() == "head")
            .or_else(|| cameras.first());
        match camera.map(|c| robot.capture(c)) {
            Some(Ok(frame)) => vec![frame],
            Some(Err(e)) => {
                tracing::warn!(error = %e, "no camera frame for the planning request");
                Vec::new()
            }
            None => Vec::new(),
        }
    }

    /// The task plan of the configured method from `state` toward `goals`.
    pub fn plan_task(&mut self, state: &ssg::RobotState, goals: &[ssg::Goal]) -> Planned {
        match self.method {
            Method::Momastage | Method::MomastageBridge | Method::MomastageFull => {
                self.plan(state, goals, false, None, "plan")
            }
            Method::Gt | Method::GtClosed => self.ground_truth(state),
            Method::VlmDirect => {
                let instruction = self.instruction.clone();
                let round = Round {
                    form: Method::VlmDirect.form(),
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
                    form: Method::Sayplan.form(),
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
            self.flush(&mut out);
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
        self.flush(&mut out);
        out
    }

    /// DeCo*: the model decomposes the instruction into subgoals; one
    /// fragment per subgoal, each checked from the initial state on its
    /// own; the concatenation is not checked.
    fn deco(&mut self, state: &ssg::RobotState, goals: &[ssg::Goal]) -> Planned {
        let mut out = Planned::none();
        let mut plan = Vec::new();
        let opts = ssg::VerifyOptions::default().collect_all();
        let instruction = self.instruction.clone();
        let subgoals = self.decomposition(goals, &mut out);
        if !self.flush(&mut out) {
            return out;
        }
        for (text, sub) in
            crate::strategies::deco_fragments(subgoals.as_deref(), &instruction, goals)
        {
            let round = Round {
                form: Method::Deco.form(),
                instruction: &text,
                goals: &sub,
                state,
                repair: false,
                scene_graph: None,
                purpose: "plan fragment",
                attempts: self.max_attempts,
            };
            let fragment = self.round(&round, Judge::Ssg(&opts));
            // The fragment's round committed its attempts.
            out.attempts.extend(fragment.attempts);
            out.recorded = out.attempts.len();
            out.last_seq = fragment.last_seq.or(out.last_seq);
            if out.first_proposal.is_none() {
                out.first_proposal = fragment.first_proposal;
            }
            if fragment.unrecorded.is_some() {
                out.unrecorded = fragment.unrecorded;
                return out;
            }
            match fragment.plan {
                Some(p) => plan.extend(p),
                None => return out,
            }
        }
        out.plan = Some(plan);
        self.finish_unverified(state, out)
    }

    /// The model's subgoals for DeCo*, with the call recorded in `out` as
    /// a `decompose` attempt. A call that fails gives one fragment, the
    /// whole instruction; an adapter that cannot decompose (contract 0.1)
    /// gives `None`, and the task's goals split the instruction instead —
    /// not the paper's DeCo*, and the attempt says so.
    fn decomposition(&mut self, goals: &[ssg::Goal], out: &mut Planned) -> Option<Vec<String>> {
        if !self.adapter.can_decompose() {
            out.attempts.push(Attempt {
                purpose: "decompose".into(),
                verdict:
                    "this adapter cannot decompose (contract 0.1): the task's goals split the \
                          instruction, which is not the paper's DeCo*"
                        .into(),
                ..Attempt::default()
            });
            return None;
        }
        let images = self.observation();
        let request = prompt::decompose_request(
            &self.instruction,
            goals,
            &images,
            self.profile,
            self.oracle(),
        );
        let mut attempt = Attempt {
            purpose: "decompose".into(),
            profile: Some(self.profile),
            oracle: self.oracle(),
            prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
            ..Attempt::default()
        };
        let start = std::time::Instant::now();
        let subgoals = match self.adapter.decompose(&request) {
            Err(e) => {
                attempt.latency_ms = start.elapsed().as_secs_f64() * 1e3;
                attempt.verdict = format!("adapter failed: {e:#}; the instruction is one fragment");
                vec![self.instruction.clone()]
            }
            Ok(call) => {
                record_call(&mut attempt, &call);
                match call.result {
                    Ok(d) if !d.subgoals.is_empty() => {
                        attempt.reply = d.reply;
                        attempt.verdict = format!("subgoals: {}", d.subgoals.join(" | "));
                        d.subgoals
                    }
                    Ok(d) => {
                        attempt.reply = d.reply;
                        attempt.verdict = "no subgoals: the instruction is one fragment".into();
                        vec![self.instruction.clone()]
                    }
                    Err(e) => {
                        attempt.verdict =
                            format!("adapter error: {e}; the instruction is one fragment");
                        vec![self.instruction.clone()]
                    }
                }
            }
        };
        out.attempts.push(attempt);
        Some(subgoals)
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
                // The note joins the committed attempt before the plan runs.
                if let (Some(rec), Some(seq)) = (&self.record, out.last_seq)
                    && let Err(e) = rec.amend_verdict(seq, &a.verdict)
                {
                    out.unrecorded = Some(e);
                    out.plan = None;
                }
            }
        }
        out
    }

    /// Propose, judge, feed back, up to the round's attempts.
    fn round(&mut self, r: &Round<'_>, judge: Judge<'_>) -> Planned {
        let mut rejected: Vec<RejectedProposal> = Vec::new();
        let mut out = Planned::none();
        let images = self.observation();
        let mut failures = 0;
        for _ in 0..r.attempts.max(1) {
            // What the last attempt decided is committed before the next
            // request builds on it.
            if !self.flush(&mut out) {
                return out;
            }
            let request = self.round_request(r, &rejected, &images);
            let mut attempt = Attempt {
                purpose: r.purpose.to_owned(),
                profile: Some(self.profile),
                oracle: self.oracle(),
                prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
                ..Attempt::default()
            };
            let proposal = match self.propose(&request, &mut attempt) {
                Ok(p) => {
                    failures = 0;
                    p
                }
                Err(NoProposal::Stop) => {
                    out.attempts.push(attempt);
                    break;
                }
                Err(NoProposal::Again) => {
                    out.attempts.push(attempt);
                    continue;
                }
                Err(NoProposal::Retry(after)) => {
                    out.attempts.push(attempt);
                    failures += 1;
                    self.back_off(failures, after);
                    continue;
                }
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
            out.attempts.push(attempt);
            if let Judge::Ssg(opts) = judge
                && self.method == Method::MomastageBridge
                && let Some(plan) = self.bridged(r, opts, &steps, &conflicts, &mut out)
            {
                out.plan = Some(plan);
                break;
            }
            // The hint is shown in the enriched profile only.
            let suggestion = match judge {
                Judge::Ssg(opts) if self.profile == PromptProfile::Enriched => {
                    self.fix(r, opts, &steps, &conflicts).map(|f| f.text())
                }
                _ => None,
            };
            rejected.push(RejectedProposal {
                steps,
                conflicts,
                suggestion,
            });
        }
        self.flush(&mut out);
        out
    }

    fn round_request(
        &self,
        r: &Round<'_>,
        rejected: &[RejectedProposal],
        images: &[momastage_runtime::caps::Image],
    ) -> PlanRequest {
        prompt::plan_request(&PlanContext {
            graph: &self.graph,
            vocabulary: Some(self.vocabulary),
            form: r.form,
            instruction: r.instruction,
            goals: r.goals,
            state: r.state,
            rejected,
            repair: r.repair,
            images,
            scene_graph: r.scene_graph,
            profile: self.profile,
            oracle: self.oracle(),
        })
    }

    /// `momastage-bridge`: the SSG search's fix for the first conflict,
    /// applied and verified, a few times over; the verified plan, or
    /// `None` for the model to repair. Each try is a `bridge` attempt (no
    /// model call); a plan it accepts leaves its trace in `out`.
    fn bridged(
        &self,
        r: &Round<'_>,
        opts: &ssg::VerifyOptions,
        steps: &[ssg::PlanStep],
        conflicts: &[ssg::Conflict],
        out: &mut Planned,
    ) -> Option<Vec<ssg::PlanStep>> {
        const TRIES: usize = 3;
        let mut candidate = steps.to_vec();
        let mut conflicts = conflicts.to_vec();
        for _ in 0..TRIES {
            let start = std::time::Instant::now();
            let Some(fix) = self.fix(r, opts, &candidate, &conflicts) else {
                out.attempts.push(Attempt {
                    purpose: "bridge".into(),
                    verdict: "no bridge: the SSG search found none; the model repairs".into(),
                    latency_ms: start.elapsed().as_secs_f64() * 1e3,
                    ..Attempt::default()
                });
                return None;
            };
            candidate = fix.apply(&candidate);
            let mut attempt = Attempt {
                purpose: "bridge".into(),
                reply: format!("{}: {}", fix.text(), steps_text(&candidate)),
                ..Attempt::default()
            };
            let verdict = self.graph.verify_with(r.state, &candidate, opts);
            attempt.latency_ms = start.elapsed().as_secs_f64() * 1e3;
            match verdict {
                // A bridge is the host's own repair: it must also reach
                // the goals it knows.
                Ok(v) if !r.goals.iter().all(|g| g.holds(&v.final_state)) => {
                    attempt.verdict = "rejected: the bridged plan verifies but misses the goals; \
                                       the model repairs"
                        .to_owned();
                    out.attempts.push(attempt);
                    return None;
                }
                Ok(v) => {
                    attempt.verdict = format!("accepted: {}", steps_text(&candidate));
                    out.attempts.push(attempt);
                    out.trace = v.trace;
                    out.verified = true;
                    return Some(candidate);
                }
                Err(rej) => {
                    attempt.verdict = format!("rejected: {rej}");
                    out.attempts.push(attempt);
                    conflicts = rej.conflicts;
                }
            }
        }
        None
    }

    /// The adapter's proposal, with its latency, usage, logs and HTTP
    /// exchanges in `attempt`; otherwise, with the verdict set, whether the
    /// round may try again.
    fn propose(
        &mut self,
        request: &PlanRequest,
        attempt: &mut Attempt,
    ) -> Result<Proposal, NoProposal> {
        let start = std::time::Instant::now();
        let call = match self.adapter.plan(request) {
            Ok(c) => c,
            Err(e) => {
                // A trap or an overrun: the instance is replaced on the
                // next call.
                attempt.latency_ms = start.elapsed().as_secs_f64() * 1e3;
                attempt.verdict = format!("adapter failed: {e:#}");
                return Err(NoProposal::Retry(None));
            }
        };
        record_call(attempt, &call);
        call.result.map_err(|e| {
            attempt.verdict = format!("adapter error: {e}");
            match e {
                AdapterError::RateLimited(after) => {
                    NoProposal::Retry(after.map(|s| std::time::Duration::from_secs(s.into())))
                }
                AdapterError::HttpStatus(f) if f.status >= 500 => NoProposal::Retry(None),
                AdapterError::Timeout | AdapterError::Network(_) => NoProposal::Retry(None),
                // The reply was read and was no plan: ask again.
                AdapterError::MalformedReply(_) | AdapterError::EmptyPlan => NoProposal::Again,
                AdapterError::NotConfigured(_)
                | AdapterError::NeedsLanguageModel(_)
                | AdapterError::HttpStatus(_)
                | AdapterError::Refused(_) => NoProposal::Stop,
            }
        })
    }

    /// Waits before the next attempt after `n` failed calls in a row: the
    /// back end's `Retry-After` when it gave one, else exponential from
    /// [`Planner::backoff`], both capped at ten times it.
    fn back_off(&self, n: u32, after: Option<std::time::Duration>) {
        let cap = self.backoff.saturating_mul(10);
        let wait = after
            .unwrap_or_else(|| {
                self.backoff
                    .saturating_mul(1 << n.min(10).saturating_sub(1))
            })
            .min(cap);
        if !wait.is_zero() {
            tracing::info!(
                wait_ms = wait.as_millis() as u64,
                "backing off before the next attempt"
            );
            std::thread::sleep(wait);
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

    /// The SSG search's fix for the first conflict, at step k: the
    /// shorter of a bridge inserted before step k (from the state the plan
    /// reached there) and a new opening that replaces steps 1..k-1 (from
    /// the start). Bounded small.
    fn fix(
        &self,
        r: &Round<'_>,
        opts: &ssg::VerifyOptions,
        steps: &[ssg::PlanStep],
        conflicts: &[ssg::Conflict],
    ) -> Option<Fix> {
        let first = conflicts.iter().map(|c| c.step).min()?;
        let k = usize::try_from(first).ok()?.checked_sub(1)?;
        let target = steps.get(k)?;
        self.graph.node(target.node.as_str())?;
        // A bridge at the start of the plan is a recovery prefix: in a
        // repair its action skills may move the robot; one inserted after
        // a semantic step may not.
        let bridge = |from: &ssg::RobotState, after: Option<ssg::SkillId>, prefix: bool| {
            let search = ssg::SearchOptions {
                max_depth: 6,
                max_expansions: 5_000,
                actions: r.repair,
                moving_actions: r.repair && prefix,
                after,
                ..ssg::SearchOptions::default()
            };
            self.graph
                .bridge(from, target, &search)
                .ok()
                .map(|p| p.0)
                .filter(|p| !p.is_empty())
        };
        let from_start = bridge(r.state, opts.after.clone(), true);
        let inserted = if k == 0 {
            None
        } else {
            let prefix = ssg::VerifyOptions {
                after: opts.after.clone(),
                moving_actions: opts.moving_actions,
                ..ssg::VerifyOptions::default()
            }
            .without_trace();
            // The edge into the bridge is from the last semantic step
            // before it (action steps do not stand in for edges).
            let last_semantic = steps[..k]
                .iter()
                .rev()
                .find(|s| {
                    self.graph
                        .node(s.node.as_str())
                        .is_some_and(|n| n.kind == ssg::SkillKind::Semantic)
                })
                .map(|s| s.node.clone())
                .or_else(|| opts.after.clone());
            self.graph
                .verify_with(r.state, &steps[..k], &prefix)
                .ok()
                .and_then(|v| bridge(&v.final_state, last_semantic, false))
        };
        match (inserted, from_start) {
            (Some(i), Some(s)) if s.len() < i.len() => Some(Fix::Replace { upto: k, steps: s }),
            (Some(i), _) => Some(Fix::Insert { at: k, steps: i }),
            (None, Some(s)) if k > 0 => Some(Fix::Replace { upto: k, steps: s }),
            (None, Some(s)) => Some(Fix::Insert { at: 0, steps: s }),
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
        let method = self.method.replanning();
        // A replan with action skills may open with a recovery prefix that
        // moves the robot.
        let opts = ssg::VerifyOptions {
            after: after.cloned(),
            moving_actions: repair,
            ..ssg::VerifyOptions::default()
        }
        .collect_all();
        let instruction = self.instruction.clone();
        let round = Round {
            form: method.form(),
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
    ) -> Result<Vec<ssg::PlanStep>, AskError> {
        // The semantic vocabulary first, so recovered plans read like the
        // task; action skills join only when it has no plan.
        let mut last = None;
        for repair in [false, true] {
            let planned = self.plan(state, goals, repair, after, "replan");
            self.history.extend(planned.attempts.iter().cloned());
            if let Some(e) = planned.unrecorded {
                return Err(AskError::Unrecorded(e));
            }
            last = planned.attempts.last().map(|a| a.verdict.clone());
            if let Some(p) = planned.plan {
                return Ok(p);
            }
        }
        Err(AskError::Failed(
            last.unwrap_or_else(|| "no attempt was made".to_owned()),
        ))
    }

    fn check(
        &mut self,
        node: &ssg::SkillNode,
        expected: &ssg::RobotState,
    ) -> Result<(bool, String), AskError> {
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
            profile: Some(self.profile),
            oracle: self.oracle(),
            prompt: format!("{}\n\n{}", request.prompt.system, request.prompt.user),
            ..Attempt::default()
        };
        let result = match self.adapter.check(&request) {
            Err(e) => Err(format!("{e:#}")),
            Ok(call) => {
                record_call(&mut attempt, &call);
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
        let recorded = self.record.as_ref().map(|rec| rec.attempt(&attempt));
        self.history.push(attempt);
        if let Some(r) = recorded {
            r?;
        }
        result.map_err(AskError::Failed)
    }
}

#[cfg(test)]
mod tests;
