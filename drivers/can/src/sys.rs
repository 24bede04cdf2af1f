//! The few operating-system calls the crate makes directly. Everything unsafe in the crate
//! is here.

#![allow(
    unsafe_code,
    reason = "thin wrappers over libc calls, each with its safety note"
)]

use std::io;
use std::time::Duration;

/// Wait up to `timeout` (nanosecond resolution, unlike `poll`'s milliseconds) for `fd` to
/// become readable. `Ok(false)` on timeout or interruption.
pub(crate) fn wait_readable(fd: std::os::fd::RawFd, timeout: Duration) -> io::Result<bool> {
    // SAFETY: timespec is plain data; all-zero is valid (and covers any padding field).
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    ts.tv_sec = libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX);
    // Below 10⁹, so it fits every `c_long` (32 bits on some targets, hence `try_from`).
    #[allow(
        clippy::unnecessary_fallible_conversions,
        reason = "c_long is 32-bit on some targets"
    )]
    let nanos = libc::c_long::try_from(timeout.subsec_nanos()).unwrap_or(0);
    ts.tv_nsec = nanos;
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd and a valid timespec, both live across the call; a null
    // signal mask means "keep the current one".
    let r = unsafe { libc::ppoll(&raw mut pfd, 1, &raw const ts, std::ptr::null()) };
    if r < 0 {
        let e = io::Error::last_os_error();
        if e.kind() == io::ErrorKind::Interrupted {
            return Ok(false);
        }
        return Err(e);
    }
    Ok(r > 0)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use std::io::Write;
    use std::os::fd::AsRawFd;
    use std::os::unix::net::UnixStream;
    use std::time::{Duration, Instant};

    #[test]
    fn wait_readable_waits_sub_millisecond_and_sees_data() {
        let (mut a, b) = UnixStream::pair().unwrap();
        let t0 = Instant::now();
        assert!(!super::wait_readable(b.as_raw_fd(), Duration::from_micros(300)).unwrap());
        assert!(t0.elapsed() >= Duration::from_micros(300));
        assert!(!super::wait_readable(b.as_raw_fd(), Duration::ZERO).unwrap());
        a.write_all(&[1]).unwrap();
        assert!(super::wait_readable(b.as_raw_fd(), Duration::from_secs(1)).unwrap());
    }
}
