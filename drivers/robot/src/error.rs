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
    #[cfg(feature = "sim")]
    #[error(transparent)]
    Sim(#[from] momastage_sim::SimError),
}

/// The broad kind of a [`RobotError`], so callers can map failures onto their own
/// categories without matching the arm and base drivers' error types.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A safety limit refused the command; nothing was sent.
    Refused,
    /// The device did not answer in time.
    Timeout,
    /// The device could not be reached: the CAN transport failed or could not be opened, or
    /// an arm has no fresh feedback (it was halted rather than held, or is halted).
    Unavailable,
    /// Anything else: a value that could not be encoded, a failed bring-up, an arm in a
    /// state that forbids the command, a simulation that could not start.
    Fault,
}

impl RobotError {
    /// Which kind of failure this is.
    #[must_use]
    pub fn kind(&self) -> ErrorKind {
        match self {
            Self::Arm(ArmError::Limit { .. }) | Self::Base(BaseError::Limit { .. }) => {
                ErrorKind::Refused
            }
            Self::Arm(ArmError::Timeout { .. }) | Self::Base(BaseError::Timeout { .. }) => {
                ErrorKind::Timeout
            }
            Self::Arm(ArmError::Transport { .. } | ArmError::NoFeedback { .. })
            | Self::Base(BaseError::Transport { .. })
            | Self::Transport { .. } => ErrorKind::Unavailable,
            _ => ErrorKind::Fault,
        }
    }
}

/// Result alias.
pub type Result<T, E = RobotError> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use momastage_can::CanError;
    use momastage_piper::LimitViolation;

    use super::*;

    fn violation() -> LimitViolation {
        LimitViolation {
            what: "joint 3 position (rad)".into(),
            requested: 0.5,
            min: -2.9,
            max: 0.0,
        }
    }

    #[test]
    fn limit_refusals_are_refused() {
        let arm = RobotError::from(ArmError::Limit {
            arm: "left".into(),
            violation: violation(),
        });
        let base = RobotError::from(BaseError::Limit {
            base: "base".into(),
            what: "linear",
            requested: 0.5,
            max: 0.25,
        });
        assert_eq!(arm.kind(), ErrorKind::Refused);
        assert_eq!(base.kind(), ErrorKind::Refused);
    }

    #[test]
    fn timeouts_are_timeouts() {
        let arm = RobotError::from(ArmError::Timeout {
            arm: "left".into(),
            what: "joints",
            after: Duration::from_secs(1),
        });
        let base = RobotError::from(BaseError::Timeout {
            base: "base".into(),
            what: "feedback",
            after: Duration::from_secs(1),
        });
        assert_eq!(arm.kind(), ErrorKind::Timeout);
        assert_eq!(base.kind(), ErrorKind::Timeout);
    }

    #[test]
    fn transport_failures_are_unavailable() {
        let arm = RobotError::from(ArmError::Transport {
            arm: "left".into(),
            source: CanError::Closed,
        });
        let base = RobotError::from(BaseError::Transport {
            base: "base".into(),
            source: CanError::Closed,
        });
        let open = RobotError::Transport {
            interface: "can_left".into(),
            source: CanError::Unsupported("SocketCAN"),
        };
        let silent = RobotError::from(ArmError::NoFeedback {
            arm: "left".into(),
            cause: momastage_piper::HaltCause::Stale {
                since: Duration::from_millis(40),
            },
        });
        for e in [arm, base, open, silent] {
            assert_eq!(e.kind(), ErrorKind::Unavailable, "{e}");
        }
    }

    #[test]
    fn everything_else_is_a_fault() {
        let not_ready = RobotError::from(ArmError::NotReady {
            arm: "left".into(),
            reason: "emergency stop".into(),
        });
        let not_enabled = RobotError::from(ArmError::NotEnabled {
            arm: "left".into(),
            missing: vec![2],
            after: Duration::from_secs(2),
        });
        for e in [not_ready, not_enabled] {
            assert_eq!(e.kind(), ErrorKind::Fault, "{e}");
        }
    }
}
