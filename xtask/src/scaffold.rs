//! `cargo xtask new-skill <name>`: a new Rust skill crate under
//! `plugins/skills/<name>` with a test that runs the built component on
//! the mock robot through `momastage-harness`.

use std::path::PathBuf;

use crate::{Result, root};

const CARGO_TOML: &str = r#"[package]
name = "momastage-skill-__NAME__"
description = "Action skills: read each gripper and report its width and effort"
version.workspace = true
edition.workspace = true
rust-version.workspace = true
license.workspace = true
publish = false

[lib]
crate-type = ["cdylib"]

[dependencies]
momastage-sdk = { workspace = true, features = ["skill"] }

[dev-dependencies]
# Runs the built component (`plugins/__NAME__.wasm`) on a mock robot.
momastage-harness = { path = "../../../tests/harness" }

# The interfaces the skill imports: `cargo xtask build` writes them into
# its manifest, `plugins/__NAME__.toml`. Grant them to the plugin in the
# host configuration: `[grants.momastage-skill-__NAME__] allow = ["gripper"]`.
[package.metadata.momastage]
capabilities = ["gripper"]

[lints]
workspace = true
"#;

const LIB_RS: &str = r#"//! Action skills, one per gripper of the embodiment:
//!
//! | node | precondition | delta | what it does |
//! | --- | --- | --- | --- |
//! | `<g>-arm-__NAME__` | — | — | read the gripper, report its width and effort |
//!
//! Build it with `cargo xtask build` (into `plugins/__NAME__.wasm`), test it
//! with `cargo test -p momastage-skill-__NAME__`, see its nodes with
//! `cargo run -p momastage-host -- load plugins/`.

use momastage_sdk::prelude::*;

#[derive(Default)]
struct __TYPE__ {
    /// Node id and the gripper it reads.
    served: Vec<(String, String)>,
}

impl Skill for __TYPE__ {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        self.served = scene
            .grippers
            .iter()
            .map(|g| (format!("{g}-arm-__NAME__"), g.clone()))
            .collect();
        Ok(self
            .served
            .iter()
            .map(|(id, g)| {
                node::action(id, format!("read the {g} gripper and report its opening"))
                    .budget_ms(1_000)
                    .build()
            })
            .collect())
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let Some((_, g)) = self.served.iter().find(|(id, _)| id == node.as_str()) else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not served by this plugin"),
            ));
        };
        let r = gripper::state(g)?;
        Ok(
            Success::new(format!("the {g} gripper is {:.3} m open", r.width))
                .observed(format!("{g}-gripper-width"), r.width, "m")
                .observed(format!("{g}-gripper-effort"), r.effort, "N"),
        )
    }
}

momastage_sdk::export_skill!(__TYPE__);
"#;

const TEST_RS: &str = r#"//! The component on the mock robot. `cargo xtask build` builds it into
//! `plugins/__NAME__.wasm`; `cargo xtask test` runs these tests.

use std::path::PathBuf;

use momastage_harness::{ErrorKind, FailureKind, Fault, GripperSetup, Harness, RobotSetup};

fn harness() -> Harness {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../__NAME__.wasm"));
    assert!(
        path.exists(),
        "{} is missing: build it with `cargo xtask build`",
        path.display()
    );
    Harness::load(&path).expect("the component loads")
}

#[test]
fn serves_one_node_per_gripper() {
    let h = harness();
    assert_eq!(h.node_ids(), ["left-arm-__NAME__", "right-arm-__NAME__"]);
}

#[test]
fn reports_the_gripper_opening() {
    let h = harness();
    let setup = RobotSetup::default().gripper(
        "left",
        GripperSetup {
            width: Some(0.03),
            effort: Some(2.0),
            ..GripperSetup::default()
        },
    );
    let robot = h.robot(&setup);
    let run = h.execute(&robot, "left-arm-__NAME__").expect("runs");
    run.assert_success();
    assert_eq!(run.observed("left-gripper-width"), Some(0.03));
    assert_eq!(run.observed("left-gripper-effort"), Some(2.0));
    assert_eq!(run.calls(), ["gripper.state(left)"]);
}

#[test]
fn a_gripper_fault_is_a_failure() {
    let h = harness();
    let setup = RobotSetup::default()
        .fault(Fault::on("gripper.state", ErrorKind::Fault).message("no feedback"));
    let run = h
        .execute(&h.robot(&setup), "right-arm-__NAME__")
        .expect("runs");
    run.assert_failure(FailureKind::Other);
    assert!(run.message().contains("no feedback"), "{run}");
}
"#;

fn valid(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 40
        && name.starts_with(|c: char| c.is_ascii_lowercase())
        && name.split('-').all(|w| {
            !w.is_empty()
                && w.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
        })
}

fn type_name(name: &str) -> String {
    name.split('-')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

/// Write the crate for `name`.
///
/// # Errors
/// When the name is not kebab-case, the folder exists, or a file cannot
/// be written.
pub fn new_skill(args: &[String]) -> Result<()> {
    let [name] = args else {
        return Err(
            "usage: cargo xtask new-skill <name>   (kebab-case, e.g. wipe-table)".to_owned(),
        );
    };
    if !valid(name) {
        return Err(format!(
            "{name:?} is not a kebab-case name (lower-case letters and digits, single '-' between words, at most 40 characters)"
        ));
    }
    let dir: PathBuf = root().join("plugins").join("skills").join(name);
    if dir.exists() {
        return Err(format!("{} already exists", dir.display()));
    }
    let fill = |t: &str| {
        t.replace("__NAME__", name)
            .replace("__TYPE__", &type_name(name))
    };
    for (path, text) in [
        ("Cargo.toml", CARGO_TOML),
        ("src/lib.rs", LIB_RS),
        ("tests/skill.rs", TEST_RS),
    ] {
        let file = dir.join(path);
        if let Some(parent) = file.parent() {
            std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
        }
        std::fs::write(&file, fill(text)).map_err(|e| format!("{}: {e}", file.display()))?;
        eprintln!("xtask: wrote {}", file.display());
    }
    // Names of any length still leave the crate formatted.
    crate::run(
        std::process::Command::new("rustfmt")
            .args(["--edition", "2024"])
            .arg(dir.join("src/lib.rs"))
            .arg(dir.join("tests/skill.rs")),
    )?;
    eprintln!(
        "xtask: next: `cargo xtask build` (builds plugins/{name}.wasm), then `cargo test -p momastage-skill-{name}`"
    );
    Ok(())
}

/// The Rust skill crates that carry their own tests (`tests/`), by package.
pub fn skill_crates_with_tests() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(root().join("plugins").join("skills")) else {
        return Vec::new();
    };
    let mut out: Vec<String> = entries
        .flatten()
        .filter(|e| e.path().join("tests").is_dir())
        .filter_map(|e| {
            let text = std::fs::read_to_string(e.path().join("Cargo.toml")).ok()?;
            text.lines().find_map(|l| {
                l.trim()
                    .strip_prefix("name = \"")
                    .and_then(|r| r.strip_suffix('"'))
                    .map(str::to_owned)
            })
        })
        .collect();
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert!(valid("wipe-table"));
        assert!(valid("lift2"));
        assert!(!valid("Wipe"));
        assert!(!valid("wipe--table"));
        assert!(!valid("-wipe"));
        assert!(!valid("2wipe"));
        assert_eq!(type_name("wipe-table"), "WipeTable");
    }
}
