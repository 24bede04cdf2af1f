//! What can go wrong in an evaluation, each naming where.

/// An evaluation error.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A protocol that does not load, parse or validate.
    #[error("protocol: {0}")]
    Protocol(String),
    /// An outcome model that does not load or validate.
    #[error("outcome model: {0}")]
    Outcomes(String),
    /// The results database.
    #[error("results {path}: {what}")]
    Results { path: String, what: String },
    /// A session or run could not be set up.
    #[error("{episode}: {source}")]
    Session {
        episode: String,
        #[source]
        source: momastage_core::Error,
    },
    /// The simulated robot did not start.
    #[error("{episode}: the simulated robot did not start: {source}")]
    Robot {
        episode: String,
        #[source]
        source: momastage_backend::Error,
    },
    /// Reports could not be written.
    #[error("report {path}: {what}")]
    Report { path: String, what: String },
}

/// The evaluation's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
