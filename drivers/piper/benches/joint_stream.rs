//! The driver's 200 Hz joint stream ([`ArmClient::start_joint_stream`]) on the virtual bus in
//! real time, with a simulated arm streaming its 3040 frames/s of feedback on the same bus.
//! Prints p50 / p99 / max jitter of the 0x155 period, the sender thread's CPU use and the
//! missed periods, for three timings of the sender thread:
//!
//! * `plain sleep`: blocking all the way to each deadline, default timer slack (how the
//!   runtime waited before the spin margin existed);
//! * `default`: [`ArmConfig::default`] (spin margin, 1 ns timer slack, normal scheduler
//!   with a short slice);
//! * `realtime`: the default with `realtime = Some(50)`; where `SCHED_FIFO` is not permitted
//!   the stream falls back to the normal scheduler, and the line says so.
//!
//! `cargo bench -p momastage-piper --bench joint_stream` (about 20 s). Set
//! `JOINT_STREAM_SPIN_US` / `JOINT_STREAM_SLICE_US` (0: none) to try another spin margin /
//! scheduler slice for `default` and `realtime`,
//! `JOINT_STREAM_PERIODS` for a longer run (default 1000 periods, 5 s), and
//! `JOINT_STREAM_CONFIGS` to run only some (`plain,default,realtime`). The "sender"
//! figures are taken as the stream calls `send`; the "receiver" ones as a listener thread
//! on the bus gets the frame, so they include that thread's own wake-up.

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use momastage_can::{CanTransport, Frame, IdFilter, Runtime, TickTiming};
use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{SimPiper, SimPiperConfig};

const PERIOD: Duration = Duration::from_millis(5);

/// Records when each 0x155 is handed to the bus.
#[derive(Debug)]
struct Tap {
    inner: Arc<dyn CanTransport>,
    sent: Mutex<Vec<Instant>>,
}

impl CanTransport for Tap {
    fn send(&self, frame: &Frame) -> momastage_can::Result<()> {
        if frame.id().raw() == 0x155 {
            let t = Instant::now();
            self.sent.lock().unwrap().push(t);
        }
        self.inner.send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> momastage_can::Result<Option<Frame>> {
        self.inner.recv_timeout(timeout)
    }
    fn try_recv(&self) -> momastage_can::Result<Option<Frame>> {
        self.inner.try_recv()
    }
    fn set_filters(&self, filters: &[IdFilter]) -> momastage_can::Result<()> {
        self.inner.set_filters(filters)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// |Δt − period| between consecutive instants, ms, sorted.
fn jitter_of(at: &[Instant]) -> Vec<f64> {
    let mut j: Vec<f64> = at
        .windows(2)
        .map(|w| ((w[1] - w[0]).as_secs_f64() - PERIOD.as_secs_f64()).abs() * 1e3)
        .collect();
    j.sort_by(f64::total_cmp);
    j
}

fn summary(j: &[f64]) -> String {
    format!(
        "p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        percentile(j, 0.5),
        percentile(j, 0.99),
        j.last().copied().unwrap_or(f64::NAN)
    )
}

/// A file of this process's thread called `name` under /proc (Linux).
fn thread_file(name: &str, file: &str) -> Option<String> {
    std::fs::read_dir("/proc/self/task")
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|dir| std::fs::read_to_string(dir.join("comm")).is_ok_and(|comm| comm.trim() == name))
        .and_then(|dir| std::fs::read_to_string(dir.join(file)).ok())
}

/// CPU time of the thread called `name`.
fn thread_cpu(name: &str) -> Option<Duration> {
    let stat = thread_file(name, "schedstat")?;
    let ns: u64 = stat.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// The scheduler slice of the thread called `name`, as the kernel reports it.
fn thread_slice(name: &str) -> Option<Duration> {
    let sched = thread_file(name, "sched")?;
    let line = sched.lines().find(|l| l.starts_with("se.slice"))?;
    let ns: u64 = line.split(':').nth(1)?.trim().parse().ok()?;
    Some(Duration::from_nanos(ns))
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".to_owned())
}

fn run(label: &str, timing: TickTiming, periods: usize) {
    let rt = Runtime::real_time();
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let tap = Arc::new(Tap {
        inner: sim.transport(),
        sent: Mutex::new(Vec::with_capacity(periods + 10)),
    });
    let config = ArmConfig {
        stream_period: PERIOD,
        stream_timing: timing,
        ..ArmConfig::default()
    };
    let arm = ArmClient::start(&rt, Arc::clone(&tap) as Arc<dyn CanTransport>, config).unwrap();
    arm.bring_up().unwrap();

    let listener = sim.transport();
    listener.set_filters(&[IdFilter::exact(0x155)]).unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let done2 = Arc::clone(&done);
    let rx = std::thread::spawn(move || {
        let mut at = Vec::with_capacity(periods + 10);
        while !done2.load(Ordering::Acquire) {
            if let Ok(Some(_)) = listener.recv_timeout(Duration::from_millis(20)) {
                at.push(Instant::now());
            }
        }
        at
    });

    let q = |k: usize| {
        let phase = k as f64 * 0.005;
        [0.3 * phase.sin(), 0.5, -0.5, 0.0, 0.2, 0.0]
    };
    let frames_before = arm.state().frames;
    let started = Instant::now();
    let stream = arm.start_joint_stream(q(0)).unwrap();
    let thread = format!("arm-{}-tx", arm.name());
    let cpu_before = thread_cpu(&thread);
    let slice = thread_slice(&thread);
    let mut k = 0;
    // The caller updates the target at about the stream's rate; when does not matter.
    while stream.stats().sent < u64::try_from(periods).unwrap() + 1 {
        k += 1;
        stream.set_target(q(k)).unwrap();
        std::thread::sleep(PERIOD);
    }
    let cpu_after = thread_cpu(&thread);
    let wall = started.elapsed();
    let stats = stream.stats();
    let scheduling = stream.scheduling().clone();
    drop(stream);
    std::thread::sleep(Duration::from_millis(50));
    done.store(true, Ordering::Release);
    let received = rx.join().unwrap();
    let feedback_rate = (arm.state().frames - frames_before) as f64 / wall.as_secs_f64();

    let sent = tap.sent.lock().unwrap().clone();
    let cpu = match (cpu_before, cpu_after) {
        (Some(a), Some(b)) => format!(
            "{:.1} % of a core",
            (b - a).as_secs_f64() / wall.as_secs_f64() * 100.0
        ),
        _ => "unknown".to_owned(),
    };
    let slice = slice.map_or_else(|| "unknown".to_owned(), |s| format!("{s:?}"));
    println!(
        "[{label}] spin margin {:?}, {scheduling}, scheduler slice {slice}",
        timing.effective_spin_margin()
    );
    println!("  sender jitter:   {}", summary(&jitter_of(&sent)));
    println!("  receiver jitter: {}", summary(&jitter_of(&received)));
    println!(
        "  {} periods sent, {} missed, {} failed; sender thread CPU {cpu}; \
         {feedback_rate:.0} feedback frames/s",
        stats.sent, stats.missed, stats.errors
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let periods = std::env::var("JOINT_STREAM_PERIODS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if std::env::args().any(|a| a == "--test") {
            // `cargo test --benches -- --test`: a short check that it runs.
            50
        } else {
            1000
        });
    let mut default = ArmConfig::default().stream_timing;
    if let Some(us) = std::env::var("JOINT_STREAM_SPIN_US")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        default.spin_margin = Duration::from_micros(us);
    }
    if let Some(us) = std::env::var("JOINT_STREAM_SLICE_US")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        default.fair_slice = (us > 0).then(|| Duration::from_micros(us));
    }
    println!(
        "joint_stream: {periods} periods at 200 Hz; load average {}",
        loadavg()
    );
    let only = std::env::var("JOINT_STREAM_CONFIGS").unwrap_or_default();
    let wanted = |c: &str| only.is_empty() || only.split(',').any(|o| o.trim() == c);
    if wanted("plain") {
        run("plain sleep", TickTiming::BLOCKING, periods);
    }
    if wanted("default") {
        run("default", default, periods);
    }
    if wanted("realtime") {
        run("realtime", default.with_realtime(50), periods);
    }
    println!("load average at the end {}", loadavg());
}
