//! The simulated world beside the simulated devices: where each object is,
//! what each simulated gripper physically holds, and seeded outcome noise.
//!
//! The world never reports to the monitor. It acts only through the
//! simulated devices: it puts an object of the right width between a
//! gripper's fingers when the gripper closes on it (so the driver reads a
//! wider, loaded gripper), removes it when the gripper opens, and injects
//! device faults. What the host observes therefore comes through the same
//! channels as on the real robot.
//!
//! Before each step the executor tells the world which node runs and what
//! the node intends ([`SimWorld::begin_step`]); the world uses the intent
//! only to decide what a closing gripper meets, as physics would.
//!
//! An object inside a closed receptacle cannot be grasped: the jaws close
//! on nothing. Objects start inside the receptacle the scene says
//! (`inside`); one taken out is no longer inside, and one put down in a
//! receptacle's reach region (when that differs from the region the
//! receptacle is opened from) goes inside it.

use momastage_runtime::caps;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, PoisonError};

use momastage_sim::{CobotMagic, PiperFault, TracerFault};
use momastage_ssg as ssg;
use serde::{Deserialize, Serialize};

use crate::outcomes::{OutcomeModel, SkillType, Trouble};
use crate::render;
use crate::robot::WorldHooks;
use momastage_core::observe::SceneObserver;
use momastage_scene::{Pose2d, Scene};

pub use crate::render::ObjectLocation;

/// Probabilities of each kind of trouble, per step of that skill type.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", default, deny_unknown_fields)]
pub struct Noise {
    /// A pick closes on nothing.
    pub grasp_miss: f64,
    /// A placed object slips off and falls out of reach.
    pub place_slip: f64,
    /// The base is blocked on a navigation.
    pub nav_blocked: f64,
    /// A manipulation trips the arm's collision protection (FLE).
    pub force_limit: f64,
}

impl Noise {
    /// No noise.
    pub const OFF: Noise = Noise {
        grasp_miss: 0.0,
        place_slip: 0.0,
        nav_blocked: 0.0,
        force_limit: 0.0,
    };
}

/// What kind of skill a step is, for the noise model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StepKind {
    Pick,
    Place,
    Navigate,
    Other,
}

#[derive(Debug, Default)]
struct Step {
    /// gripper -> object the node intends to add.
    adds: BTreeMap<String, String>,
    /// Flags a receptacle skill moves when it succeeds.
    flags: Vec<(String, bool)>,
    miss: bool,
    slip: bool,
    /// The fault the step met on an arm (`left` or `right`), injected by
    /// the world.
    arm_fault: Option<(String, PiperFault)>,
    /// The fault the step met on the base, injected by the world.
    base_fault: Option<TracerFault>,
}

#[derive(Debug)]
struct State {
    objects: BTreeMap<String, ObjectLocation>,
    /// Receptacle flags (a fridge door is open or not).
    flags: BTreeMap<String, bool>,
    /// Objects inside a receptacle, with the receptacle's flag.
    inside: BTreeMap<String, String>,
    step: Step,
    rng: SplitMix64,
    forced: Vec<Forced>,
    step_index: usize,
    /// The outcome model and the task it is applied for, if any.
    outcomes: Option<(Arc<OutcomeModel>, Option<String>)>,
    /// Semantic steps of a known type the outcome model has let succeed
    /// (the progress its stages count).
    succeeded: usize,
}

/// An outcome forced onto a given step, for tests and demos.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Forced {
    /// The pick at this step (0-based) closes on nothing.
    GraspMiss { step: usize },
    /// The arm's collision protection trips at this step.
    ForceLimit { step: usize },
    /// The base is blocked at this step.
    NavBlocked { step: usize },
}

/// The simulated world.
pub struct SimWorld {
    scene: Scene,
    pub(crate) sim: Arc<CobotMagic>,
    noise: Noise,
    state: Mutex<State>,
}

impl std::fmt::Debug for SimWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimWorld")
            .field("scene", &self.scene.name)
            .field("noise", &self.noise)
            .finish_non_exhaustive()
    }
}

impl SimWorld {
    /// A world for `scene` over the simulated devices, with objects where
    /// the scene puts them.
    #[must_use]
    pub fn new(scene: &Scene, sim: Arc<CobotMagic>, noise: Noise, seed: u64) -> SimWorld {
        let objects = scene
            .objects
            .iter()
            .filter_map(|o| {
                o.region
                    .clone()
                    .map(|r| (o.name.clone(), ObjectLocation::Resting(r)))
            })
            .collect();
        SimWorld {
            scene: scene.clone(),
            sim,
            noise,
            state: Mutex::new(State {
                objects,
                flags: scene
                    .receptacles
                    .iter()
                    .map(|r| (r.flag.clone(), r.open))
                    .collect(),
                inside: scene
                    .objects
                    .iter()
                    .filter_map(|o| {
                        let rec = o.inside.as_ref()?;
                        let flag = &scene.receptacles.iter().find(|r| &r.name == rec)?.flag;
                        Some((o.name.clone(), flag.clone()))
                    })
                    .collect(),
                step: Step::default(),
                rng: SplitMix64(seed),
                forced: Vec::new(),
                step_index: 0,
                outcomes: None,
                succeeded: 0,
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Force outcomes at given steps (on top of the noise).
    pub fn force(&self, forced: Vec<Forced>) {
        self.lock().forced = forced;
    }

    /// Decide each semantic step's outcome with `model` too (on top of
    /// the noise), with `task`'s own probabilities where the model has them.
    pub fn set_outcomes(&self, model: Arc<OutcomeModel>, task: Option<String>) {
        self.lock().outcomes = Some((model, task));
    }

    /// Where every object is.
    #[must_use]
    pub fn objects(&self) -> BTreeMap<String, ObjectLocation> {
        self.lock().objects.clone()
    }

    /// Receptacle flags as they truly are.
    #[must_use]
    pub fn flags(&self) -> BTreeMap<String, bool> {
        self.lock().flags.clone()
    }

    /// The base's true pose in the map frame.
    #[must_use]
    pub fn true_pose(&self) -> Pose2d {
        let p = self.sim.base().true_pose();
        Pose2d {
            x: p.x,
            y: p.y,
            theta: p.theta,
        }
    }

    /// The simulated cameras: `head` (top-down over the whole scene) and
    /// `<gripper>-wrist` for each gripper of the embodiment.
    #[must_use]
    pub fn camera_names(&self) -> Vec<String> {
        std::iter::once("head".to_owned())
            .chain(
                self.scene
                    .embodiment
                    .grippers
                    .iter()
                    .map(|g| format!("{g}-wrist")),
            )
            .collect()
    }

    /// A frame of `camera` rendered from the world as it is now (see
    /// [`render`]); the same state gives the same bytes.
    ///
    /// # Errors
    /// An unknown camera, naming the cameras there are; a scene the
    /// renderer cannot draw.
    pub fn render(&self, camera: &str) -> crate::Result<caps::Image> {
        let canvas = if camera == "head" {
            let (objects, flags) = {
                let st = self.lock();
                (st.objects.clone(), st.flags.clone())
            };
            render::head(&render::WorldView {
                scene: &self.scene,
                objects: &objects,
                flags: &flags,
                robot: self.true_pose(),
            })?
        } else if let Some(g) = camera
            .strip_suffix("-wrist")
            .filter(|g| self.scene.embodiment.grippers.iter().any(|x| x == g))
        {
            let held =
                self.lock().objects.iter().find_map(|(o, l)| {
                    (*l == ObjectLocation::Held(g.to_owned())).then(|| o.clone())
                });
            let stroke = self.scene.embodiment.gripper_stroke.unwrap_or(0.07);
            let width = self.arm_handle(g).truth().gripper_width;
            render::wrist(
                held.map(|o| render::object_colour(&self.scene, &o)),
                width / stroke,
            )
        } else {
            return Err(crate::Error::Render(format!(
                "no camera named {camera:?}; the simulated cameras are {}",
                self.camera_names().join(", ")
            )));
        };
        render::image(camera, &canvas)
    }

    /// Every camera's frame, in [`SimWorld::camera_names`] order: the
    /// images a semantic scene check can be given.
    ///
    /// # Errors
    /// As [`SimWorld::render`].
    pub fn frames(&self) -> crate::Result<Vec<caps::Image>> {
        self.camera_names().iter().map(|c| self.render(c)).collect()
    }

    /// The region the base truly stands in.
    #[must_use]
    pub fn true_region(&self) -> Option<String> {
        let p = self.sim.base().true_pose();
        self.scene.region_at(p.x, p.y).map(|r| r.name.clone())
    }

    /// The world's ground truth as an observation, JSON: what a scene
    /// camera with perfect recognition would report. Used only for
    /// semantic scene checks, never by the ego-state monitor.
    ///
    /// The shape is the one scene-check adapters read:
    /// `{"robot": {"region": …}, "grippers": {"left": "cup" | null},
    /// "objects": {"bowl": "pantry"}, "flags": {"fridge-open": true},
    /// "lost": ["plate"]}` — `lost` lists objects out of reach.
    #[must_use]
    pub fn observation_json(&self) -> String {
        let st = self.lock();
        let mut grippers = serde_json::Map::new();
        for g in &self.scene.embodiment.grippers {
            let held = st
                .objects
                .iter()
                .find_map(|(o, l)| (*l == ObjectLocation::Held(g.clone())).then(|| o.clone()));
            grippers.insert(g.clone(), held.map_or(serde_json::Value::Null, Into::into));
        }
        let mut objects = serde_json::Map::new();
        let mut lost = Vec::new();
        for (o, l) in &st.objects {
            match l {
                ObjectLocation::Resting(r) => {
                    objects.insert(o.clone(), r.clone().into());
                }
                ObjectLocation::Lost => lost.push(o.clone()),
                ObjectLocation::Held(_) => {}
            }
        }
        let flags: serde_json::Map<String, serde_json::Value> = st
            .flags
            .iter()
            .map(|(f, v)| (f.clone(), (*v).into()))
            .collect();
        drop(st);
        serde_json::json!({
            "robot": { "region": self.true_region() },
            "grippers": grippers,
            "objects": objects,
            "flags": flags,
            "lost": lost,
        })
        .to_string()
    }

    /// The next step is `node` with `args`: roll its noise, remember what it
    /// intends to grasp, inject faults it will meet.
    pub fn begin_step(&self, node: &ssg::SkillNode, args: &[ssg::Argument]) {
        let kind = classify(node);
        let mut st = self.lock();
        let index = st.step_index;
        st.step_index += 1;
        let forced = |f: &Forced| match f {
            Forced::GraspMiss { step }
            | Forced::ForceLimit { step }
            | Forced::NavBlocked { step } => *step == index,
        };
        let forced_now: Vec<Forced> = st.forced.iter().filter(|f| forced(f)).cloned().collect();
        let mut step = Step::default();
        for g in &node.delta.grippers {
            if let ssg::GripperChange::Add(t) = &g.change
                && let Some(o) = resolve(t, args)
            {
                step.adds.insert(g.gripper.to_string(), o);
            }
        }
        step.flags = node
            .delta
            .flags
            .iter()
            .map(|f| (f.flag.to_string(), f.value))
            .collect();
        let roll = |st: &mut State, p: f64| p > 0.0 && st.rng.next_f64() < p;
        step.miss = kind == StepKind::Pick
            && (roll(&mut st, self.noise.grasp_miss)
                || forced_now
                    .iter()
                    .any(|f| matches!(f, Forced::GraspMiss { .. })));
        step.slip = kind == StepKind::Place && roll(&mut st, self.noise.place_slip);
        let force = matches!(kind, StepKind::Pick | StepKind::Place)
            && (roll(&mut st, self.noise.force_limit)
                || forced_now
                    .iter()
                    .any(|f| matches!(f, Forced::ForceLimit { .. })));
        let blocked = kind == StepKind::Navigate
            && (roll(&mut st, self.noise.nav_blocked)
                || forced_now
                    .iter()
                    .any(|f| matches!(f, Forced::NavBlocked { .. })));
        let trouble = roll_outcome(&mut st, node);
        step.miss |= trouble == Trouble::Miss;
        let force = force || trouble == Trouble::ForceLimit;
        let blocked = blocked || trouble == Trouble::Blocked;
        if trouble == Trouble::Stuck && !force {
            let arm = first_gripper(node);
            let fault = PiperFault::OverLimit { joint: 2 };
            self.arm_handle(&arm).inject(fault);
            step.arm_fault = Some((arm, fault));
        }
        if force {
            // The arm the step uses: an opener changes no gripper, so it is
            // the one its precondition names.
            let arm = first_gripper(node);
            let fault = PiperFault::Collision { joint: 2 };
            self.arm_handle(&arm).inject(fault);
            step.arm_fault = Some((arm, fault));
        }
        if blocked {
            self.sim.base().inject(TracerFault::EmergencyStop);
            step.base_fault = Some(TracerFault::EmergencyStop);
        }
        st.step = step;
    }

    /// The step ended: clear the faults the world injected for it (and no
    /// others: a fault a test put on a device stays); a receptacle door the
    /// step opened or closed successfully has moved.
    pub fn end_step(&self, succeeded: bool) {
        let mut st = self.lock();
        let step = std::mem::take(&mut st.step);
        if let Some((arm, fault)) = &step.arm_fault {
            self.arm_handle(arm).clear(*fault);
        }
        if let Some(fault) = step.base_fault {
            self.sim.base().clear(fault);
        }
        if succeeded {
            for (f, v) in step.flags {
                st.flags.insert(f, v);
            }
        }
    }

    fn arm_handle(&self, gripper: &str) -> &momastage_sim::SimPiperHandle {
        if gripper == "right" {
            self.sim.right_arm()
        } else {
            self.sim.left_arm()
        }
    }

    /// The flag of the receptacle whose inside `region` is, for an object
    /// put down there (not when it slipped and fell).
    fn receptacle_reached_in(&self, region: Option<&str>, slipped: bool) -> Option<String> {
        let region = region.filter(|_| !slipped)?;
        self.scene
            .receptacles
            .iter()
            .find(|r| r.reach_region() == region && r.reach_region() != r.region)
            .map(|r| r.flag.clone())
    }

    fn width_of(&self, object: &str) -> f64 {
        self.scene
            .objects
            .iter()
            .find(|o| o.name == object)
            .and_then(|o| o.width)
            .unwrap_or(0.04)
    }
}

impl SceneObserver for SimWorld {
    fn begin_step(&self, node: &ssg::SkillNode, args: &[ssg::Argument]) {
        SimWorld::begin_step(self, node, args);
    }

    fn end_step(&self, succeeded: bool) {
        SimWorld::end_step(self, succeeded);
    }

    fn observation(&self) -> Option<String> {
        Some(self.observation_json())
    }

    fn frames(&self) -> Vec<caps::Image> {
        // A frame that cannot be rendered leaves the check to the
        // structured observation.
        SimWorld::frames(self).unwrap_or_default()
    }
}

impl WorldHooks for SimWorld {
    fn cameras(&self) -> Vec<String> {
        self.camera_names()
    }

    fn capture(&self, camera: &str) -> Option<Result<caps::Image, String>> {
        if !self.camera_names().iter().any(|c| c == camera) {
            return None;
        }
        Some(self.render(camera).map_err(|e| format!("{e:#}")))
    }

    fn gripper_commanded(&self, gripper: &str, width: f64) {
        let region = self.true_region();
        let mut st = self.lock();
        let held = st
            .objects
            .iter()
            .find_map(|(o, l)| (*l == ObjectLocation::Held(gripper.to_owned())).then(|| o.clone()));
        match held {
            Some(o) => {
                // Opening wider than the object releases it.
                if width > self.width_of(&o) + 1e-3 {
                    let location = match (&region, st.step.slip) {
                        (Some(r), false) => ObjectLocation::Resting(r.clone()),
                        _ => ObjectLocation::Lost,
                    };
                    match self.receptacle_reached_in(region.as_deref(), st.step.slip) {
                        Some(flag) => st.inside.insert(o.clone(), flag),
                        None => st.inside.remove(&o),
                    };
                    st.objects.insert(o, location);
                    drop(st);
                    self.arm_handle(gripper).clear_object();
                }
            }
            None => {
                // Closing: the intended object is there only if it rests in
                // the region the robot truly stands in, is not shut inside a
                // closed receptacle, and the grasp does not miss.
                let Some(target) = st.step.adds.get(gripper).cloned() else {
                    return;
                };
                let w = self.width_of(&target);
                let here = matches!(
                    (&st.objects.get(&target), &region),
                    (Some(ObjectLocation::Resting(r)), Some(now)) if r == now
                );
                let shut = st
                    .inside
                    .get(&target)
                    .is_some_and(|f| !st.flags.get(f).copied().unwrap_or(false));
                if width < w && here && !shut && !st.step.miss {
                    st.inside.remove(&target);
                    st.objects
                        .insert(target, ObjectLocation::Held(gripper.to_owned()));
                    drop(st);
                    self.arm_handle(gripper).set_object_between_fingers(w);
                }
            }
        }
    }
}

/// The outcome model's trouble for `node`, drawn from the world's
/// generator: two draws per semantic step of a known type, none otherwise
/// (and none without a model, so the noise's draws stay where they were).
fn roll_outcome(st: &mut State, node: &ssg::SkillNode) -> Trouble {
    let Some((model, task)) = st.outcomes.clone() else {
        return Trouble::None;
    };
    let Some(kind) = SkillType::of(node) else {
        return Trouble::None;
    };
    let fail = st.rng.next_f64();
    let how = st.rng.next_f64();
    let trouble = model.roll(task.as_deref(), kind, st.succeeded, fail, how);
    if trouble == Trouble::None {
        st.succeeded += 1;
    }
    trouble
}

/// The gripper (and so the arm) a manipulation node uses: the one its
/// delta changes, else the one its precondition names (a receptacle's
/// opener needs a free gripper and changes none).
fn first_gripper(node: &ssg::SkillNode) -> String {
    node.delta
        .grippers
        .first()
        .map(|g| g.gripper.to_string())
        .or_else(|| {
            node.precondition
                .grippers
                .first()
                .map(|g| g.gripper.to_string())
        })
        .unwrap_or_default()
}

fn resolve(t: &ssg::Term, args: &[ssg::Argument]) -> Option<String> {
    match t {
        ssg::Term::Named(n) => Some(n.clone()),
        ssg::Term::Param(p) => args.iter().find(|a| a.name == *p).map(|a| a.value.clone()),
    }
}

fn classify(node: &ssg::SkillNode) -> StepKind {
    let adds = node
        .delta
        .grippers
        .iter()
        .any(|g| matches!(g.change, ssg::GripperChange::Add(_)));
    let subs = node
        .delta
        .grippers
        .iter()
        .any(|g| matches!(g.change, ssg::GripperChange::Sub(_)));
    if node.kind != ssg::SkillKind::Semantic {
        return StepKind::Other;
    }
    if adds {
        StepKind::Pick
    } else if subs {
        StepKind::Place
    } else if node.delta.region.is_some() {
        StepKind::Navigate
    } else {
        StepKind::Other
    }
}

/// A small, fast, seedable generator: the same seed gives the same run.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn splitmix_is_deterministic_and_uniformish() {
        let mut a = SplitMix64(7);
        let mut b = SplitMix64(7);
        let xs: Vec<f64> = (0..1000).map(|_| a.next_f64()).collect();
        let ys: Vec<f64> = (0..1000).map(|_| b.next_f64()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.05, "{mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }
}
