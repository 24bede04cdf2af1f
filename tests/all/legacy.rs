//! A vision-language-model adapter of contract 0.1.0 (the frozen WIT) is
//! still loaded, plans through the host, and is answered for what 0.1
//! cannot do: DeCo* falls back to the task's goals and says so.

use momastage_core::planner::Method;
use momastage_core::session::{RunOptions, Session};
use momastage_runtime::adapter::{self, AdapterConfig};
use momastage_runtime::engine::RuntimeOptions;
use momastage_tests::{copy_component, plugins_dir, program, shared_cache};

const GROUND_TRUTH: [&str; 4] = [
    "left-arm-pick-blue-plate",
    "navigate-from-dining-table-to-cupboard",
    "left-arm-place-blue-plate",
    "navigate-from-cupboard-to-dining-table",
];

#[test]
fn an_adapter_of_contract_0_1_still_plans_and_deco_falls_back_for_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    for entry in std::fs::read_dir(plugins_dir()).expect("plugins") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "wasm") {
            let _ = copy_component(&path, dir.path());
        }
    }
    let legacy_file = copy_component(&program("adapter-v0-1"), dir.path());
    let mut config = AdapterConfig::default();
    config
        .settings
        .insert("plan".to_owned(), GROUND_TRUTH.join("; "));
    let session = Session::builder()
        .scene("cobot-magic-kitchen")
        .plugins(dir.path())
        .runtime(RuntimeOptions {
            cache_dir: Some(shared_cache()),
            ..RuntimeOptions::default()
        })
        .adapter("legacy", "legacy-adapter", config)
        .open()
        .expect("a session with a 0.1 adapter");
    let legacy = adapter::find(session.plugins(), "legacy-adapter").expect("loaded");
    assert_eq!(legacy.file, legacy_file);

    let task = session.task("easy-plate-to-cupboard").expect("task");
    let out = session.plan(&task, &RunOptions::default()).expect("plan");
    let planned = &out.planned;
    assert!(planned.verified, "{:?}", planned.attempts);
    let plan: Vec<String> = planned
        .plan
        .as_ref()
        .expect("a plan")
        .iter()
        .map(ToString::to_string)
        .collect();
    assert_eq!(plan, GROUND_TRUTH);
    let first = &planned.attempts[0];
    assert!(first.verdict.starts_with("accepted"), "{}", first.verdict);
    assert!(first.prompt_tokens.is_some_and(|t| t > 0), "{first:?}");
    assert!(!first.oracle);

    // DeCo*: a 0.1 adapter has no decomposition; the host says so and
    // splits by the task's goals.
    let out = session
        .plan(
            &task,
            &RunOptions {
                method: Method::Deco,
                ..RunOptions::default()
            },
        )
        .expect("plan");
    let first = &out.planned.attempts[0];
    assert_eq!(first.purpose, "decompose");
    assert!(first.verdict.contains("contract 0.1"), "{}", first.verdict);
    assert!(
        first.prompt.is_empty(),
        "no call was made: {}",
        first.prompt
    );
    assert!(
        out.planned.attempts[1..]
            .iter()
            .all(|a| a.purpose == "plan fragment"),
        "{:?}",
        out.planned.attempts
    );
}
