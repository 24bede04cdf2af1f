//! How much faster than real time a simulated Cobot Magic runs: two arms streaming their
//! full feedback (about 3040 frames/s each), the base (about 350 frames/s), the three driver
//! clients decoding all of it, a 200 Hz joint stream on both arms and the 50 Hz base stream.
//!
//! Prints the real-time factor. `cargo bench -p momastage-sim --bench cobot_magic`.

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::time::{Duration, Instant};

use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{CobotMagic, CobotMagicConfig};
use momastage_tracer::{BaseClient, BaseConfig};

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let sim = CobotMagic::new(CobotMagicConfig::default()).unwrap();
    let rt = sim.runtime().clone();
    let left = ArmClient::start(&rt, sim.left_arm_transport(), ArmConfig::default()).unwrap();
    let right = ArmClient::start(&rt, sim.right_arm_transport(), ArmConfig::default()).unwrap();
    let base = BaseClient::start(&rt, sim.base_transport(), BaseConfig::default()).unwrap();
    left.bring_up().unwrap();
    right.bring_up().unwrap();

    // `--test` (from `cargo test --benches -- --test`): one simulated
    // second, to check the bench runs and its drivers keep up.
    let quick = std::env::args().any(|a| a == "--test");
    let simulated = Duration::from_secs(if quick { 1 } else { 60 });
    let step = Duration::from_millis(5);
    let steps = simulated.as_millis() / step.as_millis();
    let wall = Instant::now();
    for k in 0..steps {
        let t = k as f64 * 0.005;
        let q = [0.3 * t.sin(), 0.6, -0.6, 0.0, 0.3, 0.0];
        left.move_joints(q).unwrap();
        right.move_joints(q).unwrap();
        if k % 4 == 0 {
            base.set_velocity(0.3, 0.2 * t.cos()).unwrap();
        }
        sim.advance(step);
    }
    let wall = wall.elapsed();
    let frames = left.state().frames + right.state().frames;
    assert!(frames > 0, "no arm feedback was decoded");
    assert!(sim.base().truth().linear > 0.0, "the base never moved");
    println!(
        "cobot_magic: {:?} simulated in {:.3} s wall = {:.1}x real time ({} arm feedback frames decoded, {:.0} frames/s wall)",
        simulated,
        wall.as_secs_f64(),
        simulated.as_secs_f64() / wall.as_secs_f64(),
        frames,
        frames as f64 / wall.as_secs_f64()
    );
}
