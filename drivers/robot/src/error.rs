//! Errors of the robot API.

use momastage_piper::ArmError;
use momastage_tracer::BaseError;

/// What can go wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobotError {
    /// An arm or gripper command failed.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// A base command failed.
    #[error(transparent)]
    Base(#[from] BaseError),
    /// A CAN interface could not be opened.
    #[error("opening {interface}: {source}")]
    Transport {
        /// Interface.
        interface: String,
        /// Cause.
        #[source]
        source: momastage_can::CanError,
    },
    /// The simulation could not start.
    #[error(transparent)]
    Sim(#[from] momastage_sim::SimError),
}

/// Result alias.
pub type Result<T, E = RobotError> = std::result::Result<T, E>;
