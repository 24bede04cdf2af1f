//! The host's HTTP API: what the plugins serve, the skill graph (JSON and
//! Graphviz DOT), the scene and its tasks, planning and verification, runs
//! started, listed, read and cancelled, a live Server-Sent-Events stream of
//! each run's events, and `POST /stop`, which makes the robot safe at once
//! whatever else the server is doing.
//!
//! The server opens its sessions through a [`SessionSource`] (the CLI's
//! configuration, or a test's simulated robot): one without a robot at
//! start for the catalogue, one per planning request, and one with a robot
//! per run. Each run executes on a thread of its own, so a slow or
//! vanished client never holds it up; its events are kept for late
//! subscribers and fanned out through a bounded broadcast channel that
//! drops a client which falls behind rather than waiting for it.
//!
//! ```no_run
//! use momastage_core::session::Session;
//! use momastage_serve::{ServeConfig, Server, SessionRequest, SessionSource};
//!
//! #[derive(Debug)]
//! struct Offline;
//! impl SessionSource for Offline {
//!     fn open(&self, request: &SessionRequest) -> Result<Session, momastage_core::BoxError> {
//!         Ok(Session::builder().open()?)
//!     }
//! }
//!
//! let server = Server::bind(ServeConfig::default(), Offline)?;
//! println!("serving on http://{}", server.local_addr());
//! server.run()?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The run log is read back at `/history` (every recorded run, and one
//! run's stored events to replay), an evaluation's report at `/eval` when
//! [`Server::eval`] was given one, and `/` serves the dashboard: a page
//! embedded in the binary that draws the skill graph, starts, follows,
//! stops and replays runs through these same routes.
//!
//! Every API route is described by the OpenAPI 3 document at
//! `/openapi.json`, generated from the handlers' request and response
//! types; the dashboard's page and assets are not API routes and are not
//! in it.

mod api;
mod auth;
mod body;
mod catalog;
mod error;
mod server;

pub use api::eval::{EvalReport, EvalSource};
pub use api::openapi;
pub use api::planning::{VerifyResponse, verify_text as verify_plan};
pub use error::{Error, Result};
pub use server::{DEFAULT_BODY_LIMIT, DEFAULT_PORT, ServeConfig, Server, ServerHandle};

use momastage_core::BoxError;
use momastage_core::session::Session;

/// Where the server's sessions come from.
pub trait SessionSource: Send + Sync + 'static {
    /// Open a session for `request`: with a robot (and the run log) when
    /// `request.robot` is set, without one for the catalogue and planning.
    ///
    /// # Errors
    /// The session cannot be opened; the message reaches the client.
    fn open(&self, request: &SessionRequest) -> std::result::Result<Session, BoxError>;

    /// Adapter names the configuration defines beyond the adapter plugins
    /// (an `[adapters.<name>]` table).
    fn configured_adapters(&self) -> Vec<String> {
        Vec::new()
    }

    /// Check a run's robot request before the run starts, so a bad one is
    /// refused with the field it is about (`noise`, `seed`) rather than
    /// ending the run.
    ///
    /// # Errors
    /// The field and what is wrong with it.
    fn check_robot(&self, robot: &RobotRequest) -> std::result::Result<(), (&'static str, String)> {
        let _ = robot;
        Ok(())
    }

    /// The run log runs are recorded in, which `/history` reads; `None`
    /// when this source records none.
    fn run_log(&self) -> Option<std::path::PathBuf> {
        None
    }
}

/// What a session is opened for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionRequest {
    /// The adapter that plans.
    pub adapter: String,
    /// The robot a run drives; `None` to plan only.
    pub robot: Option<RobotRequest>,
}

/// The robot of a run: the simulation's seed and outcome noise (`off`,
/// `on` or a noise table), ignored by a real robot's source only if it
/// refuses them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RobotRequest {
    pub seed: u64,
    pub noise: String,
}
