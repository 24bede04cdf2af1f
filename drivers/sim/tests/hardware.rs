//! The drivers against the simulated devices through the kernel's CAN stack. Needs the
//! `hardware` feature and a vcan interface (`drivers/can/scripts/vcan-up.sh`); uses
//! `MOMASTAGE_CAN_IFACE`, default `vcan0`. Real time, a few seconds.

#![cfg(all(feature = "hardware", target_os = "linux"))]
#![allow(clippy::unwrap_used, reason = "tests fail loudly")]

use std::sync::Arc;
use std::time::{Duration, Instant};

use momastage_can::{Runtime, SocketCanTransport};
use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{SimPiperConfig, SimTracerConfig, run_piper_on, run_tracer_on};
use momastage_tracer::{BaseClient, BaseConfig};

fn socket() -> Arc<SocketCanTransport> {
    let iface = std::env::var("MOMASTAGE_CAN_IFACE").unwrap_or_else(|_| "vcan0".to_owned());
    Arc::new(SocketCanTransport::open(&iface).unwrap())
}

#[test]
fn arm_and_base_over_socketcan() {
    let rt = Runtime::real_time();
    let (arm_sim, _t1) = run_piper_on(&rt, socket(), SimPiperConfig::default()).unwrap();
    let arm = ArmClient::start(&rt, socket(), ArmConfig::default()).unwrap();
    arm.bring_up().unwrap();
    let q = [0.2, 0.4, -0.4, 0.0, 0.0, 0.0];
    arm.move_joints(q).unwrap();
    arm.wait_joints(q, 1e-3, Duration::from_secs(5)).unwrap();
    assert!(arm_sim.truth().enabled.iter().all(|e| *e));
    drop(arm);
    drop(_t1);

    let (base_sim, _t2) = run_tracer_on(&rt, socket(), SimTracerConfig::default()).unwrap();
    let base = BaseClient::start(&rt, socket(), BaseConfig::default()).unwrap();
    base.wait_ready(Duration::from_secs(20)).unwrap();
    for _ in 0..50 {
        base.set_velocity(0.2, 0.0).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(base);
    // Wait for the stop, not for a time: a busy machine may deliver it late.
    let deadline = Instant::now() + Duration::from_secs(20);
    while base_sim.truth().linear != 0.0 {
        assert!(
            Instant::now() < deadline,
            "the base still moving 20 s after the drop"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}
