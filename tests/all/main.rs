//! The integration tests: one binary, a module per area.

mod adapters;
mod load;
mod scenes;
