//! Planning rounds against a scripted model: what each attempt is told and
//! how it is judged.

use std::collections::VecDeque;
use std::time::Duration;

use momastage_runtime::adapter::contract::{self, CheckRequest, PlanRequest, Proposal, Verdict};
use momastage_runtime::adapter::{AdapterInfo, Call};

use super::{Method, Model, Planner};
use crate::executor::tests::fakes::{self, PICK, PLACE, TO_COUNTER, TO_TABLE, goals, graph};

/// A model that answers each plan request with the next scripted
/// proposal, and remembers how many rejected proposals each request
/// carried and the first conflict of the last one.
struct FakeModel {
    info: AdapterInfo,
    proposals: VecDeque<Vec<&'static str>>,
    told: Vec<(usize, Option<String>)>,
}

impl FakeModel {
    fn new(proposals: Vec<Vec<&'static str>>) -> FakeModel {
        FakeModel {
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

    fn plan(&mut self, request: &PlanRequest) -> anyhow::Result<Call<Proposal>> {
        let last = request
            .rejected
            .last()
            .and_then(|r| r.conflicts.first())
            .map(|c| c.message.clone());
        self.told.push((request.rejected.len(), last));
        let steps = self
            .proposals
            .pop_front()
            .ok_or_else(|| anyhow::anyhow!("an unscripted plan request"))?;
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

    fn check(&mut self, _request: &CheckRequest) -> anyhow::Result<Call<Verdict>> {
        anyhow::bail!("no scene checks here")
    }
}

/// Plan the cup task from the scene's start with `model`.
fn plan_with(model: &mut FakeModel, max_attempts: usize) -> super::Planned {
    let scene = fakes::scene();
    let vocabulary = scene.vocabulary().unwrap();
    let mut planner = Planner {
        graph: graph(&scene),
        vocabulary: &vocabulary,
        adapter: model,
        method: Method::Momastage,
        max_attempts,
        instruction: "Put the cup on the counter.".into(),
        ground_truth: None,
        world: None,
        log: Vec::new(),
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
