//! `cargo xtask fuzz [--time S] [--sanitizer address|none] [target…]`: runs
//! the fuzz targets of `fuzz/`.
//!
//! Each target runs for `S` seconds (default 60) with libFuzzer, from its
//! checked-in seed corpus (`fuzz/corpus/<target>/`) and regression cases
//! (`fuzz/regressions/<target>/`). New inputs it finds go to a working
//! corpus under the target directory, never into the checkout, so a run
//! leaves the tree as it was; a crash is written under
//! `<target-dir>/fuzz/artifacts/<target>/` and fails the command. Installs
//! what it needs when missing: the nightly toolchain (minimal profile) and
//! cargo-fuzz.
//!
//! The targets build with AddressSanitizer (`--sanitizer address`, the
//! default and what `cargo xtask test` runs). Every crate of the workspace
//! forbids `unsafe`, so for long campaigns `--sanitizer none` trades the
//! sanitizer's check of the dependencies' unsafe code for about ten times
//! the executions a second; the properties, the panics, the timeouts and
//! the coverage guidance are the same. Its build has a directory of its
//! own, so switching does not rebuild the other.

use std::path::PathBuf;
use std::process::Command;

use crate::{Result, root, run, target_dir};

/// Seconds per target unless `--time` says otherwise.
const DEFAULT_SECONDS: u64 = 60;

/// The sanitizer the targets build with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sanitizer {
    Address,
    None,
}

impl Sanitizer {
    fn name(self) -> &'static str {
        match self {
            Sanitizer::Address => "address",
            Sanitizer::None => "none",
        }
    }
}

/// The command line.
#[derive(Debug, PartialEq, Eq)]
struct Options {
    seconds: u64,
    sanitizer: Sanitizer,
    targets: Vec<String>,
}

const USAGE: &str = "usage: cargo xtask fuzz [--time S] [--sanitizer address|none] [target…]";

/// What one target's run did.
#[derive(Debug)]
struct Outcome {
    target: String,
    executions: u64,
    per_second: u64,
    crashed: bool,
    log: PathBuf,
}

/// The command: parse the arguments, install what is missing, run each target.
///
/// # Errors
/// A bad argument, a failed install or build, or any target that crashed.
pub fn run_fuzz(args: &[String]) -> Result<()> {
    let Options {
        seconds,
        sanitizer,
        targets: wanted,
    } = parse_args(args)?;
    let all = targets()?;
    let chosen: Vec<String> = if wanted.is_empty() {
        all
    } else {
        for t in &wanted {
            if !all.contains(t) {
                return Err(format!("no fuzz target {t} (known: {})", all.join(", ")));
            }
        }
        wanted
    };
    ensure_nightly()?;
    ensure_cargo_fuzz()?;
    let mut outcomes = Vec::new();
    for t in &chosen {
        outcomes.push(fuzz_one(t, seconds, sanitizer)?);
    }
    eprintln!(
        "xtask: fuzzing, {seconds} s per target, sanitizer {}:",
        sanitizer.name()
    );
    for o in &outcomes {
        eprintln!(
            "  {:<16} {:>12} executions {:>10} exec/s{}",
            o.target,
            o.executions,
            o.per_second,
            if o.crashed { "  CRASHED" } else { "" }
        );
    }
    let crashed: Vec<String> = outcomes
        .iter()
        .filter(|o| o.crashed)
        .map(|o| format!("{} (log {})", o.target, o.log.display()))
        .collect();
    if crashed.is_empty() {
        Ok(())
    } else {
        Err(format!("fuzzing found crashes: {}", crashed.join(", ")))
    }
}

fn parse_args(args: &[String]) -> Result<Options> {
    let mut o = Options {
        seconds: DEFAULT_SECONDS,
        sanitizer: Sanitizer::Address,
        targets: Vec::new(),
    };
    let seconds = |v: &str| {
        v.parse::<u64>()
            .ok()
            .filter(|&s| s > 0)
            .ok_or_else(|| format!("--time {v}: not a number of seconds (at least 1)"))
    };
    let sanitizer = |v: &str| match v {
        "address" => Ok(Sanitizer::Address),
        "none" => Ok(Sanitizer::None),
        _ => Err(format!("--sanitizer {v}: give address or none")),
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let (flag, inline) = match a.split_once('=') {
            Some((f, v)) if f.starts_with("--") => (f, Some(v.to_owned())),
            _ => (a.as_str(), None),
        };
        let mut value = |name: &str| {
            inline
                .clone()
                .or_else(|| it.next().cloned())
                .ok_or_else(|| format!("{name} needs a value; {USAGE}"))
        };
        match flag {
            "--time" => o.seconds = seconds(&value("--time")?)?,
            "--sanitizer" => o.sanitizer = sanitizer(&value("--sanitizer")?)?,
            f if f.starts_with('-') => return Err(format!("unknown option {a}; {USAGE}")),
            _ => o.targets.push(a.clone()),
        }
    }
    Ok(o)
}

fn fuzz_dir() -> PathBuf {
    root().join("fuzz")
}

/// The targets: one file each in `fuzz/fuzz_targets/`, sorted.
fn targets() -> Result<Vec<String>> {
    let dir = fuzz_dir().join("fuzz_targets");
    let entries =
        std::fs::read_dir(&dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    let mut out: Vec<String> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "rs"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    out.sort();
    Ok(out)
}

fn ensure_nightly() -> Result<()> {
    let out = Command::new("rustup")
        .args(["toolchain", "list"])
        .output()
        .map_err(|e| format!("cannot run rustup: {e}"))?;
    if String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|l| l.starts_with("nightly"))
    {
        return Ok(());
    }
    run(Command::new("rustup").args(["toolchain", "install", "nightly", "--profile", "minimal"]))
}

fn ensure_cargo_fuzz() -> Result<()> {
    let present = nightly_cargo()
        .args(["fuzz", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if present {
        return Ok(());
    }
    run(Command::new("cargo").args(["install", "cargo-fuzz", "--locked"]))
}

/// `cargo` of the nightly toolchain, whatever toolchain runs the xtask.
fn nightly_cargo() -> Command {
    let mut c = Command::new("rustup");
    c.args(["run", "nightly", "cargo"]);
    // The xtask's own toolchain must not leak into the nightly build.
    for var in ["CARGO", "RUSTC", "RUSTDOC", "RUSTUP_TOOLCHAIN"] {
        c.env_remove(var);
    }
    c.current_dir(fuzz_dir());
    c
}

/// Build and run one target for `seconds`, its output kept in a log.
fn fuzz_one(target: &str, seconds: u64, sanitizer: Sanitizer) -> Result<Outcome> {
    let work = target_dir().join("fuzz");
    let build = match sanitizer {
        Sanitizer::Address => work.clone(),
        Sanitizer::None => work.join("unsanitized"),
    };
    let corpus = work.join("corpus").join(target);
    let artifacts = work.join("artifacts").join(target);
    for d in [&corpus, &artifacts] {
        std::fs::create_dir_all(d).map_err(|e| format!("cannot create {}: {e}", d.display()))?;
    }
    let log = work.join(format!("{target}.log"));
    let mut cmd = nightly_cargo();
    cmd.args([
        "fuzz",
        "run",
        "--sanitizer",
        sanitizer.name(),
        "--target-dir",
    ])
    .arg(&build)
    .arg(target)
    .arg(&corpus);
    for seeds in ["corpus", "regressions"] {
        let dir = fuzz_dir().join(seeds).join(target);
        if dir.is_dir() {
            cmd.arg(dir);
        }
    }
    cmd.arg("--")
        .arg(format!("-max_total_time={seconds}"))
        .arg(format!("-artifact_prefix={}/", artifacts.display()))
        .args(["-timeout=10", "-print_final_stats=1"]);
    eprintln!(
        "xtask: fuzzing {target} for {seconds} s (log {})",
        log.display()
    );
    let file =
        std::fs::File::create(&log).map_err(|e| format!("cannot write {}: {e}", log.display()))?;
    let err = file
        .try_clone()
        .map_err(|e| format!("cannot write {}: {e}", log.display()))?;
    let status = cmd
        .stdout(file)
        .stderr(err)
        .status()
        .map_err(|e| format!("cannot run cargo fuzz: {e}"))?;
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    let executions = stat(&text, "stat::number_of_executed_units:");
    let crashed = !status.success();
    if crashed {
        eprintln!("{}", tail(&text, 40));
        if executions.is_none() {
            return Err(format!(
                "fuzz target {target} did not run ({status}); log {}",
                log.display()
            ));
        }
    }
    Ok(Outcome {
        target: target.to_owned(),
        executions: executions.unwrap_or(0),
        per_second: stat(&text, "stat::average_exec_per_sec:").unwrap_or(0),
        crashed,
        log,
    })
}

/// A number libFuzzer prints after `key` in its final statistics.
fn stat(log: &str, key: &str) -> Option<u64> {
    log.lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix(key))
        .and_then(|v| v.trim().parse().ok())
}

fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn arguments() {
        let o = |seconds, sanitizer, targets: &[&str]| {
            Ok(Options {
                seconds,
                sanitizer,
                targets: args(targets),
            })
        };
        assert_eq!(parse_args(&[]), o(60, Sanitizer::Address, &[]));
        assert_eq!(
            parse_args(&args(&["--time", "20", "scene"])),
            o(20, Sanitizer::Address, &["scene"])
        );
        assert_eq!(
            parse_args(&args(&["--time=5"])),
            o(5, Sanitizer::Address, &[])
        );
        assert_eq!(
            parse_args(&args(&["--sanitizer", "none", "describe", "scene"])),
            o(60, Sanitizer::None, &["describe", "scene"])
        );
        assert_eq!(
            parse_args(&args(&["scene", "--sanitizer=address"])),
            o(60, Sanitizer::Address, &["scene"])
        );
        assert!(parse_args(&args(&["--time"])).is_err());
        assert!(parse_args(&args(&["--time", "0"])).is_err());
        assert!(parse_args(&args(&["--sanitizer", "thread"])).is_err());
        assert!(parse_args(&args(&["--jobs", "2"])).is_err());
    }

    #[test]
    fn final_statistics_are_read() {
        let log = "#2\tINITED\nDone 1234 runs in 2 second(s)\n\
                   stat::number_of_executed_units: 1234\n\
                   stat::average_exec_per_sec:     617\n";
        assert_eq!(stat(log, "stat::number_of_executed_units:"), Some(1234));
        assert_eq!(stat(log, "stat::average_exec_per_sec:"), Some(617));
        assert_eq!(stat("no stats", "stat::average_exec_per_sec:"), None);
    }

    #[test]
    fn every_target_has_a_seed_corpus() {
        let all = targets().expect("fuzz targets listed");
        assert!(all.len() >= 7, "{all:?}");
        for t in all {
            assert!(fuzz_dir().join("corpus").join(&t).is_dir(), "{t}");
        }
    }

    #[test]
    fn the_tail_keeps_the_last_lines() {
        assert_eq!(tail("a\nb\nc", 2), "b\nc");
        assert_eq!(tail("a", 5), "a");
    }
}
