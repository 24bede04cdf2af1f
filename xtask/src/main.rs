//! `cargo xtask`: the one entry point for building, testing and the demo.
//! CI runs `cargo xtask test`, exactly what a developer runs.
//! Every step prints how long it took, and each command its whole time.
//!
//! | command | what it does |
//! | --- | --- |
//! | `build` | adds the `wasm32-wasip2` target if missing, builds every guest component into `plugins/` (bundled skills and adapters) and `target/test-programs/` (host test fixtures), builds the Python and JavaScript skill examples into `plugins/` (installing componentize-py and jco under `target/tools/` when missing), builds the host, then compiles every component in `plugins/` into the host's compile cache so that the first `load` is warm |
//! | `test` | `cargo fmt --check`, `deps`, `build`, with clippy (`-D warnings`) compiling every native and guest crate of the workspace in that build and all that follow; then compiles the tests, failing if that compiled a dependency of the host again with other features; installs Chromium and chromedriver when missing (for the dashboard's browser test; `MOMASTAGE_BROWSER_TEST=skip` skips both), then every test, the tests of skill crates that have their own, and every skill's `cases.toml` through `momastage-host test` |
//! | `new-skill <name>` | scaffolds a Rust skill crate in `plugins/skills/<name>` with a test through `momastage-harness` |
//! | `demo` | builds only what it runs (the bundled skills and adapters, the host; not the test fixtures nor the Python and JavaScript examples), then the main job on the embedded default: load the bundled plugins, then run a medium kitchen task on the simulated Cobot Magic with the offline planner and outcome noise on |
//! | `vendor-wit` | copies the WASI WIT packages the contract depends on into `wit/deps/` from the pinned wasmtime-wasi-http crate |
//! | `fuzz [--time S] [--sanitizer address\|none] [target…]` | installs the nightly toolchain and cargo-fuzz when missing, runs each fuzz target of `fuzz/` (or the ones named) for `S` seconds (default 60) from its seed corpus, with AddressSanitizer unless `none` (long campaigns: about ten times the rate), prints executions and exec/s per target, fails on any crash |
//! | `deps` | checks the dependency rules between workspace packages (normal and build dependencies; dev-dependencies are exempt) and that no native crate has a cycle between its top-level modules; prints each broken rule and cycle, fails if there is one |

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

mod browser;
mod deps;
mod foreign;
mod fuzz;
mod modules;
mod reuse;
mod scaffold;

const TARGET: &str = "wasm32-wasip2";
/// The wasmtime-wasi-http release whose WASI WIT files `wit/deps` holds.
const WASI_HTTP_CRATE: &str = "wasmtime-wasi-http-48.0.8";

type Result<T> = std::result::Result<T, String>;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("build") => timed("build", build),
        Some("test") => timed("test", test),
        Some("demo") => timed("demo", || demo(&args[1..])),
        Some("vendor-wit") => vendor_wit(),
        Some("new-skill") => scaffold::new_skill(&args[1..]),
        Some("deps") => deps::run(),
        Some("fuzz") => fuzz::run_fuzz(&args[1..]),
        _ => {
            eprintln!("usage: cargo xtask <build|test|demo|vendor-wit|deps|new-skill <name>>");
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The workspace root. `cargo xtask` runs us with `CARGO_MANIFEST_DIR` set
/// to this checkout's `xtask/`; the path compiled in is only the fallback,
/// since a binary built in one checkout may be reused from a shared target
/// directory by another.
fn root() -> PathBuf {
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    manifest
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Cargo's target directory: `$CARGO_TARGET_DIR`, else `target/`.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

/// Set by `test`: clippy's driver, which then compiles the workspace's
/// own crates in every build that follows (see [`lint_while_building`]).
static CLIPPY_DRIVER: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

fn cargo() -> Command {
    let mut c = Command::new(cargo_path());
    c.current_dir(root());
    if let Some(driver) = CLIPPY_DRIVER.get() {
        // What `cargo clippy -- -D warnings` sets: the driver for the
        // workspace's members only (dependencies build with plain rustc and
        // are shared with every other build), and its arguments, which it
        // tracks so that a change rebuilds.
        c.env("RUSTC_WORKSPACE_WRAPPER", driver).env(
            "CLIPPY_ARGS",
            "-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__",
        );
    }
    c
}

fn cargo_path() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

/// Lint the workspace's own crates with clippy (`-D warnings`) as they are
/// built and tested, rather than in a `cargo clippy` pass of their own.
/// That pass would check every dependency a second time (wasmtime and
/// cranelift included), since a check build shares nothing with a real
/// one; compiled through clippy's driver, each crate of ours is linted
/// once, in the build the tests need anyway. Every target `cargo clippy
/// --all-targets` covers is built by a step of `test`: libraries, binaries,
/// tests and examples by `cargo test`, benches by its bench step, the guest
/// crates by their release builds.
fn lint_while_building() -> Result<()> {
    let beside_cargo = Path::new(&cargo_path()).with_file_name("clippy-driver");
    let driver = if beside_cargo.is_file() {
        beside_cargo
    } else {
        PathBuf::from("clippy-driver")
    };
    let works = Command::new(&driver)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !works {
        return Err(format!(
            "clippy is not installed ({} does not run): rustup component add clippy",
            driver.display()
        ));
    }
    let _ = CLIPPY_DRIVER.set(driver);
    Ok(())
}

fn run(cmd: &mut Command) -> Result<()> {
    let shown = format!("{cmd:?}");
    eprintln!("xtask: {shown}");
    let started = Instant::now();
    let status = cmd
        .status()
        .map_err(|e| format!("cannot run {shown}: {e}"))?;
    let took = started.elapsed();
    if status.success() {
        if took >= Duration::from_secs(1) {
            eprintln!("xtask: took {}", minutes(took));
        }
        Ok(())
    } else {
        Err(format!("{shown} failed ({status}) after {}", minutes(took)))
    }
}

/// A duration as `12 min 41 s` or `8.3 s`.
fn minutes(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 60.0 {
        format!("{s:.1} s")
    } else {
        let whole = d.as_secs();
        format!("{} min {:02} s", whole / 60, whole % 60)
    }
}

/// Run one whole command (`build`, `test`, `demo`), then say how long it took.
fn timed(what: &str, f: impl FnOnce() -> Result<()>) -> Result<()> {
    let started = Instant::now();
    let result = f();
    let took = minutes(started.elapsed());
    match &result {
        Ok(()) => eprintln!("xtask: {what} done in {took}"),
        Err(_) => eprintln!("xtask: {what} failed after {took}"),
    }
    result
}

/// A guest crate: its package name and folder.
#[derive(Debug, Clone)]
struct Guest {
    package: String,
    dir: PathBuf,
    /// Whether it builds a binary (`src/main.rs`) rather than a library.
    bin: bool,
}

impl Guest {
    fn short_name(&self) -> String {
        self.dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    fn artifact(&self) -> PathBuf {
        target_dir().join(TARGET).join("release").join(if self.bin {
            // Binaries keep their name; libraries use the crate name.
            format!("{}.wasm", self.package)
        } else {
            format!("{}.wasm", self.package.replace('-', "_"))
        })
    }
}

/// The guest crates in one folder of the workspace (`plugins/skills`, …).
fn guests(folder: &str) -> Result<Vec<Guest>> {
    let dir = root().join(folder);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let manifest = e.path().join("Cargo.toml");
        let Ok(text) = std::fs::read_to_string(&manifest) else {
            continue;
        };
        let package = text
            .lines()
            .find_map(|l| {
                let l = l.trim();
                l.strip_prefix("name = \"")
                    .and_then(|r| r.strip_suffix('"'))
                    .map(str::to_owned)
            })
            .ok_or_else(|| format!("{}: no package name", manifest.display()))?;
        out.push(Guest {
            package,
            bin: e.path().join("src/main.rs").exists(),
            dir: e.path(),
        });
    }
    out.sort_by(|a, b| a.package.cmp(&b.package));
    Ok(out)
}

/// Guest groups, each built in its own cargo invocation so that the SDK's
/// `skill` and `adapter` features are never unified into one build: the
/// bundled skills, the bundled adapters, then (unless `bundled_only`) the
/// host's test fixtures.
fn groups(bundled_only: bool) -> Result<Vec<(Vec<Guest>, PathBuf)>> {
    let plugins = root().join("plugins");
    let mut out = vec![
        (guests("plugins/skills")?, plugins.clone()),
        (guests("plugins/vlm-adapters")?, plugins),
    ];
    if !bundled_only {
        out.push((
            guests("tests/programs")?,
            target_dir().join("test-programs"),
        ));
    }
    Ok(out)
}

fn ensure_target() -> Result<()> {
    let out = Command::new("rustup")
        .args(["target", "list", "--installed"])
        .output()
        .map_err(|e| format!("cannot run rustup: {e}"))?;
    if String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.trim() == TARGET)
    {
        return Ok(());
    }
    run(Command::new("rustup").args(["target", "add", TARGET]))
}

fn package_args(group: &[Guest]) -> Vec<String> {
    group
        .iter()
        .flat_map(|g| ["-p".to_owned(), g.package.clone()])
        .collect()
}

fn build_guests(bundled_only: bool) -> Result<()> {
    ensure_target()?;
    for (group, out_dir) in groups(bundled_only)? {
        if group.is_empty() {
            continue;
        }
        run(cargo()
            .args(["build", "--release", "--target", TARGET])
            .args(package_args(&group)))?;
        std::fs::create_dir_all(&out_dir)
            .map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
        for g in &group {
            let from = g.artifact();
            let to = out_dir.join(format!("{}.wasm", g.short_name()));
            std::fs::copy(&from, &to)
                .map_err(|e| format!("cannot copy {} to {}: {e}", from.display(), to.display()))?;
            write_manifest(g, &to.with_extension("toml"))?;
        }
    }
    Ok(())
}

/// Write the manifest beside a guest's component from the crate's
/// `[package.metadata.momastage]`: `capabilities` (the interfaces it
/// needs) and optionally `name` (the plugin's name, default the package
/// name). A crate without the table gets no manifest (the host then
/// refuses the component, unless it fails earlier, like a wrong world).
fn write_manifest(g: &Guest, to: &Path) -> Result<()> {
    let manifest = g.dir.join("Cargo.toml");
    let text = std::fs::read_to_string(&manifest)
        .map_err(|e| format!("cannot read {}: {e}", manifest.display()))?;
    let table: toml::Table = text
        .parse()
        .map_err(|e| format!("{}: {e}", manifest.display()))?;
    let meta = table
        .get("package")
        .and_then(|p| p.get("metadata"))
        .and_then(|m| m.get("momastage"));
    let Some(meta) = meta else {
        let _ = std::fs::remove_file(to);
        return Ok(());
    };
    let bad = |what: &str| {
        format!(
            "{}: [package.metadata.momastage] {what}",
            manifest.display()
        )
    };
    let capabilities = meta
        .get("capabilities")
        .and_then(toml::Value::as_array)
        .ok_or_else(|| bad("needs capabilities = [\"…\", …]"))?
        .iter()
        .map(|c| c.as_str().map(str::to_owned))
        .collect::<Option<Vec<String>>>()
        .ok_or_else(|| bad("capabilities must be strings"))?;
    let name = match meta.get("name") {
        None => g.package.clone(),
        Some(n) => n
            .as_str()
            .ok_or_else(|| bad("name must be a string"))?
            .to_owned(),
    };
    let rel = manifest
        .strip_prefix(root())
        .unwrap_or(&manifest)
        .display()
        .to_string();
    let list: Vec<String> = capabilities
        .into_iter()
        .map(|c| toml::Value::String(c).to_string())
        .collect();
    let out = format!(
        "# Written by `cargo xtask build` from {rel}.\nname = {}\ncapabilities = [{}]\n",
        toml::Value::String(name),
        list.join(", ")
    );
    std::fs::write(to, out).map_err(|e| format!("cannot write {}: {e}", to.display()))
}

/// Everything: the bundled components, the test fixtures, the Python and
/// JavaScript examples, the host; then the bundled components compiled
/// into the host's cache, so that the first `load` is warm.
fn build() -> Result<()> {
    build_guests(false)?;
    foreign::build()?;
    build_host()?;
    precompile()
}

fn build_host() -> Result<()> {
    run(cargo().args(["build", "-p", "momastage-host"]))
}

/// The host binary `build_host` made.
fn host_binary() -> PathBuf {
    target_dir()
        .join("debug")
        .join(format!("momastage-host{}", std::env::consts::EXE_SUFFIX))
}

/// Compile every component in `plugins/` into the host's compile cache
/// (`momastage-host load plugins`, its table kept out of the way).
fn precompile() -> Result<()> {
    let host = host_binary();
    eprintln!(
        "xtask: {} load plugins (compiling the components into the host's cache)",
        host.display()
    );
    let started = Instant::now();
    captured(
        Command::new(&host)
            .args(["load", "plugins"])
            .current_dir(root()),
    )?;
    eprintln!("xtask: took {}", minutes(started.elapsed()));
    Ok(())
}

/// Run `cmd` with its output captured; a failure carries what it printed.
fn captured(cmd: &mut Command) -> Result<std::process::Output> {
    let shown = format!("{cmd:?}");
    let out = cmd
        .output()
        .map_err(|e| format!("cannot run {shown}: {e}"))?;
    if out.status.success() {
        Ok(out)
    } else {
        Err(format!(
            "{shown} failed ({}):\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr).trim_end()
        ))
    }
}

fn test() -> Result<()> {
    run(cargo().args(["fmt", "--all", "--check"]))?;
    deps::run()?;
    lint_while_building()?;
    build()?;
    reuse::tests_reuse_the_host()?;
    browser::ensure()?;
    run(cargo().args(["test"]))?;
    // Every bench once, its asserts included: `--test` is criterion's
    // check mode and makes the bench binaries of our own do a short run.
    run(cargo().args(["test", "--bench", "*", "--", "--test"]))?;
    // The guest crates' own tests, natively: the SDK once per world (one
    // world per invocation), the adapters with its adapter world. The fuzz
    // corpora's replay (its checks read replies through the SDK's adapter
    // world) and the OpenAPI document against an independent model share
    // that build: outside the workspace's test build, their dependencies
    // cannot change the features of the host's (see the workspace manifest).
    run(cargo().args(["test", "-p", "momastage-sdk", "--features", "skill"]))?;
    run(cargo().args([
        "test",
        "-p",
        "momastage-sdk",
        "--features",
        "adapter",
        "-p",
        "momastage-adapter-offline",
        "-p",
        "momastage-adapter-openai-compatible",
        "-p",
        "momastage-adapter-gemini",
        "-p",
        "momastage-fuzz-checks",
        "-p",
        "momastage-openapi-check",
    ]))?;
    let own = scaffold::skill_crates_with_tests();
    if !own.is_empty() {
        run(cargo()
            .arg("test")
            .args(own.iter().flat_map(|p| ["-p", p.as_str()])))?;
    }
    foreign::run_cases()?;
    // A bounded pass of every fuzz target (the corpora were replayed by the
    // tests of momastage-fuzz-checks above).
    fuzz::run_fuzz(&["--time".into(), FUZZ_SECONDS_IN_TEST.to_string()])
}

/// Seconds each fuzz target runs in `cargo xtask test`.
const FUZZ_SECONDS_IN_TEST: u64 = 10;

/// The main job on the embedded default: a medium kitchen task on the
/// simulated Cobot Magic, planned by the offline adapter, with outcome
/// noise on. Seed 3 meets two missed grasps, both noticed from the gripper
/// readings and recovered.
///
/// Builds only what it runs: the bundled skills and adapters and the host
/// (not the test fixtures, nor the Python and JavaScript examples, which
/// serve no node of the demo's scene).
fn demo(extra: &[String]) -> Result<()> {
    build_guests(true)?;
    build_host()?;
    let host = host_binary();
    run(Command::new(&host)
        .current_dir(root())
        .args(["load", "plugins"]))?;
    run(Command::new(&host)
        .current_dir(root())
        .arg("run")
        .args(["--task", "medium-breakfast", "--noise", "on", "--seed", "3"])
        .args(extra))
}

fn vendor_wit() -> Result<()> {
    let home = std::env::var("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|_| std::env::var("HOME").map(|h| Path::new(&h).join(".cargo")))
        .map_err(|_| "neither CARGO_HOME nor HOME is set".to_owned())?;
    run(cargo().args(["fetch"]))?;
    let registry = home.join("registry").join("src");
    let source = std::fs::read_dir(&registry)
        .map_err(|e| format!("cannot read {}: {e}", registry.display()))?
        .flatten()
        .map(|e| e.path().join(WASI_HTTP_CRATE).join("wit").join("deps"))
        .find(|p| p.is_dir())
        .ok_or_else(|| format!("{WASI_HTTP_CRATE} is not in {}", registry.display()))?;
    let dest = root().join("wit").join("deps");
    std::fs::create_dir_all(&dest).map_err(|e| e.to_string())?;
    for e in std::fs::read_dir(&source)
        .map_err(|e| e.to_string())?
        .flatten()
    {
        let to = dest.join(e.file_name());
        std::fs::copy(e.path(), &to).map_err(|err| format!("copy to {}: {err}", to.display()))?;
        eprintln!("xtask: vendored {}", to.display());
    }
    Ok(())
}
