//! Golden files of each method's planning prompt, built from the real
//! skill components' nodes for one kitchen task and one simulation task.
//!
//! A prompt that changes fails here with the first differing line. When
//! the change is meant, rewrite the files with `MOMASTAGE_BLESS=1 cargo
//! test -p momastage-tests --test all prompts` and review the diff; CI
//! never rewrites them.

use std::path::PathBuf;

use momastage_core::planner::Method;
use momastage_core::prompt::PromptProfile;
use momastage_core::session::{RunOptions, Session};
use momastage_runtime::engine::RuntimeOptions;
use momastage_tests::{plugins_dir, root, shared_cache};

const CASES: [(&str, &str); 2] = [
    ("cobot-magic-kitchen", "medium-breakfast"),
    ("set-table-agnostic", "set-table"),
];

/// The methods whose prompts the model sees (`gt` asks no model; the
/// bridge's first prompt is `momastage`'s).
const METHODS: [Method; 5] = [
    Method::Momastage,
    Method::MomastageFull,
    Method::VlmDirect,
    Method::Sayplan,
    Method::Deco,
];

fn golden_dir() -> PathBuf {
    root().join("tests").join("golden").join("prompts")
}

/// Every planning prompt of `method`'s first round for `task` of `scene`,
/// as the run log records them.
fn prompts(session: &Session, task: &str, method: Method) -> String {
    let task = session.task(task).expect("task");
    let out = session
        .plan(
            &task,
            &RunOptions {
                method,
                profile: PromptProfile::Paper,
                ..RunOptions::default()
            },
        )
        .expect("plan");
    let mut text = String::new();
    for (i, a) in out.planned.attempts.iter().enumerate() {
        if a.prompt.is_empty() {
            continue;
        }
        text.push_str(&format!(
            "=== attempt {} ({}, {} profile) ===\n",
            i + 1,
            a.purpose,
            a.profile.map_or("no", PromptProfile::as_str)
        ));
        text.push_str(&a.prompt);
        text.push('\n');
    }
    text
}

#[test]
fn each_methods_paper_prompt_matches_its_golden_file() {
    let bless = std::env::var_os("MOMASTAGE_BLESS").is_some();
    let mut failures = Vec::new();
    for (scene, task) in CASES {
        let session = Session::builder()
            .scene(scene)
            .plugins(plugins_dir())
            .runtime(RuntimeOptions {
                cache_dir: Some(shared_cache()),
                ..RuntimeOptions::default()
            })
            .open()
            .expect("session");
        for method in METHODS {
            let got = prompts(&session, task, method);
            assert!(!got.is_empty(), "{scene}/{task} {method}: no prompt");
            // The paper's profile gives the model no symbolic state and
            // no goal list, whatever the method.
            for hidden in ["Current state:", "Goals:", "suggestion:"] {
                assert!(
                    !got.contains(hidden),
                    "{scene}/{task} {method}: {hidden:?} in\n{got}"
                );
            }
            let file = golden_dir().join(format!("{scene}--{task}--{method}.txt"));
            if bless {
                std::fs::create_dir_all(golden_dir()).expect("golden dir");
                std::fs::write(&file, &got).expect("write golden file");
                continue;
            }
            let want = std::fs::read_to_string(&file).unwrap_or_else(|e| {
                panic!(
                    "{}: {e}; create it with MOMASTAGE_BLESS=1 (see this file's header)",
                    file.display()
                )
            });
            if want != got {
                let (n, (w, g)) = want
                    .lines()
                    .chain(std::iter::repeat("<end of file>"))
                    .zip(got.lines().chain(std::iter::repeat("<end of prompt>")))
                    .enumerate()
                    .find(|(_, (w, g))| w != g)
                    .unwrap_or((0, ("", "")));
                failures.push(format!(
                    "{}: line {}\n  golden: {w}\n  prompt: {g}",
                    file.display(),
                    n + 1
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "prompts differ from their golden files (rewrite with MOMASTAGE_BLESS=1 if meant):\n{}",
        failures.join("\n")
    );
}

#[test]
fn the_methods_differ_in_the_representation_they_show() {
    let session = Session::builder()
        .scene("cobot-magic-kitchen")
        .plugins(plugins_dir())
        .runtime(RuntimeOptions {
            cache_dir: Some(shared_cache()),
            ..RuntimeOptions::default()
        })
        .open()
        .expect("session");
    let task = "medium-breakfast";
    let momastage = prompts(&session, task, Method::Momastage);
    let full = prompts(&session, task, Method::MomastageFull);
    let direct = prompts(&session, task, Method::VlmDirect);
    let sayplan = prompts(&session, task, Method::Sayplan);
    // Topology only for momastage; every node's P for momastage-full.
    assert!(momastage.contains("Skill graph (topology)"), "{momastage}");
    assert!(!momastage.contains("  P: "), "{momastage}");
    assert!(full.contains("Skill graph (full)"), "{full}");
    assert!(full.contains("  P: "), "{full}");
    assert!(direct.contains("Skill graph (flat)"), "{direct}");
    assert!(!direct.contains("edges:"), "{direct}");
    assert!(sayplan.contains("scene graph:"), "{sayplan}");
    for (name, p) in [
        ("full", &full),
        ("vlm-direct", &direct),
        ("sayplan", &sayplan),
    ] {
        assert_ne!(&momastage, p, "momastage and {name} show the same prompt");
    }
}
