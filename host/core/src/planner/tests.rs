//! Planning rounds against a scripted model: what each attempt is told and
//! how it is judged.

use std::collections::VecDeque;
use std::time::Duration;

use momastage_runtime::adapter::contract::{
    self, AdapterError, CheckRequest, GraphForm, PlanRequest, Proposal, Verdict,
};
use momastage_runtime::adapter::{AdapterInfo, Call};

use super::{Method, Model, Planner};
use crate::executor::tests::fakes::{self, PICK, PLACE, TO_COUNTER, TO_TABLE, goals, graph};
use crate::prompt::PromptProfile;

/// A model that answers each plan request with the next scripted
/// proposal (or error), and remembers how many rejected proposals each
/// request carried and the first conflict of the last one, and every
/// request.
struct FakeModel {
    info: AdapterInfo,
    proposals: VecDeque<Vec<&'static str>>,
    /// Errors to answer with first, in order.
    errors: VecDeque<AdapterError>,
    told: Vec<(usize, Option<String>)>,
    requests: Vec<PlanRequest>,
    /// Looks into the run log at each call.
    probe: Option<Probe>,
}

/// A second connection to the run log a planner writes: at each plan call
/// it counts the attempts already committed, and at call `lock_at` (1-based)
/// it takes the write lock and keeps it, as another writer would.
struct Probe {
    conn: rusqlite::Connection,
    lock_at: Option<usize>,
    committed: Vec<i64>,
}

impl Probe {
    fn new(path: &std::path::Path, lock_at: Option<usize>) -> Probe {
        Probe {
            conn: rusqlite::Connection::open(path).unwrap(),
            lock_at,
            committed: Vec::new(),
        }
    }

    fn look(&mut self) {
        let n: i64 = self
            .conn
            .query_row("SELECT COUNT(*) FROM attempts", [], |r| r.get(0))
            .unwrap();
        self.committed.push(n);
        if self.lock_at == Some(self.committed.len()) {
            self.conn.execute_batch("BEGIN IMMEDIATE").unwrap();
        }
    }
}

impl FakeModel {
    fn new(proposals: Vec<Vec<&'static str>>) -> FakeModel {
        FakeModel {
            errors: VecDeque::new(),
            requests: Vec::new(),
            probe: None,
            info: AdapterInfo {
                name: "fake-model".into(),
                version: "0.0.0".into(),
                description: "scripted proposals".into(),
                accepts_images: false,
                wants_full_graph: false,
            },
            proposals: proposals.into(),
            told: Vec::new(),
        }
    }
}

fn usage() -> contract::Usage {
    contract::Usage {
        prompt_tokens: 100,
        completion_tokens: 20,
        reasoning_tokens: None,
        total_tokens: 120,
    }
}

impl Model for FakeModel {
    fn info(&self) -> &AdapterInfo {
        &self.info
    }

    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        let last = request
            .rejected
            .last()
            .and_then(|r| r.conflicts.first())
            .map(|c| c.message.clone());
        self.told.push((request.rejected.len(), last));
        self.requests.push(request.clone());
        if let Some(p) = &mut self.probe {
            p.look();
        }
        if let Some(e) = self.errors.pop_front() {
            return Ok(Call {
                result: Err(e),
                latency: Duration::from_millis(7),
                usage: None,
                logs: Vec::new(),
                http: Vec::new(),
            });
        }
        let steps = self
            .proposals
            .pop_front()
            .ok_or_else(|| momastage_runtime::Error::Config("an unscripted plan request".into()))?;
        Ok(Call {
            result: Ok(Proposal {
                steps: steps
                    .iter()
                    .map(|n| contract::PlanStep {
                        node: (*n).to_owned(),
                        args: Vec::new(),
                    })
                    .collect(),
                usage: usage(),
                reply: steps.join(", "),
                model: "fake".into(),
            }),
            latency: Duration::from_millis(5),
            usage: Some(usage()),
            logs: Vec::new(),
            http: Vec::new(),
        })
    }

    fn check(&mut self, _request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        Err(momastage_runtime::Error::Config(
            "no scene checks here".into(),
        ))
    }
}

/// Plan the cup task from the scene's start with `model`.
fn plan_with(model: &mut FakeModel, max_attempts: usize) -> super::Planned {
    plan_as(model, max_attempts, Method::Momastage, PromptProfile::Paper)
}

/// Plan the cup task with `method` and `profile`.
fn plan_as(
    model: &mut FakeModel,
    max_attempts: usize,
    method: Method,
    profile: PromptProfile,
) -> super::Planned {
    plan_recorded(model, max_attempts, method, profile, None)
}

/// [`plan_as`], committing the attempts through `record`.
fn plan_recorded(
    model: &mut FakeModel,
    max_attempts: usize,
    method: Method,
    profile: PromptProfile,
    record: Option<crate::db::Recorder<'_>>,
) -> super::Planned {
    let scene = fakes::scene();
    let vocabulary = scene.vocabulary().unwrap();
    let mut planner = Planner {
        graph: graph(&scene),
        vocabulary: &vocabulary,
        adapter: model,
        method,
        max_attempts,
        instruction: "Put the cup on the counter.".into(),
        ground_truth: Some(plan_of(&[PICK, TO_COUNTER, PLACE])),
        world: None,
        profile,
        robot: None,
        backoff: Duration::ZERO,
        record,
        history: Vec::new(),
    };
    planner.plan_task(&scene.initial_state().unwrap(), &goals())
}

fn verdicts(planned: &super::Planned) -> Vec<&str> {
    planned
        .attempts
        .iter()
        .map(|a| a.verdict.as_str())
        .collect()
}

fn plan_of(names: &[&str]) -> Vec<momastage_ssg::PlanStep> {
    fakes::steps(names)
}

#[test]
fn a_proposal_that_verifies_is_taken_at_once() {
    let mut model = FakeModel::new(vec![vec![PICK, TO_COUNTER, PLACE]]);
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert!(planned.verified);
    assert_eq!(planned.trace.len(), 4, "c0 … c3");
    assert_eq!(planned.first_proposal, planned.plan);
    assert_eq!(
        verdicts(&planned),
        ["accepted: left-arm-pick-cup ; navigate-from-table-to-counter ; left-arm-place-cup"]
    );
    let at = &planned.attempts[0];
    assert_eq!(at.purpose, "plan");
    assert_eq!(
        (at.prompt_tokens, at.completion_tokens),
        (Some(100), Some(20))
    );
    assert!((at.latency_ms - 5.0).abs() < 1e-9);
    assert!(!at.prompt.is_empty());
    assert_eq!(model.told, [(0, None)]);
}

#[test]
fn a_rejected_proposal_is_repaired_on_the_second_attempt() {
    // Driving first leaves the cup behind: the pick at the counter fails.
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert!(planned.verified);
    assert_eq!(
        planned.first_proposal,
        Some(plan_of(&[TO_COUNTER, PICK, PLACE]))
    );
    let v = verdicts(&planned);
    assert_eq!(v.len(), 2);
    assert!(v[0].starts_with("rejected: "), "{}", v[0]);
    assert!(v[0].contains("step 2 left-arm-pick-cup"), "{}", v[0]);
    assert!(v[1].starts_with("accepted: "), "{}", v[1]);
    // The repair request carried the rejected proposal with its
    // structured error.
    assert_eq!(model.told.len(), 2);
    assert_eq!(model.told[0], (0, None));
    let (carried, conflict) = &model.told[1];
    assert_eq!(*carried, 1);
    let conflict = conflict.as_deref().unwrap_or_default();
    assert!(
        conflict.starts_with("step 2 left-arm-pick-cup: "),
        "{conflict}"
    );
}

#[test]
fn no_plan_when_every_attempt_is_rejected() {
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PLACE],
        vec![TO_TABLE, PICK],
    ]);
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, None);
    assert!(!planned.verified);
    assert!(planned.trace.is_empty());
    assert_eq!(
        planned.first_proposal,
        Some(plan_of(&[TO_COUNTER, PICK, PLACE]))
    );
    let v = verdicts(&planned);
    assert_eq!(v.len(), 3, "{v:?}");
    assert!(v.iter().all(|x| x.starts_with("rejected: ")), "{v:?}");
    // Each attempt is told every rejection before it.
    let carried: Vec<usize> = model.told.iter().map(|t| t.0).collect();
    assert_eq!(carried, [0, 1, 2]);
    assert!(model.proposals.is_empty());
}

#[test]
fn the_paper_profile_shows_neither_state_nor_goals_nor_a_hint() {
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    let planned = plan_with(&mut model, 3);
    assert!(planned.plan.is_some());
    for r in &model.requests {
        let user = &r.prompt.user;
        for hidden in ["Current state:", "Goals:", "suggestion:"] {
            assert!(!user.contains(hidden), "{hidden} in\n{user}");
        }
        // Nor do the structured fields carry them to a model.
        assert!(r.goals.is_empty());
        assert_eq!(r.state, momastage_ssg::RobotState::default());
        assert!(r.nodes.is_empty());
    }
    // The repair carries the structured error.
    assert!(
        model.requests[1]
            .prompt
            .user
            .contains("step 2 left-arm-pick-cup")
    );
    assert!(
        planned
            .attempts
            .iter()
            .all(|a| a.profile == Some(PromptProfile::Paper) && !a.oracle)
    );
}

#[test]
fn the_enriched_profile_adds_state_goals_and_the_hint() {
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    let planned = plan_as(&mut model, 3, Method::Momastage, PromptProfile::Enriched);
    assert!(planned.plan.is_some());
    let first = &model.requests[0].prompt.user;
    assert!(first.contains("Current state: robot at"), "{first}");
    assert!(first.contains("Goals: cup at counter"), "{first}");
    assert!(!model.requests[0].goals.is_empty());
    let repair = &model.requests[1].prompt.user;
    assert!(repair.contains("suggestion: "), "{repair}");
    assert!(
        planned
            .attempts
            .iter()
            .all(|a| a.profile == Some(PromptProfile::Enriched))
    );
}

/// The cup graph where placing needs the robot at the counter.
fn graph_placing_at_the_counter(
    scene: &momastage_scene::Scene,
) -> std::sync::Arc<momastage_ssg::SkillGraph> {
    let nodes = fakes::nodes()
        .into_iter()
        .map(|n| {
            if n.id.as_str() == PLACE {
                fakes::node(
                    PLACE,
                    momastage_ssg::SkillKind::Semantic,
                    "holding(left, cup), at(counter)",
                    "SUB(left, cup)",
                )
            } else {
                n
            }
        })
        .collect();
    fakes::graph_of(scene, nodes)
}

#[test]
fn the_bridge_repairs_a_broken_plan_without_a_model_call() {
    let scene = fakes::scene();
    let vocabulary = scene.vocabulary().unwrap();
    let c0 = scene.initial_state().unwrap();
    let planned_with = |model: &mut FakeModel, method| {
        Planner {
            graph: graph_placing_at_the_counter(&scene),
            vocabulary: &vocabulary,
            adapter: model,
            method,
            max_attempts: 3,
            instruction: "Put the cup on the counter.".into(),
            ground_truth: None,
            world: None,
            profile: PromptProfile::Paper,
            robot: None,
            backoff: Duration::ZERO,
            record: None,
            history: Vec::new(),
        }
        .plan_task(&c0, &goals())
    };
    // The model forgets to drive: the SSG bridge inserts the drive.
    let mut model = FakeModel::new(vec![vec![PICK, PLACE]]);
    let planned = planned_with(&mut model, Method::MomastageBridge);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert!(planned.verified);
    assert_eq!(model.requests.len(), 1, "one model call: the proposal");
    let purposes: Vec<&str> = planned
        .attempts
        .iter()
        .map(|a| a.purpose.as_str())
        .collect();
    assert_eq!(purposes, ["plan", "bridge"]);
    let bridge = &planned.attempts[1];
    assert!(
        bridge.verdict.starts_with("accepted: "),
        "{}",
        bridge.verdict
    );
    assert!(
        bridge
            .reply
            .starts_with("insert navigate-from-table-to-counter before step 2"),
        "{}",
        bridge.reply
    );
    assert!(bridge.prompt.is_empty() && bridge.prompt_tokens.is_none());
    // `momastage` asks the model instead.
    let mut model = FakeModel::new(vec![vec![PICK, PLACE], vec![PICK, TO_COUNTER, PLACE]]);
    let planned = planned_with(&mut model, Method::Momastage);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert_eq!(model.requests.len(), 2);
    assert!(planned.attempts.iter().all(|a| a.purpose == "plan"));
    // A bridge that verifies but misses the goals is not taken: driving
    // away first, the bridge drives back, and the cup would stay behind.
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    let planned = plan_as(&mut model, 3, Method::MomastageBridge, PromptProfile::Paper);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert_eq!(model.requests.len(), 2, "the model repaired");
    let bridge = planned
        .attempts
        .iter()
        .find(|a| a.purpose == "bridge")
        .unwrap();
    assert!(
        bridge.verdict.contains("misses the goals"),
        "{}",
        bridge.verdict
    );
}

#[test]
fn a_failed_call_is_an_attempt_and_the_round_goes_on() {
    let mut model = FakeModel::new(vec![vec![PICK, TO_COUNTER, PLACE]]);
    model.errors.push_back(AdapterError::RateLimited(Some(0)));
    model.errors.push_back(AdapterError::Timeout);
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    let v = verdicts(&planned);
    assert_eq!(v.len(), 3, "{v:?}");
    assert_eq!(v[0], "adapter error: rate-limited: retry after 0 s");
    assert_eq!(v[1], "adapter error: timeout");
    assert!(v[2].starts_with("accepted: "), "{}", v[2]);
    // Failed calls count their latency.
    assert!(planned.attempts[0].latency_ms > 0.0);
    // The budget bounds them: three failures and no plan.
    let mut model = FakeModel::new(vec![vec![PICK, TO_COUNTER, PLACE]]);
    for _ in 0..3 {
        model
            .errors
            .push_back(AdapterError::Network("connection refused".into()));
    }
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, None);
    assert_eq!(planned.attempts.len(), 3);
}

#[test]
fn an_adapter_that_cannot_plan_ends_the_round_at_once() {
    let mut model = FakeModel::new(vec![vec![PICK, TO_COUNTER, PLACE]]);
    model
        .errors
        .push_back(AdapterError::NeedsLanguageModel("free text".into()));
    let planned = plan_with(&mut model, 3);
    assert_eq!(planned.plan, None);
    assert_eq!(
        verdicts(&planned),
        ["adapter error: needs a language model: free text"]
    );
    assert_eq!(model.requests.len(), 1);
}

#[test]
fn an_oracle_reads_the_full_graph_but_the_prompt_stays_the_methods() {
    let mut model = FakeModel::new(vec![vec![PICK, TO_COUNTER, PLACE]]);
    model.info.wants_full_graph = true;
    let planned = plan_with(&mut model, 3);
    assert!(planned.plan.is_some());
    let r = &model.requests[0];
    assert_eq!(r.graph_form, GraphForm::Topology);
    assert!(
        r.prompt.user.contains("Skill graph (topology)"),
        "{}",
        r.prompt.user
    );
    assert!(!r.prompt.user.contains("Current state:"));
    assert!(
        !r.nodes.is_empty(),
        "the oracle gets every node's P and delta"
    );
    assert!(!r.goals.is_empty(), "and the goals");
    assert!(planned.attempts.iter().all(|a| a.oracle));
}

#[test]
fn gt_is_the_ground_truth_and_runs_open_loop() {
    let mut model = FakeModel::new(Vec::new());
    let planned = plan_as(&mut model, 3, Method::Gt, PromptProfile::Paper);
    assert_eq!(planned.plan, Some(plan_of(&[PICK, TO_COUNTER, PLACE])));
    assert!(model.requests.is_empty());
    assert!(!Method::Gt.closed_loop());
    assert!(Method::GtClosed.closed_loop());
    assert_eq!("gt-closed".parse::<Method>(), Ok(Method::GtClosed));
}

/// A run log in a fresh folder with one run started.
fn run_log(busy: Duration) -> (tempfile::TempDir, crate::db::RunDb, i64) {
    let dir = tempfile::tempdir().unwrap();
    let db = crate::db::RunDb::open_with(&dir.path().join("runs.sqlite"), busy).unwrap();
    let run = db.start_run(&crate::db::RunInfo::default()).unwrap();
    (dir, db, run)
}

#[test]
fn every_attempt_is_committed_before_the_next_request_builds_on_it() {
    let (dir, db, run) = run_log(crate::db::BUSY_TIMEOUT);
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    model.probe = Some(Probe::new(&dir.path().join("runs.sqlite"), None));
    let planned = plan_recorded(
        &mut model,
        3,
        Method::Momastage,
        PromptProfile::Paper,
        Some(db.recorder(run)),
    );
    assert!(planned.plan.is_some() && planned.unrecorded.is_none());
    // Before call k, the k - 1 attempts before it were in the log.
    assert_eq!(model.probe.as_ref().unwrap().committed, [0, 1, 2]);
    let (_, _, logged) = db.show(run).unwrap().unwrap();
    let logged: Vec<&str> = logged.iter().map(|a| a.verdict.as_str()).collect();
    assert_eq!(logged, verdicts(&planned));
}

#[test]
fn an_attempt_the_log_cannot_take_withholds_the_plan_and_stops_the_round() {
    // Another writer holds the log from the second call on.
    let (dir, db, run) = run_log(Duration::from_millis(50));
    let mut model = FakeModel::new(vec![
        vec![TO_COUNTER, PICK, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
        vec![PICK, TO_COUNTER, PLACE],
    ]);
    model.probe = Some(Probe::new(&dir.path().join("runs.sqlite"), Some(2)));
    let planned = plan_recorded(
        &mut model,
        3,
        Method::Momastage,
        PromptProfile::Paper,
        Some(db.recorder(run)),
    );
    // The second proposal verifies, but its attempt is not in the log:
    // the plan is not given out, and no third call is made.
    assert_eq!(planned.plan, None);
    assert!(!planned.verified);
    let why = planned
        .unrecorded
        .as_ref()
        .expect("the failure is reported");
    assert!(why.0.contains("locked by another writer"), "{why}");
    assert_eq!(model.requests.len(), 2);
    assert_eq!(model.probe.as_ref().unwrap().committed, [0, 1]);
}

#[test]
fn an_open_loop_plan_is_logged_with_the_note_it_runs_under() {
    let (_dir, db, run) = run_log(crate::db::BUSY_TIMEOUT);
    let mut model = FakeModel::new(vec![vec![TO_COUNTER, PICK, PLACE]]);
    let planned = plan_recorded(
        &mut model,
        3,
        Method::VlmDirect,
        PromptProfile::Paper,
        Some(db.recorder(run)),
    );
    assert!(planned.plan.is_some());
    let (_, _, logged) = db.show(run).unwrap().unwrap();
    assert_eq!(logged.len(), 1);
    assert!(
        logged[0]
            .verdict
            .contains("the plan runs unverified: the SSG would reject it"),
        "{}",
        logged[0].verdict
    );
    assert_eq!(logged[0].verdict, planned.attempts[0].verdict);
}
