//! Skill components in other languages: the Python examples
//! (`plugins/skills-py/<name>/app.py`, built with componentize-py) and the
//! JavaScript ones (`plugins/skills-js/<name>/skill.js`, built with jco and
//! componentize-js), each into `plugins/<name>.wasm`, and their case files.
//!
//! The tools come from the package registries, pinned in `xtask/tools/`,
//! and are installed on first use under `target/tools/`: a Python virtual
//! environment (`pip install -r requirements.txt`) and an npm folder
//! (`npm install` of `package.json`). Nothing is installed globally.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::SystemTime;

use crate::{Result, root, run};

/// componentize-py, pinned.
const PY_REQUIREMENTS: &str = include_str!("../tools/requirements.txt");
/// jco and componentize-js, pinned.
const JS_PACKAGE: &str = include_str!("../tools/package.json");

/// A component in another language: where its source is, how it is built.
#[derive(Debug, Clone)]
pub struct Foreign {
    pub name: String,
    pub dir: PathBuf,
    pub lang: Lang,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lang {
    Python,
    JavaScript,
}

impl Foreign {
    /// The built component.
    pub fn output(&self) -> PathBuf {
        root().join("plugins").join(format!("{}.wasm", self.name))
    }

    /// Its case file, when it has one.
    pub fn cases(&self) -> Option<PathBuf> {
        Some(self.dir.join("cases.toml")).filter(|p| p.is_file())
    }
}

fn tools_dir() -> PathBuf {
    root().join("target").join("tools")
}

/// The Python and JavaScript examples, in name order.
pub fn examples() -> Vec<Foreign> {
    let mut out = Vec::new();
    for (folder, entry, lang) in [
        ("plugins/skills-py", "app.py", Lang::Python),
        ("plugins/skills-js", "skill.js", Lang::JavaScript),
    ] {
        let Ok(entries) = std::fs::read_dir(root().join(folder)) else {
            continue;
        };
        for e in entries.flatten() {
            if e.path().join(entry).is_file() {
                out.push(Foreign {
                    name: e.file_name().to_string_lossy().into_owned(),
                    dir: e.path(),
                    lang,
                });
            }
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// The newest modification time of the files under `dir`, recursively.
fn newest(dir: &Path) -> Option<SystemTime> {
    let mut best = None;
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let p = e.path();
        let t = if p.is_dir() {
            newest(&p)
        } else {
            e.metadata().and_then(|m| m.modified()).ok()
        };
        best = best.max(t);
    }
    best
}

/// Whether `out` is newer than the example's sources and the WIT.
fn up_to_date(out: &Path, inputs: &[&Path]) -> bool {
    let Ok(built) = out.metadata().and_then(|m| m.modified()) else {
        return false;
    };
    inputs.iter().filter_map(|d| newest(d)).all(|t| t < built)
}

fn need(program: &str, why: &str) -> Result<()> {
    match Command::new(program).arg("--version").output() {
        Ok(o) if o.status.success() => Ok(()),
        _ => Err(format!(
            "{program} is needed {why} (Debian: apt-get install python3 python3-venv nodejs npm)"
        )),
    }
}

/// Whether the tools in `dir` were installed from `spec` (its stamp).
fn installed(dir: &Path, spec: &str) -> bool {
    std::fs::read_to_string(dir.join(".momastage-spec")).is_ok_and(|s| s == spec)
}

fn stamp(dir: &Path, spec: &str) -> Result<()> {
    std::fs::write(dir.join(".momastage-spec"), spec)
        .map_err(|e| format!("cannot write the stamp in {}: {e}", dir.display()))
}

/// componentize-py in `target/tools/python`, installed from PyPI if
/// missing.
fn componentize_py() -> Result<PathBuf> {
    let venv = tools_dir().join("python");
    let tool = venv.join("bin").join("componentize-py");
    if tool.is_file() && installed(&venv, PY_REQUIREMENTS) {
        return Ok(tool);
    }
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_owned());
    need(&python, "to build the Python skill examples")?;
    run(Command::new(&python).arg("-m").arg("venv").arg(&venv))?;
    let requirements = venv.join("requirements.txt");
    std::fs::write(&requirements, PY_REQUIREMENTS).map_err(|e| e.to_string())?;
    run(Command::new(venv.join("bin").join("pip"))
        .args(["install", "--quiet", "--disable-pip-version-check", "-r"])
        .arg(&requirements))?;
    stamp(&venv, PY_REQUIREMENTS)?;
    Ok(tool)
}

/// jco (with componentize-js) in `target/tools/js`, installed from npm if
/// missing.
fn jco() -> Result<PathBuf> {
    let dir = tools_dir().join("js");
    let tool = dir.join("node_modules").join(".bin").join("jco");
    if tool.is_file() && installed(&dir, JS_PACKAGE) {
        return Ok(tool);
    }
    need("npm", "to build the JavaScript skill examples")?;
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("package.json"), JS_PACKAGE).map_err(|e| e.to_string())?;
    run(Command::new("npm").current_dir(&dir).args([
        "install",
        "--no-audit",
        "--no-fund",
        "--no-package-lock",
        "--loglevel=error",
    ]))?;
    stamp(&dir, JS_PACKAGE)?;
    Ok(tool)
}

fn rel(p: &Path) -> String {
    p.strip_prefix(root())
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

/// Build every example whose component is older than its sources.
///
/// # Errors
/// When a tool cannot be installed or a build fails.
pub fn build() -> Result<()> {
    let wit = frozen_wit();
    for ex in examples() {
        let out = ex.output();
        // The manifest (name and capabilities) sits in the source folder as
        // `plugin.toml` and goes beside the component.
        let manifest = ex.dir.join("plugin.toml");
        let to = out.with_extension("toml");
        std::fs::copy(&manifest, &to).map_err(|e| {
            format!(
                "cannot copy {} to {}: {e} (every example needs its plugin.toml)",
                rel(&manifest),
                rel(&to)
            )
        })?;
        if up_to_date(&out, &[&ex.dir, &wit]) {
            eprintln!("xtask: {} is up to date", rel(&out));
            continue;
        }
        let started = std::time::Instant::now();
        let (wit_dir, world) = narrowed_world(&ex, &manifest)?;
        match ex.lang {
            Lang::Python => {
                let tool = componentize_py()?;
                run(Command::new(tool)
                    .current_dir(root())
                    // No __pycache__ in the source tree.
                    .env("PYTHONDONTWRITEBYTECODE", "1")
                    .arg("-d")
                    .arg(&wit_dir)
                    .args(["-w", &world, "componentize", "app", "-p"])
                    .arg(rel(&ex.dir))
                    .arg("-o")
                    .arg(rel(&out)))?;
            }
            Lang::JavaScript => {
                let tool = jco()?;
                // The skill world imports no wasi:http, so every optional
                // WASI feature of the JS runtime is left out (`-d all`).
                run(Command::new(tool)
                    .current_dir(root())
                    .arg("componentize")
                    .arg(rel(&ex.dir.join("skill.js")))
                    .arg("--wit")
                    .arg(&wit_dir)
                    .args(["--world-name", &world, "-d", "all", "-o"])
                    .arg(rel(&out)))?;
            }
        }
        eprintln!(
            "xtask: built {} in {:.1} s",
            rel(&out),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The contract release the examples are written against: the frozen
/// `wit/since_v0.1.0/`. They stay 0.1 components on purpose, so the
/// bundled set always holds components of the older release and the
/// host's conversion of 0.1 values is exercised by every test that runs
/// them.
fn frozen_wit() -> PathBuf {
    root()
        .join("wit")
        .join(format!("since_v{EXAMPLES_CONTRACT}"))
}

/// The contract version of the examples' world.
const EXAMPLES_CONTRACT: &str = "0.1.0";

/// A copy of the examples' contract ([`frozen_wit`], under
/// `target/tools/wit/<name>`) with one more world,
/// `momastage:platform/skill-<name>@0.1.0`: the `skill`
/// world narrowed to the capabilities the example's manifest declares.
/// The guest toolchains import every interface of the world they build
/// for, used or not; built for the narrowed world, a component imports
/// only what it declares, so the host links nothing more. `wit/` itself
/// is not changed.
fn narrowed_world(ex: &Foreign, manifest: &Path) -> Result<(PathBuf, String)> {
    let text = std::fs::read_to_string(manifest)
        .map_err(|e| format!("cannot read {}: {e}", rel(manifest)))?;
    let table: toml::Table = text
        .parse()
        .map_err(|e| format!("{}: {e}", rel(manifest)))?;
    let capabilities: Vec<&str> = table
        .get("capabilities")
        .and_then(toml::Value::as_array)
        .map(|a| a.iter().filter_map(toml::Value::as_str).collect())
        .ok_or_else(|| format!("{}: needs capabilities = [\"…\", …]", rel(manifest)))?;
    for c in &capabilities {
        if !SKILL_CAPABILITIES.contains(c) {
            return Err(format!(
                "{}: {c:?} is not a skill capability (one of {})",
                rel(manifest),
                SKILL_CAPABILITIES.join(", ")
            ));
        }
    }
    let dir = tools_dir().join("wit").join(&ex.name);
    let _ = std::fs::remove_dir_all(&dir);
    copy_tree(&frozen_wit(), &dir)?;
    let world = format!("skill-{}", ex.name);
    let imports: String = capabilities
        .iter()
        .map(|c| format!("    import {c};\n"))
        .collect();
    let wit = format!(
        "package momastage:platform@{EXAMPLES_CONTRACT};\n\n\
         /// The skill world narrowed to what {} declares (generated by cargo xtask build).\n\
         world {world} {{\n{imports}\n    export skill-plugin;\n}}\n",
        rel(manifest)
    );
    std::fs::write(dir.join("narrowed.wit"), wit).map_err(|e| e.to_string())?;
    Ok((
        dir,
        format!("momastage:platform/{world}@{EXAMPLES_CONTRACT}"),
    ))
}

/// The capability interfaces of the skill world.
const SKILL_CAPABILITIES: [&str; 7] = [
    "arm",
    "gripper",
    "base",
    "perception",
    "policy",
    "clock",
    "log",
];

fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).map_err(|e| format!("cannot create {}: {e}", to.display()))?;
    for e in std::fs::read_dir(from)
        .map_err(|e| format!("cannot read {}: {e}", from.display()))?
        .flatten()
    {
        let p = e.path();
        let dest = to.join(e.file_name());
        if p.is_dir() {
            copy_tree(&p, &dest)?;
        } else {
            std::fs::copy(&p, &dest)
                .map_err(|err| format!("cannot copy {}: {err}", p.display()))?;
        }
    }
    Ok(())
}

/// Every component with a case file: the examples here and any Rust skill
/// crate with a `cases.toml` beside its `Cargo.toml`.
fn case_files() -> Vec<(PathBuf, PathBuf)> {
    let mut out: Vec<(PathBuf, PathBuf)> = examples()
        .iter()
        .filter_map(|ex| ex.cases().map(|c| (ex.output(), c)))
        .collect();
    if let Ok(entries) = std::fs::read_dir(root().join("plugins").join("skills")) {
        for e in entries.flatten() {
            let cases = e.path().join("cases.toml");
            if cases.is_file() {
                let name = e.file_name().to_string_lossy().into_owned();
                out.push((root().join("plugins").join(format!("{name}.wasm")), cases));
            }
        }
    }
    out.sort();
    out
}

/// Run every case file with `momastage-host test`.
///
/// # Errors
/// When any case fails.
pub fn run_cases() -> Result<()> {
    let mut failed = Vec::new();
    for (component, cases) in case_files() {
        let r = run(crate::cargo()
            .args(["run", "--quiet", "-p", "momastage-host", "--", "test"])
            .arg(rel(&component))
            .arg(rel(&cases)));
        if r.is_err() {
            failed.push(rel(&cases));
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!("failing cases in {}", failed.join(", ")))
    }
}
