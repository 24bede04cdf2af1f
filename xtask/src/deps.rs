//! `cargo xtask deps`: the dependency rules between the workspace's
//! packages, and no module cycles inside any native crate.
//!
//! The rules are read from `cargo metadata --no-deps`, which lists each
//! member's declared dependencies without resolving the registry, so the
//! check is quick and works offline. Only normal and build dependencies
//! count: dev-dependencies never reach a package's users, so a test may
//! pull in whatever it needs.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::{Result, captured, cargo, modules};

/// The packages a rule is about.
#[derive(Debug, Clone, Copy)]
enum Crates {
    /// One package.
    Named(&'static str),
    /// Every package whose manifest is under this folder of the checkout.
    Under(&'static str),
}

#[derive(Debug, Clone, Copy)]
enum Check {
    /// Its direct workspace dependencies are all among these.
    Only(&'static [&'static str]),
    /// None of its direct dependencies is one of these workspace packages.
    Not(Crates),
    /// Neither it nor any workspace package it reaches depends directly on
    /// one of these external crates: a workspace crate in between would
    /// still link them in.
    NotExternal(&'static [&'static str]),
}

#[derive(Debug)]
struct Rule {
    subject: Crates,
    check: Check,
    /// Quoted in every message about the rule.
    text: &'static str,
}

use Check::{Not, NotExternal, Only};
use Crates::{Named, Under};

const fn rule(subject: Crates, check: Check, text: &'static str) -> Rule {
    Rule {
        subject,
        check,
        text,
    }
}

#[rustfmt::skip]
const RULES: &[Rule] = &[
    rule(Named("momastage-ssg"), Only(&[]), "ssg depends on no workspace crate"),
    rule(Named("momastage-scene"), Only(&["momastage-ssg"]), "scene depends on no workspace crate but ssg"),
    rule(Named("momastage-config"), Only(&["momastage-robot"]), "config depends on no workspace crate but robot (the [robot] table)"),
    rule(Named("momastage-config"), NotExternal(&["wasmtime", "cranelift-codegen"]), "config never depends on the engine, not even through a workspace crate (it is fuzzed without it)"),
    rule(Named("momastage-runtime"), Not(Under("drivers")), "runtime never depends on drivers"),
    rule(Named("momastage-runtime"), Not(Named("momastage-backend")), "runtime never depends on the robot backends"),
    rule(Named("momastage-runtime"), Not(Named("momastage-core")), "runtime never depends on core"),
    rule(Named("momastage-runtime"), NotExternal(&["clap", "rusqlite"]), "runtime never depends on clap or rusqlite, not even through a workspace crate"),
    rule(Named("momastage-core"), Not(Under("drivers")), "core never depends on drivers"),
    rule(Named("momastage-core"), Not(Named("momastage-backend")), "core never depends on the robot backends"),
    rule(Named("momastage-core"), NotExternal(&["clap"]), "core never depends on clap, not even through a workspace crate"),
    rule(Named("momastage-harness"), Only(&["momastage-runtime", "momastage-scene", "momastage-ssg"]), "harness depends on no workspace crate but runtime, scene and ssg"),
    rule(Named("momastage-serve"), Only(&["momastage-core", "momastage-runtime", "momastage-scene", "momastage-ssg"]), "serve depends on no workspace crate but core, runtime, scene and ssg"),
    rule(Named("momastage-serve"), NotExternal(&["clap"]), "serve never depends on clap, not even through a workspace crate"),
    rule(Under("drivers"), Not(Under("host")), "drivers never depend on host crates"),
];

/// Folders whose packages are guest crates: workspace members, but
/// components built only for wasm32, outside the module check, which is
/// about the native crates.
const GUEST_FOLDERS: &[&str] = &["plugins", "tests/programs"];

/// A workspace member as far as the rules care.
#[derive(Debug)]
struct Package {
    name: String,
    /// The manifest's folder, relative to the workspace root.
    dir: PathBuf,
    /// Normal and build dependencies, by package name (a renamed
    /// dependency still counts under its real name).
    deps: BTreeSet<Dep>,
}

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Dep {
    name: String,
    /// A path dependency on another member.
    workspace: bool,
}

#[derive(Debug)]
struct Workspace {
    root: PathBuf,
    packages: Vec<Package>,
}

impl Workspace {
    fn package(&self, name: &str) -> Option<&Package> {
        self.packages.iter().find(|p| p.name == name)
    }

    fn selects(&self, crates: Crates, p: &Package) -> bool {
        match crates {
            Named(n) => p.name == n,
            Under(folder) => p.dir.starts_with(folder),
        }
    }

    fn select(&self, crates: Crates) -> Vec<&Package> {
        self.packages
            .iter()
            .filter(|p| self.selects(crates, p))
            .collect()
    }
}

fn parse_metadata(json: &str) -> Result<Workspace> {
    let meta: Value =
        serde_json::from_str(json).map_err(|e| format!("cargo metadata output: {e}"))?;
    let field = |v: &Value, key: &str| -> Result<String> {
        v.get(key)
            .and_then(Value::as_str)
            .map(str::to_owned)
            .ok_or_else(|| format!("cargo metadata output: no string `{key}`"))
    };
    let root = PathBuf::from(field(&meta, "workspace_root")?);
    let members: BTreeSet<&str> = meta
        .get("workspace_members")
        .and_then(Value::as_array)
        .ok_or("cargo metadata output: no `workspace_members`")?
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let listed: Vec<&Value> = meta
        .get("packages")
        .and_then(Value::as_array)
        .ok_or("cargo metadata output: no `packages`")?
        .iter()
        .filter(|p| {
            p.get("id")
                .and_then(Value::as_str)
                .is_some_and(|id| members.contains(id))
        })
        .collect();
    let mut names = BTreeSet::new();
    for p in &listed {
        names.insert(field(p, "name")?);
    }
    let mut packages = Vec::new();
    for p in listed {
        let manifest = PathBuf::from(field(p, "manifest_path")?);
        let dir = manifest
            .parent()
            .and_then(|d| d.strip_prefix(&root).ok())
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let mut deps = BTreeSet::new();
        for d in p
            .get("dependencies")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            // `kind` is null for normal dependencies; dev-dependencies are
            // exempt from every rule.
            match d.get("kind").and_then(Value::as_str) {
                None | Some("build") => {}
                Some(_) => continue,
            }
            let name = field(d, "name")?;
            let path_dep = d.get("source").is_none_or(Value::is_null);
            deps.insert(Dep {
                workspace: path_dep && names.contains(&name),
                name,
            });
        }
        packages.push(Package {
            name: field(p, "name")?,
            dir,
            deps,
        });
    }
    packages.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Workspace { root, packages })
}

#[derive(Debug, Default)]
struct Outcome {
    /// One message per offending edge.
    broken: Vec<String>,
    checked: usize,
    skipped: usize,
    /// Packages the rules name that are not members (yet).
    missing: BTreeSet<&'static str>,
}

fn check(ws: &Workspace, rules: &[Rule]) -> Outcome {
    let mut out = Outcome::default();
    for r in rules {
        let named = std::iter::once(r.subject).chain(match r.check {
            Only(allowed) => allowed.iter().map(|&n| Named(n)).collect(),
            Not(target) => vec![target],
            NotExternal(_) => Vec::new(),
        });
        for c in named {
            if let Named(n) = c
                && ws.package(n).is_none()
            {
                out.missing.insert(n);
            }
        }
        if let Named(n) = r.subject
            && ws.package(n).is_none()
        {
            out.skipped += 1;
            continue;
        }
        out.checked += 1;
        for p in ws.select(r.subject) {
            let mut broken = |what: &str| {
                out.broken
                    .push(format!("{} depends on {what} (rule: {})", p.name, r.text));
            };
            match r.check {
                Only(allowed) => {
                    for d in p.deps.iter().filter(|d| d.workspace) {
                        if !allowed.contains(&d.name.as_str()) {
                            broken(&d.name);
                        }
                    }
                }
                Not(target) => {
                    for d in p.deps.iter().filter(|d| d.workspace) {
                        if ws.package(&d.name).is_some_and(|t| ws.selects(target, t)) {
                            broken(&d.name);
                        }
                    }
                }
                NotExternal(forbidden) => {
                    for (via, ext) in reached_externals(ws, p, forbidden) {
                        if via.is_empty() {
                            broken(&ext);
                        } else {
                            broken(&format!("{ext} through {}", via.join(" → ")));
                        }
                    }
                }
            }
        }
    }
    out
}

/// The external crates among `forbidden` that `from` or a workspace
/// package it reaches depends on directly, each with the shortest chain
/// of workspace packages leading to the one that does (empty for `from`
/// itself).
fn reached_externals(
    ws: &Workspace,
    from: &Package,
    forbidden: &[&str],
) -> Vec<(Vec<String>, String)> {
    let mut chain: BTreeMap<&str, Vec<String>> = BTreeMap::from([(from.name.as_str(), Vec::new())]);
    let mut queue = VecDeque::from([from]);
    let mut found = Vec::new();
    while let Some(p) = queue.pop_front() {
        let via = chain[p.name.as_str()].clone();
        for d in &p.deps {
            if !d.workspace {
                if forbidden.contains(&d.name.as_str()) {
                    found.push((via.clone(), d.name.clone()));
                }
                continue;
            }
            let Some(next) = ws.package(&d.name) else {
                continue;
            };
            if chain.contains_key(next.name.as_str()) {
                continue;
            }
            let mut longer = via.clone();
            longer.push(next.name.clone());
            chain.insert(next.name.as_str(), longer);
            queue.push_back(next);
        }
    }
    found
}

fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

fn native(p: &Package) -> bool {
    !GUEST_FOLDERS.iter().any(|g| p.dir.starts_with(g))
}

pub fn run() -> Result<()> {
    let out = captured(cargo().args(["metadata", "--format-version", "1", "--no-deps"]))?;
    let ws = parse_metadata(&String::from_utf8_lossy(&out.stdout))?;

    println!("dependency rules (normal and build dependencies; dev-dependencies are exempt):");
    let rules = check(&ws, RULES);
    if !rules.missing.is_empty() {
        let missing: Vec<&str> = rules.missing.iter().copied().collect();
        let skipped = if rules.skipped == 0 {
            String::new()
        } else {
            format!(
                "; skipped the {} of {} rules whose package is missing",
                rules.skipped,
                RULES.len()
            )
        };
        println!(
            "  note: not in the workspace yet: {}{skipped}",
            missing.join(", ")
        );
    }
    for b in &rules.broken {
        println!("  {b}");
    }

    println!("module cycles (top-level modules of each native crate's src/, test code included):");
    let mut cycles = 0;
    let mut scanned = 0;
    for p in ws.packages.iter().filter(|p| native(p)) {
        let src = ws.root.join(&p.dir).join("src");
        if !src.is_dir() {
            println!("  note: {} has no src/, not scanned", p.name);
            continue;
        }
        scanned += 1;
        let graph = modules::crate_graph(&src)?;
        for component in modules::cycles(&graph) {
            cycles += 1;
            println!(
                "  {}: module cycle {}",
                p.name,
                modules::walk(&graph, &component).join(" → ")
            );
        }
    }

    if rules.broken.is_empty() && cycles == 0 {
        println!(
            "deps: {} dependency rules hold ({} skipped), no module cycles in {scanned} crates",
            rules.checked, rules.skipped
        );
        Ok(())
    } else {
        Err(format!(
            "deps: {}, {}",
            count(rules.broken.len(), "dependency rule violation"),
            count(cycles, "module cycle")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dependency: its name, its `kind` (`None` for normal) and whether it
    /// is a path dependency.
    type DepRow = (&'static str, Option<&'static str>, bool);

    /// The shape of `cargo metadata --format-version 1 --no-deps`, cut to
    /// the fields the rules read, for members given as name, folder and
    /// dependencies.
    fn metadata(packages: &[(&str, &str, &[DepRow])]) -> String {
        let root = "/ws";
        let pkgs: Vec<Value> = packages
            .iter()
            .map(|(name, dir, deps)| {
                let deps: Vec<Value> = deps
                    .iter()
                    .map(|(n, kind, path)| {
                        let source: Value = if *path {
                            Value::Null
                        } else {
                            "registry+https://github.com/rust-lang/crates.io-index".into()
                        };
                        serde_json::json!({ "name": n, "kind": kind, "source": source, "req": "*" })
                    })
                    .collect();
                serde_json::json!({
                    "name": name,
                    "id": format!("path+file://{root}/{dir}#0.1.0"),
                    "manifest_path": format!("{root}/{dir}/Cargo.toml"),
                    "dependencies": deps,
                })
            })
            .collect();
        let ids: Vec<Value> = pkgs.iter().map(|p| p["id"].clone()).collect();
        serde_json::json!({
            "packages": pkgs,
            "workspace_members": ids,
            "workspace_root": root,
        })
        .to_string()
    }

    #[test]
    fn the_rule_table_names_the_one_violating_edge() {
        let json = metadata(&[
            ("momastage-ssg", "ssg", &[("serde", None, false)]),
            (
                "momastage-scene",
                "host/scene",
                &[("momastage-ssg", None, true)],
            ),
            (
                "momastage-runtime",
                "host/runtime",
                &[
                    ("momastage-scene", None, true),
                    ("momastage-sim", None, true),
                    ("wasmtime", None, false),
                    // Exempt: dev-dependencies may use anything.
                    ("momastage-core", Some("dev"), true),
                    ("clap", Some("dev"), false),
                ],
            ),
            (
                "momastage-core",
                "host/core",
                &[("momastage-runtime", None, true), ("rusqlite", None, false)],
            ),
            (
                "momastage-backend",
                "host/backend",
                &[("momastage-core", None, true)],
            ),
            (
                "momastage-host",
                "host/cli",
                &[("momastage-backend", None, true), ("clap", None, false)],
            ),
            (
                "momastage-serve",
                "host/serve",
                &[("momastage-core", None, true), ("axum", None, false)],
            ),
            (
                "momastage-harness",
                "tests/harness",
                &[
                    ("momastage-runtime", None, true),
                    ("momastage-sim", Some("dev"), true),
                ],
            ),
            (
                "momastage-can",
                "drivers/can",
                &[("cc", Some("build"), false)],
            ),
            (
                "momastage-sim",
                "drivers/sim",
                &[("momastage-can", None, true)],
            ),
            (
                "momastage-config",
                "host/config",
                &[("momastage-robot", None, true), ("serde", None, false)],
            ),
            ("momastage-robot", "drivers/robot", &[]),
        ]);
        let ws = parse_metadata(&json).unwrap();
        let out = check(&ws, RULES);
        assert_eq!(
            out.broken,
            ["momastage-runtime depends on momastage-sim (rule: runtime never depends on drivers)"]
        );
        assert_eq!((out.checked, out.skipped), (RULES.len(), 0));
        assert!(out.missing.is_empty());
    }

    #[test]
    fn external_crates_are_found_through_workspace_crates() {
        let json = metadata(&[
            (
                "momastage-runtime",
                "host/runtime",
                &[("momastage-util", None, true)],
            ),
            (
                "momastage-util",
                "host/util",
                &[("momastage-args", Some("build"), true)],
            ),
            ("momastage-args", "host/args", &[("clap", None, false)]),
        ]);
        let ws = parse_metadata(&json).unwrap();
        let out = check(&ws, RULES);
        assert_eq!(
            out.broken,
            [
                "momastage-runtime depends on clap through momastage-util → momastage-args (rule: runtime never depends on clap or rusqlite, not even through a workspace crate)"
            ]
        );
    }

    #[test]
    fn rules_about_missing_packages_are_skipped_and_noted() {
        let json = metadata(&[
            ("momastage-ssg", "ssg", &[]),
            (
                "momastage-harness",
                "tests/harness",
                &[
                    ("momastage-host", None, true),
                    ("momastage-ssg", None, true),
                ],
            ),
            ("momastage-host", "host", &[("momastage-robot", None, true)]),
            ("momastage-robot", "drivers/robot", &[]),
        ]);
        let ws = parse_metadata(&json).unwrap();
        let out = check(&ws, RULES);
        assert_eq!(
            out.broken,
            [
                "momastage-harness depends on momastage-host (rule: harness depends on no workspace crate but runtime, scene and ssg)"
            ]
        );
        assert_eq!(
            out.missing.into_iter().collect::<Vec<_>>(),
            [
                "momastage-backend",
                "momastage-config",
                "momastage-core",
                "momastage-runtime",
                "momastage-scene",
                "momastage-serve"
            ]
        );
        assert_eq!((out.checked, out.skipped), (3, 12));
    }

    #[test]
    fn registry_crates_named_like_members_are_external() {
        let json = metadata(&[
            ("momastage-ssg", "ssg", &[("momastage-scene", None, false)]),
            ("momastage-scene", "host/scene", &[]),
        ]);
        let ws = parse_metadata(&json).unwrap();
        assert!(check(&ws, RULES).broken.is_empty());
    }

    #[test]
    fn guest_folders_are_not_native() {
        let json = metadata(&[
            ("momastage-sdk", "plugins/sdk", &[]),
            ("momastage-test-trap", "tests/programs/trap", &[]),
            ("momastage-harness", "tests/harness", &[]),
        ]);
        let ws = parse_metadata(&json).unwrap();
        let native: Vec<&str> = ws
            .packages
            .iter()
            .filter(|p| native(p))
            .map(|p| p.name.as_str())
            .collect();
        assert_eq!(native, ["momastage-harness"]);
    }
}
