//! What can go wrong in the backend: a robot that does not start, a
//! policy table that cannot be used, a frame that cannot be drawn. Each
//! error names what failed; its causes are a chain of sources.

/// A backend that cannot start or serve.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The simulated robot (its devices, bus and drivers) did not start.
    #[error("starting the simulated Cobot Magic")]
    Simulation {
        #[source]
        source: momastage_robot::RobotError,
    },
    /// The real robot's interfaces could not be opened, or it did not
    /// come up.
    #[error("connecting to the robot")]
    Connect {
        #[source]
        source: momastage_robot::RobotError,
    },
    /// A `[policies.<name>]` table that cannot be used.
    #[error("policies.{name}: {problem}")]
    Policy { name: String, problem: String },
    /// A scene or camera the renderer cannot draw, said in full.
    #[error("{0}")]
    Render(String),
    /// The PNG encoder refused a frame.
    #[error("{what}")]
    Png {
        what: String,
        #[source]
        source: png::EncodingError,
    },
    /// What a frame was being encoded for, around the cause.
    #[error("encoding the {camera} frame")]
    Frame {
        camera: String,
        #[source]
        source: Box<Error>,
    },
}

/// A backend result.
pub type Result<T, E = Error> = std::result::Result<T, E>;
