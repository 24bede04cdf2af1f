//! Loading real built components through the host.

use std::path::Path;
use std::process::Command;

use momastage_runtime::engine::Runtime;
use momastage_runtime::plugin::{LoadReport, Loader, PluginKind};
use momastage_scene::Scene;
use momastage_tests::{copy_component, host_binary, plugin, plugins_dir, program, shared_cache};

fn kitchen() -> Scene {
    Scene::load("cobot-magic-kitchen").expect("the kitchen scene is built in")
}

fn load(dir: &Path, scene: Option<&Scene>, cache: &Path) -> LoadReport {
    let runtime = Runtime::new(Some(cache.to_owned())).expect("runtime");
    let loader = Loader::new(&runtime).expect("loader");
    loader.load_dir(dir, scene).expect("folder readable")
}

fn node_ids(report: &LoadReport) -> Vec<String> {
    report.nodes().iter().map(|n| n.id.to_string()).collect()
}

/// A folder holding the two example skills and the three broken
/// components.
fn mixed_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    for name in ["navigate", "arm-actions"] {
        let _ = copy_component(&plugin(name), dir.path());
    }
    for name in ["wrong-world", "invalid-metadata"] {
        let _ = copy_component(&program(name), dir.path());
    }
    // Truncated in the middle: a corrupt component.
    let bytes = std::fs::read(plugin("navigate")).expect("read");
    std::fs::write(dir.path().join("corrupt.wasm"), &bytes[..bytes.len() / 3]).expect("write");
    dir
}

#[test]
fn bundled_plugins_declare_their_nodes_for_the_kitchen() {
    let cache = shared_cache();
    let scene = kitchen();
    let report = load(&plugins_dir(), Some(&scene), &cache);
    assert!(report.failures.is_empty(), "{:?}", report.failures);

    let nav = report
        .plugins
        .iter()
        .find(|p| p.info.name == "momastage-skill-navigate")
        .expect("navigate plugin loaded");
    assert_eq!(nav.kind, PluginKind::Skill);
    assert_eq!(nav.info.version, "0.1.0");
    let ids = node_ids(&report);
    for id in [
        "navigate-from-dining-table-to-cupboard",
        "navigate-from-cupboard-to-dining-table",
        "navigate-from-dining-table-to-pantry",
        "navigate-from-pantry-to-dining-table",
        "left-arm-open-gripper",
        "right-arm-close-gripper",
        "right-arm-retract-to-home",
    ] {
        assert!(ids.iter().any(|i| i == id), "{id} missing from {ids:?}");
    }
    // The navigate plugin serves exactly the four routes the scene names.
    assert_eq!(nav.nodes.len(), 4);
    let to_pantry = nav
        .nodes
        .iter()
        .find(|n| n.id.as_str() == "navigate-from-dining-table-to-pantry")
        .expect("route");
    assert_eq!(to_pantry.kind, momastage_ssg::SkillKind::Semantic);
    assert_eq!(to_pantry.precondition.to_string(), "at(dining-table)");
    assert_eq!(to_pantry.time_budget_ms, 60_000);

    // Capabilities are imported only where used: the navigation skill
    // never touches an arm.
    assert!(
        nav.imports
            .iter()
            .any(|i| i == "momastage:platform/base@0.2.0")
    );
    assert!(
        !nav.imports
            .iter()
            .any(|i| i == "momastage:platform/arm@0.2.0")
    );
}

#[test]
fn without_a_scene_scene_configured_skills_serve_nothing() {
    let cache = shared_cache();
    let report = load(&plugins_dir(), None, &cache);
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    // Routes and per-arm actions come from the scene: none without one.
    for name in ["momastage-skill-navigate", "momastage-skill-arm-actions"] {
        let p = report
            .plugins
            .iter()
            .find(|p| p.info.name == name)
            .unwrap_or_else(|| panic!("{name} loaded"));
        assert!(p.nodes.is_empty(), "{name}: {:?}", p.nodes);
    }
}

#[test]
fn broken_components_fail_one_line_each_and_the_rest_load() {
    let dir = mixed_folder();
    let cache = shared_cache();
    let scene = kitchen();
    let report = load(dir.path(), Some(&scene), &cache);

    assert_eq!(report.plugins.len(), 2, "{:?}", report.plugins);
    assert_eq!(report.failures.len(), 3, "{:?}", report.failures);
    let reason = |file: &str| {
        report
            .failures
            .iter()
            .find(|f| f.file.file_name().is_some_and(|n| n == file))
            .map(|f| f.reason.clone())
            .unwrap_or_else(|| panic!("{file} did not fail"))
    };
    assert!(
        reason("corrupt.wasm").starts_with("not a valid WebAssembly component"),
        "{}",
        reason("corrupt.wasm")
    );
    let wrong = reason("wrong-world.wasm");
    assert!(
        wrong.starts_with("wrong world: exports wasi:cli/run@"),
        "{wrong}"
    );
    assert!(
        wrong.contains("momastage:platform/skill-plugin@0.2.0"),
        "{wrong}"
    );
    let invalid = reason("invalid-metadata.wasm");
    assert!(
        invalid.starts_with("invalid metadata: broken-pick"),
        "{invalid}"
    );
    assert!(
        invalid.contains("(and "),
        "both problems are counted: {invalid}"
    );
    for f in &report.failures {
        assert!(!f.reason.contains('\n'), "one line: {:?}", f.reason);
    }
}

#[test]
fn second_load_comes_from_the_compile_cache() {
    let cache = tempfile::tempdir().expect("tempdir");
    let scene = kitchen();
    let dir = tempfile::tempdir().expect("tempdir");
    for name in ["navigate", "arm-actions"] {
        let _ = copy_component(&plugin(name), dir.path());
    }
    let first = load(dir.path(), Some(&scene), cache.path());
    assert!(first.plugins.iter().all(|p| !p.cached));
    let second = load(dir.path(), Some(&scene), cache.path());
    assert!(second.plugins.iter().all(|p| p.cached));
    assert_eq!(node_ids(&first), node_ids(&second));

    // A damaged cache entry is recompiled, not trusted.
    for e in std::fs::read_dir(cache.path())
        .expect("cache dir")
        .flatten()
    {
        std::fs::write(e.path(), b"garbage").expect("overwrite");
    }
    let third = load(dir.path(), Some(&scene), cache.path());
    assert!(third.failures.is_empty(), "{:?}", third.failures);
    assert!(third.plugins.iter().all(|p| !p.cached));
}

#[test]
fn cli_prints_the_table_and_fails_on_broken_components() {
    let cache = shared_cache();
    let two = tempfile::tempdir().expect("tempdir");
    for name in ["navigate", "arm-actions"] {
        let _ = copy_component(&plugin(name), two.path());
    }
    let out = Command::new(host_binary())
        .args(["load"])
        .arg(two.path())
        .env("MOMASTAGE_CACHE_DIR", &cache)
        .output()
        .expect("run momastage-host");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let first = stdout.lines().next().unwrap_or_default();
    for col in ["PLUGIN", "VERSION", "NODE", "KIND", "PRECONDITION", "DELTA"] {
        assert!(first.contains(col), "{first}");
    }
    let row: Vec<&str> = stdout
        .lines()
        .find(|l| l.contains("navigate-from-pantry-to-dining-table"))
        .map(|l| l.split_whitespace().collect())
        .unwrap_or_default();
    assert_eq!(
        row,
        [
            "momastage-skill-navigate",
            "0.1.0",
            "navigate-from-pantry-to-dining-table",
            "semantic",
            "at(pantry)",
            "MOVE(pantry",
            "->",
            "dining-table)"
        ],
        "{stdout}"
    );
    let summary = stdout.lines().last().unwrap_or_default();
    let rows = stdout.lines().count() - 2;
    assert!(
        summary.starts_with(&format!(
            "2 plugins loaded, 0 failed for scene cobot-magic-kitchen: {rows} nodes (4 semantic, {} action),",
            rows - 4
        )),
        "{summary}"
    );

    let dir = mixed_folder();
    let out = Command::new(host_binary())
        .args(["load", "--format", "json"])
        .arg(dir.path())
        .env("MOMASTAGE_CACHE_DIR", &cache)
        .output()
        .expect("run momastage-host");
    assert_eq!(out.status.code(), Some(1));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json output");
    assert_eq!(json["failures"].as_array().map(Vec::len), Some(3));
    assert_eq!(json["plugins"].as_array().map(Vec::len), Some(2));
    assert_eq!(json["scene"], "cobot-magic-kitchen");
}
