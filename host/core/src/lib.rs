//! # momastage-core
//!
//! Planning and closed-loop execution over the skill-state graph: the
//! prompts the model sees, the planner with its repair rounds and the
//! baselines, the executor that runs a verified plan step by step, the
//! ego-state monitor that confirms each step from proprioception, the
//! events of a run with the robot's telemetry and camera frames, and the
//! run log. It reaches the robot through the runtime's
//! [`Robot`](momastage_runtime::caps::Robot) backend and a simulated world
//! only through [`observe::SceneObserver`].
//!
//! # A run from Rust
//!
//! A [`Session`](session::Session) holds what runs need — scene, plugins,
//! graph, robot, adapter — and each [`Run`](session::Run) plans, then
//! executes with its events going to a sink (here a channel another thread
//! could watch) and a cancel handle for a stop button:
//!
//! ```no_run
//! use momastage_backend::setup::{self, SimSetup};
//! use momastage_core::session::{Backend, BackendInfo, RunOptions, Session};
//! # fn main() -> anyhow::Result<()> {
//! let session = Session::builder()
//!     .scene("cobot-magic-kitchen")
//!     .plugins("plugins")
//!     .robot(|scene| {
//!         let sim = setup::simulated(scene, &SimSetup::default())?;
//!         Ok(Backend {
//!             robot: sim.robot,
//!             world: Some(sim.world),
//!             info: BackendInfo::simulated(0, "off"),
//!         })
//!     })
//!     .open()?;
//! let mut run = session.start_run(&session.task("medium-breakfast")?, RunOptions::default())?;
//! let _stop = run.cancel_handle(); // `_stop.cancel()` from any thread stops the robot
//! run.plan()?;
//! let (events, watch) = std::sync::mpsc::channel();
//! let report = run.execute(&mut events.clone())?;
//! drop(events);
//! println!("{:?}: {} events", report.end, watch.iter().count());
//! # Ok(()) }
//! ```
//!
//! The command line, the evaluation and the HTTP server start runs this
//! way; `momastage-backend` supplies the robot (the simulated Cobot Magic
//! above, or the real one over CAN), so this crate never names a driver.
//!
//! Failures are [`Error`]s, each naming what failed — a plugin that did
//! not load, a task the scene does not have, a run log that cannot be
//! written — with the runtime's, the scene's or the backend's error as its
//! cause.

pub mod cassette;
pub mod db;
mod error;
pub mod events;
pub mod executor;
pub mod monitor;
pub mod observe;
pub mod planner;
pub mod prompt;
pub mod ratelimit;
pub mod session;
pub mod strategies;
pub mod telemetry;

pub use error::{BoxError, Error, Result};
