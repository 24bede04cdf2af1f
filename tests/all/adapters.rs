//! The real adapter components through the host: the offline planner, and
//! the OpenAI-compatible and Gemini adapters against a local HTTP server
//! on 127.0.0.1 that speaks the documented request and response shapes.

use std::sync::OnceLock;
use std::time::Duration;

use momastage_core::prompt::{self, PlanContext, PromptProfile};
use momastage_runtime::adapter::contract::{AdapterError, GraphForm, PlanRequest, Proposal};
use momastage_runtime::adapter::{self, Adapter, AdapterConfig, Call};
use momastage_runtime::caps::{Image, ImageEncoding};
use momastage_runtime::engine::Runtime;
use momastage_runtime::http::HttpOutcome;
use momastage_runtime::plugin::{LoadReport, Loader};
use momastage_scene::Scene;
use momastage_ssg as ssg;
use momastage_tests::server::{Reply, Server};
use momastage_tests::{plugin, plugins_dir};
use serde_json::{Value, json};

const SECRET: &str = "sk-test-5ecret-do-not-leak";
const KEY_VAR: &str = "MOMASTAGE_TEST_API_KEY";

fn env(var: &str) -> Option<String> {
    (var == KEY_VAR).then(|| SECRET.to_owned())
}

/// One runtime and the three adapter components, compiled once.
fn loaded() -> &'static (Runtime, LoadReport) {
    static LOADED: OnceLock<(Runtime, LoadReport)> = OnceLock::new();
    LOADED.get_or_init(|| {
        let runtime = Runtime::new(None).expect("runtime");
        let files: Vec<_> = ["openai-compatible", "gemini", "offline"]
            .into_iter()
            .map(plugin)
            .collect();
        let report = Loader::new(&runtime)
            .expect("loader")
            .load_files(&files, None);
        assert!(report.failures.is_empty(), "{:?}", report.failures);
        (runtime, report)
    })
}

fn start(plugin_name: &str, config: &AdapterConfig) -> momastage_runtime::Result<Adapter> {
    let (runtime, report) = loaded();
    let p = adapter::find(report, plugin_name).expect("adapter loaded");
    Adapter::start_with_env(runtime, p, plugin_name, config, &env)
}

// ---------------------------------------------------------------- requests

fn id(s: &str) -> ssg::SkillId {
    ssg::SkillId::new(s).expect("id")
}

/// Pick and place of a cup between two regions, with one gripper.
fn cup_graph() -> ssg::SkillGraph {
    let left = ssg::GripperId::new("left").expect("gripper");
    let cup = || ssg::Term::named("cup");
    let nav = |to: &str| {
        ssg::SkillNode::new(
            id(&format!("navigate-to-{to}")),
            ssg::SkillKind::Semantic,
            format!("drive to the {to}"),
        )
        .with_delta(ssg::Delta::default().moving(None, ssg::Term::named(to)))
    };
    let pick = ssg::SkillNode::new(
        id("left-arm-pick-cup"),
        ssg::SkillKind::Semantic,
        "pick the cup",
    )
    .with_precondition(ssg::Precondition::default().free(left.clone()).here(cup()))
    .with_delta(ssg::Delta::default().add(left.clone(), cup()));
    let place = ssg::SkillNode::new(
        id("left-arm-place-cup"),
        ssg::SkillKind::Semantic,
        "place the cup",
    )
    .with_precondition(ssg::Precondition::default().holding(left.clone(), cup()))
    .with_delta(ssg::Delta::default().sub(left, cup()));
    ssg::SkillGraph::new(vec![nav("pantry"), nav("dining-table"), pick, place]).expect("graph")
}

fn cup_state() -> ssg::RobotState {
    let mut s = ssg::RobotState::new(
        Some(ssg::RegionId::new("dining-table").expect("region")),
        [ssg::GripperId::new("left").expect("gripper")],
    );
    s.placements.insert(
        ssg::ObjectId::new("cup").expect("object"),
        ssg::RegionId::new("dining-table").expect("region"),
    );
    s
}

fn cup_to_pantry() -> ssg::Goal {
    ssg::Goal::ObjectAt(ssg::Placement {
        object: ssg::ObjectId::new("cup").expect("object"),
        region: ssg::RegionId::new("pantry").expect("region"),
    })
}

fn image() -> Image {
    Image {
        camera: "head".into(),
        width: 2,
        height: 1,
        encoding: ImageEncoding::Rgb8,
        data: vec![255, 0, 0, 0, 255, 0],
    }
}

fn request(
    graph: &ssg::SkillGraph,
    form: GraphForm,
    instruction: &str,
    goals: &[ssg::Goal],
    images: &[Image],
) -> PlanRequest {
    prompt::plan_request(&PlanContext {
        graph,
        vocabulary: None,
        form,
        instruction,
        goals,
        state: &cup_state(),
        rejected: &[],
        repair: false,
        images,
        scene_graph: None,
        // The offline planner is an oracle: it gets the state and goals.
        profile: PromptProfile::Paper,
        oracle: true,
    })
}

fn network_request() -> PlanRequest {
    request(
        &cup_graph(),
        GraphForm::Topology,
        "bring the cup to the pantry",
        &[],
        &[image()],
    )
}

fn steps(p: &Proposal) -> Vec<String> {
    p.steps.iter().map(|s| s.node.clone()).collect()
}

fn plan_reply(content: &str) -> Value {
    json!({
        "id": "chatcmpl-1",
        "object": "chat.completion",
        "model": "test-model-2025",
        "choices": [{
            "index": 0,
            "message": { "role": "assistant", "content": content },
            "finish_reason": "stop"
        }],
        "usage": {
            "prompt_tokens": 120,
            "completion_tokens": 30,
            "total_tokens": 150,
            "completion_tokens_details": { "reasoning_tokens": 12 }
        }
    })
}

const GOOD_PLAN: &str = r#"{"steps":[{"node":"left-arm-pick-cup","args":{}},{"node":"navigate-to-pantry","args":{}},{"node":"left-arm-place-cup","args":{}}]}"#;

fn openai_config(server: &Server) -> AdapterConfig {
    AdapterConfig {
        endpoint: Some(server.url("/v1")),
        model: Some("test-model".into()),
        api_key_env: Some(KEY_VAR.into()),
        temperature: Some(0.2),
        max_tokens: Some(256),
        seed: Some(7),
        timeout_ms: Some(10_000),
        ..AdapterConfig::default()
    }
}

/// The key appears nowhere the component can see or say.
fn assert_no_secret<T: std::fmt::Debug>(adapter: &Adapter, call: &Call<T>) {
    let seen = format!(
        "{:?} {:?} {:?} {:?}",
        adapter.settings(),
        call.logs,
        call.result,
        adapter.policy()
    );
    assert!(!seen.contains(SECRET), "the key leaked into: {seen}");
}

// ---------------------------------------------------------------- offline

#[test]
fn offline_plans_toward_structured_goals() {
    let mut a = start("offline", &AdapterConfig::default()).expect("offline starts");
    assert!(a.info().wants_full_graph);
    assert_eq!(a.info().name, "offline");
    let g = cup_graph();
    let req = request(&g, GraphForm::Full, "tidy up", &[cup_to_pantry()], &[]);
    let call = a.plan(&req).expect("no trap");
    let p = call.result.expect("a plan");
    assert_eq!(
        steps(&p),
        [
            "left-arm-pick-cup",
            "navigate-to-pantry",
            "left-arm-place-cup"
        ]
    );
    assert_eq!(p.model, "offline-search");
    assert_eq!(call.usage.map(|u| u.total_tokens), Some(0));
    assert!(call.http.is_empty());
    let plan = prompt::proposed_steps(&p.steps).expect("steps");
    assert!(g.verify(&cup_state(), &plan).is_ok(), "the plan verifies");

    // Deterministic: the same request, the same plan.
    let again = a.plan(&req).expect("no trap").result.expect("a plan");
    assert_eq!((steps(&again), &again.reply), (steps(&p), &p.reply));
}

#[test]
fn offline_reads_simple_instructions_and_refuses_the_rest() {
    let mut a = start("offline", &AdapterConfig::default()).expect("offline starts");
    let g = cup_graph();
    let p = a
        .plan(&request(
            &g,
            GraphForm::Full,
            "Bring the cup to the pantry.",
            &[],
            &[],
        ))
        .expect("no trap")
        .result
        .expect("a plan");
    assert_eq!(
        steps(&p),
        [
            "left-arm-pick-cup",
            "navigate-to-pantry",
            "left-arm-place-cup"
        ]
    );
    let p = a
        .plan(&request(&g, GraphForm::Full, "go to the pantry", &[], &[]))
        .expect("no trap")
        .result
        .expect("a plan");
    assert_eq!(steps(&p), ["navigate-to-pantry"]);

    match a
        .plan(&request(
            &g,
            GraphForm::Full,
            "make the kitchen look nice",
            &[],
            &[],
        ))
        .expect("no trap")
        .result
    {
        Err(AdapterError::NeedsLanguageModel(m)) => {
            assert!(m.contains("make the kitchen look nice"), "{m}");
        }
        other => panic!("expected needs-language-model, got {other:?}"),
    }
    // A request built for a model (not an oracle), in the topology form,
    // carries no P and Δ: the offline planner says it needs them.
    let mut topology = request(&g, GraphForm::Topology, "go to the pantry", &[], &[]);
    topology.nodes.clear();
    match a.plan(&topology).expect("no trap").result {
        Err(AdapterError::Refused(m)) => assert!(m.contains("full graph"), "{m}"),
        other => panic!("expected refused, got {other:?}"),
    }
}

#[test]
fn offline_navigates_the_kitchen_with_the_bundled_skills() {
    let scene = Scene::load("cobot-magic-kitchen").expect("kitchen");
    let (runtime, _) = loaded();
    let report = Loader::new(runtime)
        .expect("loader")
        .load_dir(&plugins_dir(), Some(&scene))
        .expect("plugins");
    let vocabulary = scene.vocabulary().expect("vocabulary");
    let g = ssg::SkillGraph::builder()
        .nodes(report.nodes())
        .vocabulary(vocabulary.clone())
        .build()
        .expect("graph");
    let state = vocabulary.initial_state(Some(ssg::RegionId::new("dining-table").expect("region")));
    let req = prompt::plan_request(&PlanContext {
        graph: &g,
        vocabulary: Some(&vocabulary),
        form: GraphForm::Full,
        instruction: "go to the pantry",
        goals: &[],
        state: &state,
        rejected: &[],
        repair: false,
        images: &[],
        scene_graph: None,
        profile: PromptProfile::Paper,
        oracle: true,
    });
    let p = adapter::find(&report, "offline").expect("offline in plugins/");
    let mut a = Adapter::start(runtime, p, "offline", &AdapterConfig::default()).expect("start");
    let plan = a.plan(&req).expect("no trap").result.expect("a plan");
    assert_eq!(plan.steps.len(), 1, "{:?}", steps(&plan));
    let replay = g
        .verify(&state, &prompt::proposed_steps(&plan.steps).expect("steps"))
        .expect("the plan verifies");
    assert_eq!(
        replay.final_state.region.as_ref().map(|r| r.as_str()),
        Some("pantry")
    );
}

#[test]
fn offline_answers_scene_checks_from_the_observation() {
    let mut a = start("offline", &AdapterConfig::default()).expect("offline starts");
    let mut expected = cup_state();
    expected.region = Some(ssg::RegionId::new("pantry").expect("region"));
    expected.placements.clear();
    expected.placements.insert(
        ssg::ObjectId::new("cup").expect("object"),
        ssg::RegionId::new("pantry").expect("region"),
    );
    let node = id("left-arm-place-cup");
    let good =
        r#"{"robot":{"region":"pantry"},"grippers":{"left":null},"objects":{"cup":"pantry"}}"#;
    let v = a
        .check(&prompt::check_request(
            &node,
            "Is the cup in the pantry?",
            &expected,
            Some(good),
            &[],
        ))
        .expect("no trap")
        .result
        .expect("a verdict");
    assert!(v.holds, "{}", v.explanation);
    let bad = r#"{"robot":{"region":"pantry"},"grippers":{"left":"cup"},"objects":{}}"#;
    let v = a
        .check(&prompt::check_request(
            &node,
            "Is the cup in the pantry?",
            &expected,
            Some(bad),
            &[],
        ))
        .expect("no trap")
        .result
        .expect("a verdict");
    assert!(!v.holds);
    assert!(
        v.explanation
            .contains("left gripper holds cup, expected nothing"),
        "{}",
        v.explanation
    );
    let none = a
        .check(&prompt::check_request(
            &node,
            "Is the cup in the pantry?",
            &expected,
            None,
            &[],
        ))
        .expect("no trap")
        .result;
    assert!(
        matches!(none, Err(AdapterError::NeedsLanguageModel(_))),
        "{none:?}"
    );
}

// ---------------------------------------------------------------- openai

#[test]
fn openai_compatible_round_trip() {
    let server = Server::start(vec![
        Reply::json(200, &plan_reply(GOOD_PLAN)),
        Reply::json(
            200,
            &plan_reply(r#"{"holds":true,"explanation":"the cup is on the shelf"}"#),
        ),
    ]);
    let mut a = start("openai-compatible", &openai_config(&server)).expect("starts");
    assert!(a.info().accepts_images);
    let call = a.plan(&network_request()).expect("no trap");
    let p = call.result.clone().expect("a plan");
    assert_eq!(
        steps(&p),
        [
            "left-arm-pick-cup",
            "navigate-to-pantry",
            "left-arm-place-cup"
        ]
    );
    assert_eq!(p.model, "test-model-2025");
    let u = call.usage.expect("usage");
    assert_eq!(
        (
            u.prompt_tokens,
            u.completion_tokens,
            u.reasoning_tokens,
            u.total_tokens
        ),
        (120, 30, Some(12), 150)
    );
    assert!(call.latency > Duration::ZERO);
    assert_eq!(call.http.len(), 1);
    assert_eq!(call.http[0].outcome, HttpOutcome::Status(200));
    assert!(call.http[0].credential_added);
    assert_no_secret(&a, &call);
    // The adapter logged the headers it set: no credential among them.
    let logged = call
        .logs
        .iter()
        .map(|l| l.message.as_str())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        logged.contains("content-type: application/json"),
        "{logged}"
    );
    assert!(
        !logged.to_ascii_lowercase().contains("authorization"),
        "{logged}"
    );

    let check = a
        .check(&prompt::check_request(
            &id("left-arm-place-cup"),
            "Is the cup in the pantry?",
            &cup_state(),
            None,
            &[image()],
        ))
        .expect("no trap");
    let v = check.result.expect("a verdict");
    assert!(v.holds);
    assert_eq!(v.usage.total_tokens, 150);

    let seen = server.seen();
    assert_eq!(seen.len(), 2);
    let r = &seen[0];
    assert_eq!(
        (r.method.as_str(), r.path.as_str()),
        ("POST", "/v1/chat/completions")
    );
    assert_eq!(
        r.headers.get("authorization").map(String::as_str),
        Some(&*format!("Bearer {SECRET}"))
    );
    assert_eq!(
        r.headers.get("content-type").map(String::as_str),
        Some("application/json")
    );
    let body = r.json();
    assert_eq!(body["model"], "test-model");
    assert_eq!(body["temperature"], 0.2);
    assert_eq!(body["max_tokens"], 256);
    assert_eq!(body["seed"], 7);
    assert_eq!(body["messages"][0]["role"], "system");
    assert_eq!(body["messages"][1]["role"], "user");
    let content = &body["messages"][1]["content"];
    assert_eq!(content[0]["type"], "text");
    assert!(
        content[0]["text"]
            .as_str()
            .unwrap_or_default()
            .contains("Instruction: bring the cup to the pantry")
    );
    assert_eq!(content[1]["type"], "image_url");
    assert!(
        content[1]["image_url"]["url"]
            .as_str()
            .unwrap_or_default()
            .starts_with("data:image/png;base64,iVBORw0KGgo")
    );
    let rf = &body["response_format"];
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["strict"], true);
    let nodes =
        &rf["json_schema"]["schema"]["properties"]["steps"]["items"]["properties"]["node"]["enum"];
    assert!(
        nodes
            .as_array()
            .is_some_and(|n| n.contains(&json!("navigate-to-pantry")))
    );
    assert_eq!(
        seen[1].json()["response_format"]["json_schema"]["name"],
        "verdict"
    );
}

fn plan_error(a: &mut Adapter) -> AdapterError {
    match a.plan(&network_request()).expect("no trap").result {
        Err(e) => e,
        Ok(p) => panic!("expected an error, got {p:?}"),
    }
}

#[test]
fn openai_compatible_errors_are_structured() {
    let big = "x".repeat(10_000);
    let server = Server::start(vec![
        Reply::json(429, &json!({"error": {"message": "slow down"}})).header("retry-after", "3"),
        Reply::json(503, &json!({"error": {"message": "overloaded"}})),
        Reply::json(
            200,
            &plan_reply(r#"{"steps":[{"node":"left-arm-pick-cup","args":{"#),
        ),
        Reply::json(
            200,
            &plan_reply("I think you should pick up the cup first."),
        ),
        Reply::json(200, &plan_reply(r#"{"steps":[]}"#)),
        Reply::json(
            200,
            &plan_reply(r#"{"steps":[{"node":"a","why":"because"}]}"#),
        ),
        Reply {
            body: br#"{"choices":[{"message":{"content":"{\"st"#.to_vec(),
            ..Reply::json(200, &json!({}))
        },
        Reply::json(200, &json!({ "padding": big })),
        Reply {
            unframed: true,
            ..Reply::json(200, &json!({ "padding": big }))
        },
        Reply::json(200, &plan_reply(&format!("```json\n{GOOD_PLAN}\n```"))),
    ]);
    let config = AdapterConfig {
        max_response_bytes: Some(4096),
        ..openai_config(&server)
    };
    let mut a = start("openai-compatible", &config).expect("starts");
    let e = plan_error(&mut a);
    assert!(matches!(e, AdapterError::RateLimited(Some(3))), "{e:?}");
    match plan_error(&mut a) {
        AdapterError::HttpStatus(f) => {
            assert_eq!(f.status, 503);
            assert!(f.body.contains("overloaded"), "{}", f.body);
        }
        other => panic!("{other:?}"),
    }
    let malformed = |e: AdapterError| match e {
        AdapterError::MalformedReply(m) => m.reason,
        other => panic!("expected malformed-reply, got {other:?}"),
    };
    let truncated = malformed(plan_error(&mut a));
    assert!(
        truncated.starts_with("truncated JSON at byte"),
        "{truncated}"
    );
    assert_eq!(
        malformed(plan_error(&mut a)),
        "the reply contains no JSON object"
    );
    let e = plan_error(&mut a);
    assert!(matches!(e, AdapterError::EmptyPlan), "{e:?}");
    assert!(malformed(plan_error(&mut a)).contains("unknown key \"why\""));
    assert!(malformed(plan_error(&mut a)).contains("truncated JSON"));
    for _ in 0..2 {
        match plan_error(&mut a) {
            AdapterError::Network(m) => {
                assert!(m.contains("exceeds the limit of 4096 bytes"), "{m}")
            }
            other => panic!("expected an oversized body, got {other:?}"),
        }
    }
    // Prose around a fenced plan is read by the tolerant fallback.
    let p = a
        .plan(&network_request())
        .expect("no trap")
        .result
        .expect("a plan");
    assert_eq!(p.steps.len(), 3);
}

#[test]
fn a_slow_back_end_times_out() {
    let server = Server::start(vec![Reply {
        delay: Duration::from_secs(3),
        ..Reply::json(200, &plan_reply(GOOD_PLAN))
    }]);
    let config = AdapterConfig {
        timeout_ms: Some(400),
        ..openai_config(&server)
    };
    let mut a = start("openai-compatible", &config).expect("starts");
    let call = a.plan(&network_request()).expect("no trap");
    assert!(
        matches!(call.result, Err(AdapterError::Timeout)),
        "{:?}",
        call.result
    );
    assert!(call.latency < Duration::from_secs(3), "{:?}", call.latency);
}

// ---------------------------------------------------------------- gemini

#[test]
fn gemini_round_trip_and_errors() {
    let reply = json!({
        "candidates": [{
            "content": { "role": "model", "parts": [
                { "text": "thinking about cups", "thought": true },
                { "text": GOOD_PLAN }
            ]},
            "finishReason": "STOP"
        }],
        "usageMetadata": {
            "promptTokenCount": 200,
            "candidatesTokenCount": 40,
            "thoughtsTokenCount": 25,
            "totalTokenCount": 265
        },
        "modelVersion": "gemini-test-001"
    });
    let server = Server::start(vec![
        Reply::json(200, &reply),
        Reply::json(500, &json!({"error": {"code": 500, "message": "internal"}})),
        Reply::json(429, &json!({"error": {"code": 429}})),
    ]);
    let config = AdapterConfig {
        endpoint: Some(server.url("/v1beta")),
        model: Some("gemini-test".into()),
        api_key_env: Some(KEY_VAR.into()),
        temperature: Some(0.0),
        max_tokens: Some(512),
        seed: Some(3),
        ..AdapterConfig::default()
    };
    let mut a = start("gemini", &config).expect("starts");
    let call = a.plan(&network_request()).expect("no trap");
    let p = call.result.clone().expect("a plan");
    assert_eq!(p.steps.len(), 3);
    assert_eq!(p.model, "gemini-test-001");
    let u = call.usage.expect("usage");
    assert_eq!(
        (
            u.prompt_tokens,
            u.completion_tokens,
            u.reasoning_tokens,
            u.total_tokens
        ),
        (200, 40, Some(25), 265)
    );
    assert_no_secret(&a, &call);
    match plan_error(&mut a) {
        AdapterError::HttpStatus(f) => assert_eq!(f.status, 500),
        other => panic!("{other:?}"),
    }
    let e = plan_error(&mut a);
    assert!(matches!(e, AdapterError::RateLimited(None)), "{e:?}");

    let seen = server.seen();
    let r = &seen[0];
    assert_eq!(r.path, "/v1beta/models/gemini-test:generateContent");
    assert_eq!(
        r.headers.get("x-goog-api-key").map(String::as_str),
        Some(SECRET)
    );
    assert!(!r.headers.contains_key("authorization"));
    let body = r.json();
    assert!(
        body["systemInstruction"]["parts"][0]["text"]
            .as_str()
            .is_some_and(|t| !t.is_empty())
    );
    let parts = &body["contents"][0]["parts"];
    assert!(
        parts[0]["text"]
            .as_str()
            .unwrap_or_default()
            .contains("Instruction:")
    );
    assert_eq!(parts[1]["inline_data"]["mime_type"], "image/png");
    assert!(
        parts[1]["inline_data"]["data"]
            .as_str()
            .unwrap_or_default()
            .starts_with("iVBORw0KGgo")
    );
    let gc = &body["generationConfig"];
    assert_eq!(gc["responseMimeType"], "application/json");
    assert_eq!(gc["responseSchema"]["type"], "OBJECT");
    assert_eq!(gc["maxOutputTokens"], 512);
    assert_eq!(gc["seed"], 3);
}

// ---------------------------------------------------------------- policy

#[test]
fn a_host_off_the_allow_list_is_denied_and_the_host_keeps_serving() {
    let server = Server::start(vec![Reply::json(200, &plan_reply(GOOD_PLAN))]);
    let denied = AdapterConfig {
        allow: Some(vec!["api.example.com".into()]),
        ..openai_config(&server)
    };
    let mut a = start("openai-compatible", &denied).expect("starts");
    for _ in 0..2 {
        let call = a.plan(&network_request()).expect("no trap");
        let want = format!(
            "host {} is not on this plugin's allow-list",
            server.authority()
        );
        match &call.result {
            Err(AdapterError::Network(m)) => assert_eq!(m, &want),
            other => panic!("expected a denial, got {other:?}"),
        }
        assert_eq!(call.http.len(), 1);
        assert_eq!(call.http[0].outcome, HttpOutcome::Denied);
        assert!(!call.http[0].credential_added);
    }
    assert!(server.seen().is_empty(), "nothing reached the server");

    // The same host, another adapter with the right list: served.
    let mut ok = start("openai-compatible", &openai_config(&server)).expect("starts");
    let p = ok
        .plan(&network_request())
        .expect("no trap")
        .result
        .expect("a plan");
    assert_eq!(p.steps.len(), 3);
    assert_eq!(server.seen().len(), 1);
}

#[test]
fn a_missing_key_variable_fails_at_start() {
    let config = AdapterConfig {
        endpoint: Some("http://127.0.0.1:9/v1".into()),
        model: Some("m".into()),
        api_key_env: Some("MOMASTAGE_TEST_UNSET_VARIABLE".into()),
        ..AdapterConfig::default()
    };
    let err = start("openai-compatible", &config).expect_err("no key");
    assert!(
        format!("{err:#}").contains("MOMASTAGE_TEST_UNSET_VARIABLE"),
        "{err:#}"
    );
    let err = start("openai-compatible", &AdapterConfig::default()).expect_err("no endpoint");
    assert!(format!("{err:#}").contains("endpoint"), "{err:#}");
}

// ---------------------------------------------------------------- secrets

/// Whether `needle` occurs in `hay`.
fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

#[test]
fn the_key_never_reaches_an_adapters_memory_and_travels_only_in_the_header_the_host_adds() {
    // A runtime of its own that keeps core dumps, so the adapter's linear
    // memories can be read after its call.
    let runtime = Runtime::with_options(momastage_runtime::engine::RuntimeOptions {
        coredumps: true,
        ..momastage_runtime::engine::RuntimeOptions::default()
    })
    .expect("runtime");
    let files: Vec<_> = ["openai-compatible", "gemini"]
        .into_iter()
        .map(plugin)
        .collect();
    let report = Loader::new(&runtime)
        .expect("loader")
        .load_files(&files, None);
    assert!(report.failures.is_empty(), "{:?}", report.failures);

    let gemini_reply = json!({
        "candidates": [{
            "content": { "role": "model", "parts": [{ "text": GOOD_PLAN }] },
            "finishReason": "STOP"
        }],
        "usageMetadata": { "promptTokenCount": 1, "candidatesTokenCount": 1, "totalTokenCount": 2 },
        "modelVersion": "gemini-test-001"
    });
    for (name, reply, header, value, base) in [
        (
            "openai-compatible",
            plan_reply(GOOD_PLAN),
            "authorization",
            format!("Bearer {SECRET}"),
            "/v1",
        ),
        (
            "gemini",
            gemini_reply,
            "x-goog-api-key",
            SECRET.to_owned(),
            "/v1beta",
        ),
    ] {
        let server = Server::start(vec![Reply::json(200, &reply)]);
        let config = AdapterConfig {
            endpoint: Some(server.url(base)),
            model: Some("test-model".into()),
            api_key_env: Some(KEY_VAR.into()),
            timeout_ms: Some(10_000),
            ..AdapterConfig::default()
        };
        let p = adapter::find(&report, name).expect("adapter loaded");
        let mut a = Adapter::start_with_env(&runtime, p, name, &config, &env).expect("starts");
        let call = a.plan(&network_request()).expect("no trap");
        assert!(call.result.is_ok(), "{name}: {:?}", call.result);
        assert_no_secret(&a, &call);

        // Every linear memory of the adapter's store after the call.
        let memories = a.linear_memories().expect("memories");
        assert!(!memories.is_empty(), "{name}: no memory read");
        // The scan sees what the guest handled: the instruction it was
        // given and the plan it read from the reply.
        assert!(
            memories
                .iter()
                .any(|m| contains(m, b"bring the cup to the pantry")),
            "{name}: the instruction is not in the memories read"
        );
        assert!(
            memories.iter().any(|m| contains(m, b"navigate-to-pantry")),
            "{name}: the reply is not in the memories read"
        );
        for (i, m) in memories.iter().enumerate() {
            assert!(
                !contains(m, SECRET.as_bytes()),
                "{name}: the key is in linear memory {i} ({} bytes)",
                m.len()
            );
        }

        // On the wire: the key exactly once, in the header the host added,
        // and nowhere else (no other header, not the path or query, not
        // the body).
        let seen = server.seen();
        assert_eq!(seen.len(), 1, "{name}");
        let r = &seen[0];
        assert_eq!(
            r.headers.get(header),
            Some(&value),
            "{name}: {:?}",
            r.headers
        );
        for (k, v) in &r.headers {
            assert!(
                k == header || !v.contains(SECRET),
                "{name}: the key in header {k}"
            );
        }
        assert!(!r.path.contains(SECRET), "{name}: the key in {}", r.path);
        assert!(
            !contains(&r.body, SECRET.as_bytes()),
            "{name}: the key in the body"
        );
    }
}
