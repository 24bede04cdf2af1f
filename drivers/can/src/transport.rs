//! The transport trait every driver talks through.

use std::fmt;
use std::sync::Arc;
use std::time::Duration;

use crate::error::Result;
use crate::frame::{Frame, IdFilter};

/// A CAN interface: send frames, receive frames with a timeout, filter by identifier.
///
/// Methods take `&self` so one transport can be shared (in an [`Arc`]) between a
/// receive task and the threads that send commands; implementations synchronise
/// internally, as a SocketCAN socket does.
pub trait CanTransport: Send + Sync + fmt::Debug {
    /// Queue one frame for transmission.
    ///
    /// # Errors
    /// The transport is closed or the operating system refused the frame.
    fn send(&self, frame: &Frame) -> Result<()>;

    /// Wait up to `timeout` for the next frame that passes the filters. `Ok(None)` means
    /// nothing arrived in time. Transports running on a virtual clock never block and
    /// return `Ok(None)` at once when no frame is ready.
    ///
    /// # Errors
    /// The transport is closed or the socket failed.
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>>;

    /// Receive a frame if one is ready, without waiting.
    ///
    /// # Errors
    /// As [`CanTransport::recv_timeout`].
    fn try_recv(&self) -> Result<Option<Frame>> {
        self.recv_timeout(Duration::ZERO)
    }

    /// Replace the acceptance filters; an empty list accepts every frame.
    ///
    /// # Errors
    /// The operating system rejected the filter list.
    fn set_filters(&self, filters: &[IdFilter]) -> Result<()>;

    /// A short name for logs, such as `can0` or `left-arm/host`.
    fn name(&self) -> &str;
}

impl<T: CanTransport + ?Sized> CanTransport for Arc<T> {
    fn send(&self, frame: &Frame) -> Result<()> {
        (**self).send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        (**self).recv_timeout(timeout)
    }
    fn try_recv(&self) -> Result<Option<Frame>> {
        (**self).try_recv()
    }
    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        (**self).set_filters(filters)
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}

impl<T: CanTransport + ?Sized> CanTransport for Box<T> {
    fn send(&self, frame: &Frame) -> Result<()> {
        (**self).send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        (**self).recv_timeout(timeout)
    }
    fn try_recv(&self) -> Result<Option<Frame>> {
        (**self).try_recv()
    }
    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        (**self).set_filters(filters)
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}
