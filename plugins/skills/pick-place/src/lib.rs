//! Semantic pick and place skills, and the regrasp recovery action.
//!
//! # Nodes
//!
//! The scene's settings for this plugin (`[plugins.pick-place]`) choose the
//! configuration:
//!
//! | setting | values | default |
//! | --- | --- | --- |
//! | `mode` | `per-object`, `agnostic`, `none` | `per-object` |
//! | `<gripper>-objects` | comma-separated objects that gripper's policies serve (per-object mode) | every object |
//! | `grasp-effort` | gripping force asked for, N | 2.0 |
//! | `receptacle-picks` | `shared` or `per-receptacle` (agnostic mode, see below) | `shared` |
//!
//! With several grippers node ids start with `<gripper>-arm-`; with one
//! they carry no arm prefix.
//!
//! | node | kind | precondition | delta |
//! | --- | --- | --- | --- |
//! | `<g>-arm-pick-<o>` | semantic | `free(g), here(o)` (+ `set(f)` when `o` is inside a receptacle with flag `f`) | `ADD(g, o)` |
//! | `<g>-arm-place-<o>` | semantic | `holding(g, o)` | `SUB(g, o)` |
//! | `<g>-arm-pick` (`object`) | semantic | `free(g), here($object), set(receptacle-of($object))` | `ADD(g, $object)` |
//! | `<g>-arm-place` (`object`) | semantic | `holding(g, $object), set(receptacle-here())` | `SUB(g, $object)` |
//! | `<g>-arm-regrasp` (`object`) | action | `free(g), here($object)` (+ `set(receptacle-of($object))` in agnostic mode) | `ADD(g, $object)` |
//!
//! ## Receptacles in agnostic mode
//!
//! One `pick` serves every object, so it cannot name `fridge-open`; it
//! requires *the receptacle its object is in* to be open
//! (`set(receptacle-of($object))`, contract 0.2.0), and `place` the
//! receptacle it puts the object into (`set(receptacle-here())`). The host
//! resolves both through the scene's receptacles when it verifies a plan:
//! an object rests in a receptacle when its current place is the
//! receptacle's reach region; outside every receptacle they demand
//! nothing.
//!
//! The older alternative stays available: with
//! `receptacle-picks = "per-receptacle"` the requirement is carried by the
//! region instead: for each receptacle of the scene (the
//! `receptacle.<name> = "<region> <reach-region> <flag>"` settings) there
//! is a pick and a regrasp that reach inside it, and the shared ones keep
//! out of every receptacle's reach region:
//!
//! | node | kind | precondition | delta |
//! | --- | --- | --- | --- |
//! | `<g>-arm-pick` (`object`) | semantic | `in(r1 \| r2 …), free(g), here($object)` (every region that is no reach region) | `ADD(g, $object)` |
//! | `<g>-arm-pick-from-<rec>` (`object`) | semantic | `at(reach), free(g), set(flag), here($object)` | `ADD(g, $object)` |
//! | `<g>-arm-regrasp` / `<g>-arm-regrasp-from-<rec>` | action | as the picks | `ADD(g, $object)` |
//!
//! This costs one semantic node per receptacle; with `shared` (the
//! default) the one agnostic pick carries the receptacle requirement.
//!
//! A place puts the object down in the region the robot stands in.
//!
//! # Execution
//!
//! Only arm and gripper capabilities (the arm shares its gripper's name):
//!
//! - **pick**: open the gripper, move to the pre-grasp pose, approach,
//!   close with the grasp effort, confirm the grasp, lift, confirm again.
//!   A grasp is confirmed when the jaws stopped near the object's width
//!   from the scene (within [`WIDTH_TOLERANCE`]) with at least
//!   [`MIN_GRIP_EFFORT`] of force. Jaws that closed on nothing, or on
//!   something of the wrong width, are `grasp-missed`: the gripper is
//!   opened again and the arm backs off to the pre-grasp pose, so the
//!   gripper ends free. An object lost while lifting is `grasp-missed` too.
//! - **place**: confirm something is in hand (else `grasp-missed`), move
//!   to the place pose, open, confirm the jaws opened (else `blocked`),
//!   retract to home.
//! - **regrasp**: a pick from where the arm is (after a missed or loose
//!   grasp): open, approach, close, confirm, lift.
//!
//! Capability errors keep their kind (`timeout`, `force-limit`, `blocked`
//! for refused motions, …). The arm is told to hold its position on every
//! way out.

use momastage_sdk::prelude::*;
use momastage_sdk::types::{ObjectInfo, SkillNode};

/// Jaws closer than this hold nothing, metres.
const EMPTY_WIDTH: f64 = 0.004;
/// How far the jaws may stop from the object's width, metres.
pub const WIDTH_TOLERANCE: f64 = 0.012;
/// Less gripping force than this is no grasp, N.
pub const MIN_GRIP_EFFORT: f64 = 0.3;
/// Gripping force asked for by default, N.
const DEFAULT_EFFORT: f64 = 2.0;
/// Fraction of the maximum joint speed used.
const SPEED: f64 = 0.5;
/// Longest wait for one arm motion, ms.
const MOTION_MS: u32 = 8_000;
/// Longest wait for the jaws, ms.
const JAW_MS: u32 = 4_000;

/// Joint targets (radians, base to wrist) of the manipulation phases.
mod poses {
    /// Hovering above the work surface, gripper pointing down.
    pub const PRE_GRASP: [f64; 6] = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0];
    /// Jaws around the object on the surface.
    pub const GRASP: [f64; 6] = [0.0, 1.25, -0.75, 0.0, 0.55, 0.0];
    /// Object lifted clear of the surface.
    pub const LIFT: [f64; 6] = [0.0, 1.0, -1.0, 0.0, 0.75, 0.0];
    /// Object resting on the surface, ready to let go.
    pub const PLACE: [f64; 6] = [0.0, 1.2, -0.8, 0.0, 0.6, 0.0];
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Action {
    Pick,
    Place,
    Regrasp,
}

/// What one node id means.
#[derive(Debug, Clone)]
struct Served {
    id: String,
    gripper: String,
    action: Action,
    /// The object of a per-object node; `None` for nodes with a parameter.
    object: Option<String>,
}

/// A receptacle as the scene settings describe it.
#[derive(Debug, Clone)]
struct Receptacle {
    name: String,
    reach: String,
    flag: String,
}

/// The `receptacle.<name>` settings.
fn receptacles(scene: &SceneContext) -> Result<Vec<Receptacle>, String> {
    let mut out = Vec::new();
    for s in &scene.settings {
        let Some(name) = s.key.strip_prefix("receptacle.") else {
            continue;
        };
        let parts: Vec<&str> = s.value.split_whitespace().collect();
        let [_, reach, flag] = parts[..] else {
            return Err(format!(
                "{}: {:?} is not \"<region> <reach-region> <flag>\"",
                s.key, s.value
            ));
        };
        if !scene.regions.iter().any(|r| r.name == reach) {
            return Err(format!("{}: {reach} is not a region of the scene", s.key));
        }
        out.push(Receptacle {
            name: name.to_owned(),
            reach: reach.to_owned(),
            flag: flag.to_owned(),
        });
    }
    Ok(out)
}

/// Where an object-agnostic pick (or regrasp) may reach.
#[derive(Debug, Clone)]
enum Scope {
    /// Any region.
    Anywhere,
    /// Only these regions (none of them inside a receptacle).
    OneOf(Vec<String>),
    /// Inside this receptacle, which must be open.
    Inside(Receptacle),
}

impl Scope {
    /// The region and flag parts of the precondition.
    fn apply(&self, b: node::NodeBuilder) -> node::NodeBuilder {
        match self {
            Scope::Anywhere => b,
            Scope::OneOf(rs) => b.in_one_of(rs.iter().map(String::as_str)),
            Scope::Inside(r) => b.in_region(r.reach.as_str()).flag(&r.flag, true),
        }
    }
}

/// The receptacle requirement of an object-agnostic pick that reaches
/// anywhere: the receptacle its object is in, if any, must be open. Picks
/// scoped to a receptacle (or kept out of all) carry it in their region.
trait ReceptacleIfShared {
    fn receptacle_if_shared(self, scope: &Scope) -> Self;
}

impl ReceptacleIfShared for node::NodeBuilder {
    fn receptacle_if_shared(self, scope: &Scope) -> Self {
        match scope {
            Scope::Anywhere => self.receptacle_open(node::param("object")),
            Scope::OneOf(_) | Scope::Inside(_) => self,
        }
    }
}

/// The object-agnostic picks: id suffix, description words and scope.
/// Per-object mode has one regrasp that reaches anywhere.
fn pick_scopes(scene: &SceneContext, mode: &str) -> Result<Vec<(String, String, Scope)>, String> {
    let per_receptacle = match setting(scene, "receptacle-picks").unwrap_or("shared") {
        "shared" => false,
        "per-receptacle" => true,
        other => {
            return Err(format!(
                "receptacle-picks: {other:?} is not shared or per-receptacle"
            ));
        }
    };
    if mode != "agnostic" || !per_receptacle {
        return Ok(vec![(String::new(), String::new(), Scope::Anywhere)]);
    }
    let recs = receptacles(scene)?;
    let open: Vec<String> = scene
        .regions
        .iter()
        .map(|r| r.name.clone())
        .filter(|r| !recs.iter().any(|x| &x.reach == r))
        .collect();
    let mut out = Vec::new();
    if !open.is_empty() {
        out.push((String::new(), String::new(), Scope::OneOf(open)));
    }
    for r in recs {
        out.push((
            format!("-from-{}", r.name),
            format!(" from inside the {}", words(&r.name)),
            Scope::Inside(r),
        ));
    }
    Ok(out)
}

#[derive(Default)]
struct PickPlace {
    served: Vec<Served>,
    objects: Vec<ObjectInfo>,
    effort: f64,
}

fn prefix(gripper: &str, grippers: usize) -> String {
    if grippers > 1 {
        format!("{gripper}-arm-")
    } else {
        String::new()
    }
}

fn setting<'a>(scene: &'a SceneContext, key: &str) -> Option<&'a str> {
    scene
        .settings
        .iter()
        .find(|s| s.key == key)
        .map(|s| s.value.as_str())
}

fn words(name: &str) -> String {
    name.replace('-', " ")
}

/// Holds the arm where it is when dropped, whatever way a step ends.
struct HoldOnDrop<'a>(&'a str);

impl Drop for HoldOnDrop<'_> {
    fn drop(&mut self) {
        let _ = arm::halt(self.0);
    }
}

fn move_to(arm_name: &str, q: &[f64; 6]) -> Result<(), Failure> {
    arm::move_joints(arm_name, q, SPEED)?;
    let s = arm::wait(arm_name, MOTION_MS)?;
    if s.moving {
        return Err(Failure::new(
            FailureKind::Timeout,
            format!(
                "the {arm_name} arm did not settle within {} s",
                MOTION_MS / 1000
            ),
        ));
    }
    Ok(())
}

fn reading_failure(
    kind: FailureKind,
    g: &str,
    r: &gripper::GripperReading,
    msg: String,
) -> Failure {
    Failure::new(kind, msg)
        .observed(format!("{g}-gripper-width"), r.width, "m")
        .observed(format!("{g}-gripper-effort"), r.effort, "N")
}

impl PickPlace {
    fn width_of(&self, object: &str) -> Option<f64> {
        self.objects
            .iter()
            .find(|o| o.name == object)
            .and_then(|o| o.width)
    }

    /// Is the reading a grasp of `object`? `Err` says why not.
    fn confirm(&self, g: &str, object: &str, r: &gripper::GripperReading) -> Result<(), Failure> {
        if r.width < EMPTY_WIDTH {
            return Err(reading_failure(
                FailureKind::GraspMissed,
                g,
                r,
                format!(
                    "the {g} gripper closed on nothing ({:.3} m) picking the {}",
                    r.width,
                    words(object)
                ),
            ));
        }
        if let Some(w) = self.width_of(object)
            && (r.width - w).abs() > WIDTH_TOLERANCE
        {
            return Err(reading_failure(
                FailureKind::GraspMissed,
                g,
                r,
                format!(
                    "the {g} gripper stopped at {:.3} m, the {} is {w:.3} m wide",
                    r.width,
                    words(object)
                ),
            ));
        }
        if r.effort < MIN_GRIP_EFFORT {
            return Err(reading_failure(
                FailureKind::GraspMissed,
                g,
                r,
                format!("no grip on the {}: {:.2} N", words(object), r.effort),
            ));
        }
        Ok(())
    }

    /// After a failed grasp: let go and back off, so the gripper ends free.
    fn abandon(g: &str) {
        let _ = gripper::open(g, JAW_MS);
        let _ = arm::move_joints(g, &poses::PRE_GRASP, SPEED);
        let _ = arm::wait(g, MOTION_MS);
    }

    fn pick(&self, g: &str, object: &str, from_pre_grasp: bool) -> Outcome {
        let _hold = HoldOnDrop(g);
        let before = gripper::state(g)?;
        if before.width > EMPTY_WIDTH && before.effort >= MIN_GRIP_EFFORT {
            return Err(reading_failure(
                FailureKind::Blocked,
                g,
                &before,
                format!("the {g} gripper already holds something"),
            ));
        }
        let opened = gripper::open(g, JAW_MS)?;
        if let Some(w) = self.width_of(object)
            && opened.width < w
        {
            return Err(reading_failure(
                FailureKind::Blocked,
                g,
                &opened,
                format!(
                    "the {g} gripper opens only {:.3} m, the {} is {w:.3} m wide",
                    opened.width,
                    words(object)
                ),
            ));
        }
        if from_pre_grasp {
            move_to(g, &poses::PRE_GRASP)?;
        }
        move_to(g, &poses::GRASP)?;
        let closed = gripper::close(g, self.effort, JAW_MS)?;
        if let Err(f) = self.confirm(g, object, &closed) {
            log::warn(&f.message);
            Self::abandon(g);
            return Err(f);
        }
        move_to(g, &poses::LIFT)?;
        let lifted = gripper::state(g)?;
        if let Err(mut f) = self.confirm(g, object, &lifted) {
            f.message = format!("lost the {} while lifting: {}", words(object), f.message);
            Self::abandon(g);
            return Err(f);
        }
        Ok(
            Success::new(format!("the {g} gripper holds the {}", words(object)))
                .observed(format!("{g}-gripper-width"), lifted.width, "m")
                .observed(format!("{g}-gripper-effort"), lifted.effort, "N"),
        )
    }

    fn place(g: &str, object: &str) -> Outcome {
        let _hold = HoldOnDrop(g);
        let held = gripper::state(g)?;
        if held.width < EMPTY_WIDTH || held.effort < MIN_GRIP_EFFORT {
            return Err(reading_failure(
                FailureKind::GraspMissed,
                g,
                &held,
                format!(
                    "nothing in the {g} gripper to place; the {} is gone",
                    words(object)
                ),
            ));
        }
        move_to(g, &poses::PRE_GRASP)?;
        move_to(g, &poses::PLACE)?;
        let open = gripper::open(g, JAW_MS)?;
        if open.width < open.max_width * 0.9 {
            return Err(reading_failure(
                FailureKind::Blocked,
                g,
                &open,
                format!(
                    "the {g} gripper did not open to release the {}",
                    words(object)
                ),
            ));
        }
        move_to(g, &poses::PRE_GRASP)?;
        arm::move_home(g, SPEED)?;
        arm::wait(g, MOTION_MS)?;
        Ok(
            Success::new(format!("placed the {}", words(object))).observed(
                format!("{g}-gripper-width"),
                open.width,
                "m",
            ),
        )
    }
}

impl Skill for PickPlace {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        self.served.clear();
        self.objects = scene.objects.clone();
        self.effort = match setting(scene, "grasp-effort") {
            Some(v) => v
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|e| e.is_finite() && *e > 0.0)
                .ok_or_else(|| {
                    format!("grasp-effort: {v:?} is not a positive number of newtons")
                })?,
            None => DEFAULT_EFFORT,
        };
        if scene.objects.is_empty() {
            return Ok(Vec::new());
        }
        let mode = setting(scene, "mode").unwrap_or("per-object");
        let pick_scopes = pick_scopes(scene, mode)?;
        let n = scene.grippers.len();
        let mut nodes = Vec::new();
        for g in &scene.grippers {
            let p = prefix(g, n);
            let arm_words = if n > 1 {
                format!(" with the {g} arm")
            } else {
                String::new()
            };
            match mode {
                "per-object" => {
                    let objects: Vec<String> = match setting(scene, &format!("{g}-objects")) {
                        Some(list) => {
                            let list: Vec<String> = list
                                .split(',')
                                .map(str::trim)
                                .filter(|s| !s.is_empty())
                                .map(str::to_owned)
                                .collect();
                            if let Some(bad) = list
                                .iter()
                                .find(|o| !scene.objects.iter().any(|x| &x.name == *o))
                            {
                                return Err(format!(
                                    "{g}-objects: {bad} is not an object of the scene"
                                ));
                            }
                            list
                        }
                        None => scene.objects.iter().map(|o| o.name.clone()).collect(),
                    };
                    for o in &objects {
                        let id = format!("{p}pick-{o}");
                        let mut b =
                            node::semantic(&id, format!("pick the {}{arm_words}", words(o)))
                                .gripper_free(g)
                                .object_here(o)
                                .adds(g, o)
                                .budget_ms(30_000);
                        if let Some(flag) = setting(scene, &format!("inside.{o}")) {
                            b = b.flag(flag, true);
                        }
                        nodes.push(b.build());
                        self.served.push(Served {
                            id,
                            gripper: g.clone(),
                            action: Action::Pick,
                            object: Some(o.clone()),
                        });
                    }
                    for o in &objects {
                        let id = format!("{p}place-{o}");
                        nodes.push(
                            node::semantic(
                                &id,
                                format!("place the {}{arm_words} where the robot is", words(o)),
                            )
                            .gripper_holding(g, o)
                            .subs(g, o)
                            .budget_ms(30_000)
                            .build(),
                        );
                        self.served.push(Served {
                            id,
                            gripper: g.clone(),
                            action: Action::Place,
                            object: Some(o.clone()),
                        });
                    }
                }
                "agnostic" => {
                    for (id, what, region) in &pick_scopes {
                        let b = node::semantic(
                            format!("{p}pick{id}"),
                            format!("pick the given object{what}{arm_words}"),
                        )
                        .object_param("object");
                        nodes.push(
                            region
                                .apply(b)
                                .receptacle_if_shared(region)
                                .gripper_free(g)
                                .object_here(node::param("object"))
                                .adds(g, node::param("object"))
                                .budget_ms(30_000)
                                .build(),
                        );
                        self.served.push(Served {
                            id: format!("{p}pick{id}"),
                            gripper: g.clone(),
                            action: Action::Pick,
                            object: None,
                        });
                    }
                    let id = format!("{p}place");
                    nodes.push(
                        node::semantic(
                            &id,
                            format!("place the held object{arm_words} where the robot is"),
                        )
                        .object_param("object")
                        .gripper_holding(g, node::param("object"))
                        .receptacle_here_open()
                        .subs(g, node::param("object"))
                        .budget_ms(30_000)
                        .build(),
                    );
                    self.served.push(Served {
                        id,
                        gripper: g.clone(),
                        action: Action::Place,
                        object: None,
                    });
                }
                "none" => {}
                other => {
                    return Err(format!(
                        "mode: {other:?} is not per-object, agnostic or none"
                    ));
                }
            }
            for (id, what, region) in &pick_scopes {
                let b = node::action(
                    format!("{p}regrasp{id}"),
                    format!("reopen and grasp the given object again{what}{arm_words}"),
                )
                .object_param("object");
                let b = region.apply(b);
                let b = if mode == "agnostic" {
                    b.receptacle_if_shared(region)
                } else {
                    b
                };
                nodes.push(
                    b.gripper_free(g)
                        .object_here(node::param("object"))
                        .adds(g, node::param("object"))
                        .budget_ms(20_000)
                        .build(),
                );
                self.served.push(Served {
                    id: format!("{p}regrasp{id}"),
                    gripper: g.clone(),
                    action: Action::Regrasp,
                    object: None,
                });
            }
        }
        Ok(nodes)
    }

    fn execute(&mut self, node: &SkillId, args: &Args) -> Outcome {
        let Some(s) = self.served.iter().find(|s| s.id == node.as_str()).cloned() else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not served by pick-place"),
            ));
        };
        let object = match &s.object {
            Some(o) => o.clone(),
            None => args.require("object")?.to_owned(),
        };
        if !self.objects.iter().any(|o| o.name == object) {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{object} is not an object of the scene"),
            ));
        }
        log::info(&format!(
            "{node}: {:?} the {object} with the {} gripper",
            s.action, s.gripper
        ));
        match s.action {
            Action::Pick => self.pick(&s.gripper, &object, true),
            Action::Regrasp => self.pick(&s.gripper, &object, false),
            Action::Place => Self::place(&s.gripper, &object),
        }
    }
}

momastage_sdk::export_skill!(PickPlace);
