//! Simulation end-to-end tests: the real clients against the simulated devices on a
//! virtual clock. The few that run in real time wait for conditions ([`wait_until`]), never
//! for a time.

#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use std::time::{Duration, Instant};

/// Calls `step` every few milliseconds until `done` holds; panics naming `what` if it does
/// not within 20 s of wall time (generous: a busy machine may pause any thread).
fn wait_until(what: &str, mut done: impl FnMut() -> bool, mut step: impl FnMut()) {
    let deadline = Instant::now() + Duration::from_secs(20);
    while !done() {
        assert!(Instant::now() < deadline, "{what}: not within 20 s");
        step();
        std::thread::sleep(Duration::from_millis(5));
    }
}

mod arm;
mod base;
mod determinism;
mod faults;
mod replay;
mod safety;
