//! The integration tests: one binary, a module per area.

mod adapters;
mod browser;
mod durability;
mod eval;
mod export;
mod faults;
mod harness;
mod legacy;
mod load;
mod prompts;
mod reload;
mod run;
mod sandbox;
mod scenes;
mod scripted;
mod serve;
mod session;
mod stop;
