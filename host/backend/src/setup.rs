//! Starting a robot backend for a scene: the simulated Cobot Magic with
//! its world on a virtual clock, or the real robot over SocketCAN, with
//! odometry reset to the scene's start pose.

use std::sync::Arc;

use crate::error::{Error, Result};

use crate::robot::{DriverRobot, WorldHooks};
use crate::world::{Noise, SimWorld};
use momastage_scene::Scene;
/// Options for a simulated robot.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSetup {
    pub seed: u64,
    pub noise: Noise,
}

impl Default for SimSetup {
    fn default() -> Self {
        SimSetup {
            seed: 0,
            noise: Noise::OFF,
        }
    }
}

/// The simulated devices, for tests and tools that look at (or upset)
/// what the simulated hardware does: `devices.left_arm().truth()`,
/// `devices.base().inject(TracerFault::CommLoss)`.
pub use momastage_sim::{
    CobotMagic, PiperFault, PiperTruth, SimPiperHandle, SimTracerHandle, TracerFault, TracerTruth,
};

/// A simulated Cobot Magic placed at the scene's start, with its world.
pub struct SimRobot {
    pub robot: Arc<DriverRobot>,
    pub world: Arc<SimWorld>,
    /// The simulated arms and base on their virtual buses: the ground
    /// truth of what the robot does, whatever the drivers report.
    pub devices: Arc<CobotMagic>,
}

impl std::fmt::Debug for SimRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRobot").finish_non_exhaustive()
    }
}

/// Start the simulated robot for `scene` on a virtual clock (faster than
/// real time), with the base standing at the start region's goal pose.
///
/// # Errors
/// When the simulation or the drivers do not come up.
pub fn simulated(scene: &Scene, setup: &SimSetup) -> Result<SimRobot> {
    let mut opts = momastage_robot::SimOptions::default();
    opts.sim.seed = setup.seed;
    let (drivers, sim) =
        momastage_robot::Robot::simulated(opts).map_err(|source| Error::Simulation { source })?;
    let sim = Arc::new(sim);
    if let Some(start) = scene
        .embodiment
        .start_region
        .as_ref()
        .and_then(|s| scene.regions.iter().find(|r| &r.name == s))
    {
        let pose = momastage_robot::Pose2 {
            x: start.goal.x,
            y: start.goal.y,
            theta: start.goal.theta,
        };
        sim.base().set_true_pose(pose);
        drivers.base().reset_odometry(pose);
    }
    let world = Arc::new(SimWorld::new(scene, sim.clone(), setup.noise, setup.seed));
    let hooks: Arc<dyn WorldHooks> = world.clone();
    let robot = Arc::new(DriverRobot::new(drivers, scene, Some(hooks)));
    // Let the odometry settle on the reset pose.
    robot.drivers().sleep(std::time::Duration::from_millis(100));
    Ok(SimRobot {
        robot,
        world,
        devices: sim,
    })
}

/// Connect to the real robot described by `config` (SocketCAN), in real
/// time, with odometry reset to the scene's start pose: the operator
/// places the robot there before the run.
///
/// # Errors
/// An interface that cannot be opened (named in the error), or a failed
/// bring-up; nothing has moved then.
pub fn real(scene: &Scene, config: &momastage_robot::RobotConfig) -> Result<Arc<DriverRobot>> {
    let drivers =
        momastage_robot::Robot::connect(config).map_err(|source| Error::Connect { source })?;
    if let Some(start) = scene
        .embodiment
        .start_region
        .as_ref()
        .and_then(|s| scene.regions.iter().find(|r| &r.name == s))
    {
        drivers.base().reset_odometry(momastage_robot::Pose2 {
            x: start.goal.x,
            y: start.goal.y,
            theta: start.goal.theta,
        });
    }
    Ok(Arc::new(DriverRobot::new(drivers, scene, None)))
}
