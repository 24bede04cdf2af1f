//! The robot API against the simulated Cobot Magic on a virtual clock. No test reads wall
//! time.

#![cfg(feature = "sim")]
#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

mod freshness;
mod safety;
