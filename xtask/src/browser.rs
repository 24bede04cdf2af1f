//! Chromium and chromedriver for the dashboard's browser test
//! (`tests/all/browser.rs`), installed from the system's packages when
//! missing.
//!
//! `MOMASTAGE_BROWSER_TEST=skip` skips the install, and the test then
//! skips itself; without it a browser that cannot be installed fails
//! `cargo xtask test`, saying why.

use std::path::Path;
use std::process::Command;

use crate::{Result, run};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// The Debian packages that hold them.
const PACKAGES: [&str; 2] = ["chromium", "chromium-driver"];

fn present() -> bool {
    let at = |var: &str, default: &str| {
        std::env::var_os(var)
            .map_or_else(|| Path::new(default).is_file(), |p| Path::new(&p).is_file())
    };
    at("MOMASTAGE_CHROMIUM", CHROMIUM) && at("MOMASTAGE_CHROMEDRIVER", CHROMEDRIVER)
}

/// Make sure the browser test can run: install the packages when they
/// are missing (as root directly, else through `sudo -n`).
pub fn ensure() -> Result<()> {
    if std::env::var("MOMASTAGE_BROWSER_TEST").is_ok_and(|v| v == "skip") {
        eprintln!("xtask: MOMASTAGE_BROWSER_TEST=skip: the dashboard's browser test is skipped");
        return Ok(());
    }
    if present() {
        return Ok(());
    }
    if !Path::new("/usr/bin/apt-get").is_file() {
        return Err(unavailable("there is no apt-get here"));
    }
    let root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let apt = |args: &[&str]| {
        let mut c = if root {
            Command::new("apt-get")
        } else {
            let mut c = Command::new("sudo");
            c.args(["-n", "apt-get"]);
            c
        };
        c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
        c
    };
    eprintln!(
        "xtask: installing {} for the dashboard's browser test",
        PACKAGES.join(" ")
    );
    run(&mut apt(&["update", "-q"])).map_err(|e| unavailable(&e))?;
    run(apt(&["install", "-y", "-q"]).args(PACKAGES)).map_err(|e| unavailable(&e))?;
    if present() {
        Ok(())
    } else {
        Err(unavailable(
            "the packages installed, but the binaries are not where expected",
        ))
    }
}

fn unavailable(why: &str) -> String {
    format!(
        "the dashboard's browser test needs {CHROMIUM} and {CHROMEDRIVER} and they could not be \
         installed ({why}): install `{}` yourself, point MOMASTAGE_CHROMIUM and \
         MOMASTAGE_CHROMEDRIVER at them, or set MOMASTAGE_BROWSER_TEST=skip",
        PACKAGES.join(" ")
    )
}
