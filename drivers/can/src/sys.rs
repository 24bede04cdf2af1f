//! The few operating-system calls the runtime needs for timing: timer slack, scheduler slice
//! and real-time priority of the calling thread, and a sub-millisecond wait on a file
//! descriptor. Everything unsafe in the crate is here. Elsewhere than Linux the scheduling
//! calls do nothing or report "not supported".

#[cfg(target_os = "linux")]
pub(crate) use linux::*;
#[cfg(not(target_os = "linux"))]
pub(crate) use other::*;

#[cfg(target_os = "linux")]
#[allow(
    unsafe_code,
    reason = "thin wrappers over libc calls, each with its safety note"
)]
mod linux {
    use std::io;
    use std::time::Duration;

    /// Set the calling thread's timer slack (`prctl(PR_SET_TIMERSLACK)`), in nanoseconds.
    pub(crate) fn set_timer_slack(ns: u64) -> io::Result<()> {
        let ns = libc::c_ulong::try_from(ns).unwrap_or(libc::c_ulong::MAX);
        // SAFETY: PR_SET_TIMERSLACK takes its argument by value and touches no memory.
        let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns, 0 as libc::c_ulong, 0, 0) };
        if r == -1 {
            Err(io::Error::last_os_error())
        } else {
            Ok(())
        }
    }

    /// The kernel's `struct sched_attr` (first version, 56 bytes), which libc does not
    /// define.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Default)]
    struct SchedAttr {
        size: u32,
        sched_policy: u32,
        sched_flags: u64,
        sched_nice: i32,
        sched_priority: u32,
        sched_runtime: u64,
        sched_deadline: u64,
        sched_period: u64,
        sched_util_min: u32,
        sched_util_max: u32,
    }

    const SCHED_ATTR_SIZE: u32 = 56;

    fn get_attr() -> io::Result<SchedAttr> {
        let mut attr = SchedAttr::default();
        // SAFETY: the calling thread (tid 0); `attr` is a writable sched_attr of the size
        // passed, which the kernel fills up to that size.
        let r = unsafe {
            libc::syscall(
                libc::SYS_sched_getattr,
                0,
                &raw mut attr,
                SCHED_ATTR_SIZE,
                0,
            )
        };
        if r == 0 {
            Ok(attr)
        } else {
            Err(io::Error::last_os_error())
        }
    }

    /// The calling thread's priority if it already runs on a real-time policy
    /// (`SCHED_FIFO` or `SCHED_RR`, for example inherited from a process started under
    /// `chrt`).
    pub(crate) fn inherited_realtime() -> Option<u8> {
        let attr = get_attr().ok()?;
        let policy = i32::try_from(attr.sched_policy).ok()?;
        (policy == libc::SCHED_FIFO || policy == libc::SCHED_RR)
            .then(|| u8::try_from(attr.sched_priority).unwrap_or(u8::MAX))
    }

    /// Ask for a scheduler slice of `slice` for the calling thread if it runs on the fair
    /// scheduler: Linux ≥ 6.12 takes `sched_runtime` of `SCHED_OTHER` / `SCHED_BATCH` as the
    /// slice (clamped to 0.1-100 ms); nice and policy are kept. Needs no privilege. Returns
    /// the slice in force, `None` when the kernel ignores the request or the thread is not
    /// on the fair scheduler.
    pub(crate) fn set_fair_slice(slice: Duration) -> io::Result<Option<Duration>> {
        let mut attr = get_attr()?;
        let policy = i32::try_from(attr.sched_policy).unwrap_or(-1);
        if policy != libc::SCHED_OTHER && policy != libc::SCHED_BATCH {
            return Ok(None);
        }
        attr.size = SCHED_ATTR_SIZE;
        attr.sched_flags = 0;
        attr.sched_runtime = u64::try_from(slice.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: the calling thread (tid 0); `attr` is a valid sched_attr read back from
        // the kernel with only the runtime changed.
        let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &raw const attr, 0) };
        if r != 0 {
            return Err(io::Error::last_os_error());
        }
        let now = get_attr()?;
        Ok((now.sched_runtime != 0).then(|| Duration::from_nanos(now.sched_runtime)))
    }

    /// Move the calling thread to `SCHED_FIFO` at `priority` with `pthread_setschedparam`.
    ///
    /// # Errors
    /// A description of why not: the priority is outside the policy's range, or the system
    /// refused (usually `EPERM`: no `CAP_SYS_NICE` and no `RLIMIT_RTPRIO`).
    pub(crate) fn set_fifo(priority: u8) -> Result<(), String> {
        // SAFETY: plain queries with no pointers.
        let (min, max) = unsafe {
            (
                libc::sched_get_priority_min(libc::SCHED_FIFO),
                libc::sched_get_priority_max(libc::SCHED_FIFO),
            )
        };
        let prio = i32::from(priority);
        if prio < min || prio > max {
            return Err(format!(
                "priority {priority} is outside SCHED_FIFO's {min}..={max}"
            ));
        }
        // SAFETY: sched_param is plain data; all-zero is a valid value on every libc.
        let mut param: libc::sched_param = unsafe { std::mem::zeroed() };
        param.sched_priority = prio;
        // SAFETY: pthread_self() is always a valid thread; `param` lives across the call.
        let r = unsafe {
            libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &raw const param)
        };
        if r == 0 {
            Ok(())
        } else {
            Err(io::Error::from_raw_os_error(r).to_string())
        }
    }

    /// Wait up to `timeout` (nanosecond resolution, unlike `poll`'s milliseconds) for `fd` to
    /// become readable. `Ok(false)` on timeout or interruption.
    #[cfg(feature = "socketcan")]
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
}

#[cfg(not(target_os = "linux"))]
mod other {
    use std::io;
    use std::time::Duration;

    pub(crate) fn set_timer_slack(_ns: u64) -> io::Result<()> {
        Err(io::Error::new(
            io::ErrorKind::Unsupported,
            "timer slack is Linux-only",
        ))
    }

    pub(crate) fn inherited_realtime() -> Option<u8> {
        None
    }

    pub(crate) fn set_fair_slice(_slice: Duration) -> io::Result<Option<Duration>> {
        Ok(None)
    }

    pub(crate) fn set_fifo(_priority: u8) -> Result<(), String> {
        Err("real-time scheduling is only implemented on Linux".to_owned())
    }
}

#[cfg(all(test, target_os = "linux"))]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use std::time::Duration;

    #[cfg(feature = "socketcan")]
    #[test]
    fn wait_readable_waits_sub_millisecond_and_sees_data() {
        use std::io::Write;
        use std::os::fd::AsRawFd;
        use std::os::unix::net::UnixStream;
        use std::time::Instant;

        let (mut a, b) = UnixStream::pair().unwrap();
        let t0 = Instant::now();
        assert!(!super::wait_readable(b.as_raw_fd(), Duration::from_micros(300)).unwrap());
        assert!(t0.elapsed() >= Duration::from_micros(300));
        assert!(!super::wait_readable(b.as_raw_fd(), Duration::ZERO).unwrap());
        a.write_all(&[1]).unwrap();
        assert!(super::wait_readable(b.as_raw_fd(), Duration::from_secs(1)).unwrap());
    }

    #[test]
    fn fair_slice_is_set_or_politely_ignored() {
        std::thread::spawn(|| {
            // Kernels before 6.12 ignore it (`None`); newer ones clamp to at least 0.1 ms.
            if let Some(s) = super::set_fair_slice(Duration::from_micros(300)).unwrap() {
                assert_eq!(s, Duration::from_micros(300));
            }
            if let Some(s) = super::set_fair_slice(Duration::from_nanos(1)).unwrap() {
                assert_eq!(s, Duration::from_micros(100));
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn out_of_range_priorities_are_refused_without_a_system_call() {
        assert!(super::set_fifo(0).unwrap_err().contains("outside"));
        assert!(super::set_fifo(200).unwrap_err().contains("outside"));
    }
}
