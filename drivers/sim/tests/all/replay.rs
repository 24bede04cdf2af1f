use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use momastage_can::candump::{Pacing, Recorder, Replay, read_log};
use momastage_can::{Runtime, VirtualClock};
use momastage_piper::{ArmClient, ArmConfig};
use momastage_sim::{SimPiper, SimPiperConfig};

#[derive(Clone, Default)]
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

/// Record a simulated arm's traffic, replay it into a fresh client, and get the same state.
#[test]
fn recorded_feedback_replays_into_the_same_state() {
    let rt = Runtime::virtual_time(VirtualClock::new());
    let sim = SimPiper::start(&rt, SimPiperConfig::default()).unwrap();
    let sink = Sink::default();
    let node = momastage_can::VirtualBus::node(sim.bus(), "host");
    let rec = Recorder::new(node, Box::new(sink.clone()), "can_left", false);
    let arm = ArmClient::start(&rt, Arc::new(rec), ArmConfig::default()).unwrap();
    arm.bring_up().unwrap();
    arm.move_joints([0.3, 0.3, -0.3, 0.1, 0.1, 0.1]).unwrap();
    rt.sleep(Duration::from_millis(500));
    let live = arm.state();
    drop(arm);

    let log = sink.0.lock().unwrap().clone();
    let entries = read_log(log.as_slice()).unwrap();
    assert!(entries.len() > 1000);
    let rt2 = Runtime::virtual_time(VirtualClock::new());
    let replay = Arc::new(Replay::new(entries, Pacing::AsFastAsPossible));
    let again = ArmClient::start(&rt2, Arc::clone(&replay) as _, ArmConfig::default()).unwrap();
    rt2.sleep(Duration::from_millis(10));
    assert!(replay.is_finished());
    assert_eq!(again.state().joints, live.joints);
    assert_eq!(again.state().gripper, live.gripper);
}
