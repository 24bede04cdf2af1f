//! Making the robot safe on the ways out of the process that skip the
//! run's own stop: a signal (see `cli::run`) and a panic.
//!
//! The command that drives a robot registers it ([`register`]) for as long
//! as it runs. The registration holds the robot weakly: it never keeps the
//! robot alive past the session, so the stop its `Drop` makes still runs
//! when the session ends.
//!
//! The panic hook ([`install_panic_hook`]), before the default hook
//! prints the panic:
//!
//! - leaves a panic the runtime turns into a trap alone (a capability
//!   implementation that panicked while a skill called it: the step fails
//!   and the skill runner makes the robot safe);
//! - otherwise makes the registered robot safe and prints what it did on
//!   standard error. The stop runs on its own thread and the hook waits
//!   for it at most [`HOOK_STOP_WAIT`]: the panicking thread may hold a
//!   lock the stop needs, which only its unwinding releases;
//! - and when the panic is on the thread that registered the robot (the
//!   run thread), ends the process with exit code 101 should it still be
//!   running [`EXIT_GRACE`] after the stop, so a run thread that panics
//!   while another thread keeps the process alive (a plugin watcher
//!   waiting to be told to stop) cannot leave it hanging.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex, PoisonError, TryLockError, Weak};
use std::thread::ThreadId;
use std::time::Duration;

use momastage_runtime::caps::{Robot, SafeStop, panic_becomes_trap};

/// How long the panic hook waits for the robot to be made safe before it
/// lets the panic go on (the stop goes on on its own thread).
pub const HOOK_STOP_WAIT: Duration = Duration::from_secs(2);
/// How long the process may go on after a panic of the run thread (and
/// the stop), while its unwinding ends it normally.
pub const EXIT_GRACE: Duration = Duration::from_secs(5);
/// The longest a stop still under way when the hook gave up waiting may
/// delay the end of the process.
const LATE_STOP_WAIT: Duration = Duration::from_secs(10);
/// The name of the thread that makes the robot safe from the panic hook.
const STOPPER: &str = "momastage-panic-stop";

struct Registered {
    robot: Weak<dyn Robot>,
    thread: ThreadId,
}

static CURRENT: Mutex<Option<Registered>> = Mutex::new(None);

/// The robot stays registered until this is dropped.
#[derive(Debug)]
#[must_use = "the robot is unregistered when this is dropped"]
pub struct Registration(());

impl Drop for Registration {
    fn drop(&mut self) {
        *CURRENT.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }
}

/// Register `robot`, driven from the calling thread, for the panic hook.
pub fn register(robot: &Arc<dyn Robot>) -> Registration {
    *CURRENT.lock().unwrap_or_else(PoisonError::into_inner) = Some(Registered {
        robot: Arc::downgrade(robot),
        thread: std::thread::current().id(),
    });
    Registration(())
}

/// The registered robot, if it is still alive, and its thread. Never
/// blocks: a hook running while the registry is locked sees nothing.
fn registered() -> Option<(Arc<dyn Robot>, ThreadId)> {
    let guard = match CURRENT.try_lock() {
        Ok(g) => g,
        Err(TryLockError::Poisoned(p)) => p.into_inner(),
        Err(TryLockError::WouldBlock) => return None,
    };
    let r = guard.as_ref()?;
    Some((r.robot.upgrade()?, r.thread))
}

/// One line per device of `stop`, indented, for standard error.
#[must_use]
pub fn report_lines(stop: &SafeStop) -> String {
    if stop.devices.is_empty() {
        return "  (the robot has no devices)".to_owned();
    }
    stop.devices
        .iter()
        .map(|d| match &d.error {
            None => format!("  {}: {}", d.device, d.action),
            Some(e) => format!("  {}: FAILED ({}): {e}", d.device, d.action),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Install the panic hook described in the module docs, in front of the
/// default one.
pub fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        // A panic the runtime turns into a failed step, or one of the
        // stop itself, is only reported.
        let caught = panic_becomes_trap() || std::thread::current().name() == Some(STOPPER);
        let target = if caught { None } else { registered() };
        let Some((robot, run_thread)) = target else {
            default(info);
            return;
        };
        let on_run_thread = std::thread::current().id() == run_thread;
        let pending = stop_after_panic(robot, HOOK_STOP_WAIT);
        default(info);
        if on_run_thread {
            end_after_grace(pending);
        }
    }));
}

/// Make `robot` safe on a thread of its own, waiting at most `wait` and
/// printing the report. Returns the stop still under way, if the wait ran
/// out.
fn stop_after_panic(robot: Arc<dyn Robot>, wait: Duration) -> Option<Receiver<SafeStop>> {
    let (tx, rx) = mpsc::channel();
    let spawned = std::thread::Builder::new()
        .name(STOPPER.to_owned())
        .spawn(move || {
            let _ = tx.send(robot.make_safe());
        });
    if let Err(e) = spawned {
        eprintln!("panic: cannot start a thread to make the robot safe ({e})");
        return None;
    }
    match rx.recv_timeout(wait) {
        Ok(stop) => {
            print_stop(&stop);
            None
        }
        Err(RecvTimeoutError::Timeout) => {
            eprintln!(
                "panic: making the robot safe has not finished within {} (the panic may hold what it needs); it goes on",
                momastage_runtime::sandbox::human(wait)
            );
            Some(rx)
        }
        Err(RecvTimeoutError::Disconnected) => {
            eprintln!("panic: making the robot safe panicked");
            None
        }
    }
}

fn print_stop(stop: &SafeStop) {
    let what = if stop.ok() {
        "the robot was made safe"
    } else {
        "the robot could NOT be made safe everywhere"
    };
    eprintln!("panic: {what}:\n{}", report_lines(stop));
}

/// After a panic of the run thread: wait for a stop still under way, then
/// give the unwinding [`EXIT_GRACE`] to end the process, then end it.
fn end_after_grace(pending: Option<Receiver<SafeStop>>) {
    let reaper = std::thread::Builder::new()
        .name("momastage-panic-exit".to_owned())
        .spawn(move || {
            if let Some(rx) = pending {
                match rx.recv_timeout(LATE_STOP_WAIT) {
                    Ok(stop) => print_stop(&stop),
                    Err(_) => eprintln!(
                        "panic: making the robot safe did not finish within {} s more",
                        LATE_STOP_WAIT.as_secs()
                    ),
                }
            }
            std::thread::sleep(EXIT_GRACE);
            eprintln!("panic: the run thread panicked and the process did not end; exiting (101)");
            std::process::exit(101);
        });
    if reaper.is_err() {
        eprintln!("panic: cannot watch for the end of the process");
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc::Sender;

    use super::*;
    use momastage_runtime::caps::{
        ActionChunk, ArmState, CallControl, CapabilityError, Detached, DeviceSafeStop,
        GripperReading, Image, Observation, OdometryReading, Pose, Pose2d,
    };

    /// A robot whose stop waits for the test to let it through, as one
    /// would behind a lock the panicking thread holds.
    struct Gate {
        inner: Detached,
        open: Mutex<Receiver<()>>,
        entered: Mutex<Sender<()>>,
    }

    impl Robot for Gate {
        fn arms(&self) -> Vec<String> {
            self.inner.arms()
        }
        fn move_joints(&self, a: &str, p: &[f64], s: f64) -> Result<(), CapabilityError> {
            self.inner.move_joints(a, p, s)
        }
        fn move_pose(&self, a: &str, t: Pose, s: f64) -> Result<(), CapabilityError> {
            self.inner.move_pose(a, t, s)
        }
        fn move_home(&self, a: &str, s: f64) -> Result<(), CapabilityError> {
            self.inner.move_home(a, s)
        }
        fn arm_wait(
            &self,
            a: &str,
            t: Duration,
            c: &CallControl,
        ) -> Result<ArmState, CapabilityError> {
            self.inner.arm_wait(a, t, c)
        }
        fn arm_halt(&self, a: &str) -> Result<(), CapabilityError> {
            self.inner.arm_halt(a)
        }
        fn arm_state(&self, a: &str) -> Result<ArmState, CapabilityError> {
            self.inner.arm_state(a)
        }
        fn grippers(&self) -> Vec<String> {
            self.inner.grippers()
        }
        fn gripper_command(&self, g: &str, w: f64, e: f64) -> Result<(), CapabilityError> {
            self.inner.gripper_command(g, w, e)
        }
        fn gripper_wait(
            &self,
            g: &str,
            t: Duration,
            c: &CallControl,
        ) -> Result<GripperReading, CapabilityError> {
            self.inner.gripper_wait(g, t, c)
        }
        fn gripper_state(&self, g: &str) -> Result<GripperReading, CapabilityError> {
            self.inner.gripper_state(g)
        }
        fn base_set_velocity(&self, l: f64, a: f64) -> Result<(), CapabilityError> {
            self.inner.base_set_velocity(l, a)
        }
        fn base_stop(&self) -> Result<(), CapabilityError> {
            self.inner.base_stop()
        }
        fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
            self.inner.base_odometry()
        }
        fn region_goal(&self, r: &str) -> Result<Pose2d, CapabilityError> {
            self.inner.region_goal(r)
        }
        fn cameras(&self) -> Vec<String> {
            self.inner.cameras()
        }
        fn capture(&self, c: &str) -> Result<Image, CapabilityError> {
            self.inner.capture(c)
        }
        fn run_policy(&self, n: &str, o: Observation) -> Result<ActionChunk, CapabilityError> {
            self.inner.run_policy(n, o)
        }
        fn now(&self) -> Duration {
            self.inner.now()
        }
        fn sleep(&self, d: Duration, c: &CallControl) -> Result<(), CapabilityError> {
            self.inner.sleep(d, c)
        }
        fn make_safe(&self) -> SafeStop {
            let _ = self.entered.lock().map(|t| t.send(()));
            let _ = self.open.lock().map(|r| r.recv());
            SafeStop {
                devices: vec![DeviceSafeStop {
                    device: "base".to_owned(),
                    action: "stopped".to_owned(),
                    error: None,
                }],
            }
        }
    }

    #[test]
    fn the_registry_holds_the_robot_weakly_and_a_slow_stop_is_handed_on() {
        let (open, gate) = mpsc::channel();
        let (entered, inside) = mpsc::channel();
        let robot: Arc<dyn Robot> = Arc::new(Gate {
            inner: Detached::default(),
            open: Mutex::new(gate),
            entered: Mutex::new(entered),
        });
        let registration = register(&robot);
        let (seen, thread) = registered().expect("registered");
        assert!(Arc::ptr_eq(&seen, &robot));
        assert_eq!(thread, std::thread::current().id());
        drop(seen);
        assert_eq!(
            Arc::strong_count(&robot),
            1,
            "the registry holds no strong reference"
        );

        // The stop cannot finish while the gate is shut: the hook's wait
        // runs out and hands the stop on, still under way.
        let pending = stop_after_panic(robot.clone(), Duration::from_millis(1))
            .expect("the stop is still under way");
        inside.recv().expect("the stop started");
        open.send(()).expect("open the gate");
        let stop = pending.recv().expect("the stop finished");
        assert_eq!(report_lines(&stop), "  base: stopped");
        // The stop's thread lets go of its clone as it ends, which may be
        // just after it has sent the report.
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while Arc::strong_count(&robot) > 1 {
            assert!(
                std::time::Instant::now() < deadline,
                "the stop's thread still holds the robot"
            );
            std::thread::sleep(Duration::from_millis(1));
        }

        drop(registration);
        assert!(registered().is_none(), "unregistered");
        let again = register(&robot);
        drop(robot);
        assert!(registered().is_none(), "a dropped robot is not made safe");
        drop(again);
    }
}
