//! The evaluation end to end through the CLI: the `smoke` protocol against
//! a scripted model whose first proposal is wrong, its report with every
//! table, and the results of a sharded-then-merged run and of an
//! interrupted-then-resumed run equal to those of one uninterrupted run.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use momastage_tests::server::{Reply, Seen, Server};
use momastage_tests::{host_binary, plugins_dir, shared_cache};
use serde_json::{Value, json};

const GROUND_TRUTH: [&str; 4] = [
    "navigate-from-dining-table-to-kitchen-counter",
    "pick-milk",
    "navigate-from-kitchen-counter-to-fridge",
    "place-milk",
];

fn eval(dir: &Path, args: &[&str]) -> Output {
    Command::new(host_binary())
        .arg("eval")
        .args(args)
        .arg("--plugins")
        .arg(plugins_dir())
        .arg("--quiet")
        .current_dir(dir)
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .env_remove("MOMASTAGE_CONFIG")
        .output()
        .expect("run momastage-host eval")
}

fn ok(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// Every episode's record (JSON) by id; timings left out.
fn records(db: &Path) -> BTreeMap<String, Value> {
    let conn = rusqlite::Connection::open(db).expect("open results");
    let mut stmt = conn
        .prepare("SELECT id, record FROM episodes")
        .expect("episodes table");
    stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?)))
        .expect("query")
        .map(|r| {
            let (id, body) = r.expect("row");
            (id, serde_json::from_str(&body).expect("record JSON"))
        })
        .collect()
}

fn chat(content: &str) -> Reply {
    Reply::chat(content)
}

fn plan(nodes: &[&str]) -> String {
    let steps: Vec<Value> = nodes
        .iter()
        .map(|n| json!({ "node": n, "args": {} }))
        .collect();
    json!({ "steps": steps }).to_string()
}

/// A model that forgets the pick in every first proposal, and proposes
/// the ground truth when asked to repair; every scene check holds.
fn scripted() -> Server {
    Server::respond(|seen: &Seen, _| {
        let body = String::from_utf8_lossy(&seen.body);
        if body.contains("You check whether a robot skill") {
            return chat(r#"{"holds":true,"explanation":"the scene shows it"}"#);
        }
        if body.contains("rejected by verification") {
            chat(&plan(&GROUND_TRUTH))
        } else {
            chat(&plan(&[GROUND_TRUTH[0], GROUND_TRUTH[2], GROUND_TRUTH[3]]))
        }
    })
}

#[test]
fn smoke_against_a_scripted_model_reports_every_table_with_the_repair_counted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let server = scripted();
    std::fs::write(
        dir.path().join("host.toml"),
        format!(
            "[adapters.scripted]\nplugin = \"openai-compatible\"\nendpoint = \"{}\"\nmodel = \"scripted\"\ntimeout-ms = 10000\nrequests-per-minute = 60000\ntokens-per-minute = 10000000\n",
            server.url("/v1")
        ),
    )
    .expect("config");
    let stdout = ok(&eval(
        dir.path(),
        &[
            "smoke",
            "--adapter",
            "scripted",
            "--config",
            "host.toml",
            "--jobs",
            "2",
        ],
    ));
    assert!(stdout.contains("12 of 12 episodes done"), "{stdout}");
    // Every request the server saw went through the adapter's limiter.
    let calls = server.seen().len();
    assert!(
        stdout.contains(&format!("scripted: {calls} calls, ")),
        "{calls} requests: {stdout}"
    );

    let recs = records(&dir.path().join("eval/smoke.sqlite"));
    assert_eq!(recs.len(), 12);
    for (id, r) in &recs {
        assert_eq!(r["oracle"], false, "{id}");
        let gt: Vec<Value> = GROUND_TRUTH.iter().map(|s| json!(s)).collect();
        assert_eq!(r["ground_truth"], json!(gt), "{id}");
        if r["key"]["method"] == "momastage" {
            // Wrong first, repaired from the structured error: two calls.
            assert_eq!(
                r["first_proposal"].as_array().map(Vec::len),
                Some(3),
                "{id}"
            );
            assert_eq!(r["accepted"], json!(gt), "{id}");
            assert_eq!(r["usage"]["calls"], 2, "{id}");
            assert_eq!(r["usage"]["prompt_tokens"], 200, "{id}");
        }
        if r["key"]["method"] == "vlm-direct" {
            assert_eq!(r["execution"], Value::Null, "planned only: {id}");
            assert_eq!(r["accepted"].as_array().map(Vec::len), Some(3), "{id}");
        }
    }

    let md = std::fs::read_to_string(dir.path().join("eval/smoke/tables.md")).expect("tables.md");
    for title in [
        "## Table 1 — planning validity",
        "## Table 2 — survival@k",
        "## Table 3 — planning cost",
        "## Table 4 — initial / final planning validity",
        "## Table 5 — terminal failure modes",
        "## Kitchen tiers",
        "## Every cell of smoke",
    ] {
        assert!(md.contains(title), "{title} missing:\n{md}");
    }
    assert!(md.contains("- adapters: scripted"), "{md}");
    assert!(
        md.contains("- adapter scripted: plugin openai-compatible, model scripted"),
        "{md}"
    );
    assert!(md.contains("RL:Per_Obj: paper"), "{md}");
    assert!(
        md.contains("momastage-skill-navigate"),
        "the plugins are named: {md}"
    );
    // The model's cells: momastage's first proposals all wrong, every
    // accepted plan right; vlm-direct's plan is its wrong first proposal.
    let row = md
        .lines()
        .find(|l| l.contains("put-milk-away momastage [scripted]"))
        .expect("the momastage cell");
    assert!(row.contains("| 4.0 | 0.0 ± 0.0 | 100.0 ± 0.0 |"), "{row}");
    let row = md
        .lines()
        .find(|l| l.contains("put-milk-away vlm-direct [scripted]"))
        .expect("the vlm-direct cell");
    assert!(row.contains("| 4.0 | 0.0 ± 0.0 | 0.0 ± 0.0 |"), "{row}");
    let csv = std::fs::read_to_string(dir.path().join("eval/smoke/tables.csv")).expect("csv");
    assert!(csv.starts_with("table,row,column,value,std,paper,paper_std,difference\n"));
    let html = std::fs::read_to_string(dir.path().join("eval/smoke/report.html")).expect("html");
    assert!(html.contains("<svg"), "the plots are inline");
    assert!(
        dir.path()
            .join("eval/smoke/survival-put-milk-away-rl-per-obj.svg")
            .exists()
    );
    let json: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("eval/smoke/report.json")).expect("json"),
    )
    .expect("report JSON");
    assert_eq!(json["tables"].as_array().map(Vec::len), Some(7));

    // `eval report` regenerates the same tables from the database.
    ok(&Command::new(host_binary())
        .args(["eval", "report", "eval/smoke.sqlite", "--out", "again"])
        .current_dir(dir.path())
        .output()
        .expect("eval report"));
    let again = std::fs::read_to_string(dir.path().join("again/tables.md")).expect("again");
    let strip = |s: &str| -> String {
        // Planning times are wall clock; every other cell must agree.
        s.lines()
            .filter(|l| !l.contains("Table 3") && !l.contains('['))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&again), strip(&md));
}

#[test]
fn sharded_and_merged_or_interrupted_and_resumed_equals_one_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    ok(&eval(
        d,
        &["smoke", "--results", "whole.sqlite", "--out", "whole"],
    ));
    let whole = records(&d.join("whole.sqlite"));
    assert_eq!(whole.len(), 12);
    let md = std::fs::read_to_string(d.join("whole/tables.md")).expect("tables");
    assert!(md.contains("**Planned by an oracle.**"), "{md}");

    ok(&eval(
        d,
        &[
            "smoke",
            "--shard",
            "1/2",
            "--results",
            "a.sqlite",
            "--out",
            "a",
        ],
    ));
    ok(&eval(
        d,
        &[
            "smoke",
            "--shard",
            "2/2",
            "--results",
            "b.sqlite",
            "--out",
            "b",
        ],
    ));
    assert_eq!(records(&d.join("a.sqlite")).len(), 6);
    let out = Command::new(host_binary())
        .args(["eval", "merge", "merged.sqlite", "a.sqlite", "b.sqlite"])
        .current_dir(d)
        .output()
        .expect("merge");
    let stdout = ok(&out);
    assert!(stdout.contains("12 episodes added, 12 in all"), "{stdout}");
    assert_eq!(
        records(&d.join("merged.sqlite")),
        whole,
        "sharded + merged = one run"
    );

    // Interrupted after 5 episodes, then resumed: the same 12 records.
    let first = ok(&eval(
        d,
        &[
            "smoke",
            "--limit",
            "5",
            "--results",
            "r.sqlite",
            "--out",
            "r",
        ],
    ));
    assert!(first.contains("5 of 12 episodes done"), "{first}");
    let second = ok(&eval(d, &["smoke", "--results", "r.sqlite", "--out", "r"]));
    assert!(
        second.contains("12 of 12 episodes done (7 this run, 5 skipped"),
        "{second}"
    );
    assert_eq!(
        records(&d.join("r.sqlite")),
        whole,
        "interrupted + resumed = one run"
    );

    // A results file of one protocol refuses another.
    let other = d.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(momastage_tests::root().join("host/eval/protocols/smoke.toml"))
            .expect("smoke")
            .replace("episodes = 2", "episodes = 1"),
    )
    .expect("write");
    let out = eval(d, &["other.toml", "--results", "r.sqlite"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("holds the results of protocol \"smoke\""),
        "{err}"
    );
}

#[test]
fn an_evaluation_recorded_to_cassettes_replays_offline_to_the_same_records() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let server = scripted();
    let config = |endpoint: &str| {
        format!(
            "[adapters.scripted]\nplugin = \"openai-compatible\"\nendpoint = \"{endpoint}\"\nmodel = \"scripted\"\ntimeout-ms = 10000\n"
        )
    };
    std::fs::write(d.join("live.toml"), config(&server.url("/v1"))).expect("config");
    let run = |config: &str, results: &str, cassettes: (&str, &str)| {
        ok(&eval(
            d,
            &[
                "smoke",
                "--adapter",
                "scripted",
                "--config",
                config,
                "--results",
                results,
                "--out",
                &format!("{results}.out"),
                cassettes.0,
                cassettes.1,
            ],
        ))
    };
    run("live.toml", "recorded.sqlite", ("--record", "cassettes"));
    let recorded = records(&d.join("recorded.sqlite"));
    assert_eq!(recorded.len(), 12);
    let files = std::fs::read_dir(d.join("cassettes"))
        .expect("cassettes")
        .count();
    assert_eq!(files, 12, "one cassette per episode");

    // Offline: the endpoint now refuses every connection.
    std::fs::write(d.join("offline.toml"), config("http://127.0.0.1:9/v1")).expect("config");
    run("offline.toml", "replayed.sqlite", ("--replay", "cassettes"));
    assert_eq!(records(&d.join("replayed.sqlite")), recorded);
}
