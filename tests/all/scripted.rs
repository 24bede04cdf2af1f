//! End-to-end runs with scripted model replies: the real
//! `openai-compatible` adapter component talks to a local server that
//! answers from a script, so the planner's repair loop, the baselines'
//! feedback and the executor's guard are exercised as a model would drive
//! them, through the CLI, on the simulated Cobot Magic.

use std::path::Path;
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};

use momastage_tests::server::{Reply, Seen, Server};
use momastage_tests::{host_binary, newest_run, plugins_dir, shared_cache};
use serde_json::{Value, json};

fn chat(content: &str) -> Reply {
    Reply::chat(content)
}

fn plan_json(nodes: &[&str]) -> String {
    let steps: Vec<Value> = nodes
        .iter()
        .map(|n| json!({ "node": n, "args": {} }))
        .collect();
    json!({ "steps": steps }).to_string()
}

/// Whether a request is a scene check (the check prompt) or a plan.
fn is_check(seen: &Seen) -> bool {
    String::from_utf8_lossy(&seen.body).contains("You check whether a robot skill")
}

/// A server that answers plan requests from `plans` in order (the last
/// one again when they run out) and every scene check with "holds".
fn model(plans: Vec<String>) -> (Server, Arc<Mutex<Vec<String>>>) {
    let prompts = Arc::new(Mutex::new(Vec::new()));
    let log = prompts.clone();
    let server = Server::respond(move |seen, _| {
        if is_check(seen) {
            return chat(r#"{"holds":true,"explanation":"the scene shows it"}"#);
        }
        let mut log = log.lock().expect("prompts");
        let body: Value = serde_json::from_slice(&seen.body).unwrap_or(Value::Null);
        log.push(body["messages"].to_string());
        let i = (log.len() - 1).min(plans.len() - 1);
        chat(&plans[i])
    });
    (server, prompts)
}

/// As [`model`], but scene checks are answered from `checks` in order
/// ("holds" once they run out).
fn model_with_checks(plans: Vec<String>, checks: Vec<bool>) -> Server {
    let asked = Arc::new(Mutex::new((0usize, 0usize)));
    Server::respond(move |seen, _| {
        let mut n = asked.lock().expect("counts");
        if is_check(seen) {
            let holds = checks.get(n.1).copied().unwrap_or(true);
            n.1 += 1;
            return chat(&if holds {
                r#"{"holds":true,"explanation":"the scene shows it"}"#.to_owned()
            } else {
                r#"{"holds":false,"explanation":"the door is still shut"}"#.to_owned()
            });
        }
        let i = n.0.min(plans.len() - 1);
        n.0 += 1;
        chat(&plans[i])
    })
}

fn run(db: &Path, server: &Server, args: &[&str]) -> Output {
    let dir = db.parent().expect("db dir");
    let config = dir.join("momastage.toml");
    std::fs::write(
        &config,
        format!(
            "[adapters.scripted]\nplugin = \"openai-compatible\"\nendpoint = \"{}\"\nmodel = \"scripted\"\ntimeout-ms = 10000\n",
            server.url("/v1")
        ),
    )
    .expect("write config");
    Command::new(host_binary())
        .arg("run")
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--db")
        .arg(db)
        .arg("--config")
        .arg(&config)
        .args(["--adapter", "scripted"])
        .args(args)
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .output()
        .expect("run momastage-host")
}

fn nodes_run(events: &[(String, Value)]) -> Vec<String> {
    events
        .iter()
        .filter(|(k, _)| k == "step-finished")
        .map(|(_, v)| v["node"].as_str().unwrap_or_default().to_owned())
        .collect()
}

const GROUND_TRUTH: [&str; 4] = [
    "left-arm-pick-blue-plate",
    "navigate-from-dining-table-to-cupboard",
    "left-arm-place-blue-plate",
    "navigate-from-cupboard-to-dining-table",
];

#[test]
fn an_invalid_proposal_is_rejected_with_its_structured_error_and_the_repair_runs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    // First the model forgets to pick the plate up; then it repairs.
    let (server, prompts) = model(vec![
        plan_json(&[
            "navigate-from-dining-table-to-cupboard",
            "left-arm-place-blue-plate",
            "navigate-from-cupboard-to-dining-table",
        ]),
        plan_json(&GROUND_TRUTH),
    ]);
    let out = run(&db, &server, &["--task", "easy-plate-to-cupboard"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let log = newest_run(&db);
    assert_eq!(log.status, "succeeded");
    // The rejection names the step, the node, the gripper and both sides.
    let rejected = &log.verdicts[0];
    assert!(rejected.starts_with("rejected:"), "{rejected}");
    assert!(
        rejected.contains(
            "step 2 left-arm-place-blue-plate: left gripper holds nothing, requires blue-plate"
        ),
        "{rejected}"
    );
    assert!(
        log.verdicts[1].starts_with("accepted:"),
        "{:?}",
        log.verdicts
    );
    // The repair request carried the structured error back to the model.
    let prompts = prompts.lock().expect("prompts").clone();
    assert_eq!(prompts.len(), 2, "one proposal and one repair");
    assert!(!prompts[0].contains("rejected by verification"));
    assert!(
        prompts[1].contains("rejected by verification"),
        "{}",
        prompts[1]
    );
    assert!(
        prompts[1].contains("left gripper holds nothing, requires blue-plate"),
        "{}",
        prompts[1]
    );
    // The paper's profile: the structured error and nothing the model
    // could not have seen — no repair hint, no symbolic state, no goals.
    for p in &prompts {
        for hidden in ["suggestion:", "Current state:", "Goals:"] {
            assert!(!p.contains(hidden), "{hidden} in\n{p}");
        }
    }
    // Only the repaired plan moved the robot.
    assert_eq!(nodes_run(&log.events), GROUND_TRUTH);
    assert!(stdout.contains("goals met: 3 of 3"), "{stdout}");
}

#[test]
fn sayplan_repairs_from_the_scene_graph_and_the_host_refuses_what_the_embodiment_cannot_do() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (server, prompts) = model(vec![
        // The bowl is in the cupboard, not at the table: the scene graph
        // sees that.
        plan_json(&["left-arm-pick-bowl"]),
        // Two objects in one gripper: the scene graph cannot see that.
        plan_json(&[
            "left-arm-pick-blue-plate",
            "navigate-from-dining-table-to-cupboard",
            "left-arm-pick-bowl",
            "left-arm-place-blue-plate",
            "navigate-from-cupboard-to-dining-table",
        ]),
    ]);
    let out = run(
        &db,
        &server,
        &["--task", "easy-plate-to-cupboard", "--method", "sayplan"],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");

    let log = newest_run(&db);
    assert_eq!(log.status, "failed");
    let first = &log.verdicts[0];
    assert!(
        first.starts_with("rejected by the scene-graph simulator:"),
        "{first}"
    );
    assert!(first.contains("bowl is in cupboard"), "{first}");
    let second = &log.verdicts[1];
    assert!(second.contains("the plan runs unverified"), "{second}");
    assert!(second.contains("left gripper holds blue-plate"), "{second}");
    let prompts = prompts.lock().expect("prompts").clone();
    assert!(prompts[0].contains("scene graph:"), "{}", prompts[0]);
    assert!(
        prompts[1].contains("failed in the scene-graph simulator"),
        "{}",
        prompts[1]
    );
    // Open loop: the two feasible steps ran, the third was refused before
    // anything moved, and nothing was replanned.
    assert_eq!(
        nodes_run(&log.events),
        [
            "left-arm-pick-blue-plate",
            "navigate-from-dining-table-to-cupboard"
        ]
    );
    assert!(!log.events.iter().any(|(k, _)| k == "replanned"));
    let (_, end) = log.events.last().expect("events");
    assert_eq!(end["end"]["end"], "failed");
    let reason = end["end"]["reason"].as_str().unwrap_or_default();
    assert!(
        reason.contains("left gripper holds blue-plate, requires free"),
        "{reason}"
    );
}

/// The paper's closed loop: a scene check that says the fridge did not
/// open is a deviation, recovered from c_obs (where the fridge is still
/// shut) by running the opener again.
#[test]
fn a_failed_semantic_check_is_recovered_from_what_was_observed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let gt = [
        "navigate-from-dining-table-to-fridge-front",
        "open-fridge",
        "navigate-from-fridge-front-to-fridge",
        "pick-yogurt",
        "navigate-from-fridge-to-dining-table",
        "place-yogurt",
        "navigate-from-dining-table-to-fridge-front",
        "close-fridge",
    ];
    let server = model_with_checks(vec![plan_json(&gt)], vec![false]);
    let out = run(
        &db,
        &server,
        &["--scene", "set-table-per-object", "--task", "fetch-yogurt"],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let log = newest_run(&db);
    assert_eq!(
        log.status,
        "succeeded",
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let deviation = log
        .events
        .iter()
        .find(|(k, _)| k == "deviation")
        .map(|(_, v)| v)
        .expect("a deviation");
    assert_eq!(deviation["node"], "open-fridge");
    let m = deviation["mismatches"][0].as_str().unwrap_or_default();
    assert!(
        m.starts_with("semantic check: the scene does not show it"),
        "{m}"
    );
    let opened = nodes_run(&log.events)
        .iter()
        .filter(|n| *n == "open-fridge")
        .count();
    assert_eq!(opened, 2, "the opener ran again");
    let summary = log.summary.expect("summary");
    assert_eq!(summary["deviations"], 1);
    assert!(summary["terminal"].is_null());
}

/// VLM-Direct is unverified: a skill the model made up is recorded and
/// fails the run at its step, nothing having moved for it.
#[test]
fn vlm_direct_runs_a_made_up_skill_as_the_failure_it_is() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let bodies = Arc::new(Mutex::new(Vec::new()));
    let seen = bodies.clone();
    let reply = plan_json(&[
        "left-arm-pick-blue-plate",
        "teleport-to-cupboard",
        "left-arm-place-blue-plate",
    ]);
    let server = Server::respond(move |s, _| {
        seen.lock()
            .expect("bodies")
            .push(String::from_utf8_lossy(&s.body).into_owned());
        chat(&reply)
    });
    let out = run(
        &db,
        &server,
        &["--task", "easy-plate-to-cupboard", "--method", "vlm-direct"],
    );
    assert_eq!(out.status.code(), Some(1));
    let log = newest_run(&db);
    assert_eq!(log.status, "failed");
    assert_eq!(nodes_run(&log.events), ["left-arm-pick-blue-plate"]);
    let deviation = log
        .events
        .iter()
        .find(|(k, _)| k == "deviation")
        .map(|(_, v)| v)
        .expect("a deviation");
    assert_eq!(deviation["node"], "teleport-to-cupboard");
    // One request, whose reply schema does not enumerate the skill ids:
    // the model was free to name a skill the graph does not have.
    let bodies = bodies.lock().expect("bodies").clone();
    assert_eq!(bodies.len(), 1);
    let body: Value = serde_json::from_str(&bodies[0]).expect("request JSON");
    let node = &body["response_format"]["json_schema"]["schema"]["properties"]["steps"]["items"]["properties"]
        ["node"];
    assert_eq!(node["type"], "string", "{body}");
    assert!(node.get("enum").is_none(), "{node}");
    // The plan's verdict records what verification would have said.
    assert!(
        log.verdicts[0].contains("unknown-skill") || log.verdicts[0].contains("unknown skill"),
        "{:?}",
        log.verdicts
    );
}

/// An unverified plan that drives away before picking: the place is
/// blocked by its unmet precondition — PTF.
#[test]
fn an_open_loop_step_blocked_by_its_precondition_is_ptf() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (server, _) = model(vec![plan_json(&[
        "navigate-from-dining-table-to-cupboard",
        "left-arm-place-blue-plate",
    ])]);
    let out = run(
        &db,
        &server,
        &["--task", "easy-plate-to-cupboard", "--method", "vlm-direct"],
    );
    assert_eq!(out.status.code(), Some(1));
    let log = newest_run(&db);
    assert_eq!(log.status, "failed");
    assert_eq!(
        nodes_run(&log.events),
        ["navigate-from-dining-table-to-cupboard"]
    );
    assert_eq!(log.summary.expect("summary")["terminal"], "PTF");
}

/// `momastage-bridge`: the host bridges a broken proposal with the SSG
/// search and takes the bridged plan when it verifies — the model is asked
/// once, never to repair.
#[test]
fn momastage_bridge_repairs_a_broken_plan_with_no_model_call() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    // The drive to the cupboard is missing: the place there cannot run.
    let (server, prompts) = model(vec![plan_json(&[
        "left-arm-pick-blue-plate",
        "left-arm-place-blue-plate",
        "navigate-from-cupboard-to-dining-table",
    ])]);
    let out = run(
        &db,
        &server,
        &[
            "--task",
            "easy-plate-to-cupboard",
            "--method",
            "momastage-bridge",
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = newest_run(&db);
    assert_eq!(log.status, "succeeded");
    // One plan request: the proposal. No repair request was sent.
    assert_eq!(prompts.lock().expect("prompts").len(), 1);
    assert!(
        log.verdicts[0].starts_with("rejected:"),
        "{:?}",
        log.verdicts
    );
    let bridged = log
        .verdicts
        .iter()
        .find(|v| v.starts_with("accepted:"))
        .expect("an accepted bridge");
    assert!(
        bridged.contains("navigate-from-dining-table-to-cupboard"),
        "{bridged}"
    );
    assert_eq!(nodes_run(&log.events), GROUND_TRUTH);
    // The run log counts the proposal as the only planning call; the
    // rest are the scene checks of the run.
    let checks = log
        .events
        .iter()
        .filter(|(k, _)| k == "semantic-check")
        .count();
    assert_eq!(db_totals(&db), 1 + i64::try_from(checks).expect("count"));
}

/// The model calls the newest run of `db` made, as the run log totals them.
fn db_totals(db: &Path) -> i64 {
    let log = momastage_core::db::RunDb::open(db).expect("run db");
    let row = log.runs().expect("runs").into_iter().next().expect("a run");
    row.totals.expect("totals at the end").model_calls
}

/// A run recorded to a cassette replays offline: the same verdicts, steps,
/// tokens and outcome, without a request to the model; a replay asked a
/// different question stops naming the first difference.
#[test]
fn a_recorded_run_replays_from_its_cassette_without_the_model() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let cassette = dir.path().join("run.cassette.jsonl");
    let cassette_arg = cassette.to_string_lossy().into_owned();
    // A broken first proposal, then the repair.
    let (server, prompts) = model(vec![
        plan_json(&[
            "navigate-from-dining-table-to-cupboard",
            "left-arm-place-blue-plate",
            "navigate-from-cupboard-to-dining-table",
        ]),
        plan_json(&GROUND_TRUTH),
    ]);
    let task = ["--task", "easy-plate-to-cupboard"];
    let out = run(
        &db,
        &server,
        &[&task[..], &["--record", &cassette_arg]].concat(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let recorded = newest_run(&db);
    let asked = prompts.lock().expect("prompts").len();
    assert_eq!(asked, 2);

    let out = run(
        &db,
        &server,
        &[&task[..], &["--replay", &cassette_arg]].concat(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        prompts.lock().expect("prompts").len(),
        asked,
        "the replay sent nothing to the model"
    );
    let replayed = newest_run(&db);
    assert_eq!(replayed.status, recorded.status);
    assert_eq!(replayed.verdicts, recorded.verdicts);
    assert_eq!(nodes_run(&replayed.events), nodes_run(&recorded.events));
    assert_eq!(db_totals(&db), {
        let log = momastage_core::db::RunDb::open(&db).expect("run db");
        let rows = log.runs().expect("runs");
        rows[1].totals.expect("totals").model_calls
    });

    // Another task asks other questions: the replay refuses to answer them.
    let out = run(
        &db,
        &server,
        &["--task", "easy-bread-to-table", "--replay", &cassette_arg],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("request 1 (plan) has another prompt than recorded"),
        "{stderr}"
    );
    assert!(stderr.contains("run.cassette.jsonl"), "{stderr}");
}
