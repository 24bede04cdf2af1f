//! `momastage-host serve`: the HTTP API over the configured robot (the
//! simulated Cobot Magic unless the configuration names a real one), every
//! run recorded in the run database.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;
use momastage_core::BoxError;
use momastage_core::db::RunDb;
use momastage_core::session::Session;
use momastage_scene::{DEFAULT_SCENE, Scene};
use momastage_serve::{
    EvalReport, EvalSource, RobotRequest, ServeConfig, Server, SessionRequest, SessionSource,
};

use crate::config::{HostConfig, HostConfigExt as _};

/// The environment variable that holds the bearer token.
pub const TOKEN_VAR: &str = "MOMASTAGE_SERVE_TOKEN";

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The address to listen on; beyond loopback, a bearer token is
    /// required (`MOMASTAGE_SERVE_TOKEN` or `[serve] token`).
    #[arg(long, default_value_t = ServeConfig::default().bind)]
    pub bind: SocketAddr,
    /// A built-in scene name or a scene file.
    #[arg(long, default_value = DEFAULT_SCENE)]
    pub scene: String,
    /// The plugin folder.
    #[arg(long, default_value = "plugins")]
    pub plugins: PathBuf,
    /// The host configuration file (default: `$MOMASTAGE_CONFIG`, else
    /// `momastage.toml` when present).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The run database runs started through the API are recorded in.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// An evaluation's results database whose report (tables, plots) the
    /// server shows at `/eval` and on the dashboard.
    #[arg(long, value_name = "RESULTS")]
    pub eval: Option<PathBuf>,
    /// The largest request body taken, in bytes.
    #[arg(long, default_value_t = momastage_serve::DEFAULT_BODY_LIMIT)]
    pub body_limit: usize,
    /// Print the API's OpenAPI document (what `/openapi.json` serves) and
    /// exit, without binding: for generating a client.
    #[arg(long)]
    pub openapi: bool,
}

/// Sessions as the configuration describes them.
struct Configured {
    config: HostConfig,
    scene: Scene,
    plugins: PathBuf,
    db: PathBuf,
}

impl SessionSource for Configured {
    fn open(&self, request: &SessionRequest) -> Result<Session, BoxError> {
        let builder = self
            .config
            .session(&request.adapter)
            .map_err(BoxError::from)?
            .scene_loaded(self.scene.clone())
            .plugins(&self.plugins);
        let builder = match &request.robot {
            None => builder,
            Some(r) => builder
                .robot(
                    super::run::backend_with(r.seed, &r.noise, &[], &self.config)
                        .map_err(BoxError::from)?,
                )
                .run_log(&self.db),
        };
        Ok(builder.open()?)
    }

    fn run_log(&self) -> Option<PathBuf> {
        Some(self.db.clone())
    }

    fn configured_adapters(&self) -> Vec<String> {
        self.config.adapters.keys().cloned().collect()
    }

    fn check_robot(&self, robot: &RobotRequest) -> Result<(), (&'static str, String)> {
        if self.config.robot.is_some() && robot.noise != "off" {
            return Err(("noise", "applies to the simulated robot only".to_owned()));
        }
        super::run::parse_noise(&robot.noise)
            .map(|_| ())
            .map_err(|e| ("noise", format!("{e:#}")))
    }
}

/// The report of an evaluation's results database, read afresh at each
/// request so an evaluation under way shows its episodes so far.
struct Evaluation(PathBuf);

impl EvalSource for Evaluation {
    fn report(&self) -> Result<EvalReport, String> {
        let at = |e: momastage_eval::Error| format!("{}: {e}", self.0.display());
        let results = momastage_eval::Results::open(&self.0).map_err(at)?;
        let report = momastage_eval::report::Report::of(&results).map_err(at)?;
        Ok(EvalReport {
            report: serde_json::to_value(&report).map_err(|e| e.to_string())?,
            page: momastage_eval::report::page(&report),
            plots: momastage_eval::report::plots(&report),
        })
    }
}

/// `serve`: bind, then serve until the process ends.
pub fn run(a: &ServeArgs) -> Result<ExitCode> {
    if a.openapi {
        println!(
            "{}",
            serde_json::to_string_pretty(&momastage_serve::openapi())?
        );
        return Ok(ExitCode::SUCCESS);
    }
    let config = HostConfig::load(a.config.as_deref())?;
    let token = std::env::var(TOKEN_VAR)
        .ok()
        .filter(|t| !t.is_empty())
        .or_else(|| config.serve.token.clone());
    let source = Configured {
        scene: Scene::load(&a.scene)?,
        plugins: a.plugins.clone(),
        db: a.db.clone().unwrap_or_else(RunDb::default_path),
        config,
    };
    let server = Server::bind(
        ServeConfig {
            bind: a.bind,
            token,
            body_limit: a.body_limit,
        },
        source,
    )
    .context("serve")?;
    let server = match &a.eval {
        // Opening a missing file would create an empty database.
        Some(path) if !path.is_file() => {
            anyhow::bail!("--eval {}: no such results database", path.display())
        }
        Some(path) => server.eval(Evaluation(path.clone())),
        None => server,
    };
    println!(
        "serving on http://{} (OpenAPI at /openapi.json)",
        server.local_addr()
    );
    server.run()?;
    Ok(ExitCode::SUCCESS)
}
