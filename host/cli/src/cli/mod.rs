//! One module per subcommand.

pub mod load;
pub mod run;
pub mod run_skill;
pub mod test;
