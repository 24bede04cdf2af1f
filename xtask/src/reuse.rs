//! The workspace's test build reuses the host's dependencies.
//!
//! Cargo compiles a dependency once per feature set. A test-only dependency
//! that enables one more feature of a crate the host also uses (`semver`'s
//! `default`, `arbitrary`'s `derive`) makes `cargo test` compile that crate
//! and everything above it again, and above `semver` and `arbitrary` sit
//! wasmtime and cranelift: minutes of a 2-core machine. A feature turned on
//! in a proc macro's dependencies does the same through the macro. `test`
//! builds the host, then the tests, and fails naming every dependency the
//! tests use in another build than the host's (another file than the
//! host's), with the features of each.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use serde_json::Value;

use crate::{Result, cargo, root};

/// One compiled unit, as cargo's JSON messages report it.
#[derive(Debug)]
struct Unit {
    /// `name@version (kind)`.
    package: String,
    member: bool,
    features: Vec<String>,
    /// What it built; another build of the same package has other names.
    files: Vec<String>,
}

/// `name@version` and whether it is a path package of this checkout, from
/// a package id (`registry+…#semver@1.0.28`, `path+file:///…/cli#momastage-host@0.1.0`).
fn package(id: &str, root: &str) -> (String, bool) {
    let (source, spec) = id.rsplit_once('#').unwrap_or((id, ""));
    let member = source.starts_with("path+file://") && source.contains(root);
    let spec = if spec.contains('@') {
        spec.to_owned()
    } else {
        // `path+file:///…/name#version`: the name is the folder's.
        let name = source.rsplit('/').next().unwrap_or_default();
        format!("{name}@{spec}")
    };
    (spec, member)
}

fn units(cmd: &mut Command) -> Result<Vec<Unit>> {
    let shown = format!("{cmd:?}");
    eprintln!("xtask: {shown}");
    let out = cmd
        .stderr(std::process::Stdio::inherit())
        .output()
        .map_err(|e| format!("cannot run {shown}: {e}"))?;
    if !out.status.success() {
        return Err(format!("{shown} failed ({})", out.status));
    }
    let root = root().display().to_string();
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|m| m["reason"] == "compiler-artifact")
        .map(|m| {
            let (package, member) = package(m["package_id"].as_str().unwrap_or_default(), &root);
            let strings = |v: &Value| -> Vec<String> {
                v.as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|f| f.as_str().map(str::to_owned))
                    .collect()
            };
            Unit {
                package: format!("{package} ({})", strings(&m["target"]["kind"]).join(",")),
                member,
                features: strings(&m["features"]),
                files: strings(&m["filenames"]),
            }
        })
        .collect())
}

/// Build the host, then compile the tests (not run them), failing when the
/// tests compiled a dependency of the host again.
///
/// # Errors
/// A build that fails, or the dependencies built twice.
pub fn tests_reuse_the_host() -> Result<()> {
    let json = "--message-format=json-render-diagnostics";
    let host = units(cargo().args(["build", "-p", "momastage-host", json]))?;
    let tests = units(cargo().args(["test", "--no-run", json]))?;
    let mut built: BTreeMap<&str, (BTreeSet<String>, BTreeSet<&str>)> = BTreeMap::new();
    for u in host.iter().filter(|u| !u.member) {
        let (features, files) = built.entry(&u.package).or_default();
        features.insert(u.features.join(","));
        files.extend(u.files.iter().map(String::as_str));
    }
    let again: BTreeSet<String> = tests
        .iter()
        .filter(|u| !u.member)
        .filter_map(|u| {
            let (features, files) = built.get(u.package.as_str())?;
            if u.files.iter().all(|f| files.contains(f.as_str())) {
                return None;
            }
            Some(format!(
                "{} (host: [{}]; tests: [{}])",
                u.package,
                features.iter().cloned().collect::<Vec<_>>().join("] ["),
                u.features.join(",")
            ))
        })
        .collect();
    if again.is_empty() {
        return Ok(());
    }
    Err(format!(
        "the tests build {} of the host's dependencies a second time: a test-only dependency turns \
         on other features of them, or of what a proc macro above them uses (`cargo tree -e \
         features -i <crate>` shows who). Keep that dependency out of the workspace's default \
         members, as tests/fuzz-checks and tests/openapi are:\n  {}",
        again.len(),
        again.into_iter().collect::<Vec<_>>().join("\n  ")
    ))
}

#[cfg(test)]
mod tests {
    use super::package;

    #[test]
    fn package_ids_name_the_package_and_its_source() {
        assert_eq!(
            package(
                "registry+https://github.com/rust-lang/crates.io-index#semver@1.0.28",
                "/work/main"
            ),
            ("semver@1.0.28".to_owned(), false)
        );
        assert_eq!(
            package(
                "path+file:///work/main/host/cli#momastage-host@0.1.0",
                "/work/main"
            ),
            ("momastage-host@0.1.0".to_owned(), true)
        );
        assert_eq!(
            package("path+file:///work/main/ssg#0.1.0", "/work/main"),
            ("ssg@0.1.0".to_owned(), true)
        );
    }
}
