//! The planner's own overhead on the kitchen scene: everything of a
//! plan–verify round but the model call (topology extraction, the prompt,
//! the request's structure, reading the proposal, SSG verification), with
//! a model that answers at once from a recorded reply. Beside it, as the
//! baseline, the call it leaves out: the offline adapter component
//! planning the same request. Target: ≤ 1 ms per plan–verify round.
//!
//! Needs the bundled plugins: `cargo xtask build`, then
//! `cargo bench -p momastage-host --bench planner`.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "benchmark set-up")]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use momastage_core::planner::{Method, Model, Planner};
use momastage_core::prompt::PromptProfile;
use momastage_core::session;
use momastage_runtime::adapter::contract::{
    CheckRequest, PlanRequest, PlanStep, Proposal, Usage, Verdict,
};
use momastage_runtime::adapter::{self, Adapter, AdapterConfig, AdapterInfo, Call};
use momastage_runtime::engine::{CompileCache, Runtime};
use momastage_scene::Scene;
use momastage_ssg as ssg;

fn info(wants_full_graph: bool) -> AdapterInfo {
    AdapterInfo {
        name: "recorded".into(),
        version: "0".into(),
        description: String::new(),
        accepts_images: false,
        wants_full_graph,
    }
}

/// A model that answers from recorded replies, in turn.
struct Recorded {
    info: AdapterInfo,
    replies: Vec<Vec<ssg::PlanStep>>,
    next: usize,
}

impl Model for Recorded {
    fn info(&self) -> &AdapterInfo {
        &self.info
    }
    fn plan(&mut self, _request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        let steps = &self.replies[self.next % self.replies.len()];
        self.next += 1;
        let usage = Usage {
            prompt_tokens: 0,
            completion_tokens: 0,
            reasoning_tokens: None,
            total_tokens: 0,
        };
        Ok(Call {
            result: Ok(Proposal {
                steps: steps
                    .iter()
                    .map(|s| PlanStep {
                        node: s.node.to_string(),
                        args: Vec::new(),
                    })
                    .collect(),
                usage,
                reply: String::new(),
                model: "recorded".into(),
            }),
            latency: Duration::ZERO,
            usage: Some(usage),
            logs: Vec::new(),
            http: Vec::new(),
        })
    }
    fn check(&mut self, _request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        Err(momastage_runtime::Error::Config("not used".into()))
    }
}

/// Keeps the request a planning round sends, to replay it to a real
/// adapter.
struct Capture {
    info: AdapterInfo,
    request: Option<PlanRequest>,
}

impl Model for Capture {
    fn info(&self) -> &AdapterInfo {
        &self.info
    }
    fn plan(&mut self, request: &PlanRequest) -> momastage_runtime::Result<Call<Proposal>> {
        self.request = Some(request.clone());
        Err(momastage_runtime::Error::Config("captured".into()))
    }
    fn check(&mut self, _request: &CheckRequest) -> momastage_runtime::Result<Call<Verdict>> {
        Err(momastage_runtime::Error::Config("not used".into()))
    }
}

fn bench(c: &mut Criterion) {
    let root = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("../..");
    let runtime = Runtime::new(Some(CompileCache::default_dir())).unwrap();
    let scene = Scene::load("cobot-magic-kitchen").unwrap();
    let report = session::load_plugins(&runtime, &root.join("plugins"), &scene)
        .expect("the bundled plugins (cargo xtask build)");
    let graph = std::sync::Arc::new(session::graph(&report, &scene).unwrap());
    let vocabulary = scene.vocabulary().unwrap();
    let c0 = scene.initial_state().unwrap();
    let task = scene.task("medium-breakfast").unwrap();
    let goals = task.goals().unwrap();
    let gt = task.ground_truth().unwrap().0;
    // An invalid first proposal (the first pick dropped), then the plan.
    let invalid: Vec<ssg::PlanStep> = gt[1..].to_vec();

    let mut g = c.benchmark_group("planner");
    for (name, replies, rounds) in [
        ("one plan-verify round", vec![gt.clone()], 1),
        (
            "rejected then repaired (two rounds)",
            vec![invalid, gt.clone()],
            2,
        ),
    ] {
        let mut model = Recorded {
            info: info(false),
            replies,
            next: 0,
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                model.next = 0;
                let mut planner = Planner {
                    graph: graph.clone(),
                    vocabulary: &vocabulary,
                    adapter: &mut model,
                    method: Method::Momastage,
                    max_attempts: 3,
                    instruction: task.instruction.clone(),
                    ground_truth: None,
                    world: None,
                    profile: PromptProfile::Paper,
                    robot: None,
                    backoff: Duration::ZERO,
                    record: None,
                    history: Vec::new(),
                };
                let p = planner.plan_task(black_box(&c0), black_box(&goals));
                assert!(p.plan.is_some() && p.attempts.len() == rounds);
                black_box(p)
            });
        });
    }

    // The baseline: the call the overhead leaves out, the offline adapter
    // component planning one request of the same round.
    let loaded = adapter::find(&report, "offline").unwrap();
    let mut offline =
        Adapter::start(&runtime, loaded, "offline", &AdapterConfig::default()).unwrap();
    let mut capture = Capture {
        info: info(offline.info().wants_full_graph),
        request: None,
    };
    let mut planner = Planner {
        graph: graph.clone(),
        vocabulary: &vocabulary,
        adapter: &mut capture,
        method: Method::Momastage,
        max_attempts: 1,
        instruction: task.instruction.clone(),
        ground_truth: None,
        world: None,
        profile: PromptProfile::Paper,
        robot: None,
        backoff: Duration::ZERO,
        record: None,
        history: Vec::new(),
    };
    let _ = planner.plan_task(&c0, &goals);
    let request = capture.request.expect("a request");
    g.bench_function("baseline: the offline adapter's plan call", |b| {
        b.iter(|| {
            let call = offline.plan(black_box(&request)).unwrap();
            assert!(call.result.is_ok());
            black_box(call)
        });
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(4));
    targets = bench
}
criterion_main!(benches);
