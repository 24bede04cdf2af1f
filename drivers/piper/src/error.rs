//! The arm client's error type.

use std::fmt;
use std::time::Duration;

use crate::protocol::ProtocolError;

/// A limit the caller's request broke, with what was asked and what is allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{what}: requested {requested}, allowed {min}..={max}")]
pub struct LimitViolation {
    /// Which limit, for example `joint 2 position (rad)`.
    pub what: String,
    /// The requested value.
    pub requested: f64,
    /// Lowest allowed value.
    pub min: f64,
    /// Highest allowed value.
    pub max: f64,
}

/// What can go wrong talking to an arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArmError {
    /// The transport failed.
    #[error("arm {arm}: transport: {source}")]
    Transport {
        /// Arm name.
        arm: String,
        /// Cause.
        #[source]
        source: momastage_can::CanError,
    },
    /// A value could not be encoded.
    #[error("arm {arm}: {source}")]
    Protocol {
        /// Arm name.
        arm: String,
        /// Cause.
        #[source]
        source: ProtocolError,
    },
    /// The request broke a safety limit and the policy is to refuse.
    #[error("arm {arm}: refused: {violation}")]
    Limit {
        /// Arm name.
        arm: String,
        /// What was broken.
        violation: LimitViolation,
    },
    /// No answer in time.
    #[error("arm {arm}: {what} timed out after {after:?}")]
    Timeout {
        /// Arm name.
        arm: String,
        /// What was waited for.
        what: &'static str,
        /// How long.
        after: Duration,
    },
    /// Bring-up could not enable every joint.
    #[error("arm {arm}: joints {missing:?} did not report enabled within {after:?}")]
    NotEnabled {
        /// Arm name.
        arm: String,
        /// Joints (1..=6) that stayed disabled.
        missing: Vec<u8>,
        /// How long bring-up tried.
        after: Duration,
    },
    /// There is no fresh feedback, so the arm was halted rather than held at a pose
    /// ([`crate::ArmClient::hold`]), or a motion command was refused because the arm is
    /// halted until feedback returns ([`crate::ArmClient::halted`]).
    #[error("arm {arm}: no fresh feedback ({cause}); the arm is halted")]
    NoFeedback {
        /// Arm name.
        arm: String,
        /// Why the feedback is not fresh.
        cause: HaltCause,
    },
    /// The arm is in a state that forbids the command (e-stop, leader role, not brought up).
    #[error("arm {arm}: {reason}")]
    NotReady {
        /// Arm name.
        arm: String,
        /// Why.
        reason: String,
    },
}

/// Result alias for the arm client.
pub type Result<T, E = ArmError> = std::result::Result<T, E>;

/// Why an arm was halted instead of held at a measured pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum HaltCause {
    /// No complete joint reading has arrived since the client started.
    NeverHeard,
    /// The last complete joint reading (or, for the watchdog, the last feedback frame of any
    /// kind) arrived at `since` and is older than the feedback timeout.
    Stale {
        /// Client clock time of that reading.
        since: Duration,
    },
    /// The client's receive task ended (it panicked, or its transport closed): no feedback
    /// can be read any more.
    ReceiveTaskEnded,
}

impl fmt::Display for HaltCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NeverHeard => f.write_str("no joint feedback received yet"),
            Self::Stale { since } => write!(f, "last feedback at {since:?} is stale"),
            Self::ReceiveTaskEnded => f.write_str("the receive task ended"),
        }
    }
}
