//! Plan verification: replay from `c0`, one precondition check per step,
//! `c_i = Δ(s_i)(c_{i-1})`.
//!
//! # What is checked, in order, for step `i`
//! 1. The skill exists (`unknown-skill`, with the nearest names) and its
//!    arguments bind exactly its parameters to well-formed names of the
//!    right kind — names of the scene when the graph has a vocabulary
//!    (`bad-argument`).
//! 2. The edge rules (all off with [`VerifyOptions::check_edges`] false):
//!    - A semantic step must be joined by an edge to the **last semantic
//!      step before it** — the step just before, or the last semantic
//!      step before the run of action steps just before it — or, when the
//!      plan has none, to [`VerifyOptions::after`] (`not-an-edge`). Action
//!      steps do not reset it: `pick ; open-gripper ; place` is judged by
//!      the edge `pick → place`, so action skills cannot stand in for a
//!      missing edge. A semantic step with no semantic step (nor `after`)
//!      before it has no edge to check.
//!    - An action step whose delta moves the robot (a MOVE in its Δ) may
//!      run only in a **recovery prefix**: when
//!      [`VerifyOptions::moving_actions`] is set and no semantic step has
//!      come before it in this plan (`after` does not count)
//!      (`moving-action`). Anywhere else it would do a navigation skill's
//!      work without the edges that navigation skill must respect.
//!
//!    Edges into and out of action nodes are never checked: an action step
//!    is judged by its precondition alone.
//! 3. The precondition, together with what the delta implies (MOVE from
//!    `a` requires the robot in `a`, ADD requires the gripper free, SUB(o)
//!    requires it to hold `o`, CLEAR requires the gripper to exist): region
//!    first, then grippers, flags and objects that must rest here.
//!
//! Then the delta is applied: gripper changes (in the region where the
//! skill starts), flags, then the move.
//!
//! In [`VerifyMode::CollectAll`] the replay goes on after a conflict: the
//! delta is applied regardless (a conflicting semantic step still becomes
//! the last semantic step), and a step whose skill or arguments cannot be
//! resolved changes nothing — except that, since it may have been meant
//! as a semantic step, the next semantic step is not edge-checked across
//! it; it does not end a recovery prefix.
//!
//! The no-trace first-conflict fast path (`replay`) applies the same rules
//! and hands the failing step to the loop here, which explains it.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::compile::{ABSENT, CNode, CState, Compiled, Extra, NONE, Names, Op, Origin, View, term};
use crate::graph::SkillGraph;
use crate::id::{FlagId, GripperId, ObjectId, RegionId, SkillId, name_problem};
use crate::node::{ParameterKind, SkillKind};
use crate::plan::PlanStep;
use crate::replay::{Chain, Hot, RStep, replay};
use crate::state::{GripperState, Occupancy, RobotState};

/// The kind of a verification conflict. Serialises in kebab-case
/// (`gripper-occupied`), the form the WIT `conflict.kind` carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum ConflictKind {
    /// The plan names a skill the graph does not have.
    UnknownSkill,
    /// Two consecutive semantic steps are not joined by an edge.
    NotAnEdge,
    /// The robot is not in the required region.
    RegionMismatch,
    /// The gripper must be free and holds an object.
    GripperOccupied,
    /// The gripper must hold an object and holds nothing.
    GripperEmpty,
    /// The gripper holds another object than the one required.
    WrongObject,
    /// The skill names a gripper the embodiment does not have.
    UnknownGripper,
    /// A flag has the wrong value.
    Flag,
    /// An object does not rest in the robot's region.
    ObjectNotHere,
    /// An action skill that moves the robot outside a recovery prefix.
    MovingAction,
    /// An argument is missing, repeated, malformed, of the wrong kind or
    /// names no parameter.
    BadArgument,
    /// The initial state is inconsistent (step 0).
    BadState,
}

impl ConflictKind {
    /// The kebab-case name, e.g. `gripper-occupied`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            ConflictKind::UnknownSkill => "unknown-skill",
            ConflictKind::NotAnEdge => "not-an-edge",
            ConflictKind::RegionMismatch => "region-mismatch",
            ConflictKind::GripperOccupied => "gripper-occupied",
            ConflictKind::GripperEmpty => "gripper-empty",
            ConflictKind::WrongObject => "wrong-object",
            ConflictKind::UnknownGripper => "unknown-gripper",
            ConflictKind::Flag => "flag",
            ConflictKind::ObjectNotHere => "object-not-here",
            ConflictKind::MovingAction => "moving-action",
            ConflictKind::BadArgument => "bad-argument",
            ConflictKind::BadState => "bad-state",
        }
    }
}

impl fmt::Display for ConflictKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One verification conflict: the WIT `conflict` record plus the nearest
/// skill names for `unknown-skill`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Conflict {
    /// 1-based step index; 0 for the initial state.
    pub step: u32,
    /// The step's skill as the plan names it.
    pub node: String,
    /// The kind of conflict.
    pub kind: ConflictKind,
    /// The offending state variable: `region`, `gripper:left`,
    /// `flag:fridge-open`, `object:cup`, `edge`, `skill`, `arg:object`,
    /// `state`.
    pub variable: String,
    /// What was required, e.g. `free`.
    pub required: String,
    /// What held, e.g. `cup`.
    pub held: String,
    /// For `unknown-skill`: the closest existing names, best first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub nearest: Vec<SkillId>,
    /// The conflict as a sentence: "step 3 left-arm-pick-blue-plate: left
    /// gripper holds cup, requires free".
    pub message: String,
}

impl fmt::Display for Conflict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

#[allow(clippy::too_many_arguments, reason = "a record constructor")]
fn conflict(
    step: u32,
    node: &str,
    kind: ConflictKind,
    variable: String,
    required: String,
    held: String,
    detail: String,
    nearest: Vec<SkillId>,
) -> Conflict {
    let message = if step == 0 {
        format!("initial state: {detail}")
    } else {
        format!("step {step} {node}: {detail}")
    };
    Conflict {
        step,
        node: node.to_owned(),
        kind,
        variable,
        required,
        held,
        nearest,
        message,
    }
}

/// A rejected plan: the conflicts found, in step order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Rejection {
    /// At least one conflict; exactly one in
    /// [`VerifyMode::FirstConflict`].
    pub conflicts: Vec<Conflict>,
    /// The state just before the first conflicting step (the state to
    /// repair from).
    pub state_before: RobotState,
}

impl Rejection {
    /// The first conflict.
    #[must_use]
    pub fn first(&self) -> Option<&Conflict> {
        self.conflicts.first()
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, c) in self.conflicts.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            f.write_str(&c.message)?;
        }
        Ok(())
    }
}

impl std::error::Error for Rejection {}

/// An accepted plan.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Verified {
    /// The number of steps replayed.
    pub steps: usize,
    /// `c_n`, the state after the last step.
    pub final_state: RobotState,
    /// `c_0 … c_n` when [`VerifyOptions::trace`] is set; empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trace: Vec<RobotState>,
}

/// Stop at the first conflict or collect them all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VerifyMode {
    /// Reject on the first conflict.
    #[default]
    FirstConflict,
    /// Replay every step and report every conflict.
    CollectAll,
}

/// How to verify.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct VerifyOptions {
    /// First conflict or all.
    pub mode: VerifyMode,
    /// Return the full state trace of an accepted plan.
    pub trace: bool,
    /// Apply the edge rules (see the [module docs](self)): every semantic
    /// step joined by an edge to the last semantic step before it, across
    /// action steps, and moving actions only in a recovery prefix.
    pub check_edges: bool,
    /// The node that ran just before step 1 (a repair spliced after
    /// completed steps): the first semantic step of the plan is
    /// edge-checked against it when it is semantic.
    pub after: Option<SkillId>,
    /// The plan may start with a recovery prefix that moves the robot by
    /// action skills (`return-to-<region>`): an action step whose delta
    /// has a MOVE is allowed while no semantic step has run in this plan.
    /// Off by default: a moving action is then a `moving-action` conflict
    /// wherever it stands.
    #[serde(default)]
    pub moving_actions: bool,
}

impl Default for VerifyOptions {
    fn default() -> Self {
        VerifyOptions {
            mode: VerifyMode::FirstConflict,
            trace: true,
            check_edges: true,
            after: None,
            moving_actions: false,
        }
    }
}

impl VerifyOptions {
    /// Collect every conflict.
    #[must_use]
    pub fn collect_all(mut self) -> Self {
        self.mode = VerifyMode::CollectAll;
        self
    }

    /// No state trace (the fast path for long plans).
    #[must_use]
    pub fn without_trace(mut self) -> Self {
        self.trace = false;
        self
    }

    /// Edge-check the plan's first semantic step against `node`.
    #[must_use]
    pub fn after(mut self, node: SkillId) -> Self {
        self.after = Some(node);
        self
    }

    /// Allow a recovery prefix of action skills that move the robot
    /// ([`moving_actions`](Self::moving_actions)).
    #[must_use]
    pub fn allow_moving_actions(mut self) -> Self {
        self.moving_actions = true;
        self
    }
}

/// A plan resolved to graph indices, ready for [`SkillGraph::verify_resolved`].
/// Resolving once and verifying against several initial states skips the
/// name lookups.
#[derive(Debug, Clone)]
pub struct ResolvedPlan {
    steps: Vec<RStep>,
    args: Vec<u32>,
    /// Resolution conflicts, in step order.
    errors: Vec<Conflict>,
    objects: Extra,
    regions: Extra,
}

impl ResolvedPlan {
    /// The number of steps.
    #[must_use]
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True for the empty plan.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
}

/// Names for the error path and for building states.
struct Naming<'a> {
    c: &'a Compiled,
    objects: &'a Extra,
    regions: &'a Extra,
    grippers: &'a Extra,
}

impl Naming<'_> {
    fn region(&self, r: u32) -> String {
        if r == NONE {
            return "none".into();
        }
        self.regions
            .name(&self.c.regions, r)
            .unwrap_or("?")
            .to_owned()
    }
    fn object(&self, o: u32) -> String {
        self.objects
            .name(&self.c.objects, o)
            .unwrap_or("?")
            .to_owned()
    }
    fn gripper(&self, g: u32) -> String {
        self.grippers
            .name(&self.c.grippers, g)
            .unwrap_or("?")
            .to_owned()
    }
    fn flag(&self, f: u32) -> String {
        self.c
            .flags
            .list
            .get(f as usize)
            .cloned()
            .unwrap_or_default()
    }
    fn receptacle(&self, r: u32) -> String {
        self.c
            .receptacles
            .get(r as usize)
            .map_or_else(|| "?".to_owned(), |n| n.replace('-', " "))
    }
}

/// The conflict of a flag requirement resolved through a receptacle:
/// "flag fridge-open is clear, requires set (yogurt is in the fridge)".
fn flag_conflict(
    mk: impl Fn(ConflictKind, String, String, String, String) -> Conflict,
    fname: String,
    v: bool,
    why: &str,
) -> Conflict {
    let word = |b: bool| if b { "set" } else { "clear" };
    mk(
        ConflictKind::Flag,
        format!("flag:{fname}"),
        word(v).into(),
        word(!v).into(),
        format!("flag {fname} is {}, requires {} ({why})", word(!v), word(v)),
    )
}

/// The initial state, compiled, with what is needed to turn compiled states
/// back into [`RobotState`]s.
struct StateCtx {
    grippers: Extra,
    order: Vec<u32>,
    other_flags: Vec<(FlagId, bool)>,
}

/// A state already converted back, for [`SkillGraph::to_state`]: the
/// compiled placements and the converted ones.
struct Base<'a> {
    cs: &'a [u32],
    placements: &'a BTreeMap<ObjectId, RegionId>,
}

impl SkillGraph {
    /// Verifies `plan` from `initial` with the default options (first
    /// conflict, full trace, edges checked).
    ///
    /// # Errors
    /// A [`Rejection`] naming the first conflict.
    pub fn verify(&self, initial: &RobotState, plan: &[PlanStep]) -> Result<Verified, Rejection> {
        self.verify_with(initial, plan, &VerifyOptions::default())
    }

    /// Verifies `plan` from `initial`.
    ///
    /// # Errors
    /// A [`Rejection`] with the first conflict, or every conflict in
    /// [`VerifyMode::CollectAll`].
    pub fn verify_with(
        &self,
        initial: &RobotState,
        plan: &[PlanStep],
        options: &VerifyOptions,
    ) -> Result<Verified, Rejection> {
        let resolved = self.resolve(plan);
        self.verify_resolved(initial, &resolved, options)
    }

    /// Resolves skill names and arguments to indices. Never fails: what
    /// cannot be resolved becomes a conflict reported when the step is
    /// replayed.
    #[must_use]
    pub fn resolve(&self, plan: &[PlanStep]) -> ResolvedPlan {
        let c = &self.compiled;
        let mut r = ResolvedPlan {
            steps: Vec::with_capacity(plan.len()),
            args: Vec::new(),
            errors: Vec::new(),
            objects: Extra::default(),
            regions: Extra::default(),
        };
        let vocab = self.vocabulary();
        // Nearest names are costly; a long plan may repeat one unknown name.
        let mut unknown: rustc_hash::FxHashMap<&str, Conflict> = rustc_hash::FxHashMap::default();
        for (i, step) in plan.iter().enumerate() {
            let n = step_number(i);
            let Some(ix) = self.index_of(step.node.as_str()) else {
                let name = step.node.as_str();
                let template = unknown
                    .entry(name)
                    .or_insert_with(|| self.unknown_skill(1, name));
                let mut c = template.clone();
                c.step = n;
                let rest = template.message.strip_prefix("step 1 ").unwrap_or(name);
                c.message = format!("step {n} {rest}");
                r.errors.push(c);
                r.steps.push(RStep {
                    node: NONE,
                    args: 0,
                });
                continue;
            };
            let cn = &c.nodes[ix as usize];
            let args_start = r.args.len() as u32;
            if cn.params == 0 && step.args.is_empty() {
                r.steps.push(RStep {
                    node: ix,
                    args: args_start,
                });
                continue;
            }
            let mut ok = true;
            let names = c.param_names(cn);
            let kinds = c.param_kinds(cn);
            let node = step.node.as_str();
            for (pname, &kind) in names.iter().zip(kinds) {
                let mut given = step.args.iter().filter(|a| &a.name == pname);
                let bad = |required: String, held: String, detail: String| {
                    conflict(
                        n,
                        node,
                        ConflictKind::BadArgument,
                        format!("arg:{pname}"),
                        required,
                        held,
                        detail,
                        Vec::new(),
                    )
                };
                let what = kind.as_str();
                match (given.next(), given.next()) {
                    (None, _) => {
                        r.errors.push(bad(
                            format!("a {what}"),
                            "missing".into(),
                            format!("argument {pname} is missing, requires a {what}"),
                        ));
                        ok = false;
                    }
                    (Some(_), Some(_)) => {
                        r.errors.push(bad(
                            "one value".into(),
                            "several".into(),
                            format!("argument {pname} is given more than once"),
                        ));
                        ok = false;
                    }
                    (Some(a), None) => {
                        let known = match (vocab, kind) {
                            (None, _) => true,
                            (Some(v), ParameterKind::Object) => v.has_object(&a.value),
                            (Some(v), ParameterKind::Region) => v.has_region(&a.value),
                        };
                        if let Some(reason) = name_problem(&a.value) {
                            r.errors.push(bad(
                                format!("a {what} name"),
                                cut(&a.value),
                                format!("argument {pname} = {:?} {reason}", cut(&a.value)),
                            ));
                            ok = false;
                        } else if !known {
                            r.errors.push(bad(
                                format!("a {what} of the scene"),
                                a.value.clone(),
                                format!(
                                    "argument {pname} = {} is not a {what} of the scene",
                                    a.value
                                ),
                            ));
                            ok = false;
                        } else {
                            let v = match kind {
                                ParameterKind::Object => r.objects.intern(&c.objects, &a.value),
                                ParameterKind::Region => r.regions.intern(&c.regions, &a.value),
                            };
                            r.args.push(v);
                        }
                    }
                }
            }
            for a in &step.args {
                if !names.contains(&a.name) {
                    r.errors.push(conflict(
                        n,
                        node,
                        ConflictKind::BadArgument,
                        format!("arg:{}", cut(&a.name)),
                        "no such argument".into(),
                        cut(&a.value),
                        format!("argument {} is not a parameter of {node}", cut(&a.name)),
                        Vec::new(),
                    ));
                    ok = false;
                }
            }
            if ok {
                r.steps.push(RStep {
                    node: ix,
                    args: args_start,
                });
            } else {
                r.args.truncate(args_start as usize);
                r.steps.push(RStep {
                    node: NONE,
                    args: 0,
                });
            }
        }
        r
    }

    fn unknown_skill(&self, step: u32, name: &str) -> Conflict {
        let nearest = self.nearest(name, 3);
        let list: Vec<&str> = nearest.iter().map(SkillId::as_str).collect();
        let detail = if list.is_empty() {
            "unknown skill".to_owned()
        } else {
            format!("unknown skill; nearest: {}", list.join(", "))
        };
        conflict(
            step,
            name,
            ConflictKind::UnknownSkill,
            "skill".into(),
            "a skill of the graph".into(),
            name.to_owned(),
            detail,
            nearest,
        )
    }

    /// Up to `k` node ids closest to `name` (normalised Levenshtein, ties
    /// in node order).
    #[must_use]
    pub fn nearest(&self, name: &str, k: usize) -> Vec<SkillId> {
        let mut scored: Vec<(f64, usize)> = self
            .nodes()
            .iter()
            .enumerate()
            .map(|(i, n)| (strsim::normalized_levenshtein(name, n.id.as_str()), i))
            .filter(|(s, _)| *s > 0.3)
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored
            .into_iter()
            .take(k)
            .map(|(_, i)| self.nodes()[i].id.clone())
            .collect()
    }

    fn compile_state(
        &self,
        s: &RobotState,
        objects: &mut Extra,
        regions: &mut Extra,
    ) -> Result<(CState, StateCtx), String> {
        s.validate().map_err(|e| match e {
            crate::error::Error::InvalidState(m) => m,
            other => other.to_string(),
        })?;
        let c = &self.compiled;
        let mut ctx = StateCtx {
            grippers: Extra::default(),
            order: Vec::with_capacity(s.grippers.len()),
            other_flags: Vec::new(),
        };
        for g in &s.grippers {
            let gi = ctx.grippers.intern(&c.grippers, g.gripper.as_str());
            ctx.order.push(gi);
        }
        let region = s
            .region
            .as_ref()
            .map_or(NONE, |r| regions.intern(&c.regions, r.as_str()));
        let places: Vec<(u32, u32)> = s
            .placements
            .iter()
            .map(|(o, r)| {
                (
                    objects.intern(&c.objects, o.as_str()),
                    regions.intern(&c.regions, r.as_str()),
                )
            })
            .collect();
        for g in &s.grippers {
            if let Occupancy::Holding(o) = &g.occupancy {
                objects.intern(&c.objects, o.as_str());
            }
        }
        let mut cs = CState::new(
            ctx.grippers.len(&c.grippers),
            objects.len(&c.objects),
            c.flags.len(),
        );
        cs.region = region;
        for (g, &gi) in s.grippers.iter().zip(&ctx.order) {
            let v = match &g.occupancy {
                Occupancy::Free => NONE,
                Occupancy::Holding(o) => objects.get(&c.objects, o.as_str()).unwrap_or(NONE),
            };
            cs.grippers[gi as usize] = v;
        }
        for (oi, ri) in places {
            cs.set_placement(oi, ri);
        }
        for (f, &v) in &s.flags {
            match c.flags.get(f.as_str()) {
                Some(fi) => cs.set_flag(fi, v),
                None => ctx.other_flags.push((f.clone(), v)),
            }
        }
        Ok((cs, ctx))
    }

    /// Turns a compiled state back into a [`RobotState`]. Placements are
    /// the costly part of a large scene: they are taken from `base`, an
    /// earlier state already converted, and changed where they differ.
    fn to_state(
        &self,
        cs: &CState,
        ctx: &StateCtx,
        naming: &Naming<'_>,
        base: &Base<'_>,
    ) -> RobotState {
        let c = &self.compiled;
        let mut s = RobotState {
            region: if cs.region == NONE {
                None
            } else {
                RegionId::new(naming.region(cs.region)).ok()
            },
            ..RobotState::default()
        };
        for &gi in &ctx.order {
            let occupancy = match cs.gripper(gi) {
                NONE | ABSENT => Occupancy::Free,
                o => match ObjectId::new(naming.object(o)) {
                    Ok(o) => Occupancy::Holding(o),
                    Err(_) => Occupancy::Free,
                },
            };
            if let Ok(gripper) = GripperId::new(naming.gripper(gi)) {
                s.grippers.push(GripperState { gripper, occupancy });
            }
        }
        for f in 0..c.flags.len() {
            if cs.known(f)
                && let Ok(id) = FlagId::new(naming.flag(f))
            {
                s.flags.insert(id, cs.flag(f));
            }
        }
        for (f, v) in &ctx.other_flags {
            s.flags.insert(f.clone(), *v);
        }
        s.placements = base.placements.clone();
        let n = cs.placements.len().max(base.cs.len());
        for o in 0..n {
            let was = base.cs.get(o).copied().unwrap_or(NONE);
            let r = cs.placements.get(o).copied().unwrap_or(NONE);
            if r == was {
                continue;
            }
            let Ok(o) = ObjectId::new(naming.object(o as u32)) else {
                continue;
            };
            let r = if r == NONE {
                None
            } else {
                RegionId::new(naming.region(r)).ok()
            };
            match r {
                Some(r) => s.placements.insert(o, r),
                None => s.placements.remove(&o),
            };
        }
        s
    }

    /// Verifies a plan resolved by [`resolve`](Self::resolve).
    ///
    /// # Errors
    /// A [`Rejection`], as [`verify_with`](Self::verify_with).
    pub fn verify_resolved(
        &self,
        initial: &RobotState,
        plan: &ResolvedPlan,
        options: &VerifyOptions,
    ) -> Result<Verified, Rejection> {
        let c = &self.compiled;
        let mut objects = plan.objects.clone();
        let mut regions = plan.regions.clone();
        let (mut cs, ctx) = match self.compile_state(initial, &mut objects, &mut regions) {
            Ok(x) => x,
            Err(m) => return Err(bad_state(initial, m)),
        };
        let naming = Naming {
            c,
            objects: &objects,
            regions: &regions,
            grippers: &ctx.grippers,
        };
        // The initial placements convert back to `initial.placements`.
        let start = cs.placements.clone();
        let base = Base {
            cs: &start,
            placements: &initial.placements,
        };
        let mut chain = Chain {
            prev: match &options.after {
                Some(a) => match self.index_of(a.as_str()) {
                    Some(i) if c.nodes[i as usize].kind == SkillKind::Semantic => i,
                    _ => NONE,
                },
                None => NONE,
            },
            moving: options.moving_actions,
        };
        // The fast path: no trace, stop at the first conflict. It replays
        // up to the first failing step; the general loop then explains
        // that step.
        let mut start_at = 0;
        if options.mode == VerifyMode::FirstConflict && !options.trace {
            let words = cs.flags.len();
            let mut hot = Hot::load(&mut cs);
            let failed = replay(
                c,
                &self.fast,
                &plan.steps,
                &plan.args,
                &mut hot,
                &mut chain,
                options.check_edges,
            );
            hot.store(&mut cs, words);
            match failed {
                None => {
                    return Ok(Verified {
                        steps: plan.steps.len(),
                        final_state: self.to_state(&cs, &ctx, &naming, &base),
                        trace: Vec::new(),
                    });
                }
                Some(k) => start_at = k,
            }
        }
        let run = self.replay_explained(plan, start_at, cs, chain, options, &naming);
        if !run.conflicts.is_empty() {
            let before = run.state_before.unwrap_or(run.last);
            return Err(Rejection {
                conflicts: run.conflicts,
                state_before: self.to_state(&before, &ctx, &naming, &base),
            });
        }
        let states = self.to_states(&run.trace, &ctx, &naming, &base);
        let final_state = match states.last() {
            Some(s) => s.clone(),
            None => self.to_state(&run.last, &ctx, &naming, &base),
        };
        Ok(Verified {
            steps: plan.steps.len(),
            final_state,
            trace: states,
        })
    }

    /// Converts a trace, each state from the one before (the first from
    /// `base`).
    fn to_states(
        &self,
        trace: &[CState],
        ctx: &StateCtx,
        naming: &Naming<'_>,
        base: &Base<'_>,
    ) -> Vec<RobotState> {
        let mut states: Vec<RobotState> = Vec::with_capacity(trace.len());
        for (i, t) in trace.iter().enumerate() {
            let state = match i.checked_sub(1) {
                Some(j) => {
                    let prev = Base {
                        cs: &trace[j].placements,
                        placements: &states[j].placements,
                    };
                    self.to_state(t, ctx, naming, &prev)
                }
                None => self.to_state(t, ctx, naming, base),
            };
            states.push(state);
        }
        states
    }

    /// The general loop: replays `plan` from step `start_at` in state `cs`
    /// under the edge rules' `chain`, explaining every conflict (the first
    /// only in [`VerifyMode::FirstConflict`]) and keeping the trace when
    /// asked.
    fn replay_explained(
        &self,
        plan: &ResolvedPlan,
        start_at: usize,
        mut cs: CState,
        mut chain: Chain,
        options: &VerifyOptions,
        naming: &Naming<'_>,
    ) -> Replayed {
        let c = &self.compiled;
        let first_only = options.mode == VerifyMode::FirstConflict;
        let check_edges = options.check_edges;
        let mut trace: Vec<CState> = Vec::new();
        if options.trace {
            trace.reserve(plan.steps.len() + 1);
            trace.push(cs.clone());
        }
        let mut conflicts: Vec<Conflict> = Vec::new();
        let mut state_before: Option<CState> = None;
        let mut err_cursor = 0usize;
        for (i, st) in plan.steps.iter().enumerate().skip(start_at) {
            if st.node == NONE {
                // Resolution conflicts; the step changes nothing.
                let n = step_number(i);
                while err_cursor < plan.errors.len() && plan.errors[err_cursor].step < n {
                    err_cursor += 1;
                }
                if state_before.is_none() {
                    state_before = Some(cs.clone());
                }
                while err_cursor < plan.errors.len() && plan.errors[err_cursor].step == n {
                    conflicts.push(plan.errors[err_cursor].clone());
                    err_cursor += 1;
                    if first_only {
                        break;
                    }
                }
                if first_only {
                    break;
                }
                chain.prev = NONE;
                if options.trace {
                    trace.push(cs.clone());
                }
                continue;
            }
            let n = &c.nodes[st.node as usize];
            let args = &plan.args[st.args as usize..(st.args + n.params) as usize];
            let semantic = n.kind == SkillKind::Semantic;
            let edge_ok =
                !check_edges || !semantic || chain.prev == NONE || c.has_edge(chain.prev, st.node);
            let move_ok = !check_edges || !n.moving_action() || chain.moving;
            if !edge_ok || !move_ok || !c.all_hold(n, args, &cs) {
                if state_before.is_none() {
                    state_before = Some(cs.clone());
                }
                let before = conflicts.len();
                let rules = Rules {
                    prev: chain.prev,
                    edge_ok,
                    across_actions: i > 0
                        && c.nodes
                            .get(plan.steps[i - 1].node as usize)
                            .is_some_and(|p| p.kind == SkillKind::Action),
                    move_ok,
                    moving_allowed: options.moving_actions,
                };
                self.explain(
                    i,
                    st.node,
                    n,
                    args,
                    &rules,
                    &cs,
                    naming,
                    first_only,
                    &mut conflicts,
                );
                if first_only && conflicts.len() > before {
                    break;
                }
            }
            c.apply(n, args, &mut cs);
            chain.after_step(st.node, semantic);
            if options.trace {
                trace.push(cs.clone());
            }
        }
        Replayed {
            conflicts,
            state_before,
            trace,
            last: cs,
        }
    }

    #[allow(
        clippy::too_many_arguments,
        reason = "the error path of the replay loop"
    )]
    fn explain(
        &self,
        i: usize,
        ix: u32,
        n: &CNode,
        args: &[u32],
        rules: &Rules,
        s: &CState,
        naming: &Naming<'_>,
        first_only: bool,
        out: &mut Vec<Conflict>,
    ) {
        let c = &self.compiled;
        let step = step_number(i);
        let node = self.nodes()[ix as usize].id.as_str();
        if !rules.edge_ok {
            let p = self.nodes()[rules.prev as usize].id.as_str();
            let detail = if rules.across_actions {
                format!(
                    "no edge from {p} to {node}; the action steps between them do not replace an edge"
                )
            } else {
                format!("no edge from {p} to {node}")
            };
            out.push(conflict(
                step,
                node,
                ConflictKind::NotAnEdge,
                "edge".into(),
                format!("an edge from {p}"),
                "none".into(),
                detail,
                Vec::new(),
            ));
            if first_only {
                return;
            }
        }
        if !rules.move_ok {
            out.push(self.explain_moving(step, node, n, args, rules, naming));
            if first_only {
                return;
            }
        }
        let checks = c.checks(n);
        let origins = &c.origins[n.ops_start as usize..n.ops_start as usize + checks.len()];
        for (&op, &origin) in checks.iter().zip(origins) {
            if c.holds(op, args, s) {
                continue;
            }
            out.push(self.explain_op(step, node, op, origin, args, s, naming));
            if first_only {
                return;
            }
        }
    }

    /// The `moving-action` conflict of an action step that moves the robot
    /// outside a recovery prefix.
    fn explain_moving(
        &self,
        step: u32,
        node: &str,
        n: &CNode,
        args: &[u32],
        rules: &Rules,
        naming: &Naming<'_>,
    ) -> Conflict {
        let to = self
            .compiled
            .effects(n)
            .iter()
            .find_map(|&op| match op {
                Op::Move(t) => Some(naming.region(term(t, args))),
                _ => None,
            })
            .unwrap_or_else(|| "none".into());
        let (required, detail) = if rules.moving_allowed {
            let after = match self.nodes().get(rules.prev as usize) {
                Some(p) => format!("the semantic step {}", p.id),
                None => "a semantic step".to_owned(),
            };
            (
                "no move by an action skill after a semantic step".to_owned(),
                format!(
                    "moves the robot to {to} after {after}; action skills may move the robot only before the first semantic step of a recovery plan; use a navigation skill"
                ),
            )
        } else {
            (
                "no move by an action skill".to_owned(),
                format!(
                    "moves the robot to {to}, and action skills may not move the robot in this plan; use a navigation skill"
                ),
            )
        };
        conflict(
            step,
            node,
            ConflictKind::MovingAction,
            "region".into(),
            required,
            format!("moved to {to}"),
            detail,
            Vec::new(),
        )
    }

    #[allow(
        clippy::too_many_arguments,
        reason = "the error path of the replay loop"
    )]
    fn explain_op(
        &self,
        step: u32,
        node: &str,
        op: Op,
        origin: Origin,
        args: &[u32],
        s: &CState,
        naming: &Naming<'_>,
    ) -> Conflict {
        let c = &self.compiled;
        let mk = |kind, variable: String, required: String, held: String, detail: String| {
            conflict(
                step,
                node,
                kind,
                variable,
                required,
                held,
                detail,
                Vec::new(),
            )
        };
        let here = s.region();
        let robot_in = if here == NONE {
            "robot is in no known region".to_owned()
        } else {
            format!("robot is in {}", naming.region(here))
        };
        match op {
            Op::RegionEq(t) => {
                let want = naming.region(term(t, args));
                let why = if origin == Origin::Delta {
                    " (MOVE origin)"
                } else {
                    ""
                };
                mk(
                    ConflictKind::RegionMismatch,
                    "region".into(),
                    want.clone(),
                    naming.region(here),
                    format!("{robot_in}, requires {want}{why}"),
                )
            }
            Op::RegionIn { start, len } => {
                let want: Vec<String> = c.terms[start as usize..(start + len) as usize]
                    .iter()
                    .map(|&t| naming.region(term(t, args)))
                    .collect();
                let want = format!("one of {}", want.join(", "));
                mk(
                    ConflictKind::RegionMismatch,
                    "region".into(),
                    want.clone(),
                    naming.region(here),
                    format!("{robot_in}, requires {want}"),
                )
            }
            Op::Free(g) | Op::Holding(g, _) | Op::HoldingAny(g) | Op::Present(g) => {
                let gname = naming.gripper(g);
                let variable = format!("gripper:{gname}");
                let held = s.gripper(g);
                if held == ABSENT {
                    return mk(
                        ConflictKind::UnknownGripper,
                        variable,
                        format!("a gripper {gname}"),
                        "none".into(),
                        format!("the robot has no {gname} gripper"),
                    );
                }
                let held_name = if held == NONE {
                    "nothing".to_owned()
                } else {
                    naming.object(held)
                };
                let (kind, required) = match op {
                    Op::Free(_) => (ConflictKind::GripperOccupied, "free".to_owned()),
                    Op::Holding(_, t) if held == NONE => {
                        (ConflictKind::GripperEmpty, naming.object(term(t, args)))
                    }
                    Op::Holding(_, t) => (ConflictKind::WrongObject, naming.object(term(t, args))),
                    _ => (ConflictKind::GripperEmpty, "an object".to_owned()),
                };
                mk(
                    kind,
                    variable,
                    required.clone(),
                    if held == NONE {
                        "nothing".into()
                    } else {
                        held_name.clone()
                    },
                    format!("{gname} gripper holds {held_name}, requires {required}"),
                )
            }
            Op::Flag(f, v) => {
                let fname = naming.flag(f);
                let word = |b: bool| if b { "set" } else { "clear" };
                mk(
                    ConflictKind::Flag,
                    format!("flag:{fname}"),
                    word(v).into(),
                    word(!v).into(),
                    format!("flag {fname} is {}, requires {}", word(!v), word(v)),
                )
            }
            Op::FlagOf(t, v) => {
                let o = term(t, args);
                let (f, r) = c.receptacle_at(s.placement(o));
                let why = format!("{} is in the {}", naming.object(o), naming.receptacle(r));
                flag_conflict(mk, naming.flag(f), v, &why)
            }
            Op::FlagHere(v) => {
                let (f, r) = c.receptacle_at(here);
                let why = format!(
                    "the robot is at the {}'s reach region {}",
                    naming.receptacle(r),
                    naming.region(here)
                );
                flag_conflict(mk, naming.flag(f), v, &why)
            }
            Op::Here(t) => {
                let o = term(t, args);
                let oname = naming.object(o);
                let required = if here == NONE {
                    "the robot's region (none known)".to_owned()
                } else {
                    naming.region(here)
                };
                let holder = s
                    .grippers
                    .iter()
                    .position(|&h| h == o)
                    .map(|g| naming.gripper(g as u32));
                let p = s.placement(o);
                let (held, detail) = match (holder, p) {
                    (Some(g), _) => (
                        format!("held by {g}"),
                        format!(
                            "{oname} is held by the {g} gripper, requires resting in {required}"
                        ),
                    ),
                    (None, NONE) => (
                        "unknown".to_owned(),
                        format!("{oname} has no known place, requires {required}"),
                    ),
                    (None, r) => {
                        let r = naming.region(r);
                        (
                            r.clone(),
                            format!("{oname} rests in {r}, requires {required}"),
                        )
                    }
                };
                mk(
                    ConflictKind::ObjectNotHere,
                    format!("object:{oname}"),
                    required,
                    held,
                    detail,
                )
            }
            _ => mk(
                ConflictKind::BadState,
                "state".into(),
                String::new(),
                String::new(),
                "internal: an effect was checked".into(),
            ),
        }
    }

    /// Compiles a state for search; shares the verification conversion.
    pub(crate) fn search_state(
        &self,
        s: &RobotState,
        objects: &mut Extra,
        regions: &mut Extra,
    ) -> crate::error::Result<(CState, SearchCtx)> {
        let (cs, ctx) = self
            .compile_state(s, objects, regions)
            .map_err(crate::error::Error::InvalidState)?;
        Ok((cs, SearchCtx(ctx)))
    }

    pub(crate) fn names(&self) -> (&Names, &Names) {
        (&self.compiled.objects, &self.compiled.regions)
    }
}

/// What the general loop found.
struct Replayed {
    conflicts: Vec<Conflict>,
    /// The state before the first conflicting step.
    state_before: Option<CState>,
    /// `c_0 … c_n` when asked for.
    trace: Vec<CState>,
    /// The state after the last step replayed.
    last: CState,
}

/// What the edge rules found for one step, for the error path.
struct Rules {
    /// The last semantic step before it (or `after`), [`NONE`] for none.
    prev: u32,
    edge_ok: bool,
    /// Action steps stand between `prev` and the step.
    across_actions: bool,
    move_ok: bool,
    /// [`VerifyOptions::moving_actions`].
    moving_allowed: bool,
}

/// The compiled initial state's context, for search.
pub(crate) struct SearchCtx(StateCtx);

impl SearchCtx {
    pub(crate) fn gripper_extra(&self) -> &Extra {
        &self.0.grippers
    }
}

/// The rejection of an inconsistent initial state (step 0).
fn bad_state(initial: &RobotState, m: String) -> Rejection {
    Rejection {
        conflicts: vec![conflict(
            0,
            "",
            ConflictKind::BadState,
            "state".into(),
            "a consistent state".into(),
            m.clone(),
            m,
            Vec::new(),
        )],
        state_before: initial.clone(),
    }
}

fn step_number(i: usize) -> u32 {
    u32::try_from(i).map_or(u32::MAX, |i| i.saturating_add(1))
}

fn cut(s: &str) -> String {
    s.chars().take(80).collect()
}

#[cfg(test)]
pub(crate) mod tests {
    //! The edge rules on a small graph, in every replay: traced, the
    //! no-trace fast path (its record loop and its generic-node path) and
    //! collect-all.

    use super::*;
    use crate::id::ObjectId;
    use crate::node::{Delta, ParameterKind, Precondition, SkillNode};
    use crate::text::parse_plan;

    fn sid(s: &str) -> SkillId {
        SkillId::new(s).expect("valid")
    }

    fn node(id: &str, kind: SkillKind, pre: &str, delta: &str, next: &[&str]) -> SkillNode {
        let n = SkillNode::new(sid(id), kind, id)
            .with_precondition(pre.parse::<Precondition>().expect("pre"))
            .with_delta(delta.parse::<Delta>().expect("delta"));
        match kind {
            SkillKind::Semantic => n.with_successors(next.iter().map(|s| sid(s)).collect()),
            SkillKind::Action => n,
        }
    }

    /// Regions cupboard and table, one gripper, a cup. `pick-cup` may
    /// follow itself (a regrasp) but `place` may not follow it: the plan
    /// must drive first (either way); nothing may be followed by `wave`.
    /// `place` (a parameter) and `open-gripper` (CLEAR)
    /// and `return-to` (a parameter) are generic nodes of the fast path;
    /// the others are records.
    pub(crate) fn graph() -> SkillGraph {
        use SkillKind::{Action, Semantic};
        let to_table = "navigate-from-cupboard-to-table";
        let to_cupboard = "navigate-from-table-to-cupboard";
        SkillGraph::new(vec![
            node(
                "pick-cup",
                Semantic,
                "free(left), here(cup)",
                "ADD(left, cup)",
                &["pick-cup", to_table, to_cupboard],
            ),
            node(
                "place",
                Semantic,
                "holding(left, $object)",
                "SUB(left, $object)",
                &[to_cupboard],
            )
            .with_parameter("object", ParameterKind::Object),
            node(
                to_table,
                Semantic,
                "true",
                "MOVE(cupboard -> table)",
                &["place", to_cupboard],
            ),
            node(
                to_cupboard,
                Semantic,
                "true",
                "MOVE(table -> cupboard)",
                &["pick-cup", to_table],
            ),
            node("wave", Semantic, "true", "none", &[]),
            node("lift", Action, "true", "none", &[]),
            node("open-gripper", Action, "true", "CLEAR(left)", &[]),
            node(
                "return-to-cupboard",
                Action,
                "true",
                "MOVE(* -> cupboard)",
                &[],
            ),
            node("return-to", Action, "true", "MOVE(* -> $region)", &[])
                .with_parameter("region", ParameterKind::Region),
        ])
        .expect("valid graph")
    }

    pub(crate) fn at_cupboard() -> RobotState {
        let mut s = RobotState::new(Some(RegionId::new("cupboard").expect("r")), [left()]);
        s.placements.insert(
            ObjectId::new("cup").expect("o"),
            RegionId::new("cupboard").expect("r"),
        );
        s
    }

    pub(crate) fn left() -> GripperId {
        GripperId::new("left").expect("g")
    }

    /// Verifies in every replay, asserts they agree, returns the traced
    /// result.
    fn verify(
        g: &SkillGraph,
        c0: &RobotState,
        text: &str,
        opts: &VerifyOptions,
    ) -> Result<Verified, Rejection> {
        let plan = parse_plan(text).expect("plan").0;
        let traced = g.verify_with(c0, &plan, opts);
        let fast = g.verify_with(c0, &plan, &opts.clone().without_trace());
        let all = g.verify_with(c0, &plan, &opts.clone().collect_all());
        let all_fast = g.verify_with(c0, &plan, &opts.clone().collect_all().without_trace());
        match (&traced, &fast, &all, &all_fast) {
            (Ok(t), Ok(f), Ok(a), Ok(af)) => {
                assert_eq!(t.final_state, f.final_state, "{text}");
                assert_eq!(t, a, "{text}");
                assert_eq!(f, af, "{text}");
            }
            (Err(t), Err(f), Err(a), Err(af)) => {
                assert_eq!(t, f, "{text}");
                assert_eq!(a, af, "{text}");
                assert_eq!(t.conflicts[0], a.conflicts[0], "{text}");
                assert_eq!(t.state_before, a.state_before, "{text}");
            }
            _ => panic!("{text}: the replays disagree: {traced:?} {fast:?} {all:?} {all_fast:?}"),
        }
        traced
    }

    fn first(r: Result<Verified, Rejection>) -> (u32, ConflictKind, String) {
        let r = r.expect_err("rejected");
        let c = r.first().expect("a conflict");
        (c.step, c.kind, c.message.clone())
    }

    #[test]
    fn action_steps_do_not_stand_in_for_an_edge() {
        let g = graph();
        let c0 = at_cupboard();
        for opts in [
            VerifyOptions::default(),
            VerifyOptions::default().allow_moving_actions(),
        ] {
            // pick → place is no edge: a step between them changes nothing.
            assert_eq!(
                first(verify(&g, &c0, "pick-cup ; place(object=cup)", &opts)),
                (
                    2,
                    ConflictKind::NotAnEdge,
                    "step 2 place: no edge from pick-cup to place".into()
                )
            );
            assert_eq!(
                first(verify(&g, &c0, "pick-cup ; lift ; lift ; place(object=cup)", &opts)),
                (
                    4,
                    ConflictKind::NotAnEdge,
                    "step 4 place: no edge from pick-cup to place; the action steps between them do not replace an edge".into()
                )
            );
            // The same with a semantic record after action records (the
            // fast path's own loop, not its generic-node path).
            assert_eq!(
                first(verify(&g, &c0, "pick-cup ; lift ; wave", &opts)),
                (
                    3,
                    ConflictKind::NotAnEdge,
                    "step 3 wave: no edge from pick-cup to wave; the action steps between them do not replace an edge".into()
                )
            );
        }
    }

    #[test]
    fn an_action_skill_does_not_drive_after_a_semantic_step() {
        let g = graph();
        let c0 = at_cupboard();
        // Without the option: refused wherever it stands.
        let opts = VerifyOptions::default();
        for text in [
            "pick-cup ; return-to-cupboard ; place(object=cup)",
            "pick-cup ; return-to(region=table) ; place(object=cup)",
        ] {
            let (step, kind, message) = first(verify(&g, &c0, text, &opts));
            assert_eq!((step, kind), (2, ConflictKind::MovingAction), "{text}");
            assert!(
                message.ends_with(
                    "and action skills may not move the robot in this plan; use a navigation skill"
                ),
                "{message}"
            );
        }
        // With it: still refused after a semantic step.
        let opts = VerifyOptions::default().allow_moving_actions();
        assert_eq!(
            first(verify(&g, &c0, "pick-cup ; return-to(region=table) ; place(object=cup)", &opts)),
            (
                2,
                ConflictKind::MovingAction,
                "step 2 return-to: moves the robot to table after the semantic step pick-cup; action skills may move the robot only before the first semantic step of a recovery plan; use a navigation skill".into()
            )
        );
        let r = verify(&g, &c0, "pick-cup ; lift ; return-to-cupboard", &opts).expect_err("moving");
        let c = r.first().expect("a conflict");
        assert_eq!(
            (c.variable.as_str(), c.required.as_str(), c.held.as_str()),
            (
                "region",
                "no move by an action skill after a semantic step",
                "moved to cupboard"
            )
        );
    }

    #[test]
    fn recovery_between_edge_joined_steps_verifies() {
        let g = graph();
        let c0 = at_cupboard();
        let opts = VerifyOptions::default();
        // Reopen and regrasp: pick-cup → pick-cup is an edge.
        let ok =
            verify(&g, &c0, "pick-cup ; open-gripper ; lift ; pick-cup", &opts).expect("regrasp");
        assert_eq!(ok.steps, 4);
        let ok = verify(
            &g,
            &c0,
            "pick-cup ; lift ; navigate-from-cupboard-to-table ; lift ; place(object=cup)",
            &opts,
        )
        .expect("actions around the drive");
        assert_eq!(
            ok.final_state.placement(&ObjectId::new("cup").expect("o")),
            Some(&RegionId::new("table").expect("r"))
        );
    }

    #[test]
    fn a_moving_recovery_prefix_needs_the_option() {
        let g = graph();
        // Lost, holding the cup.
        let mut lost = at_cupboard();
        lost.region = None;
        lost.placements.clear();
        lost.set_occupancy(
            &left(),
            Occupancy::Holding(ObjectId::new("cup").expect("o")),
        );
        let text = "lift ; return-to(region=table) ; place(object=cup)";
        let (step, kind, _) = first(verify(&g, &lost, text, &VerifyOptions::default()));
        assert_eq!((step, kind), (2, ConflictKind::MovingAction));
        let allow = VerifyOptions::default().allow_moving_actions();
        verify(&g, &lost, text, &allow).expect("a recovery prefix");
        verify(
            &g,
            &lost,
            "return-to-cupboard ; return-to(region=table) ; place(object=cup)",
            &allow,
        )
        .expect("two moves in the prefix");
        // `after` seeds the last semantic step but does not end the
        // prefix; the first semantic step is still checked against it.
        let after = |n: &str| allow.clone().after(sid(n));
        verify(&g, &lost, text, &after("navigate-from-cupboard-to-table")).expect("edge to place");
        assert_eq!(
            first(verify(&g, &lost, text, &after("pick-cup"))),
            (
                3,
                ConflictKind::NotAnEdge,
                "step 3 place: no edge from pick-cup to place; the action steps between them do not replace an edge".into()
            )
        );
        // Edge checks off: neither rule applies.
        let loose = VerifyOptions {
            check_edges: false,
            ..VerifyOptions::default()
        };
        verify(
            &g,
            &at_cupboard(),
            "pick-cup ; return-to(region=table) ; place(object=cup)",
            &loose,
        )
        .expect("no edge rules");
    }

    #[test]
    fn collect_all_goes_on_across_the_rules() {
        let g = graph();
        let r = g
            .verify_with(
                &at_cupboard(),
                &parse_plan("pick-cup ; return-to-cupboard ; place(object=cup) ; no-such ; place(object=cup)")
                    .expect("plan")
                    .0,
                &VerifyOptions::default().collect_all(),
            )
            .expect_err("rejected");
        let got: Vec<(u32, ConflictKind)> = r.conflicts.iter().map(|c| (c.step, c.kind)).collect();
        // After the unknown step the last `place` is not edge-checked (it
        // may have been a semantic step); it holds nothing, though.
        assert_eq!(
            got,
            vec![
                (2, ConflictKind::MovingAction),
                (3, ConflictKind::NotAnEdge),
                (4, ConflictKind::UnknownSkill),
                (5, ConflictKind::GripperEmpty),
            ]
        );
    }

    /// A set-table kitchen with object-agnostic skills: the pick needs the
    /// receptacle its object is in open, the place the receptacle the
    /// robot reaches into.
    pub(crate) fn kitchen() -> (SkillGraph, RobotState) {
        use crate::id::{FlagId, ReceptacleId};
        use crate::vocab::SceneVocabulary;
        use SkillKind::Semantic;
        let r = |s: &str| RegionId::new(s).expect("region");
        let vocab = SceneVocabulary::default()
            .region(r("table"), &[])
            .region(r("fridge-front"), &[])
            .region(r("fridge"), &[])
            .object(ObjectId::new("milk").expect("o"), &[], Some(r("fridge")))
            .object(ObjectId::new("cup").expect("o"), &[], Some(r("table")))
            .gripper(left())
            .flag(FlagId::new("fridge-open").expect("f"))
            .receptacle(
                ReceptacleId::new("fridge").expect("rec"),
                &[],
                FlagId::new("fridge-open").expect("f"),
                Some(r("fridge")),
            )
            .inside(
                &ObjectId::new("milk").expect("o"),
                ReceptacleId::new("fridge").expect("rec"),
            );
        let nodes = vec![
            node(
                "pick",
                Semantic,
                "free(left), here($object), set(receptacle-of($object))",
                "ADD(left, $object)",
                &["navigate"],
            )
            .with_parameter("object", ParameterKind::Object),
            node(
                "place",
                Semantic,
                "holding(left, $object), set(receptacle-here())",
                "SUB(left, $object)",
                &["navigate"],
            )
            .with_parameter("object", ParameterKind::Object),
            node(
                "navigate",
                Semantic,
                "true",
                "MOVE(* -> $to)",
                &["pick", "place", "open-fridge"],
            )
            .with_parameter("to", ParameterKind::Region),
            node(
                "open-fridge",
                Semantic,
                "at(fridge-front), unset(fridge-open)",
                "SET(fridge-open)",
                &["navigate"],
            ),
        ];
        let g = SkillGraph::builder()
            .vocabulary(vocab.clone())
            .nodes(nodes)
            .build()
            .expect("graph");
        (g, vocab.initial_state(Some(r("table"))))
    }

    #[test]
    fn a_pick_needs_the_receptacle_its_object_is_in_open() {
        let (g, c0) = kitchen();
        let o = VerifyOptions::default();
        let skip = "navigate(to=fridge); pick(object=milk)";
        let (step, kind, message) = first(verify(&g, &c0, skip, &o));
        assert_eq!((step, kind), (2, ConflictKind::Flag));
        assert_eq!(
            message,
            "step 2 pick: flag fridge-open is clear, requires set (milk is in the fridge)"
        );
        let r = verify(&g, &c0, skip, &o).expect_err("rejected");
        let c = &r.conflicts[0];
        assert_eq!(
            (c.variable.as_str(), c.required.as_str(), c.held.as_str()),
            ("flag:fridge-open", "set", "clear")
        );
        // Opened first, the pick verifies; the cup on the table needs no
        // receptacle, and milk out of the fridge none either.
        let opened = "navigate(to=fridge-front); open-fridge; navigate(to=fridge); \
                      pick(object=milk); navigate(to=table); place(object=milk)";
        verify(&g, &c0, opened, &o).expect("verifies");
        verify(&g, &c0, "pick(object=cup)", &o).expect("verifies");
        let mut out = c0.clone();
        out.placements.insert(
            ObjectId::new("milk").expect("o"),
            RegionId::new("table").expect("r"),
        );
        verify(&g, &out, "pick(object=milk)", &o).expect("verifies");
    }

    #[test]
    fn a_place_into_a_closed_receptacle_is_refused() {
        let (g, c0) = kitchen();
        let o = VerifyOptions::default();
        let plan = "pick(object=cup); navigate(to=fridge); place(object=cup)";
        let (step, kind, message) = first(verify(&g, &c0, plan, &o));
        assert_eq!((step, kind), (3, ConflictKind::Flag));
        assert_eq!(
            message,
            "step 3 place: flag fridge-open is clear, requires set (the robot is at the fridge's reach region fridge)"
        );
        let open = "navigate(to=fridge-front); open-fridge; navigate(to=table); pick(object=cup); \
                    navigate(to=fridge); place(object=cup)";
        let ok = verify(&g, &c0, open, &o).expect("verifies");
        assert_eq!(
            ok.final_state
                .placements
                .get(&ObjectId::new("cup").expect("o")),
            Some(&RegionId::new("fridge").expect("r"))
        );
    }
}
