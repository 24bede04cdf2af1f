//! The crate's error type.

use std::io;

/// What can go wrong in framing or transport.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CanError {
    /// A standard identifier above 0x7FF or an extended one above 0x1FFF_FFFF.
    #[error("CAN identifier {id:#x} does not fit in {bits} bits")]
    IdOutOfRange {
        /// The identifier that was given.
        id: u32,
        /// 11 for standard, 29 for extended identifiers.
        bits: u8,
    },
    /// More than 8 data bytes for a classic CAN frame.
    #[error("a classic CAN frame carries at most 8 bytes, got {0}")]
    TooLong(usize),
    /// The peer or the bus is gone (a virtual node whose bus was dropped, a closed socket).
    #[error("transport closed")]
    Closed,
    /// The controller is bus-off: it takes no part in bus traffic and refuses to send.
    #[error("bus off: the CAN controller accepts no frames")]
    BusOff,
    /// The operating system's CAN socket failed.
    #[error("CAN socket I/O on {interface}: {source}")]
    Io {
        /// The interface name, for example `can0`.
        interface: String,
        /// The underlying error.
        #[source]
        source: io::Error,
    },
    /// A candump log line could not be parsed.
    #[error("candump line {line}: {reason}")]
    Candump {
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// Writing a log failed.
    #[error("writing candump log: {0}")]
    Log(#[source] io::Error),
    /// The transport does not exist on this platform or build.
    #[error("{0} is not available in this build")]
    Unsupported(&'static str),
}

/// Result alias for this crate.
pub type Result<T, E = CanError> = std::result::Result<T, E>;
