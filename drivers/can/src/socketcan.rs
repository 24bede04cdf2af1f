//! SocketCAN transport (Linux, feature `socketcan`).

use std::fmt;
use std::io;
use std::os::fd::AsRawFd;
use std::time::Duration;

use socketcan::{
    CanFilter, CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame as _, Id, Socket,
    SocketOptions, StandardId,
};

use crate::error::{CanError, Result};
use crate::frame::{CanId, Frame, IdFilter};
use crate::transport::CanTransport;

const CAN_EFF_FLAG: u32 = 0x8000_0000;

/// A raw CAN socket bound to one interface (`can0`, `vcan0`, an slcan device brought up
/// with `slcand`). Remote and error frames are skipped on receive.
pub struct SocketCanTransport {
    socket: CanSocket,
    interface: String,
}

impl SocketCanTransport {
    /// Open `interface`. The interface must already be up at the right bit rate
    /// (1 Mbit/s for a Piper, 500 kbit/s for a Tracer).
    ///
    /// # Errors
    /// [`CanError::Io`] when the interface does not exist or cannot be opened.
    pub fn open(interface: &str) -> Result<Self> {
        let socket = CanSocket::open(interface).map_err(|source| CanError::Io {
            interface: interface.to_owned(),
            source,
        })?;
        Ok(Self {
            socket,
            interface: interface.to_owned(),
        })
    }

    fn io(&self, source: io::Error) -> CanError {
        CanError::Io {
            interface: self.interface.clone(),
            source,
        }
    }
}

impl fmt::Debug for SocketCanTransport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SocketCanTransport")
            .field("interface", &self.interface)
            .finish_non_exhaustive()
    }
}

fn to_socketcan(frame: &Frame) -> Option<CanFrame> {
    let id: Id = if frame.id().is_extended() {
        Id::Extended(ExtendedId::new(frame.id().raw())?)
    } else {
        Id::Standard(StandardId::new(u16::try_from(frame.id().raw()).ok()?)?)
    };
    CanFrame::new(id, frame.data())
}

fn from_socketcan(frame: &CanFrame) -> Option<Frame> {
    let CanFrame::Data(data) = frame else {
        return None;
    };
    let id = if data.is_extended() {
        CanId::extended(data.raw_id()).ok()?
    } else {
        CanId::standard(u16::try_from(data.raw_id()).ok()?).ok()?
    };
    Frame::new(id, data.data()).ok()
}

impl CanTransport for SocketCanTransport {
    fn send(&self, frame: &Frame) -> Result<()> {
        let f = to_socketcan(frame).ok_or(CanError::IdOutOfRange {
            id: frame.id().raw(),
            bits: 29,
        })?;
        self.socket.write_frame(&f).map_err(|e| self.io(e))
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        // `read_frame_timeout` polls with whole milliseconds, so a wait shorter than 1 ms
        // would return at once and a longer one up to 1 ms early; `ppoll` keeps the runtime's
        // waits as long as asked.
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if !crate::sys::wait_readable(self.socket.as_raw_fd(), left).map_err(|e| self.io(e))? {
                if left.is_zero() {
                    return Ok(None);
                }
                // Timed out or interrupted: the loop ends once the deadline has passed.
                continue;
            }
            match self.socket.read_frame() {
                Ok(f) => {
                    if let Some(f) = from_socketcan(&f) {
                        return Ok(Some(f));
                    }
                    if left.is_zero() {
                        return Ok(None);
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None);
                }
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        if filters.is_empty() {
            return self.socket.set_filter_accept_all().map_err(|e| self.io(e));
        }
        let list: Vec<CanFilter> = filters
            .iter()
            .map(|f| {
                let flag = if f.extended { CAN_EFF_FLAG } else { 0 };
                CanFilter::new(f.id | flag, f.mask | CAN_EFF_FLAG)
            })
            .collect();
        self.socket.set_filters(&list).map_err(|e| self.io(e))
    }

    fn name(&self) -> &str {
        &self.interface
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn frame_conversion_roundtrips() {
        for f in [
            Frame::standard8(0x2A5, [1, 2, 3, 4, 5, 6, 7, 8]),
            Frame::new(CanId::extended(0x1ABC_DEF0).unwrap(), &[9]).unwrap(),
            Frame::new(CanId::standard(0x421).unwrap(), &[1]).unwrap(),
        ] {
            assert_eq!(from_socketcan(&to_socketcan(&f).unwrap()), Some(f));
        }
    }

    #[test]
    fn opening_a_missing_interface_is_a_typed_error() {
        assert!(matches!(
            SocketCanTransport::open("momastage-none0"),
            Err(CanError::Io { .. })
        ));
    }
}
