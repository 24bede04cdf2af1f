//! The document the built host prints (`serve --openapi`, the same the
//! server serves at `/openapi.json`, which `tests/all` asserts).

use std::path::PathBuf;
use std::process::Command;

/// `momastage-host` in the target directory this test was built in
/// (`MOMASTAGE_HOST` overrides it).
fn host() -> PathBuf {
    if let Some(p) = std::env::var_os("MOMASTAGE_HOST") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/document-<hash> -> target/<profile>/momastage-host
    let host = exe
        .parent()
        .and_then(|deps| deps.parent())
        .map(|d| d.join("momastage-host"))
        .expect("a target directory");
    assert!(
        host.is_file(),
        "{} is not built: run `cargo build -p momastage-host` first (cargo xtask test does)",
        host.display()
    );
    host
}

#[test]
fn the_hosts_openapi_document_is_valid_openapi_3_1() {
    let out = Command::new(host())
        .args(["serve", "--openapi"])
        .output()
        .expect("the host runs");
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).expect("UTF-8");
    let operations = momastage_openapi_check::check(&text).unwrap_or_else(|e| panic!("{e}"));
    assert!(operations >= 20, "{operations} operations");
}
