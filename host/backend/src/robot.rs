//! The capability backend over the native drivers: what a skill's
//! capability call becomes on the CAN bus, through `momastage-robot`.
//!
//! The same code drives the real Cobot Magic and the simulated one; in
//! simulation an optional [`WorldHooks`] sees gripper commands so the
//! simulated world can put objects between the fingers, and renders the
//! simulated camera frames. Without one (the real robot) there are no
//! cameras. Learned policies go to the back ends set with
//! [`DriverRobot::set_policies`] (the host configuration's
//! `[policies.<name>]` tables).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError, RwLock};
use std::time::Duration;

use momastage_robot as drv;

use crate::policies::Policies;
use momastage_runtime::caps::{
    ActionChunk, ArmState, GripperReading, Image, Observation, OdometryReading, Pose, Pose2d,
};
use momastage_runtime::caps::{
    CallControl, CapabilityError, DeviceSafeStop, Robot, SafeStop, Sensor,
};
use momastage_scene::Scene;

/// How often blocking waits look at the feedback.
const POLL: Duration = Duration::from_millis(10);
/// Joint tolerance for "reached the target", rad.
const JOINT_TOL: f64 = 2e-3;
/// Below this speed a joint is still, rad/s.
const STILL_SPEED: f64 = 1e-3;
/// Below this change per poll the jaws are still, m.
const JAW_STILL: f64 = 2e-5;
/// The oldest arm or gripper reading handed out: the Piper reports at
/// 200 Hz, so a reading older than this means the arm fell silent.
pub const ARM_READING_MAX_AGE: Duration = Duration::from_millis(100);
/// The oldest odometry handed out (the Tracer reports at 50 Hz).
pub const BASE_READING_MAX_AGE: Duration = Duration::from_millis(200);

/// `Ok` when a reading of `what` is `age` old and no older than `max`;
/// otherwise `unavailable`, naming the device and how old it is.
fn fresh(what: &str, age: Option<Duration>, max: Duration) -> Result<(), CapabilityError> {
    match age {
        Some(a) if a <= max => Ok(()),
        Some(a) => Err(CapabilityError::Unavailable(format!(
            "{what}: the last reading is {} ms old (at most {} ms is accepted)",
            a.as_millis(),
            max.as_millis()
        ))),
        None => Err(CapabilityError::Unavailable(format!(
            "{what}: no reading has arrived"
        ))),
    }
}

/// Lets the simulated world react to what the robot is told to do.
pub trait WorldHooks: Send + Sync {
    /// A gripper was commanded to `width`; called before the command goes
    /// out, so the world can place or remove an object between the fingers.
    fn gripper_commanded(&self, gripper: &str, width: f64);

    /// The cameras the world renders frames for; none unless overridden.
    fn cameras(&self) -> Vec<String> {
        Vec::new()
    }

    /// The current frame of `camera`: `None` when the world has no such
    /// camera, `Some(Err(why))` when it could not render it.
    fn capture(&self, camera: &str) -> Option<Result<Image, String>> {
        let _ = camera;
        None
    }
}

#[derive(Debug, Default, Clone, Copy)]
struct ArmTarget {
    joints: Option<[f64; 6]>,
}

/// A [`Robot`] over the drivers.
pub struct DriverRobot {
    robot: drv::Robot,
    goals: HashMap<String, Pose2d>,
    targets: Mutex<HashMap<String, ArmTarget>>,
    last_jaw: Mutex<HashMap<String, f64>>,
    max_stroke: f64,
    hooks: Option<Arc<dyn WorldHooks>>,
    policies: RwLock<Arc<Policies>>,
}

impl std::fmt::Debug for DriverRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DriverRobot")
            .field("arms", &self.robot.arm_names())
            .finish_non_exhaustive()
    }
}

impl DriverRobot {
    /// Wrap a connected robot; region goals come from the scene.
    #[must_use]
    pub fn new(robot: drv::Robot, scene: &Scene, hooks: Option<Arc<dyn WorldHooks>>) -> Self {
        let goals = scene
            .regions
            .iter()
            .map(|r| {
                (
                    r.name.clone(),
                    Pose2d {
                        x: r.goal.x,
                        y: r.goal.y,
                        theta: r.goal.theta,
                    },
                )
            })
            .collect();
        let max_stroke = robot
            .arm_names()
            .first()
            .and_then(|n| robot.arm(n))
            .map_or(0.07, |a| a.client().config().limits.gripper_max_stroke);
        DriverRobot {
            robot,
            goals,
            targets: Mutex::new(HashMap::new()),
            last_jaw: Mutex::new(HashMap::new()),
            max_stroke,
            hooks,
            policies: RwLock::new(Arc::new(Policies::default())),
        }
    }

    /// Serve `policy.run` from these back ends from now on (none are
    /// configured until this is called).
    pub fn set_policies(&self, policies: Policies) {
        *self
            .policies
            .write()
            .unwrap_or_else(PoisonError::into_inner) = Arc::new(policies);
    }

    /// The drivers underneath.
    #[must_use]
    pub fn drivers(&self) -> &drv::Robot {
        &self.robot
    }

    fn arm(&self, name: &str) -> Result<drv::Arm, CapabilityError> {
        self.robot.arm(name).ok_or_else(|| {
            CapabilityError::InvalidArgument(format!(
                "no arm named {name:?}; this robot has {}",
                self.robot.arm_names().join(", ")
            ))
        })
    }

    fn gripper(&self, name: &str) -> Result<drv::Gripper, CapabilityError> {
        self.robot.gripper(name).ok_or_else(|| {
            CapabilityError::InvalidArgument(format!(
                "no gripper named {name:?}; this robot has {}",
                self.robot.arm_names().join(", ")
            ))
        })
    }

    fn set_target(&self, arm: &str, joints: Option<[f64; 6]>) {
        self.targets
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(arm.to_owned(), ArmTarget { joints });
    }

    fn target(&self, arm: &str) -> ArmTarget {
        self.targets
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(arm)
            .copied()
            .unwrap_or_default()
    }

    /// The arm's state, refused when its joint reading is missing or
    /// stale.
    fn arm_state_of(&self, a: &drv::Arm) -> Result<ArmState, CapabilityError> {
        fresh(
            &format!("arm {}", a.name()),
            a.joints_age(),
            ARM_READING_MAX_AGE,
        )?;
        let s = a.state();
        let target = self.target(a.name());
        let velocities: Vec<f64> = s.motors.iter().map(|m| m.speed).collect();
        let efforts: Vec<f64> = s.motors.iter().map(|m| m.effort).collect();
        let moving = velocities.iter().any(|v| v.abs() > STILL_SPEED)
            || target.joints.is_some_and(|t| {
                t.iter()
                    .zip(s.joints.iter())
                    .any(|(t, q)| (t - q).abs() > JOINT_TOL)
            });
        let alarms = drv::Arm::alarms_of(&s);
        Ok(ArmState {
            positions: s.joints.to_vec(),
            velocities,
            efforts,
            end_pose: Pose {
                x: s.end_pose.x,
                y: s.end_pose.y,
                z: s.end_pose.z,
                roll: s.end_pose.rx,
                pitch: s.end_pose.ry,
                yaw: s.end_pose.rz,
            },
            enabled: a.is_fresh() && s.motors.iter().all(|m| m.status.enabled()),
            moving,
            alarms,
        })
    }

    /// The gripper's reading, refused when it is missing or stale.
    fn reading(&self, name: &str) -> Result<GripperReading, CapabilityError> {
        self.sample(name).map(|(r, _)| r)
    }

    /// [`DriverRobot::reading`] and when the frame it came from arrived.
    fn sample(&self, name: &str) -> Result<(GripperReading, Option<Duration>), CapabilityError> {
        let g = self.gripper(name)?;
        let r = g.reading();
        fresh(
            &format!("{name} gripper"),
            r.age(self.robot.now()),
            ARM_READING_MAX_AGE,
        )?;
        let mut last = self.last_jaw.lock().unwrap_or_else(PoisonError::into_inner);
        let prev = last.insert(name.to_owned(), r.width);
        let reading = GripperReading {
            width: r.width,
            effort: r.effort,
            moving: prev.is_some_and(|p| (p - r.width).abs() > JAW_STILL),
            max_width: self.max_stroke,
        };
        Ok((reading, r.received_at))
    }

    fn sleep_slice(&self, control: &CallControl) -> Result<(), CapabilityError> {
        if control.cancelled() {
            return Err(CapabilityError::Cancelled);
        }
        self.robot.sleep(POLL);
        Ok(())
    }
}

fn arm_err(e: drv::RobotError) -> CapabilityError {
    match e.kind() {
        drv::ErrorKind::Refused => CapabilityError::Refused(e.to_string()),
        // A driver timeout is the device not answering, not the caller's deadline running
        // out (that is `CapabilityError::Timeout`, from the waits here).
        drv::ErrorKind::Timeout | drv::ErrorKind::Unavailable => {
            CapabilityError::Unavailable(e.to_string())
        }
        _ => CapabilityError::Fault(e.to_string()),
    }
}

fn joints6(positions: &[f64]) -> Result<[f64; 6], CapabilityError> {
    let q: [f64; 6] = positions.try_into().map_err(|_| {
        CapabilityError::InvalidArgument(format!(
            "expected 6 joint positions, got {}",
            positions.len()
        ))
    })?;
    if q.iter().any(|v| !v.is_finite()) {
        return Err(CapabilityError::InvalidArgument(
            "joint positions must be finite".to_owned(),
        ));
    }
    Ok(q)
}

fn speed_percent(speed: f64) -> Result<u8, CapabilityError> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 1.0) {
        return Err(CapabilityError::InvalidArgument(format!(
            "speed {speed} is not a fraction in (0, 1]"
        )));
    }
    Ok((speed * 100.0).round().clamp(1.0, 100.0) as u8)
}

impl Robot for DriverRobot {
    fn arms(&self) -> Vec<String> {
        self.robot.arm_names()
    }

    fn move_joints(&self, arm: &str, positions: &[f64], speed: f64) -> Result<(), CapabilityError> {
        let q = joints6(positions)?;
        let pct = speed_percent(speed)?;
        let a = self.arm(arm)?;
        let sent = a
            .client()
            .move_joints_at(q, pct)
            .map_err(|e| arm_err(drv::RobotError::Arm(e)))?;
        self.set_target(arm, Some(sent));
        Ok(())
    }

    fn move_pose(&self, arm: &str, target: Pose, speed: f64) -> Result<(), CapabilityError> {
        speed_percent(speed)?;
        let v = [
            target.x,
            target.y,
            target.z,
            target.roll,
            target.pitch,
            target.yaw,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(CapabilityError::InvalidArgument(
                "pose must be finite".to_owned(),
            ));
        }
        let a = self.arm(arm)?;
        a.move_pose(
            drv::EndPose {
                x: target.x,
                y: target.y,
                z: target.z,
                rx: target.roll,
                ry: target.pitch,
                rz: target.yaw,
            },
            false,
        )
        .map_err(arm_err)?;
        self.set_target(arm, None);
        Ok(())
    }

    fn move_home(&self, arm: &str, speed: f64) -> Result<(), CapabilityError> {
        self.move_joints(arm, &drv::Arm::HOME, speed)
    }

    fn arm_wait(
        &self,
        arm: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<ArmState, CapabilityError> {
        let a = self.arm(arm)?;
        let start = self.robot.now();
        let mut still = 0;
        let mut last_frame = None;
        loop {
            let frame = a.state().joints_at;
            let s = self.arm_state_of(&a)?;
            if s.alarms.iter().any(|x| x.contains("collision")) {
                let _ = a.hold();
                return Err(CapabilityError::ForceLimit(format!(
                    "arm {arm}: collision protection tripped ({})",
                    s.alarms.join(", ")
                )));
            }
            // As for the gripper: only new joint frames show the arm still.
            let new_frame = frame != last_frame;
            last_frame = frame;
            still = if s.moving {
                0
            } else if new_frame {
                still + 1
            } else {
                still
            };
            if still >= 3 {
                return Ok(s);
            }
            if self.robot.now().saturating_sub(start) >= timeout {
                return Err(CapabilityError::Timeout);
            }
            self.sleep_slice(control)?;
        }
    }

    fn arm_halt(&self, arm: &str) -> Result<(), CapabilityError> {
        self.arm(arm)?.hold().map_err(arm_err)?;
        self.set_target(arm, None);
        Ok(())
    }

    fn arm_state(&self, arm: &str) -> Result<ArmState, CapabilityError> {
        let a = self.arm(arm)?;
        self.arm_state_of(&a)
    }

    fn grippers(&self) -> Vec<String> {
        self.robot.arm_names()
    }

    fn gripper_command(
        &self,
        gripper: &str,
        width: f64,
        effort: f64,
    ) -> Result<(), CapabilityError> {
        if !(width.is_finite() && effort.is_finite()) {
            return Err(CapabilityError::InvalidArgument(
                "width and effort must be finite".to_owned(),
            ));
        }
        let g = self.gripper(gripper)?;
        if let Some(h) = &self.hooks {
            h.gripper_commanded(gripper, width);
        }
        g.set(width, effort).map_err(arm_err)?;
        Ok(())
    }

    fn gripper_wait(
        &self,
        gripper: &str,
        timeout: Duration,
        control: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        let start = self.robot.now();
        // Give the command one feedback period to start the motion.
        self.sleep_slice(control)?;
        let mut still = 0;
        let mut last_frame = None;
        loop {
            let (r, frame) = self.sample(gripper)?;
            // Only a new frame shows the jaws still: a reading that stopped
            // arriving repeats itself until it goes stale (and fails here).
            let new_frame = frame != last_frame;
            last_frame = frame;
            still = if r.moving {
                0
            } else if new_frame {
                still + 1
            } else {
                still
            };
            if still >= 5 {
                return Ok(r);
            }
            if self.robot.now().saturating_sub(start) >= timeout {
                return Err(CapabilityError::Timeout);
            }
            self.sleep_slice(control)?;
        }
    }

    fn gripper_state(&self, gripper: &str) -> Result<GripperReading, CapabilityError> {
        self.reading(gripper)
    }

    fn base_set_velocity(&self, linear: f64, angular: f64) -> Result<(), CapabilityError> {
        if !(linear.is_finite() && angular.is_finite()) {
            return Err(CapabilityError::InvalidArgument(
                "velocities must be finite".to_owned(),
            ));
        }
        self.robot
            .base()
            .set_velocity(linear, angular)
            .map_err(arm_err)?;
        Ok(())
    }

    fn base_stop(&self) -> Result<(), CapabilityError> {
        self.robot.base().stop().map_err(arm_err)
    }

    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        let b = self.robot.base();
        fresh("the base", b.odometry_age(), BASE_READING_MAX_AGE)?;
        let p = b.pose();
        let t = b.twist();
        Ok(OdometryReading {
            pose: Pose2d {
                x: p.x,
                y: p.y,
                theta: p.theta,
            },
            linear: t.linear,
            angular: t.angular,
        })
    }

    fn reading_age(&self, sensor: Sensor<'_>) -> Option<Duration> {
        match sensor {
            Sensor::Arm(name) => self.robot.arm(name)?.joints_age(),
            Sensor::Gripper(name) => self.robot.gripper(name)?.reading_age(),
            Sensor::Base => self.robot.base().odometry_age(),
        }
    }

    fn region_goal(&self, region: &str) -> Result<Pose2d, CapabilityError> {
        self.goals.get(region).copied().ok_or_else(|| {
            CapabilityError::InvalidArgument(format!("the map has no region named {region:?}"))
        })
    }

    fn cameras(&self) -> Vec<String> {
        self.hooks.as_ref().map(|h| h.cameras()).unwrap_or_default()
    }

    fn capture(&self, camera: &str) -> Result<Image, CapabilityError> {
        let Some(hooks) = &self.hooks else {
            return Err(CapabilityError::InvalidArgument(format!(
                "no camera named {camera:?}: this robot has no cameras (frames are rendered only in simulation)"
            )));
        };
        match hooks.capture(camera) {
            Some(Ok(image)) => Ok(image),
            Some(Err(why)) => Err(CapabilityError::Fault(format!("camera {camera}: {why}"))),
            None => {
                let there = hooks.cameras();
                Err(CapabilityError::InvalidArgument(if there.is_empty() {
                    format!("no camera named {camera:?}: this robot has no cameras")
                } else {
                    format!(
                        "no camera named {camera:?}; this robot has {}",
                        there.join(", ")
                    )
                }))
            }
        }
    }

    fn run_policy(&self, name: &str, obs: Observation) -> Result<ActionChunk, CapabilityError> {
        let policies = Arc::clone(&self.policies.read().unwrap_or_else(PoisonError::into_inner));
        policies.run(name, &obs)
    }

    fn now(&self) -> Duration {
        self.robot.now()
    }

    fn sleep(&self, d: Duration, control: &CallControl) -> Result<(), CapabilityError> {
        let end = self.robot.now() + d;
        while self.robot.now() < end {
            if control.cancelled() {
                return Err(CapabilityError::Cancelled);
            }
            let left = end.saturating_sub(self.robot.now());
            self.robot.sleep(left.min(POLL));
        }
        Ok(())
    }

    fn make_safe(&self) -> SafeStop {
        let report = self.robot.safe_stop();
        for n in self.robot.arm_names() {
            self.set_target(&n, None);
        }
        SafeStop {
            devices: report
                .devices
                .into_iter()
                .map(|d| match d.outcome {
                    drv::StopOutcome::Failed(e) => DeviceSafeStop {
                        device: d.device.to_string(),
                        action: "not made safe".to_owned(),
                        error: Some(e.to_string()),
                    },
                    outcome => DeviceSafeStop {
                        device: d.device.to_string(),
                        action: outcome.to_string(),
                        error: None,
                    },
                })
                .collect(),
        }
    }
}
