//! The handles skills' capability calls land on.

use std::sync::Arc;
use std::time::Duration;

use momastage_can::{CanTransport, Runtime, TaskState};
use momastage_piper::protocol::ArmStatus;
use momastage_piper::{ArmClient, ArmConfig, ArmState, EndPose, Health, SafeOutcome};
#[cfg(feature = "sim")]
use momastage_sim::CobotMagic;
use momastage_tracer::{BaseClient, BaseConfig, BaseState, Pose2, Twist};

#[cfg(feature = "sim")]
use crate::config::SimOptions;
use crate::config::{ArmProfile, BaseProfile, RobotConfig, SafetyConfig, Transport};
use crate::error::{Result, RobotError};
use crate::stop::{Device, DeviceStop, SafeStopReport, StopOutcome};

/// How long blocking gripper calls wait for the fingers to settle.
const GRIPPER_SETTLE: Duration = Duration::from_secs(3);

/// One arm. Cheap to clone; all clones drive the same client. When the last clone (with the
/// [`Robot`]) is dropped, the client makes the arm safe: it holds the fresh measured pose,
/// or halts the arm when feedback is stale or missing ([`Arm::make_safe`]).
#[derive(Clone, Debug)]
pub struct Arm {
    client: Arc<ArmClient>,
}

impl Arm {
    /// The home joint configuration, rad: every joint at its zero, the Piper's retracted
    /// (folded) pose. Inside the default limits with a margin
    /// ([`momastage_piper::HOME_MARGIN`]), so it passes the refuse policy.
    pub const HOME: [f64; 6] = [0.0; 6];

    /// The arm's name (`left`, `right`).
    #[must_use]
    pub fn name(&self) -> &str {
        self.client.name()
    }

    /// Move to joint angles (rad); returns the targets sent after limits.
    ///
    /// # Errors
    /// Limit refusal or transport failure.
    pub fn move_joints(&self, q: [f64; 6]) -> Result<[f64; 6]> {
        Ok(self.client.move_joints(q)?)
    }

    /// Move the end effector (MOVE P, or MOVE L when `linear`).
    ///
    /// # Errors
    /// Transport failure.
    pub fn move_pose(&self, pose: EndPose, linear: bool) -> Result<()> {
        Ok(self.client.move_pose(pose, linear)?)
    }

    /// Wait until the joints are within `tolerance` of `target`.
    ///
    /// # Errors
    /// Timeout.
    pub fn wait_joints(&self, target: [f64; 6], tolerance: f64, timeout: Duration) -> Result<()> {
        Ok(self.client.wait_joints(target, tolerance, timeout)?)
    }

    /// Hold the current position: re-send the measured joints as the target, only if they
    /// are fresh (a complete reading within the arm's feedback timeout), clamped into the
    /// limits, so a hold is never refused because the arm sits at or past a limit. Ends the
    /// arm's joint streams. With stale or missing feedback no pose is sent and the arm is
    /// halted instead; [`Arm::make_safe`] says which happened without an error.
    ///
    /// # Errors
    /// [`ErrorKind::Unavailable`](crate::ErrorKind::Unavailable)
    /// ([`momastage_piper::ArmError::NoFeedback`]) when the arm was halted instead of held;
    /// transport failure; a leader arm.
    pub fn hold(&self) -> Result<()> {
        self.client.hold()?;
        Ok(())
    }

    /// Make the arm safe and say how: held at its fresh measured pose, halted because its
    /// feedback is stale or missing, or failed (logged with `tracing::error!`). See
    /// [`ArmClient::make_safe`].
    pub fn make_safe(&self) -> StopOutcome {
        match self.client.make_safe() {
            Ok(SafeOutcome::Held {
                joints,
                measured_at,
            }) => StopOutcome::ArmHeld {
                joints,
                age: self.client.runtime().now().saturating_sub(measured_at),
            },
            Ok(SafeOutcome::Halted { cause, estop_sent }) => {
                StopOutcome::ArmHalted { cause, estop_sent }
            }
            Err(e) => {
                tracing::error!(arm = self.name(), error = %e, "making the arm safe failed");
                StopOutcome::Failed(e.into())
            }
        }
    }

    /// Emergency stop.
    ///
    /// # Errors
    /// Transport failure.
    pub fn emergency_stop(&self) -> Result<()> {
        Ok(self.client.emergency_stop()?)
    }

    /// Leave e-stop and bring the arm up again (the vendor reset may drop motor power).
    ///
    /// # Errors
    /// As bring-up.
    pub fn resume(&self) -> Result<()> {
        Ok(self.client.resume()?)
    }

    /// Joint angles, rad.
    #[must_use]
    pub fn joints(&self) -> [f64; 6] {
        self.client.state().joints
    }

    /// End pose.
    #[must_use]
    pub fn end_pose(&self) -> EndPose {
        self.client.state().end_pose
    }

    /// Everything the arm reports.
    #[must_use]
    pub fn state(&self) -> ArmState {
        self.client.state()
    }

    /// Whether feedback is fresh.
    #[must_use]
    pub fn is_fresh(&self) -> bool {
        self.client.health() == Health::Fresh
    }

    /// Age of the joint angles ([`Arm::joints`]) on the robot's clock; `None` until a
    /// complete reading (all three joint frames) arrived. Refuse readings older than your
    /// tolerance (the driver's own is `feedback_timeout`, 100 ms by default).
    #[must_use]
    pub fn joints_age(&self) -> Option<Duration> {
        self.client.state().joints_age(self.client.runtime().now())
    }

    /// Age of the newest feedback frame of any kind; `None` if nothing arrived. The
    /// per-reading times are in [`Arm::state`] (`joints_at`, `end_pose_at`, `gripper_at`,
    /// `status_at`, per motor `high_speed_at` / `low_speed_at`).
    #[must_use]
    pub fn feedback_age(&self) -> Option<Duration> {
        self.client
            .state()
            .feedback_age(self.client.runtime().now())
    }

    /// Whether the arm's receive task (feedback and watchdog) runs, or how it ended.
    #[must_use]
    pub fn task_state(&self) -> TaskState {
        self.client.receive_task()
    }

    /// The active alarms in the latest feedback, named as in [`Arm::alarms_of`].
    #[must_use]
    pub fn alarms(&self) -> Vec<String> {
        Self::alarms_of(&self.client.state())
    }

    /// The active alarms in `state`, named for skills and logs:
    ///
    /// | name | when |
    /// |---|---|
    /// | `arm-collision` | the arm status is `Collision` |
    /// | `status-<status>` | any other abnormal arm status, lowercase (`status-emergencystop`) |
    /// | `joint-N-over-limit` | joint N (1..=6) reports it is past its angle limit |
    /// | `joint-N-collision` | joint N's driver tripped collision protection |
    ///
    /// Every collision alarm contains `collision`. Nothing is reported for the arm status
    /// or joint limits before the first status frame.
    #[must_use]
    pub fn alarms_of(state: &ArmState) -> Vec<String> {
        let mut alarms = Vec::new();
        if let Some(st) = &state.status {
            match st.arm_status {
                ArmStatus::Normal => {}
                ArmStatus::Collision => alarms.push("arm-collision".to_owned()),
                other => alarms.push(format!("status-{other:?}").to_lowercase()),
            }
            for j in 1..=6u8 {
                if st.errors.joint_over_limit(j) {
                    alarms.push(format!("joint-{j}-over-limit"));
                }
            }
        }
        for (i, m) in state.motors.iter().enumerate() {
            if m.status.collision_protection() {
                alarms.push(format!("joint-{}-collision", i + 1));
            }
        }
        alarms
    }

    /// The driver underneath, for what this API does not cover (MIT, queries).
    #[must_use]
    pub fn client(&self) -> &ArmClient {
        &self.client
    }
}

/// A gripper reading: what ego-state monitoring uses to judge occupancy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperReading {
    /// Opening, m.
    pub width: f64,
    /// Effort, N·m.
    pub effort: f64,
    /// When the reading (0x2A8) arrived, on the robot's clock; `None` if none has (the
    /// width and effort are then zeros, not a measurement).
    pub received_at: Option<Duration>,
}

impl GripperReading {
    /// Age of the reading at `now` (the robot's clock, [`Robot::now`]); `None` if it never
    /// arrived.
    #[must_use]
    pub fn age(&self, now: Duration) -> Option<Duration> {
        self.received_at.map(|t| now.saturating_sub(t))
    }
}

/// The gripper on one arm.
#[derive(Clone, Debug)]
pub struct Gripper {
    client: Arc<ArmClient>,
}

impl Gripper {
    /// Name (same as its arm).
    #[must_use]
    pub fn name(&self) -> &str {
        self.client.name()
    }

    /// Open fully (the configured maximum stroke) and wait for the fingers to settle.
    ///
    /// # Errors
    /// Transport failure or timeout.
    pub fn open(&self) -> Result<GripperReading> {
        let max = self.client.config().limits.gripper_max_stroke;
        self.client.gripper(max, 1.0)?;
        self.settle()
    }

    /// Close with `effort` (N·m, limited) and wait for the fingers to settle.
    ///
    /// # Errors
    /// Limit refusal, transport failure or timeout.
    pub fn close(&self, effort: f64) -> Result<GripperReading> {
        self.client.gripper(0.0, effort)?;
        self.settle()
    }

    /// Command a width (m) and effort without waiting.
    ///
    /// # Errors
    /// Limit refusal or transport failure.
    pub fn set(&self, width: f64, effort: f64) -> Result<(f64, f64)> {
        Ok(self.client.gripper(width, effort)?)
    }

    /// The latest reading, with the time it arrived.
    #[must_use]
    pub fn reading(&self) -> GripperReading {
        let s = self.client.state();
        GripperReading {
            width: s.gripper.width,
            effort: s.gripper.effort,
            received_at: s.gripper_at,
        }
    }

    /// Age of the latest reading on the robot's clock; `None` if none arrived.
    #[must_use]
    pub fn reading_age(&self) -> Option<Duration> {
        self.reading().age(self.client.runtime().now())
    }

    /// Wait for the fingers to settle, then the latest (settled) reading.
    fn settle(&self) -> Result<GripperReading> {
        self.client.wait_gripper_settled(GRIPPER_SETTLE)?;
        Ok(self.reading())
    }
}

/// The mobile base. Clones share one client; the base stops when the last is dropped.
#[derive(Clone, Debug)]
pub struct Base {
    client: Arc<BaseClient>,
}

impl Base {
    /// Ask for a body velocity (m/s, rad/s); repeat faster than the caller timeout.
    /// Returns the target after limits.
    ///
    /// # Errors
    /// Limit refusal.
    pub fn set_velocity(&self, linear: f64, angular: f64) -> Result<Twist> {
        Ok(self.client.set_velocity(linear, angular)?)
    }

    /// Stop now.
    ///
    /// # Errors
    /// Transport failure of the immediate frame (the stream still sends zero).
    pub fn stop(&self) -> Result<()> {
        Ok(self.client.stop()?)
    }

    /// Stop now and say how it went: [`StopOutcome::BaseStopped`], or
    /// [`StopOutcome::Failed`] (logged with `tracing::error!`; the stream still sends zero
    /// while its task runs).
    pub fn make_safe(&self) -> StopOutcome {
        match self.client.stop() {
            Ok(()) => StopOutcome::BaseStopped,
            Err(e) => {
                tracing::error!(error = %e, "stopping the base failed");
                StopOutcome::Failed(e.into())
            }
        }
    }

    /// Odometry pose.
    #[must_use]
    pub fn pose(&self) -> Pose2 {
        self.client.pose()
    }

    /// Reported velocity.
    #[must_use]
    pub fn twist(&self) -> Twist {
        self.client.state().twist
    }

    /// Everything the base reports.
    #[must_use]
    pub fn state(&self) -> BaseState {
        self.client.state()
    }

    /// Reset odometry to `pose` (for example to the scene's start pose).
    pub fn reset_odometry(&self, pose: Pose2) {
        self.client.reset_odometry(pose);
    }

    /// Clear latched base faults.
    ///
    /// # Errors
    /// Transport failure.
    pub fn clear_faults(&self) -> Result<()> {
        Ok(self.client.clear_faults()?)
    }

    /// Whether feedback is fresh.
    #[must_use]
    pub fn is_fresh(&self) -> bool {
        self.client.is_fresh()
    }

    /// Age of the odometry reading ([`Base::pose`] and [`Base::twist`]) on the robot's
    /// clock: the older of the two; `None` until both have arrived.
    #[must_use]
    pub fn odometry_age(&self) -> Option<Duration> {
        self.client.odometry_age()
    }

    /// Whether the base's stream task runs, or how it ended (a panicked task still sent
    /// zero velocity from its stop hook).
    #[must_use]
    pub fn task_state(&self) -> TaskState {
        self.client.task_state()
    }
}

/// A connected robot: named arms with their grippers, and a base.
#[derive(Debug)]
pub struct Robot {
    rt: Runtime,
    arms: Vec<Arm>,
    base: Base,
}

fn arm_config(p: &ArmProfile, safety: &SafetyConfig) -> ArmConfig {
    ArmConfig {
        name: p.name.clone(),
        limits: safety.arm.clone(),
        ..p.driver.clone()
    }
}

fn base_config(p: &BaseProfile, safety: &SafetyConfig) -> BaseConfig {
    BaseConfig {
        limits: safety.base.clone(),
        ..p.driver.clone()
    }
}

impl Robot {
    /// Connect over the given transports (all on `rt`) and bring the arms up unless
    /// `skip_bring_up`.
    ///
    /// # Errors
    /// Bring-up or start failures.
    pub fn from_transports(
        rt: &Runtime,
        arms: Vec<(ArmProfile, Arc<dyn CanTransport>)>,
        base: (BaseProfile, Arc<dyn CanTransport>),
        safety: &SafetyConfig,
        skip_bring_up: bool,
    ) -> Result<Self> {
        let base_client = BaseClient::start(rt, base.1, base_config(&base.0, safety))?;
        let mut out = Vec::new();
        for (profile, t) in arms {
            let client = ArmClient::start(rt, t, arm_config(&profile, safety))?;
            if !skip_bring_up {
                client.bring_up()?;
            }
            out.push(Arm {
                client: Arc::new(client),
            });
        }
        Ok(Self {
            rt: rt.clone(),
            arms: out,
            base: Base {
                client: Arc::new(base_client),
            },
        })
    }

    /// Connect to real hardware in real time. Every transport must be
    /// [`Transport::Socketcan`].
    ///
    /// # Errors
    /// [`RobotError::Transport`] if an interface cannot be opened (or the build has no
    /// SocketCAN), then bring-up failures.
    pub fn connect(config: &RobotConfig) -> Result<Self> {
        let rt = Runtime::real_time();
        let open = |t: &Transport| -> Result<Arc<dyn CanTransport>> {
            match t {
                Transport::Socketcan(iface) => open_socketcan(iface),
                Transport::Simulated => Err(RobotError::Transport {
                    interface: "simulated".into(),
                    source: momastage_can::CanError::Unsupported(
                        "a simulated device in Robot::connect (use Robot::simulated)",
                    ),
                }),
            }
        };
        let mut arms = Vec::new();
        for a in &config.arms {
            arms.push((a.clone(), open(&a.transport)?));
        }
        let base = (config.base.clone(), open(&config.base.transport)?);
        Self::from_transports(&rt, arms, base, &config.safety, false)
    }

    /// A simulated Cobot Magic with the drivers connected to it. Keep the returned
    /// [`CobotMagic`] to reach the world hooks (objects between fingers, true base pose,
    /// fault injection) and the clock.
    ///
    /// # Errors
    /// Start or bring-up failures.
    #[cfg(feature = "sim")]
    pub fn simulated(opts: SimOptions) -> Result<(Self, CobotMagic)> {
        let sim = CobotMagic::new(opts.sim)?;
        let rt = sim.runtime().clone();
        let mut arms = Vec::new();
        for (i, a) in opts.robot.arms.iter().enumerate() {
            let t = match i {
                0 => sim.left_arm_transport(),
                _ => sim.right_arm_transport(),
            };
            arms.push((a.clone(), t));
        }
        let base = (opts.robot.base.clone(), sim.base_transport());
        let robot = Self::from_transports(&rt, arms, base, &opts.robot.safety, opts.skip_bring_up)?;
        Ok((robot, sim))
    }

    /// Arm by name.
    #[must_use]
    pub fn arm(&self, name: &str) -> Option<Arm> {
        self.arms.iter().find(|a| a.name() == name).cloned()
    }

    /// Gripper by name (the arm's name).
    #[must_use]
    pub fn gripper(&self, name: &str) -> Option<Gripper> {
        self.arm(name).map(|a| Gripper { client: a.client })
    }

    /// The names of the arms (and grippers), in order.
    #[must_use]
    pub fn arm_names(&self) -> Vec<String> {
        self.arms.iter().map(|a| a.name().to_owned()).collect()
    }

    /// The base.
    #[must_use]
    pub fn base(&self) -> Base {
        self.base.clone()
    }

    /// The runtime (clock) the drivers run on.
    #[must_use]
    pub fn runtime(&self) -> &Runtime {
        &self.rt
    }

    /// Let `d` pass on the robot's clock (virtual in simulation: advances it).
    pub fn sleep(&self, d: Duration) {
        self.rt.sleep(d);
    }

    /// Current time on the robot's clock.
    #[must_use]
    pub fn now(&self) -> Duration {
        self.rt.now()
    }

    /// Leave the robot safe after a skill ends badly: stop the base, then make every arm
    /// safe (hold its fresh measured pose, or halt it when feedback is stale or missing).
    /// Every part is tried; the report says what happened to each, and failures are also
    /// logged with `tracing::error!`.
    pub fn safe_stop(&self) -> SafeStopReport {
        let mut devices = vec![DeviceStop {
            device: Device::Base,
            outcome: self.base.make_safe(),
        }];
        for a in &self.arms {
            devices.push(DeviceStop {
                device: Device::Arm(a.name().to_owned()),
                outcome: a.make_safe(),
            });
        }
        let report = SafeStopReport { devices };
        if report.all_succeeded() {
            tracing::info!(%report, "safe stop");
        } else {
            tracing::error!(%report, "safe stop: not every device was made safe");
        }
        report
    }
}

impl Drop for Robot {
    fn drop(&mut self) {
        // Each client also makes its device safe when its last handle goes; doing it here
        // covers a skill still holding a Base or Arm clone.
        let _report = self.safe_stop();
    }
}

#[cfg(all(target_os = "linux", feature = "socketcan"))]
fn open_socketcan(iface: &str) -> Result<Arc<dyn CanTransport>> {
    momastage_can::SocketCanTransport::open(iface)
        .map(|t| Arc::new(t) as Arc<dyn CanTransport>)
        .map_err(|source| RobotError::Transport {
            interface: iface.to_owned(),
            source,
        })
}

#[cfg(not(all(target_os = "linux", feature = "socketcan")))]
fn open_socketcan(iface: &str) -> Result<Arc<dyn CanTransport>> {
    Err(RobotError::Transport {
        interface: iface.to_owned(),
        source: momastage_can::CanError::Unsupported("SocketCAN"),
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[cfg(feature = "sim")]
    #[test]
    fn safety_config_reads_from_toml_and_reaches_the_drivers() {
        let text = r#"
            [arm]
            max_speed_percent = 30
            policy = "refuse"
            [base]
            max_linear = 0.25
        "#;
        let safety: SafetyConfig = toml::from_str(text).unwrap();
        assert_eq!(safety.arm.max_speed_percent, 30);
        let (robot, _sim) = Robot::simulated(SimOptions {
            robot: RobotConfig {
                safety,
                ..RobotConfig::default()
            },
            ..SimOptions::default()
        })
        .unwrap();
        assert!(robot.base().set_velocity(0.2, 0.0).is_ok());
        assert_eq!(robot.base().set_velocity(0.5, 0.0).unwrap().linear, 0.25);
        let left = robot.arm("left").unwrap();
        assert!(left.move_joints([0.0, 0.0, 0.5, 0.0, 0.0, 0.0]).is_err());
        assert_eq!(robot.arm_names(), vec!["left", "right"]);
    }

    #[test]
    fn stream_timing_reads_from_toml() {
        let text = r#"
            name = "left"
            transport = { socketcan = "can_left" }
            [driver.stream_timing]
            realtime = 50
        "#;
        let arm: ArmProfile = toml::from_str(text).unwrap();
        let t = arm.driver.stream_timing;
        assert_eq!(t.realtime, Some(50));
        assert_eq!(
            t.spin_margin,
            momastage_can::TickTiming::DEFAULT_SPIN_MARGIN
        );
        let text = r#"
            transport = "simulated"
            [driver.stream_timing]
            realtime = 40
            spin_margin = { secs = 0, nanos = 0 }
        "#;
        let base: BaseProfile = toml::from_str(text).unwrap();
        assert_eq!(base.driver.stream_timing.realtime, Some(40));
        assert_eq!(base.driver.stream_timing.spin_margin, Duration::ZERO);
    }

    #[test]
    fn alarms_name_the_arm_status_joint_limits_and_collisions() {
        use momastage_piper::protocol::{
            ArmErrorBits, ArmStatusFrame, CtrlMode, MotionStatus, MoveMode, TeachStatus,
        };
        let frame = |arm_status, errors| ArmStatusFrame {
            ctrl_mode: CtrlMode::CanCommand,
            arm_status,
            mode_feed: MoveMode::J,
            teach_status: TeachStatus::Off,
            motion_status: MotionStatus::Reached,
            trajectory_point: 0,
            errors,
        };
        let mut s = ArmState::default();
        assert!(Arm::alarms_of(&s).is_empty(), "no status frame yet");
        s.status = Some(frame(ArmStatus::Normal, ArmErrorBits::default()));
        assert!(Arm::alarms_of(&s).is_empty());

        let over = ArmErrorBits::default()
            .with_over_limit(1, true)
            .with_over_limit(6, true)
            .with_comm_error(3, true);
        s.status = Some(frame(ArmStatus::Collision, over));
        s.motors[2].status = s.motors[2].status.with(4, true);
        assert_eq!(
            Arm::alarms_of(&s),
            [
                "arm-collision",
                "joint-1-over-limit",
                "joint-6-over-limit",
                "joint-3-collision"
            ]
        );

        s.motors[2].status = s.motors[2].status.with(4, false);
        s.status = Some(frame(ArmStatus::EmergencyStop, ArmErrorBits::default()));
        assert_eq!(Arm::alarms_of(&s), ["status-emergencystop"]);
        s.status = Some(frame(ArmStatus::Unknown(0x42), ArmErrorBits::default()));
        assert_eq!(Arm::alarms_of(&s), ["status-unknown(66)"]);
    }

    #[cfg(feature = "sim")]
    #[test]
    fn alarms_report_faults_of_the_simulated_arm() {
        use momastage_sim::PiperFault;
        let (robot, sim) = Robot::simulated(SimOptions::default()).unwrap();
        let arm = robot.arm("left").unwrap();
        robot.sleep(Duration::from_millis(30));
        assert!(arm.alarms().is_empty(), "{:?}", arm.alarms());
        sim.left_arm().inject(PiperFault::Collision { joint: 2 });
        robot.sleep(Duration::from_millis(30));
        assert_eq!(arm.alarms(), ["arm-collision", "joint-2-collision"]);
        sim.left_arm().clear_faults();
        sim.left_arm().inject(PiperFault::OverLimit { joint: 4 });
        robot.sleep(Duration::from_millis(30));
        assert_eq!(
            arm.alarms(),
            ["status-targetoverlimit", "joint-4-over-limit"]
        );
    }

    #[test]
    fn home_is_the_retracted_zero_pose() {
        assert_eq!(Arm::HOME, [0.0; 6]);
    }

    #[test]
    fn handles_can_be_shared_across_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<Robot>();
        send_sync::<Arm>();
        send_sync::<Gripper>();
        send_sync::<Base>();
    }

    #[test]
    fn connect_refuses_simulated_transports_and_missing_interfaces() {
        assert!(Robot::connect(&RobotConfig::default()).is_err());
        assert!(Robot::connect(&RobotConfig::cobot_magic_socketcan()).is_err());
    }

    #[cfg(feature = "sim")]
    #[test]
    fn safe_stop_stops_the_base_and_holds_the_arms() {
        let (robot, sim) = Robot::simulated(SimOptions::default()).unwrap();
        let base = robot.base();
        for _ in 0..25 {
            base.set_velocity(0.3, 0.0).unwrap();
            robot.sleep(Duration::from_millis(20));
        }
        let arm = robot.arm("right").unwrap();
        arm.move_joints([1.0, 1.0, -1.0, 0.0, 0.0, 0.0]).unwrap();
        robot.sleep(Duration::from_millis(100));
        robot.safe_stop();
        robot.sleep(Duration::from_millis(300));
        let held = sim.right_arm().truth();
        assert_eq!(held.joints, held.targets);
        assert!(held.joints[0] < 0.9);
        assert_eq!(sim.base().truth().linear, 0.0);
        drop(robot);
        drop(base);
        sim.advance(Duration::from_millis(100));
        assert_eq!(sim.base().truth().target, (0.0, 0.0));
    }
}
