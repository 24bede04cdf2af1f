//! One session, many episodes: a robot and a world whose simulated devices
//! are replaced between runs.
//!
//! A [`Session`](momastage_core::session::Session) loads the plugins, builds
//! the graph and starts the robot once; an episode needs a fresh simulated
//! Cobot Magic (its own devices, virtual clock, world and seed). The
//! session is given a [`SlotRobot`] and a [`SlotWorld`], which forward every
//! call to the simulated robot currently in the slot; [`Slot::load`] puts a
//! new one in before each run. Nothing is shared between episodes but the
//! loaded components, so an episode run in a reused session is the episode
//! run in a fresh one.

use std::sync::{Arc, PoisonError, RwLock};
use std::time::Duration;

use momastage_backend::outcomes::OutcomeModel;
use momastage_backend::setup::{self, SimRobot, SimSetup};
use momastage_backend::world::SimWorld;
use momastage_core::observe::SceneObserver;
use momastage_runtime::caps::{
    ActionChunk, ArmState, CallControl, CapabilityError, GripperReading, Image, Observation,
    OdometryReading, Pose, Pose2d, Robot, SafeStop,
};
use momastage_scene::Scene;
use momastage_ssg as ssg;

/// The simulated robot of the current episode.
#[derive(Debug, Clone)]
pub struct Slot(Arc<RwLock<Arc<SimRobot>>>);

impl Slot {
    /// A slot holding a simulated robot for `scene` with `setup`.
    ///
    /// # Errors
    /// The simulation does not start.
    pub fn new(scene: &Scene, setup: &SimSetup) -> momastage_backend::Result<Slot> {
        Ok(Slot(Arc::new(RwLock::new(Arc::new(setup::simulated(
            scene, setup,
        )?)))))
    }

    /// Replace the robot with a fresh one for `scene` seeded `seed`, its
    /// world deciding outcomes with `outcomes` for `task`. The old robot is
    /// made safe and dropped.
    ///
    /// # Errors
    /// The simulation does not start.
    pub fn load(
        &self,
        scene: &Scene,
        seed: u64,
        outcomes: Option<(Arc<OutcomeModel>, Option<String>)>,
    ) -> momastage_backend::Result<()> {
        let sim = setup::simulated(
            scene,
            &SimSetup {
                seed,
                noise: momastage_backend::world::Noise::OFF,
            },
        )?;
        if let Some((model, task)) = outcomes {
            sim.world.set_outcomes(model, task);
        }
        let old = std::mem::replace(
            &mut *self.0.write().unwrap_or_else(PoisonError::into_inner),
            Arc::new(sim),
        );
        let _ = old.robot.make_safe();
        Ok(())
    }

    fn current(&self) -> Arc<SimRobot> {
        self.0
            .read()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// The world of the current episode.
    #[must_use]
    pub fn world(&self) -> Arc<SimWorld> {
        self.current().world.clone()
    }

    /// The robot the session drives.
    #[must_use]
    pub fn robot(&self) -> Arc<SlotRobot> {
        Arc::new(SlotRobot(self.clone()))
    }

    /// The world the session observes.
    #[must_use]
    pub fn observer(&self) -> Arc<SlotWorld> {
        Arc::new(SlotWorld(self.clone()))
    }
}

/// The current episode's robot, as a [`Robot`].
#[derive(Debug)]
pub struct SlotRobot(Slot);

/// The current episode's world, as a [`SceneObserver`].
#[derive(Debug)]
pub struct SlotWorld(Slot);

impl SceneObserver for SlotWorld {
    fn begin_step(&self, node: &ssg::SkillNode, args: &[ssg::Argument]) {
        self.0.world().begin_step(node, args);
    }
    fn end_step(&self, succeeded: bool) {
        self.0.world().end_step(succeeded);
    }
    fn observation(&self) -> Option<String> {
        Some(self.0.world().observation_json())
    }
    fn frames(&self) -> Vec<Image> {
        SceneObserver::frames(self.0.world().as_ref())
    }
}

impl Robot for SlotRobot {
    fn arms(&self) -> Vec<String> {
        self.0.current().robot.arms()
    }
    fn move_joints(&self, arm: &str, positions: &[f64], speed: f64) -> Result<(), CapabilityError> {
        self.0.current().robot.move_joints(arm, positions, speed)
    }
    fn move_pose(&self, arm: &str, target: Pose, speed: f64) -> Result<(), CapabilityError> {
        self.0.current().robot.move_pose(arm, target, speed)
    }
    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError> {
        self.0.current().robot.move_home(arm, speed)
    }
    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<ArmState, CapabilityError> {
        self.0.current().robot.arm_wait(arm, timeout, control)
    }
    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError> {
        self.0.current().robot.arm_halt(arm)
    }
    fn arm_state(&self, arm: &str) -> Result<ArmState, CapabilityError> {
        self.0.current().robot.arm_state(arm)
    }
    fn grippers(&self) -> Vec<String> {
        self.0.current().robot.grippers()
    }
    fn gripper_command(
        &self,
        gripper: &str,
        width: f64,
        effort: f64,
    ) -> Result<(), CapabilityError> {
        self.0
            .current()
            .robot
            .gripper_command(gripper, width, effort)
    }
    fn gripper_wait(
        &self,
        gripper: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        self.0
            .current()
            .robot
            .gripper_wait(gripper, timeout, control)
    }
    fn gripper_state(&self, gripper: &str) -> Result<GripperReading, CapabilityError> {
        self.0.current().robot.gripper_state(gripper)
    }
    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError> {
        self.0.current().robot.base_set_velocity(linear, angular)
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        self.0.current().robot.base_stop()
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        self.0.current().robot.base_odometry()
    }
    fn reading_age(&self, sensor: momastage_runtime::caps::Sensor<'_>) -> Option<Duration> {
        self.0.current().robot.reading_age(sensor)
    }
    fn region_goal(&self, region: &str) -> Result<Pose2d, CapabilityError> {
        self.0.current().robot.region_goal(region)
    }
    fn cameras(&self) -> Vec<String> {
        self.0.current().robot.cameras()
    }
    fn capture(&self, camera: &str) -> Result<Image, CapabilityError> {
        self.0.current().robot.capture(camera)
    }
    fn run_policy(&self, name: &str, obs: Observation) -> Result<ActionChunk, CapabilityError> {
        self.0.current().robot.run_policy(name, obs)
    }
    fn now(&self) -> Duration {
        self.0.current().robot.now()
    }
    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        self.0.current().robot.sleep(d, control)
    }
    fn virtual_clock(&self) -> bool {
        self.0.current().robot.virtual_clock()
    }
    fn make_safe(&self) -> SafeStop {
        self.0.current().robot.make_safe()
    }
}
