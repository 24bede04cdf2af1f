//! # momastage-sim: simulated Cobot Magic devices on the virtual bus
//!
//! Simulated Piper arms and a Tracer base that speak the real protocol (they use the same
//! codecs as the drivers) on [`momastage_can::VirtualBus`]es, so the driver code that runs
//! on the robot runs unchanged against them. A [`CobotMagic`] puts the left and right
//! follower arms on separate buses and the base on a third, as on the robot.
//!
//! | device | ticks | sends | reacts to |
//! |---|---|---|---|
//! | [`SimPiperHandle`] | 5 ms | 0x2A1-0x2A8 and 0x251-0x256 every 5 ms (200 Hz); 0x261-0x266 every 25 ms (40 Hz); replies 0x473, 0x476, 0x478, 0x47B, 0x47C, 0x47E, 0x4AF | 0x150 e-stop / reset (reset disables the motors, as the vendor warns), 0x151, 0x155-0x157, 0x15A-0x15F, 0x159, 0x470, 0x471, 0x472, 0x474, 0x475, 0x477, 0x479, 0x47A, 0x47D, 0x4AF |
//! | [`SimTracerHandle`] | 20 ms | 0x211, 0x221, 0x231, 0x251/0x252, 0x311 every 20 ms; 0x261/0x262 and 0x361 every 100 ms | 0x421 (command mode), 0x111 (velocity), 0x121 (front light, reported back on 0x231), 0x441 (fault clear: all, motor 1, motor 2); stops after 500 ms without 0x111 |
//!
//! Joint motion is rate-limited at each motor's maximum speed × the commanded speed %. The
//! gripper closes at 0.1 m/s; with an object between the fingers
//! ([`SimPiperHandle::set_object_between_fingers`]) it stops at the object's width and
//! reports the commanded effort, so "closed on an object" reads wider and with more effort
//! than "closed empty". Faults: [`PiperFault`] (communication loss, feedback-only loss,
//! collision, over-limit, motor not enabled, latched joint or gripper driver error) and
//! [`TracerFault`] (communication loss, e-stop, latched motor over-temperature on one or
//! both motors, battery low).
//!
//! A [`SimPiper`] or [`SimTracer`] talks to its bus through a
//! [`momastage_can::FaultLayer`]; [`SimPiper::link`] and [`SimTracer::link`] give the
//! [`FaultControl`] for it, where *outbound* is what the device sends (feedback) and
//! *inbound* what it receives (commands). Its faults are seeded with 0 until
//! [`FaultControl::reseed`].
//!
//! ## Time
//!
//! [`SimClock::Virtual`] runs everything on a [`momastage_can::VirtualClock`]: nothing moves
//! until [`CobotMagic::advance`] (or any driver call that waits, which sleeps on the same
//! runtime), then every device and driver task due in the interval runs, in order, as fast
//! as the CPU allows. The same inputs and seed give the same run. [`SimClock::RealTime`]
//! runs each device on its own thread at wall-clock rates.
//!
//! ## Example: a simulated Cobot Magic driven by the real clients
//!
//! ```
//! use std::time::Duration;
//! use momastage_piper::{ArmClient, ArmConfig};
//! use momastage_sim::{CobotMagic, CobotMagicConfig};
//! use momastage_tracer::{BaseClient, BaseConfig};
//!
//! let sim = CobotMagic::new(CobotMagicConfig::default())?; // virtual clock, seed 0
//! let rt = sim.runtime().clone();
//! let left = ArmClient::start(&rt, sim.left_arm_transport(), ArmConfig::default())?;
//! left.bring_up()?;                                  // advances virtual time while it waits
//! left.move_joints([0.3, 0.5, -0.5, 0.0, 0.2, 0.0])?;
//! left.wait_joints([0.3, 0.5, -0.5, 0.0, 0.2, 0.0], 1e-3, Duration::from_secs(5))?;
//!
//! // Open, then a world model puts a 3 cm object between the fingers; closing stops on it.
//! left.gripper(0.07, 1.0)?;
//! left.wait_gripper_settled(Duration::from_secs(2))?;
//! sim.left_arm().set_object_between_fingers(0.03);
//! left.gripper(0.0, 2.0)?;
//! let g = left.wait_gripper_settled(Duration::from_secs(2))?;
//! assert!((g.width - 0.03).abs() < 1e-3 && g.effort > 1.0);
//!
//! let base = BaseClient::start(&rt, sim.base_transport(), BaseConfig::default())?;
//! for _ in 0..100 {                                   // 2 s of driving at 0.3 m/s
//!     base.set_velocity(0.3, 0.0)?;
//!     sim.advance(Duration::from_millis(20));
//! }
//! drop(base);                                         // stops the base
//! sim.advance(Duration::from_secs(1));
//! let truth = sim.base().true_pose();
//! assert!(truth.x > 0.4 && sim.base().truth().linear.abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod piper;
mod tracer;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use momastage_can::{
    CanError, CanTransport, FaultConfig, FaultControl, FaultLayer, Runtime, TaskHandle, VirtualBus,
    VirtualClock,
};

pub use piper::{
    FAST_PERIOD, LOW_SPEED_DIVIDER, PiperFault, PiperTruth, SimPiperConfig, SimPiperHandle,
};
pub use tracer::{
    COMMAND_TIMEOUT, LOW_SPEED_DIVIDER as TRACER_LOW_SPEED_DIVIDER, PERIOD as TRACER_PERIOD,
    SimTracerConfig, SimTracerHandle, TracerFault, TracerTruth,
};

/// How simulated time passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SimClock {
    /// A virtual clock: runs only when advanced, as fast as the CPU allows, deterministic.
    #[default]
    Virtual,
    /// Wall-clock time, a thread per device.
    RealTime,
}

/// Configuration of a simulated Cobot Magic.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CobotMagicConfig {
    /// Virtual or real time.
    pub clock: SimClock,
    /// Seed for everything random (bus faults, odometry noise).
    pub seed: u64,
    /// Left follower arm.
    pub left_arm: SimPiperConfig,
    /// Right follower arm.
    pub right_arm: SimPiperConfig,
    /// Base.
    pub base: SimTracerConfig,
    /// Faults on all three buses (loss, delay, corruption); the seed is mixed with `seed`.
    pub bus_faults: FaultConfig,
}

/// Errors building a simulation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A device task could not start.
    #[error("starting simulated device: {0}")]
    Start(#[from] CanError),
}

/// A simulated AgileX Cobot Magic: two follower Piper arms, each on its own 1 Mbit/s bus,
/// and a Tracer base on a 500 kbit/s bus, all virtual.
#[derive(Debug)]
pub struct CobotMagic {
    rt: Runtime,
    left_bus: VirtualBus,
    right_bus: VirtualBus,
    base_bus: VirtualBus,
    left: SimPiperHandle,
    right: SimPiperHandle,
    base: SimTracerHandle,
    _tasks: Vec<TaskHandle>,
}

impl CobotMagic {
    /// Build the buses and devices and start the devices.
    ///
    /// # Errors
    /// [`SimError::Start`] if a real-time device thread cannot start.
    pub fn new(config: CobotMagicConfig) -> Result<Self, SimError> {
        let rt = match config.clock {
            SimClock::Virtual => Runtime::virtual_time(VirtualClock::new()),
            SimClock::RealTime => Runtime::real_time(),
        };
        let bus = |name: &str, salt: u64| {
            let b = VirtualBus::with_clock(name, rt.clock());
            b.set_faults(FaultConfig {
                seed: config.seed ^ config.bus_faults.seed ^ salt,
                ..config.bus_faults
            });
            b
        };
        let left_bus = bus("can_left", 0x1EF7);
        let right_bus = bus("can_right", 0x2167);
        let base_bus = bus("can_base", 0xBA5E);
        let left = SimPiperHandle {
            inner: Arc::new(Mutex::new(piper::PiperSim::new(config.left_arm))),
        };
        let right = SimPiperHandle {
            inner: Arc::new(Mutex::new(piper::PiperSim::new(config.right_arm))),
        };
        let mut base_cfg = config.base;
        base_cfg.seed ^= config.seed;
        let base = SimTracerHandle {
            inner: Arc::new(Mutex::new(tracer::TracerSim::new(base_cfg))),
        };
        let tasks = vec![
            rt.spawn(
                "sim-left-arm",
                Arc::new(left_bus.node("piper")),
                piper::PiperTask {
                    inner: Arc::clone(&left.inner),
                },
            )?,
            rt.spawn(
                "sim-right-arm",
                Arc::new(right_bus.node("piper")),
                piper::PiperTask {
                    inner: Arc::clone(&right.inner),
                },
            )?,
            rt.spawn(
                "sim-base",
                Arc::new(base_bus.node("tracer")),
                tracer::TracerTask {
                    inner: Arc::clone(&base.inner),
                },
            )?,
        ];
        Ok(Self {
            rt,
            left_bus,
            right_bus,
            base_bus,
            left,
            right,
            base,
            _tasks: tasks,
        })
    }

    /// The runtime every driver on this simulation must be started on.
    #[must_use]
    pub fn runtime(&self) -> &Runtime {
        &self.rt
    }

    /// Let `d` of simulated time pass (virtual: instantly, running every device and driver
    /// task due; real time: sleeps).
    pub fn advance(&self, d: Duration) {
        self.rt.sleep(d);
    }

    /// Simulated time since start.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.rt.now()
    }

    /// A new host-side endpoint on the left arm's bus.
    #[must_use]
    pub fn left_arm_transport(&self) -> Arc<dyn CanTransport> {
        Arc::new(self.left_bus.node("host"))
    }

    /// A new host-side endpoint on the right arm's bus.
    #[must_use]
    pub fn right_arm_transport(&self) -> Arc<dyn CanTransport> {
        Arc::new(self.right_bus.node("host"))
    }

    /// A new host-side endpoint on the base's bus.
    #[must_use]
    pub fn base_transport(&self) -> Arc<dyn CanTransport> {
        Arc::new(self.base_bus.node("host"))
    }

    /// The buses (left arm, right arm, base), e.g. to change faults or attach a recorder.
    #[must_use]
    pub fn buses(&self) -> [&VirtualBus; 3] {
        [&self.left_bus, &self.right_bus, &self.base_bus]
    }

    /// The simulated left arm.
    #[must_use]
    pub fn left_arm(&self) -> &SimPiperHandle {
        &self.left
    }

    /// The simulated right arm.
    #[must_use]
    pub fn right_arm(&self) -> &SimPiperHandle {
        &self.right
    }

    /// The simulated base.
    #[must_use]
    pub fn base(&self) -> &SimTracerHandle {
        &self.base
    }
}

/// Run a simulated arm on any transport (for example a SocketCAN `vcan0` socket, to test
/// the drivers through the kernel's CAN stack). Dropping the task handle stops it.
///
/// # Errors
/// [`SimError::Start`].
pub fn run_piper_on(
    rt: &Runtime,
    transport: Arc<dyn CanTransport>,
    config: SimPiperConfig,
) -> Result<(SimPiperHandle, TaskHandle), SimError> {
    let handle = SimPiperHandle {
        inner: Arc::new(Mutex::new(piper::PiperSim::new(config))),
    };
    let task = rt.spawn(
        "sim-arm",
        transport,
        piper::PiperTask {
            inner: Arc::clone(&handle.inner),
        },
    )?;
    Ok((handle, task))
}

/// Run a simulated base on any transport. Dropping the task handle stops it.
///
/// # Errors
/// [`SimError::Start`].
pub fn run_tracer_on(
    rt: &Runtime,
    transport: Arc<dyn CanTransport>,
    config: SimTracerConfig,
) -> Result<(SimTracerHandle, TaskHandle), SimError> {
    let handle = SimTracerHandle {
        inner: Arc::new(Mutex::new(tracer::TracerSim::new(config))),
    };
    let task = rt.spawn(
        "sim-base",
        transport,
        tracer::TracerTask {
            inner: Arc::clone(&handle.inner),
        },
    )?;
    Ok((handle, task))
}

/// A single simulated Piper on its own bus, for tests that need only one arm.
#[derive(Debug)]
pub struct SimPiper {
    bus: VirtualBus,
    handle: SimPiperHandle,
    link: FaultControl,
    _task: TaskHandle,
}

impl SimPiper {
    /// Start a simulated arm on a new bus driven by `rt`.
    ///
    /// # Errors
    /// [`SimError::Start`].
    pub fn start(rt: &Runtime, config: SimPiperConfig) -> Result<Self, SimError> {
        let bus = VirtualBus::with_clock("can_arm", rt.clock());
        let device = FaultLayer::new(Arc::new(bus.node("piper")), rt.clock(), 0);
        let link = device.control();
        let handle = SimPiperHandle {
            inner: Arc::new(Mutex::new(piper::PiperSim::new(config))),
        };
        let task = rt.spawn(
            "sim-arm",
            Arc::new(device),
            piper::PiperTask {
                inner: Arc::clone(&handle.inner),
            },
        )?;
        Ok(Self {
            bus,
            handle,
            link,
            _task: task,
        })
    }

    /// The faults between the device and its bus: outbound = what the device sends,
    /// inbound = what it receives.
    #[must_use]
    pub fn link(&self) -> &FaultControl {
        &self.link
    }

    /// A new host-side endpoint.
    #[must_use]
    pub fn transport(&self) -> Arc<dyn CanTransport> {
        Arc::new(self.bus.node("host"))
    }

    /// The bus.
    #[must_use]
    pub fn bus(&self) -> &VirtualBus {
        &self.bus
    }

    /// The device.
    #[must_use]
    pub fn handle(&self) -> &SimPiperHandle {
        &self.handle
    }
}

/// A single simulated Tracer on its own bus.
#[derive(Debug)]
pub struct SimTracer {
    bus: VirtualBus,
    handle: SimTracerHandle,
    link: FaultControl,
    _task: TaskHandle,
}

impl SimTracer {
    /// Start a simulated base on a new bus driven by `rt`.
    ///
    /// # Errors
    /// [`SimError::Start`].
    pub fn start(rt: &Runtime, config: SimTracerConfig) -> Result<Self, SimError> {
        let bus = VirtualBus::with_clock("can_base", rt.clock());
        let device = FaultLayer::new(Arc::new(bus.node("tracer")), rt.clock(), 0);
        let link = device.control();
        let handle = SimTracerHandle {
            inner: Arc::new(Mutex::new(tracer::TracerSim::new(config))),
        };
        let task = rt.spawn(
            "sim-base",
            Arc::new(device),
            tracer::TracerTask {
                inner: Arc::clone(&handle.inner),
            },
        )?;
        Ok(Self {
            bus,
            handle,
            link,
            _task: task,
        })
    }

    /// The faults between the device and its bus: outbound = what the device sends,
    /// inbound = what it receives.
    #[must_use]
    pub fn link(&self) -> &FaultControl {
        &self.link
    }

    /// A new host-side endpoint.
    #[must_use]
    pub fn transport(&self) -> Arc<dyn CanTransport> {
        Arc::new(self.bus.node("host"))
    }

    /// The bus.
    #[must_use]
    pub fn bus(&self) -> &VirtualBus {
        &self.bus
    }

    /// The device.
    #[must_use]
    pub fn handle(&self) -> &SimTracerHandle {
        &self.handle
    }
}
