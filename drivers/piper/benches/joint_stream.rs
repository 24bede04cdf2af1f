//! A 200 Hz joint-command stream through `ArmClient` on the virtual bus in real time, with a
//! simulated arm streaming its 3040 frames/s of feedback on the same bus. Measures the period
//! of the 0x155 frames as a listener receives them and prints p50 / p99 / max jitter.
//!
//! `cargo bench -p momastage-piper --bench joint_stream` (about 5 s). A control loop on the
//! robot runs with real-time priority; measure the same way with
//! `chrt -f 50 target/release/deps/joint_stream-*`. Without it, on a loaded machine the
//! sender's own wake-up dominates (compare "sender-side jitter" with "period jitter"; the
//! "send-to-receive latency" line is what the bus and driver add).

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use momastage_can::{CanTransport, IdFilter, Runtime};
use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{SimPiper, SimPiperConfig};

const PERIOD: Duration = Duration::from_millis(5);
const PERIODS: usize = 1000;
/// The last stretch before a deadline is spent yielding instead of sleeping, because a
/// plain sleep overshoots by the scheduler's timer slack.
const SPIN: Duration = Duration::from_micros(300);

fn sleep_until(t: Instant) {
    loop {
        let now = Instant::now();
        if now >= t {
            return;
        }
        let left = t - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::thread::yield_now();
        }
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let rt = Runtime::real_time();
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let arm = ArmClient::start(&rt, sim.transport(), ArmConfig::default()).unwrap();
    arm.bring_up().unwrap();

    let listener = sim.transport();
    listener.set_filters(&[IdFilter::exact(0x155)]).unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let done2 = Arc::clone(&done);
    let rx = std::thread::spawn(move || {
        let mut at = Vec::with_capacity(PERIODS + 10);
        while !done2.load(Ordering::Acquire) {
            if let Ok(Some(_)) = listener.recv_timeout(Duration::from_millis(20)) {
                at.push(Instant::now());
            }
        }
        at
    });

    let start = Instant::now() + Duration::from_millis(20);
    let mut sent_at = Vec::with_capacity(PERIODS);
    let mut batch_start = Vec::with_capacity(PERIODS);
    for k in 0..PERIODS {
        sleep_until(start + PERIOD * u32::try_from(k).unwrap());
        let phase = k as f64 * 0.005;
        let q = [0.3 * phase.sin(), 0.5, -0.5, 0.0, 0.2, 0.0];
        batch_start.push(Instant::now());
        arm.move_joints(q).unwrap();
        sent_at.push(Instant::now());
    }
    std::thread::sleep(Duration::from_millis(50));
    done.store(true, Ordering::Release);
    let at = rx.join().unwrap();

    let jitter_of = |at: &[Instant]| {
        let mut j: Vec<f64> = at
            .windows(2)
            .map(|w| ((w[1] - w[0]).as_secs_f64() - PERIOD.as_secs_f64()).abs() * 1e3)
            .collect();
        j.sort_by(f64::total_cmp);
        j
    };
    let jitter = jitter_of(&at);
    let send_jitter = jitter_of(&sent_at);
    println!(
        "joint_stream: {} frames at 200 Hz with {} feedback frames/s on the bus",
        at.len(),
        (arm.state().frames as f64 / (Instant::now() - start).as_secs_f64()).round()
    );
    println!(
        "period jitter: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        percentile(&jitter, 0.5),
        percentile(&jitter, 0.99),
        jitter.last().copied().unwrap_or(0.0)
    );
    // Time from the start of a batch (0x151 + 0x155..0x157) to the listener holding 0x155:
    // what the bus and the driver add, independent of when the sender woke.
    let mut latency: Vec<f64> = batch_start
        .iter()
        .zip(&at)
        .map(|(s, a)| a.saturating_duration_since(*s).as_secs_f64() * 1e3)
        .collect();
    latency.sort_by(f64::total_cmp);
    println!(
        "send-to-receive latency: p50 {:.3} ms, p99 {:.3} ms",
        percentile(&latency, 0.5),
        percentile(&latency, 0.99)
    );
    println!(
        "sender-side jitter: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        percentile(&send_jitter, 0.5),
        percentile(&send_jitter, 0.99),
        send_jitter.last().copied().unwrap_or(0.0)
    );
}
