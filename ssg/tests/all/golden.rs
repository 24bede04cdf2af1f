//! Golden files for structured outputs. `UPDATE_GOLDEN=1` rewrites them.

use std::path::PathBuf;

use momastage_ssg::{PlanStep, VerifyOptions, parse_plan};

use crate::kitchen;

pub fn check(name: &str, actual: &str) {
    let path = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("tests/golden")
        .join(name);
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, actual).expect("write golden");
        return;
    }
    let expected = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("missing golden {name}; run with UPDATE_GOLDEN=1"));
    assert!(
        expected == actual,
        "golden {name} differs; rerun with UPDATE_GOLDEN=1 and review the diff\n--- expected\n{expected}\n--- actual\n{actual}"
    );
}

fn plan(text: &str) -> Vec<PlanStep> {
    parse_plan(text).expect("plan parses").0
}

#[test]
fn kitchen_stats() {
    let g = kitchen::graph();
    check(
        "kitchen-stats.json",
        &(serde_json::to_string_pretty(&g.stats()).expect("json") + "\n"),
    );
    let s = g.stats();
    assert_eq!((s.semantic_nodes, s.action_nodes), (16, 6));
    assert_eq!(s.semantic_edges, 63);
    assert_eq!(s.declared_edges, 63);
}

#[test]
fn topology_text() {
    let g = kitchen::graph();
    let topo = g.extract_topology(
        "Put the cup on the dining table",
        &kitchen::vocabulary(),
        Some(&kitchen::rid("dining-table")),
    );
    check("topology-cup.txt", &g.render_topology(&topo));
    check(
        "topology-cup.json",
        &(serde_json::to_string_pretty(&topo).expect("json") + "\n"),
    );
    let all = g.topology();
    check("topology-full.txt", &g.render_topology(&all));
    let none = g.extract_topology("Tidy up, please", &kitchen::vocabulary(), None);
    assert!(none.fallback.is_some());
    assert_eq!(none.nodes, all.nodes);
}

#[test]
fn full_text_json_dot() {
    let g = kitchen::graph();
    check("kitchen-full.txt", &g.render_full());
    check("kitchen-flat.txt", &g.render_flat());
    check("kitchen.json", &(g.to_json().expect("json") + "\n"));
    check("kitchen.dot", &g.to_dot(None));
    let topo = g.extract_topology(
        "bring the plate to the table",
        &kitchen::vocabulary(),
        Some(&kitchen::rid("pantry")),
    );
    check("topology-plate.dot", &g.to_dot(Some(&topo)));
    check(
        "agnostic-full.txt",
        &kitchen::agnostic_graph().render_full(),
    );
}

#[test]
fn verification_errors() {
    let g = kitchen::graph();
    let c0 = kitchen::start("pantry");
    let mut out = String::new();
    let cases = [
        // The sentence of DESIGN.md: the left gripper already holds the cup.
        "left-arm-pick-cup\nleft-arm-pick-bowl",
        "navigate-from-pantry-to-dining-table\nleft-arm-pick-blue-plate",
        "left-arm-pick-plate",
        "left-arm-pick-cup\nnavigate-from-cupboard-to-dining-table",
        "left-arm-place-cup",
        "right-arm-pick-cup\nright-arm-place-bowl",
        "left-arm-pick-cup\nleft-arm-place-cup\nleft-arm-pick-cup\nleft-arm-pick-bowl\nretract-arm-left(x=y)",
        "navigate-from-pantry-to-dining-table\nnavigate-from-pantry-to-dining-table",
    ];
    for text in cases {
        let r = g
            .verify_with(&c0, &plan(text), &VerifyOptions::default().collect_all())
            .expect_err("rejected");
        out.push_str(&format!("# {}\n", text.replace('\n', " ; ")));
        for c in &r.conflicts {
            out.push_str(&c.message);
            out.push('\n');
        }
    }
    check("conflicts.txt", &out);
    let r = g
        .verify(&c0, &plan("navigate-from-pantry-to-dining-table\nright-arm-pick-cup\nleft-arm-pick-blue-plate"))
        .expect_err("rejected");
    check(
        "conflict.json",
        &(serde_json::to_string_pretty(&r).expect("json") + "\n"),
    );
}

#[test]
fn accepted_trace() {
    let g = kitchen::graph();
    let c0 = kitchen::start("pantry");
    let ok = g
        .verify(
            &c0,
            &plan("left-arm-pick-cup\nright-arm-pick-bowl\nnavigate-from-pantry-to-dining-table\nleft-arm-place-cup\nright-arm-place-bowl"),
        )
        .expect("accepted");
    check(
        "trace.json",
        &(serde_json::to_string_pretty(&ok).expect("json") + "\n"),
    );
}

#[test]
fn lint_output() {
    let g = kitchen::graph();
    let lints: Vec<String> = g.lint().iter().map(ToString::to_string).collect();
    check("kitchen-lint.txt", &(lints.join("\n") + "\n"));
}
