//! `momastage-host test <component.wasm> <cases.toml>`: run a case file
//! against one component on the mock robot. The case format is documented
//! in `momastage_harness`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use momastage_harness::{CaseFile, RunOptions, run_file};
use momastage_runtime::engine::CompileCache;

#[derive(Debug, Args)]
pub struct TestArgs {
    /// The built component, in any language.
    pub component: PathBuf,
    /// The case file (TOML).
    pub cases: PathBuf,
    /// Show the calls and logs of passing cases too.
    #[arg(long, short)]
    pub verbose: bool,
    /// Compile the component afresh, without the compile cache.
    #[arg(long)]
    pub no_cache: bool,
}

/// Exit code 0 when every case passed, 1 otherwise.
pub fn run(args: &TestArgs) -> Result<ExitCode> {
    let file = CaseFile::load(&args.cases)?;
    let options = RunOptions {
        cache_dir: (!args.no_cache).then(CompileCache::default_dir),
        verbose: args.verbose,
    };
    let mut out = std::io::stdout().lock();
    let summary = run_file(&args.component, &file, &options, &mut out)?;
    Ok(if summary.failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
