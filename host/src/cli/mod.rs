//! One module per subcommand.

pub mod load;
pub mod run_skill;
pub mod test;
pub mod run;
