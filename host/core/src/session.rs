//! Putting a session together: the scene, the robot (the simulated Cobot
//! Magic with its world, or the real one), the loaded plugins, the graph
//! and the skill runner.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use momastage_ssg as ssg;

use crate::caps::Robot;
use crate::grants::Grants;
use crate::plugin::{LoadReport, Loader};
use crate::robot::{DriverRobot, WorldHooks};
use crate::runtime::Runtime;
use crate::scene::Scene;
use crate::world::{Noise, SimWorld};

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

/// A simulated Cobot Magic placed at the scene's start, with its world.
pub struct SimRobot {
    pub robot: Arc<DriverRobot>,
    pub world: Arc<SimWorld>,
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
        momastage_robot::Robot::simulated(opts).context("starting the simulated Cobot Magic")?;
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
    Ok(SimRobot { robot, world })
}

/// Connect to the real robot described by `config` (SocketCAN), in real
/// time, with odometry reset to the scene's start pose: the operator
/// places the robot there before the run.
///
/// # Errors
/// An interface that cannot be opened (named in the error), or a failed
/// bring-up; nothing has moved then.
pub fn real(scene: &Scene, config: &momastage_robot::RobotConfig) -> Result<Arc<DriverRobot>> {
    let drivers = momastage_robot::Robot::connect(config).context("connecting to the robot")?;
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

/// The initial symbolic state: read from proprioception (region from
/// odometry, grippers from width and effort), with the scene's object
/// placements.
#[must_use]
pub fn initial_state(robot: &dyn Robot, scene: &Scene) -> ssg::RobotState {
    let region = robot
        .base_odometry()
        .ok()
        .and_then(|o| scene.region_at(o.pose.x, o.pose.y))
        .and_then(|r| ssg::RegionId::new(r.name.clone()).ok());
    let grippers = scene
        .embodiment
        .grippers
        .iter()
        .filter_map(|g| ssg::GripperId::new(g.clone()).ok());
    let mut state = ssg::RobotState::new(region, grippers);
    for o in &scene.objects {
        if let (Some(r), Ok(id)) = (&o.region, ssg::ObjectId::new(o.name.clone()))
            && let Ok(r) = ssg::RegionId::new(r.clone())
        {
            state.placements.insert(id, r);
        }
    }
    for g in &scene.embodiment.grippers {
        if let (Ok(r), Ok(id)) = (robot.gripper_state(g), ssg::GripperId::new(g.clone()))
            && r.width > crate::monitor::OCCUPIED_WIDTH
            && r.effort > crate::monitor::OCCUPIED_EFFORT
        {
            state.set_occupancy(
                &id,
                ssg::Occupancy::Holding(crate::monitor::unknown_object()),
            );
        }
    }
    state
}

/// Load the plugins in `dir` for `scene` with the built-in grants of the
/// bundled plugins, refusing to go on if any fails (a run must not start
/// with part of its skills missing).
///
/// # Errors
/// Any load failure, naming each file.
pub fn load_plugins(runtime: &Runtime, dir: &Path, scene: &Scene) -> Result<LoadReport> {
    load_plugins_granted(runtime, dir, scene, Grants::bundled())
}

/// [`load_plugins`] granting `grants` (the host configuration's, from
/// [`crate::config::HostConfig::grants`]).
///
/// # Errors
/// Any load failure, naming each file.
pub fn load_plugins_granted(
    runtime: &Runtime,
    dir: &Path,
    scene: &Scene,
    grants: Grants,
) -> Result<LoadReport> {
    let report = Loader::new(runtime)?
        .with_grants(grants)
        .load_dir(dir, Some(scene))?;
    if !report.failures.is_empty() {
        let lines: Vec<String> = report
            .failures
            .iter()
            .map(|f| format!("{}: {}", f.file.display(), f.reason))
            .collect();
        bail!("some plugins did not load:\n  {}", lines.join("\n  "));
    }
    Ok(report)
}

/// The SSG of the loaded nodes with the scene's vocabulary.
///
/// # Errors
/// When the graph cannot be built.
pub fn graph(report: &LoadReport, scene: &Scene) -> Result<ssg::SkillGraph> {
    scene
        .graph_builder(report.nodes())?
        .build()
        .context("building the skill-state graph")
}
