//! The `momastage-host` command line.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;
mod config;
mod logging;
mod report;
mod safety;

/// MoMaStage: skill-state-graph guided planning and closed-loop execution
/// for mobile manipulators, with skills as sandboxed WebAssembly components.
#[derive(Debug, Parser)]
#[command(name = "momastage-host", version, about)]
struct Args {
    /// Log level of the host's and the drivers' diagnostics on standard
    /// error: error, warn, info, debug or trace (`RUST_LOG` overrides it).
    #[arg(long, global = true, default_value = "warn", value_parser = ["error", "warn", "info", "debug", "trace", "off"])]
    log: String,
    /// Log lines as text or as JSON objects, one per line.
    #[arg(long, global = true, value_enum, default_value_t = logging::LogFormat::Text)]
    log_format: logging::LogFormat,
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
    Plan(cli::task::TaskArgs),
    /// Plan and execute a task in the closed loop on the simulated robot.
    Run(cli::run::RunArgs),
    /// List the recorded runs.
    Runs(cli::runs::RunsArgs),
    /// Print one recorded run.
    Show(cli::show::ShowArgs),
    /// Write one recorded run as MCAP for robotics viewers.
    Export(cli::export::ExportArgs),
    /// Run an evaluation protocol, merge shards, report beside the paper.
    Eval(Box<cli::eval::EvalArgs>),
    /// Serve the HTTP API: plugins, graph, planning, runs, events, stop.
    Serve(cli::serve::ServeArgs),
    /// Print the Skill-State Graph as Graphviz DOT or JSON.
    Graph(cli::graph::GraphArgs),
    /// Verify a plan from a file against the graph.
    Verify(cli::verify::VerifyArgs),
}

fn main() -> ExitCode {
    let args = Args::parse();
    logging::init(&args.log, args.log_format);
    safety::install_panic_hook();
    let result = match args.command {
        Command::Load(a) => cli::load::run(&a),
        Command::RunSkill(a) => cli::run_skill::run(&a),
        Command::Plan(a) => cli::plan::run(&a),
        Command::Run(a) => cli::run::run(&a),
        Command::Runs(a) => cli::runs::run(&a),
        Command::Show(a) => cli::show::run(&a),
        Command::Export(a) => cli::export::run(&a),
        Command::Eval(a) => cli::eval::run(&a),
        Command::Test(a) => cli::test::run(&a),
        Command::Serve(a) => cli::serve::run(&a),
        Command::Graph(a) => cli::graph::run(&a),
        Command::Verify(a) => cli::verify::run(&a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", report::error_chain(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
