//! Stand-ins for what the executor talks to — the skill components, the
//! robot, the planner, the plugin watcher, the event sink — with scripted
//! behaviour, and a one-arm scene with two regions and a cup.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use momastage_runtime::caps::{
    ActionChunk, ArmState, GripperReading, Image, Observation, OdometryReading, Pose, Pose2d,
};
use momastage_runtime::caps::{CallControl, CapabilityError, Robot};
use momastage_runtime::reload::{ReloadEvent, Update};
use momastage_runtime::skills::{FailureKind, StepOutcome};
use momastage_scene::Scene;
use momastage_ssg as ssg;

use crate::executor::{AskError, Event, EventSink, Reloads, Replanner, Skills, Unrecorded};

const SCENE: &str = r#"
name = "test-table"

[embodiment]
name = "one-arm"
grippers = ["left"]
arms = ["left"]
start-region = "table"

[[regions]]
name = "table"
area = { min = [0.0, 0.0], max = [1.0, 1.0] }
goal = { x = 0.5, y = 0.5 }

[[regions]]
name = "counter"
area = { min = [2.0, 0.0], max = [3.0, 1.0] }
goal = { x = 2.5, y = 0.5 }

[[objects]]
name = "cup"
region = "table"
width = 0.05
"#;

pub(crate) const PICK: &str = "left-arm-pick-cup";
pub(crate) const PLACE: &str = "left-arm-place-cup";
pub(crate) const TO_COUNTER: &str = "navigate-from-table-to-counter";
pub(crate) const TO_TABLE: &str = "navigate-from-counter-to-table";
pub(crate) const OPEN: &str = "left-arm-open-gripper";

pub(crate) fn scene() -> Scene {
    Scene::parse(SCENE, "test").unwrap()
}

pub(crate) const LIGHTS: &str = "turn-on-lights";

/// The scene with a `lights-on` flag, for a skill that changes the scene
/// beyond what proprioception sees.
pub(crate) fn scene_with_lights() -> Scene {
    Scene::parse(&format!("flags = [\"lights-on\"]\n{SCENE}"), "test").unwrap()
}

/// [`nodes`] and a skill that turns the lights on.
pub(crate) fn nodes_with_lights() -> Vec<ssg::SkillNode> {
    let mut n = nodes();
    n.push(node(
        LIGHTS,
        ssg::SkillKind::Semantic,
        "true",
        "SET(lights-on)",
    ));
    n
}

pub(crate) fn node(id: &str, kind: ssg::SkillKind, pre: &str, delta: &str) -> ssg::SkillNode {
    ssg::SkillNode::new(ssg::SkillId::new(id).unwrap(), kind, id.replace('-', " "))
        .with_precondition(pre.parse().unwrap())
        .with_delta(delta.parse().unwrap())
}

/// Pick and place the cup, drive between the regions, reopen the gripper
/// (an action skill).
pub(crate) fn nodes() -> Vec<ssg::SkillNode> {
    use ssg::SkillKind::{Action, Semantic};
    vec![
        node(PICK, Semantic, "free(left), here(cup)", "ADD(left, cup)"),
        node(PLACE, Semantic, "holding(left, cup)", "SUB(left, cup)"),
        node(TO_COUNTER, Semantic, "at(table)", "MOVE(table -> counter)"),
        node(TO_TABLE, Semantic, "at(counter)", "MOVE(counter -> table)"),
        node(OPEN, Action, "true", "CLEAR(left)"),
    ]
}

pub(crate) fn graph_of(scene: &Scene, nodes: Vec<ssg::SkillNode>) -> Arc<ssg::SkillGraph> {
    Arc::new(scene.graph_builder(nodes).unwrap().build().unwrap())
}

pub(crate) fn graph(scene: &Scene) -> Arc<ssg::SkillGraph> {
    graph_of(scene, nodes())
}

pub(crate) fn steps(names: &[&str]) -> Vec<ssg::PlanStep> {
    names
        .iter()
        .map(|n| ssg::PlanStep::new(ssg::SkillId::new(*n).unwrap()))
        .collect()
}

/// The cup on the counter, the gripper free.
pub(crate) fn goals() -> Vec<ssg::Goal> {
    vec![
        ssg::Goal::ObjectAt(ssg::Placement {
            object: ssg::ObjectId::new("cup").unwrap(),
            region: ssg::RegionId::new("counter").unwrap(),
        }),
        ssg::Goal::AllGrippersFree,
    ]
}

/// What proprioception reads: the base position, and each gripper's width
/// and effort (a gripper left out gives no reading).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Readings {
    pub pose: (f64, f64),
    pub grippers: Vec<(String, f64, f64)>,
}

/// The base at the goal pose of `region` (or at a point in no region for
/// `"nowhere"`), the left gripper loaded or empty.
pub(crate) fn reads(region: &str, loaded: bool) -> Readings {
    let pose = match region {
        "table" => (0.5, 0.5),
        "counter" => (2.5, 0.5),
        _ => (10.0, 10.0),
    };
    let (width, effort) = if loaded { (0.05, 1.0) } else { (0.0, 0.0) };
    Readings {
        pose,
        grippers: vec![("left".to_owned(), width, effort)],
    }
}

/// A robot whose readings are whatever the last scripted step left.
#[derive(Debug)]
pub(crate) struct FakeRobot {
    readings: Mutex<Readings>,
}

impl FakeRobot {
    pub(crate) fn new(readings: Readings) -> FakeRobot {
        FakeRobot {
            readings: Mutex::new(readings),
        }
    }

    fn set(&self, readings: Readings) {
        *self.readings.lock().unwrap() = readings;
    }
}

fn unavailable<T>() -> Result<T, CapabilityError> {
    Err(CapabilityError::Unavailable("a fake robot".to_owned()))
}

impl Robot for FakeRobot {
    fn arms(&self) -> Vec<String> {
        vec!["left".to_owned()]
    }
    fn move_joints(&self, _: &str, _: &[f64], _: f64) -> Result<(), CapabilityError> {
        unavailable()
    }
    fn move_pose(&self, _: &str, _: Pose, _: f64) -> Result<(), CapabilityError> {
        unavailable()
    }
    fn move_home(&self, _: &str, _: f64) -> Result<(), CapabilityError> {
        unavailable()
    }
    fn arm_wait(&self, _: &str, _: Duration, _: &CallControl) -> Result<ArmState, CapabilityError> {
        unavailable()
    }
    fn arm_halt(&self, _: &str) -> Result<(), CapabilityError> {
        Ok(())
    }
    fn arm_state(&self, _: &str) -> Result<ArmState, CapabilityError> {
        unavailable()
    }
    fn grippers(&self) -> Vec<String> {
        vec!["left".to_owned()]
    }
    fn gripper_command(&self, _: &str, _: f64, _: f64) -> Result<(), CapabilityError> {
        unavailable()
    }
    fn gripper_wait(
        &self,
        _: &str,
        _: Duration,
        _: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        unavailable()
    }
    fn gripper_state(&self, name: &str) -> Result<GripperReading, CapabilityError> {
        let r = self.readings.lock().unwrap();
        let Some(&(_, width, effort)) = r.grippers.iter().find(|g| g.0 == name) else {
            return unavailable();
        };
        Ok(GripperReading {
            width,
            effort,
            moving: false,
            max_width: 0.07,
        })
    }
    fn base_set_velocity(&self, _: f64, _: f64) -> Result<(), CapabilityError> {
        unavailable()
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        Ok(())
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        let (x, y) = self.readings.lock().unwrap().pose;
        Ok(OdometryReading {
            pose: Pose2d { x, y, theta: 0.0 },
            linear: 0.0,
            angular: 0.0,
        })
    }
    fn region_goal(&self, _: &str) -> Result<Pose2d, CapabilityError> {
        unavailable()
    }
    fn cameras(&self) -> Vec<String> {
        Vec::new()
    }
    fn capture(&self, _: &str) -> Result<Image, CapabilityError> {
        unavailable()
    }
    fn run_policy(&self, _: &str, _: Observation) -> Result<ActionChunk, CapabilityError> {
        unavailable()
    }
    fn now(&self) -> Duration {
        Duration::ZERO
    }
    fn sleep(&self, _: Duration, _: &CallControl) -> Result<(), CapabilityError> {
        Ok(())
    }
    fn make_safe(&self) -> momastage_runtime::caps::SafeStop {
        momastage_runtime::caps::SafeStop::default()
    }
}

/// One scripted step: the node the executor must run, what the skill
/// reports, what the robot reads afterwards, and whether the run is
/// cancelled while it runs.
#[derive(Debug, Clone)]
pub(crate) struct Scripted {
    pub node: &'static str,
    pub outcome: StepOutcome,
    pub after: Readings,
    pub cancel: bool,
}

/// A step of `node` that succeeds and leaves the robot reading `after`.
pub(crate) fn ok(node: &'static str, after: Readings) -> Scripted {
    Scripted {
        node,
        outcome: StepOutcome {
            failure: None,
            message: format!("{node} done"),
            observed: Vec::new(),
            logs: Vec::new(),
            calls: Vec::new(),
            duration_ms: 0,
            unsafe_after: None,
        },
        after,
        cancel: false,
    }
}

/// A step of `node` that fails with `kind`.
pub(crate) fn failed(
    node: &'static str,
    kind: FailureKind,
    message: &str,
    after: Readings,
) -> Scripted {
    Scripted {
        outcome: StepOutcome::failed(kind, message.to_owned()),
        ..ok(node, after)
    }
}

/// Skills that play a script, one entry per executed step, and set the
/// fake robot's readings as each step leaves them.
#[derive(Debug)]
pub(crate) struct FakeSkills<'r> {
    robot: &'r FakeRobot,
    script: VecDeque<Scripted>,
    cancelled: bool,
    /// Refuse reloaded sets with this reason.
    pub refuse_reloads: Option<String>,
    /// The reloaded sets taken, by their changed files.
    pub applied: Vec<Vec<std::path::PathBuf>>,
}

impl<'r> FakeSkills<'r> {
    pub(crate) fn new(robot: &'r FakeRobot, script: Vec<Scripted>) -> FakeSkills<'r> {
        FakeSkills {
            robot,
            script: script.into(),
            cancelled: false,
            refuse_reloads: None,
            applied: Vec::new(),
        }
    }

    /// Steps scripted but never run.
    pub(crate) fn left_over(&self) -> Vec<&'static str> {
        self.script.iter().map(|s| s.node).collect()
    }
}

impl Skills for FakeSkills<'_> {
    fn execute(&mut self, node: &ssg::SkillNode, _args: &[ssg::Argument]) -> StepOutcome {
        let Some(step) = self.script.pop_front() else {
            panic!("{} ran, but the script has no more steps", node.id);
        };
        assert_eq!(
            node.id.as_str(),
            step.node,
            "the step run is not the one scripted"
        );
        self.robot.set(step.after);
        self.cancelled |= step.cancel;
        step.outcome
    }

    fn plugin_of(&self, _node: &str) -> Option<&str> {
        Some("fake-skills")
    }

    fn cancelled(&self) -> bool {
        self.cancelled
    }

    fn apply(&mut self, update: &Update) -> Result<(), String> {
        if let Some(reason) = &self.refuse_reloads {
            return Err(reason.clone());
        }
        self.applied.push(update.changed.clone());
        Ok(())
    }
}

/// A planner with scripted replies, recording what it was asked.
#[derive(Debug, Default)]
pub(crate) struct FakeReplanner {
    pub plans: VecDeque<Result<Vec<ssg::PlanStep>, String>>,
    pub checks: VecDeque<Result<(bool, String), String>>,
    /// Every replan asked for: from which state, after which node.
    pub asked: Vec<(ssg::RobotState, Option<String>)>,
    /// Every node a scene check was asked about.
    pub checked: Vec<String>,
    /// How many graphs reloads handed over.
    pub graphs: usize,
}

impl FakeReplanner {
    pub(crate) fn with_checks(checks: Vec<Result<(bool, String), String>>) -> FakeReplanner {
        FakeReplanner {
            checks: checks.into(),
            ..FakeReplanner::default()
        }
    }

    pub(crate) fn then_plan(mut self, reply: Result<Vec<ssg::PlanStep>, String>) -> Self {
        self.plans.push_back(reply);
        self
    }
}

impl Replanner for FakeReplanner {
    fn replan(
        &mut self,
        state: &ssg::RobotState,
        _goals: &[ssg::Goal],
        after: Option<&ssg::SkillId>,
    ) -> Result<Vec<ssg::PlanStep>, AskError> {
        self.asked
            .push((state.clone(), after.map(ToString::to_string)));
        self.plans
            .pop_front()
            .unwrap_or_else(|| panic!("an unscripted replan from {state:?}"))
            .map_err(AskError::Failed)
    }

    fn set_graph(&mut self, _graph: Arc<ssg::SkillGraph>) {
        self.graphs += 1;
    }

    fn check(
        &mut self,
        node: &ssg::SkillNode,
        _expected: &ssg::RobotState,
    ) -> Result<(bool, String), AskError> {
        self.checked.push(node.id.to_string());
        self.checks
            .pop_front()
            .unwrap_or_else(|| panic!("an unscripted scene check of {}", node.id))
            .map_err(AskError::Failed)
    }
}

/// Reload outcomes in the order the executor polls: `None` ends one
/// between-steps poll ("nothing waiting").
#[derive(Debug, Default)]
pub(crate) struct FakeReloads(pub VecDeque<Option<ReloadEvent>>);

impl Reloads for FakeReloads {
    fn poll(&mut self) -> Option<ReloadEvent> {
        self.0.pop_front().flatten()
    }
}

/// A reload of the plugin file `file` serving `graph`'s nodes.
pub(crate) fn update(file: &str, graph: Arc<ssg::SkillGraph>) -> ReloadEvent {
    ReloadEvent::Updated(Box::new(Update {
        plugins: Vec::new(),
        graph,
        changed: vec![file.into()],
        removed: Vec::new(),
        added_nodes: Vec::new(),
        removed_nodes: Vec::new(),
        adapters: Vec::new(),
        since: None,
    }))
}

/// Every event of a run, in order.
#[derive(Debug, Default)]
pub(crate) struct Events(pub Vec<Event>);

impl EventSink for Events {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        self.0.push(event.clone());
        Ok(())
    }
}

/// A run log that takes the first `n` events, then fails every write (a
/// full disk); it keeps every event it was given.
#[derive(Debug, Default)]
pub(crate) struct FailingLog {
    pub(crate) events: Events,
    pub(crate) takes: usize,
}

impl EventSink for FailingLog {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        self.events.0.push(event.clone());
        if self.events.0.len() > self.takes {
            return Err(Unrecorded("disk full".to_owned()));
        }
        Ok(())
    }
}

impl Events {
    /// Each event in one line, with what tells events of its kind apart.
    pub(crate) fn digest(&self) -> Vec<String> {
        self.0.iter().map(digest).collect()
    }

    pub(crate) fn replanned(&self) -> Vec<(usize, Vec<String>, Vec<String>)> {
        self.0
            .iter()
            .filter_map(|e| match e {
                Event::Replanned {
                    index,
                    prefix,
                    plan,
                } => Some((*index, prefix.clone(), plan.clone())),
                _ => None,
            })
            .collect()
    }
}

fn kind(failure: Option<FailureKind>) -> &'static str {
    failure.map_or("ok", FailureKind::as_str)
}

fn digest(e: &Event) -> String {
    match e {
        Event::StepStarted {
            index,
            position,
            total,
            node,
            ..
        } => format!("start {index} {node} {position}/{total}"),
        Event::StepFinished {
            index,
            node,
            outcome,
            mismatches,
            ..
        } => format!(
            "finish {index} {node} {} {mismatches:?}",
            kind(outcome.failure)
        ),
        Event::SemanticCheck { index, holds, .. } => format!("check {index} holds={holds}"),
        Event::Unconfirmed { index, node, .. } => format!("unconfirmed {index} {node}"),
        Event::Deviation {
            index,
            node,
            failure,
            ..
        } => format!("deviation {index} {node} {}", kind(*failure)),
        Event::Retry { index, .. } => format!("retry {index}"),
        Event::Replanned {
            index,
            prefix,
            plan,
        } => format!(
            "replanned {index} [{}] [{}]",
            prefix.join(", "),
            plan.join(", ")
        ),
        Event::Reloaded { index, files, .. } => format!("reloaded {index} {files:?}"),
        Event::AdapterReloaded { index, plugin, .. } => format!("adapter {index} {plugin}"),
        Event::ReloadRejected { index, reason, .. } => format!("reload-rejected {index} {reason}"),
        Event::Telemetry(t) => {
            let failed: Vec<String> = t
                .arms
                .iter()
                .filter(|a| a.reading.ok().is_none())
                .map(|a| format!("arm {}", a.arm))
                .chain(
                    t.grippers
                        .iter()
                        .filter(|g| g.reading.ok().is_none())
                        .map(|g| format!("gripper {}", g.gripper)),
                )
                .chain(t.base.ok().is_none().then(|| "base".to_owned()))
                .collect();
            format!(
                "telemetry {} {:?} failed [{}]",
                t.index,
                t.point,
                failed.join(", ")
            )
        }
        Event::Frame(f) => format!("frame {} {}", f.index, f.camera),
        Event::Finished { end } => format!("finished {}", end.status()),
    }
}
