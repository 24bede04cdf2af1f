//! The integration tests: one binary, a module per area.

mod adapters;
mod harness;
mod load;
mod reload;
mod run;
mod sandbox;
mod scenes;
mod scripted;
mod session;
