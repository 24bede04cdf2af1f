//! candump log files (`candump -l` / `-L` format): parse, write, record a live transport,
//! and replay a log as a transport.
//!
//! A line looks like `(1436509052.249713) can0 123#DEADBEEF`; an extended identifier has
//! eight hex digits. Remote, error and CAN FD (`##`) lines are rejected with a typed error.

use std::collections::VecDeque;
use std::fmt;
use std::io::{BufRead, Write};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use crate::error::{CanError, Result};
use crate::frame::{CanId, Frame, IdFilter, passes};
use crate::transport::CanTransport;

/// One logged frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogEntry {
    /// Timestamp as written in the log (seconds since some epoch).
    pub timestamp: Duration,
    /// Interface name, for example `can0`.
    pub interface: String,
    /// The frame.
    pub frame: Frame,
}

impl fmt::Display for LogEntry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "({}.{:06}) {} {}",
            self.timestamp.as_secs(),
            self.timestamp.subsec_micros(),
            self.interface,
            self.frame
        )
    }
}

fn bad(line: usize, reason: impl Into<String>) -> CanError {
    CanError::Candump {
        line,
        reason: reason.into(),
    }
}

/// Parse one log line; `Ok(None)` for blank lines and `#` comments. `line_no` is only used
/// in error messages.
///
/// # Errors
/// [`CanError::Candump`] naming what is malformed.
pub fn parse_line(text: &str, line_no: usize) -> Result<Option<LogEntry>> {
    let text = text.trim();
    if text.is_empty() || text.starts_with('#') {
        return Ok(None);
    }
    let mut parts = text.split_whitespace();
    let ts = parts.next().ok_or_else(|| bad(line_no, "empty line"))?;
    let ts = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| bad(line_no, "timestamp must be in parentheses"))?;
    let (secs, frac) = ts.split_once('.').unwrap_or((ts, "0"));
    let secs: u64 = secs
        .parse()
        .map_err(|_| bad(line_no, format!("bad seconds {secs:?}")))?;
    if frac.is_empty() || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad(line_no, format!("bad fraction {frac:?}")));
    }
    let mut nanos: u32 = frac.parse().map_err(|_| bad(line_no, "bad fraction"))?;
    for _ in frac.len()..9 {
        nanos *= 10;
    }
    let interface = parts
        .next()
        .ok_or_else(|| bad(line_no, "missing interface"))?
        .to_owned();
    let body = parts.next().ok_or_else(|| bad(line_no, "missing frame"))?;
    let frame = parse_frame(body).map_err(|r| bad(line_no, r))?;
    Ok(Some(LogEntry {
        timestamp: Duration::new(secs, nanos),
        interface,
        frame,
    }))
}

/// Parse candump's compact `ID#HEX` notation.
///
/// # Errors
/// A message saying what is malformed.
pub fn parse_frame(body: &str) -> std::result::Result<Frame, String> {
    let (id, data) = body
        .split_once('#')
        .ok_or_else(|| format!("no '#' in {body:?}"))?;
    if data.starts_with('#') {
        return Err("CAN FD frames are not supported".into());
    }
    if data.starts_with('R') || data.starts_with('r') {
        return Err("remote frames are not supported".into());
    }
    let raw = u32::from_str_radix(id, 16).map_err(|_| format!("bad identifier {id:?}"))?;
    let can_id = match id.len() {
        3 => CanId::standard(u16::try_from(raw).map_err(|_| "bad identifier")?),
        8 => CanId::extended(raw),
        n => return Err(format!("identifier must have 3 or 8 hex digits, has {n}")),
    }
    .map_err(|e| e.to_string())?;
    if data.len() % 2 != 0 || data.len() > 16 {
        return Err(format!("bad payload {data:?}"));
    }
    let mut bytes = [0u8; 8];
    for (i, chunk) in data.as_bytes().chunks(2).enumerate() {
        let s = std::str::from_utf8(chunk).map_err(|_| "payload is not ASCII")?;
        bytes[i] = u8::from_str_radix(s, 16).map_err(|_| format!("bad payload byte {s:?}"))?;
    }
    Frame::new(can_id, &bytes[..data.len() / 2]).map_err(|e| e.to_string())
}

/// Read a whole log.
///
/// # Errors
/// The first malformed line, or an I/O error (reported as [`CanError::Log`]).
pub fn read_log(reader: impl BufRead) -> Result<Vec<LogEntry>> {
    let mut out = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.map_err(CanError::Log)?;
        if let Some(e) = parse_line(&line, i + 1)? {
            out.push(e);
        }
    }
    Ok(out)
}

/// Writes entries in candump log format.
#[derive(Debug)]
pub struct CandumpWriter<W: Write> {
    out: W,
}

impl<W: Write> CandumpWriter<W> {
    /// A writer over `out`.
    pub fn new(out: W) -> Self {
        Self { out }
    }

    /// Write one line.
    ///
    /// # Errors
    /// [`CanError::Log`] when the writer fails.
    pub fn write(&mut self, entry: &LogEntry) -> Result<()> {
        writeln!(self.out, "{entry}").map_err(CanError::Log)
    }

    /// Flush and return the inner writer.
    ///
    /// # Errors
    /// [`CanError::Log`] when flushing fails.
    pub fn into_inner(mut self) -> Result<W> {
        self.out.flush().map_err(CanError::Log)?;
        Ok(self.out)
    }
}

type SharedWriter = Arc<Mutex<CandumpWriter<Box<dyn Write + Send>>>>;

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A transport wrapper that logs every frame it receives (and, optionally, sends) in
/// candump format, timestamped from wall time since the recorder was made.
pub struct Recorder<T> {
    inner: T,
    writer: SharedWriter,
    interface: String,
    record_sent: bool,
    origin: Instant,
}

impl<T: CanTransport> Recorder<T> {
    /// Record `inner`'s traffic to `out`, naming the interface `interface` in the log.
    pub fn new(inner: T, out: Box<dyn Write + Send>, interface: &str, record_sent: bool) -> Self {
        Self {
            inner,
            writer: Arc::new(Mutex::new(CandumpWriter::new(out))),
            interface: interface.to_owned(),
            record_sent,
            origin: Instant::now(),
        }
    }

    fn log(&self, frame: &Frame) {
        let entry = LogEntry {
            timestamp: self.origin.elapsed(),
            interface: self.interface.clone(),
            frame: *frame,
        };
        if let Err(e) = lock(&self.writer).write(&entry) {
            tracing::warn!(interface = %self.interface, error = %e, "recorder: writing the log failed");
        }
    }
}

impl<T> fmt::Debug for Recorder<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Recorder")
            .field("interface", &self.interface)
            .finish_non_exhaustive()
    }
}

impl<T: CanTransport> CanTransport for Recorder<T> {
    fn send(&self, frame: &Frame) -> Result<()> {
        self.inner.send(frame)?;
        if self.record_sent {
            self.log(frame);
        }
        Ok(())
    }
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        let f = self.inner.recv_timeout(timeout)?;
        if let Some(f) = &f {
            self.log(f);
        }
        Ok(f)
    }
    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        self.inner.set_filters(filters)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
}

/// How a [`Replay`] paces its frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Every frame is available at once.
    AsFastAsPossible,
    /// Frames become available at their logged offsets from the first frame (wall time).
    Original,
}

struct ReplayState {
    pending: VecDeque<LogEntry>,
    filters: Vec<IdFilter>,
    sent: Vec<Frame>,
}

/// A transport that plays back a log as received frames and keeps what is sent to it, so a
/// driver can be run against recorded traffic and its answers checked.
pub struct Replay {
    state: Mutex<ReplayState>,
    pacing: Pacing,
    start: Instant,
    first: Duration,
    name: String,
}

impl Replay {
    /// Replay `entries` in order.
    #[must_use]
    pub fn new(entries: Vec<LogEntry>, pacing: Pacing) -> Self {
        let first = entries.first().map_or(Duration::ZERO, |e| e.timestamp);
        Self {
            state: Mutex::new(ReplayState {
                pending: entries.into(),
                filters: Vec::new(),
                sent: Vec::new(),
            }),
            pacing,
            start: Instant::now(),
            first,
            name: "replay".to_owned(),
        }
    }

    /// Frames sent to this transport so far.
    #[must_use]
    pub fn sent(&self) -> Vec<Frame> {
        lock(&self.state).sent.clone()
    }

    /// Whether every logged frame has been delivered.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        lock(&self.state).pending.is_empty()
    }
}

impl fmt::Debug for Replay {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Replay")
            .field("pacing", &self.pacing)
            .field("finished", &self.is_finished())
            .finish_non_exhaustive()
    }
}

impl CanTransport for Replay {
    fn send(&self, frame: &Frame) -> Result<()> {
        lock(&self.state).sent.push(*frame);
        Ok(())
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>> {
        let deadline = Instant::now() + timeout;
        loop {
            let wait = {
                let mut st = lock(&self.state);
                loop {
                    let Some(head) = st.pending.front() else {
                        return Ok(None);
                    };
                    let due = self.start + head.timestamp.saturating_sub(self.first);
                    if self.pacing == Pacing::Original && due > Instant::now() {
                        break due;
                    }
                    let Some(e) = st.pending.pop_front() else {
                        return Ok(None);
                    };
                    if passes(&st.filters, e.frame.id()) {
                        return Ok(Some(e.frame));
                    }
                }
            };
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep(wait.min(deadline) - now);
        }
    }

    fn set_filters(&self, filters: &[IdFilter]) -> Result<()> {
        lock(&self.state).filters = filters.to_vec();
        Ok(())
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    const LOG: &str = "\
(1436509052.249713) can0 2A5#0001ADB0FFFFF448
# a comment

(1436509052.254713) can0 471#0702000000000000
(1436509052.259713) can0 12345678#DEAD
";

    #[test]
    fn parses_and_formats_back() {
        let entries = read_log(LOG.as_bytes()).unwrap();
        assert_eq!(entries.len(), 3);
        assert_eq!(
            entries[0].frame,
            Frame::standard8(0x2A5, [0x00, 0x01, 0xAD, 0xB0, 0xFF, 0xFF, 0xF4, 0x48])
        );
        assert_eq!(entries[2].frame.id(), CanId::extended(0x1234_5678).unwrap());
        let mut w = CandumpWriter::new(Vec::new());
        for e in &entries {
            w.write(e).unwrap();
        }
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let expected: Vec<&str> = LOG
            .lines()
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .collect();
        assert_eq!(text.lines().collect::<Vec<_>>(), expected);
    }

    #[test]
    fn rejects_malformed_lines() {
        for bad in [
            "1.0 can0 123#00",
            "(1.0) can0",
            "(1.0) can0 1234#00",
            "(1.0) can0 123#0",
            "(1.0) can0 123#R",
            "(1.0) can0 123##1",
            "(1.x) can0 123#00",
            "(1.0) can0 800#00",
            "(1.0) can0 123#000000000000000000",
        ] {
            assert!(parse_line(bad, 1).is_err(), "{bad}");
        }
    }

    #[test]
    fn replay_delivers_filtered_frames_and_keeps_sent() {
        let entries = read_log(LOG.as_bytes()).unwrap();
        let r = Replay::new(entries, Pacing::AsFastAsPossible);
        r.set_filters(&[IdFilter::exact(0x471)]).unwrap();
        let f = r.try_recv().unwrap().unwrap();
        assert_eq!(f.standard_id(), Some(0x471));
        assert_eq!(r.try_recv().unwrap(), None);
        assert!(r.is_finished());
        r.send(&f).unwrap();
        assert_eq!(r.sent(), vec![f]);
    }

    #[test]
    fn recorder_writes_received_frames() {
        let bus = crate::VirtualBus::new("t");
        let a = bus.node("a");
        let buf = Arc::new(Mutex::new(Vec::new()));
        struct Sink(Arc<Mutex<Vec<u8>>>);
        impl Write for Sink {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let rec = Recorder::new(
            bus.node("b"),
            Box::new(Sink(Arc::clone(&buf))),
            "vcan0",
            false,
        );
        a.send(&Frame::standard8(0x111, [0, 0x64, 0, 0, 0, 0, 0, 0]))
            .unwrap();
        rec.try_recv().unwrap().unwrap();
        let text = String::from_utf8(buf.lock().unwrap().clone()).unwrap();
        let entry = parse_line(text.trim(), 1).unwrap().unwrap();
        assert_eq!(entry.interface, "vcan0");
        assert_eq!(entry.frame.to_string(), "111#0064000000000000");
    }
}
