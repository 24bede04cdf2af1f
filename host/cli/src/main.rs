//! The `momastage-host` command line.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// MoMaStage: skill-state-graph guided planning and closed-loop execution
/// for mobile manipulators, with skills as sandboxed WebAssembly components.
#[derive(Debug, Parser)]
#[command(name = "momastage-host", version, about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load every component in a folder and show the nodes they declare.
    Load(cli::load::LoadArgs),
    /// Execute one node on the simulated robot and show what happened.
    RunSkill(cli::run_skill::RunSkillArgs),
    /// Run a case file against one component on a mock robot.
    Test(cli::test::TestArgs),
    /// Plan a task: propose, verify, repair; print the plan and its cost.
    Plan(cli::run::TaskArgs),
    /// Plan and execute a task in the closed loop on the simulated robot.
    Run(cli::run::RunArgs),
    /// List the recorded runs.
    Runs(cli::run::RunsArgs),
    /// Print one recorded run.
    Show(cli::run::ShowArgs),
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match args.command {
        Command::Load(a) => cli::load::run(&a),
        Command::RunSkill(a) => cli::run_skill::run(&a),
        Command::Plan(a) => cli::run::plan(&a),
        Command::Run(a) => cli::run::run(&a),
        Command::Runs(a) => cli::run::runs(&a),
        Command::Show(a) => cli::run::show(&a),
        Command::Test(a) => cli::test::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", momastage_host::report::error_chain(&e));
            ExitCode::FAILURE
        }
    }
}
