//! Simulation end-to-end tests: the real clients against the simulated devices on a
//! virtual clock. No test reads wall time.

#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

mod arm;
mod base;
mod determinism;
mod faults;
mod replay;
mod safety;
