//! One module per subcommand.

pub mod eval;
pub mod export;
pub mod graph;
pub mod load;
pub mod plan;
pub mod run;
pub mod run_skill;
pub mod runs;
pub mod serve;
pub mod show;
pub mod task;
pub mod test;
pub mod verify;
