use std::time::Duration;

use momastage_can::FaultConfig;
use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{CobotMagic, CobotMagicConfig, SimTracerConfig};
use momastage_tracer::{BaseClient, BaseConfig};

/// Runs a fixed scenario with lossy buses and odometry noise; returns what the drivers saw.
fn run(seed: u64) -> (Vec<f64>, (f64, f64, f64), u64) {
    let sim = CobotMagic::new(CobotMagicConfig {
        seed,
        bus_faults: FaultConfig {
            loss: 0.02,
            ..FaultConfig::NONE
        },
        base: SimTracerConfig {
            odometry_noise: 0.05,
            ..SimTracerConfig::default()
        },
        ..CobotMagicConfig::default()
    })
    .unwrap();
    let rt = sim.runtime().clone();
    let left = ArmClient::start(&rt, sim.left_arm_transport(), ArmConfig::default()).unwrap();
    let right = ArmClient::start(&rt, sim.right_arm_transport(), ArmConfig::default()).unwrap();
    let base = BaseClient::start(&rt, sim.base_transport(), BaseConfig::default()).unwrap();
    left.bring_up().unwrap();
    right.bring_up().unwrap();
    left.move_joints([0.4, 0.4, -0.4, 0.0, 0.0, 0.0]).unwrap();
    right.move_joints([-0.4, 0.4, -0.4, 0.0, 0.0, 0.0]).unwrap();
    for _ in 0..100 {
        base.set_velocity(0.3, 0.2).unwrap();
        sim.advance(Duration::from_millis(20));
    }
    let mut joints = left.state().joints.to_vec();
    joints.extend(right.state().joints);
    let p = base.pose();
    (joints, (p.x, p.y, p.theta), left.state().frames)
}

#[test]
fn same_seed_same_run() {
    let a = run(42);
    let b = run(42);
    assert_eq!(a, b);
    let c = run(43);
    assert_ne!(a.2, c.2, "a different seed loses different frames");
}
