//! Symbolic search over (last node, state): bridges to a node's
//! precondition and full plans to goal conditions.
//!
//! Breadth-first, so the first answer is a shortest one (fewest steps);
//! ties go to the earlier node in declaration order, then the earlier
//! grounding. Object-agnostic nodes are grounded over the scene's objects
//! and regions (the vocabulary's when the graph has one, else every name
//! the graph and the state mention). Moves obey the same rules as
//! verification ([`crate::verify`]) — each semantic step joined by an edge
//! to the last semantic step before it, across any action steps the search
//! inserts; action skills that move the robot only before the first
//! semantic step and only with [`SearchOptions::moving_actions`];
//! preconditions with what deltas imply — so every result verifies with
//! the matching [`VerifyOptions`](crate::VerifyOptions) (`after`,
//! `check_edges`, `moving_actions`).
//!
//! A search state is (state, last semantic step, moving actions still
//! allowed): two paths to the same robot state that end on different
//! semantic steps continue differently.

use std::collections::VecDeque;

use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

use crate::compile::{ABSENT, CState, Extra, NONE, View};
use crate::error::{Error, NoPathReason, Result};
use crate::graph::SkillGraph;
use crate::id::SkillId;
use crate::node::{ParameterKind, SkillKind};
use crate::plan::{Argument, Goal, Plan, PlanStep};
use crate::replay::Chain;
use crate::state::{Occupancy, RobotState};

/// The most grounded actions a search may consider.
const MAX_GROUNDED: usize = 1_000_000;

/// Bounds and vocabulary of a search.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct SearchOptions {
    /// The longest plan considered.
    pub max_depth: usize,
    /// The most states expanded.
    pub max_expansions: usize,
    /// Use semantic skills.
    pub semantic: bool,
    /// Use action skills.
    pub actions: bool,
    /// Apply the edge rules of verification: each semantic step joined to
    /// the last semantic step before it, moving actions only in a
    /// recovery prefix.
    pub check_edges: bool,
    /// The node that ran just before the first step (its edges constrain
    /// the first semantic step).
    pub after: Option<SkillId>,
    /// Action skills that move the robot may open the plan, before its
    /// first semantic step, as with
    /// [`VerifyOptions::moving_actions`](crate::VerifyOptions::moving_actions).
    /// Off by default: the search never uses them.
    #[serde(default)]
    pub moving_actions: bool,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            max_depth: 24,
            max_expansions: 200_000,
            semantic: true,
            actions: true,
            check_edges: true,
            after: None,
            moving_actions: false,
        }
    }
}

impl SearchOptions {
    /// Semantic skills only (the planning vocabulary).
    #[must_use]
    pub fn semantic_only(mut self) -> Self {
        self.actions = false;
        self
    }

    /// Sets the depth bound.
    #[must_use]
    pub fn max_depth(mut self, d: usize) -> Self {
        self.max_depth = d;
        self
    }

    /// Sets the expansion bound.
    #[must_use]
    pub fn max_expansions(mut self, n: usize) -> Self {
        self.max_expansions = n;
        self
    }

    /// Constrains the first semantic step by the edges of `node`.
    #[must_use]
    pub fn after(mut self, node: SkillId) -> Self {
        self.after = Some(node);
        self
    }

    /// Lets action skills that move the robot open the plan
    /// ([`moving_actions`](Self::moving_actions)).
    #[must_use]
    pub fn allow_moving_actions(mut self) -> Self {
        self.moving_actions = true;
        self
    }
}

struct Grounded {
    node: u32,
    args: std::ops::Range<usize>,
}

struct Space<'g> {
    g: &'g SkillGraph,
    actions: Vec<Grounded>,
    args: Vec<u32>,
    objects: Extra,
    regions: Extra,
}

impl<'g> Space<'g> {
    fn new(
        g: &'g SkillGraph,
        opts_semantic: bool,
        opts_actions: bool,
        objects: Extra,
        regions: Extra,
    ) -> Result<Self> {
        let c = &g.compiled;
        let (obj_names, reg_names) = g.names();
        let (objs, regs): (Vec<u32>, Vec<u32>) = match g.vocabulary() {
            Some(v) => (
                v.objects
                    .iter()
                    .filter_map(|o| obj_names.get(o.id.as_str()))
                    .collect(),
                v.regions
                    .iter()
                    .filter_map(|r| reg_names.get(r.id.as_str()))
                    .collect(),
            ),
            None => (
                (0..objects.len(obj_names)).collect(),
                (0..regions.len(reg_names)).collect(),
            ),
        };
        let mut s = Space {
            g,
            actions: Vec::new(),
            args: Vec::new(),
            objects,
            regions,
        };
        for (i, n) in c.nodes.iter().enumerate() {
            let allowed = match n.kind {
                SkillKind::Semantic => opts_semantic,
                SkillKind::Action => opts_actions,
            };
            if !allowed {
                continue;
            }
            let kinds = c.param_kinds(n);
            let domains: Vec<&[u32]> = kinds
                .iter()
                .map(|k| match k {
                    ParameterKind::Object => objs.as_slice(),
                    ParameterKind::Region => regs.as_slice(),
                })
                .collect();
            if domains.iter().any(|d| d.is_empty()) {
                continue;
            }
            let mut idx = vec![0usize; domains.len()];
            loop {
                let start = s.args.len();
                s.args.extend(idx.iter().zip(&domains).map(|(&k, d)| d[k]));
                s.actions.push(Grounded {
                    node: i as u32,
                    args: start..s.args.len(),
                });
                if s.actions.len() > MAX_GROUNDED {
                    return Err(Error::TooLarge("more than a million grounded actions"));
                }
                let mut k = 0;
                while k < idx.len() {
                    idx[k] += 1;
                    if idx[k] < domains[k].len() {
                        break;
                    }
                    idx[k] = 0;
                    k += 1;
                }
                if k == idx.len() {
                    break;
                }
            }
        }
        Ok(s)
    }

    fn step(&self, a: &Grounded) -> PlanStep {
        let c = &self.g.compiled;
        let n = &c.nodes[a.node as usize];
        let names = c.param_names(n);
        let kinds = c.param_kinds(n);
        let mut step = PlanStep::new(self.g.nodes()[a.node as usize].id.clone());
        for ((name, kind), &v) in names.iter().zip(kinds).zip(&self.args[a.args.clone()]) {
            let value = match kind {
                ParameterKind::Object => self.objects.name(&c.objects, v),
                ParameterKind::Region => self.regions.name(&c.regions, v),
            };
            step.args
                .push(Argument::new(name.clone(), value.unwrap_or("?")));
        }
        step
    }
}

struct Entry {
    state: CState,
    chain: Chain,
    parent: u32,
    action: u32,
    depth: u32,
}

/// Breadth-first search; returns the index of the first entry accepted by
/// `goal`, with the arena. With `opts.check_edges` the chains carry the
/// edge rules; without, they stay as given.
fn bfs(
    space: &Space<'_>,
    start: Vec<(CState, Chain)>,
    opts: &SearchOptions,
    mut goal: impl FnMut(&CState, Chain) -> bool,
    mut on_apply: impl FnMut(u32),
) -> std::result::Result<(Vec<Entry>, usize), (NoPathReason, usize)> {
    let c = &space.g.compiled;
    let mut arena: Vec<Entry> = Vec::new();
    let mut seen: FxHashMap<(Chain, CState), ()> = FxHashMap::default();
    let mut queue = VecDeque::new();
    for (state, chain) in start {
        if seen.insert((chain, state.clone()), ()).is_some() {
            continue;
        }
        let ix = arena.len();
        let hit = goal(&state, chain);
        arena.push(Entry {
            state,
            chain,
            parent: u32::MAX,
            action: u32::MAX,
            depth: 0,
        });
        if hit {
            return Ok((arena, ix));
        }
        queue.push_back(ix);
    }
    let mut expanded = 0usize;
    let mut depth_cut = false;
    while let Some(ix) = queue.pop_front() {
        if arena[ix].depth as usize >= opts.max_depth {
            depth_cut = true;
            continue;
        }
        if expanded >= opts.max_expansions {
            return Err((NoPathReason::ExpansionLimit, expanded));
        }
        expanded += 1;
        for (ai, a) in space.actions.iter().enumerate() {
            let n = &c.nodes[a.node as usize];
            let args = &space.args[a.args.clone()];
            let (chain, state) = (arena[ix].chain, &arena[ix].state);
            let semantic = n.kind == SkillKind::Semantic;
            if opts.check_edges && !chain.admits(c, a.node) {
                continue;
            }
            if !c.all_hold(n, args, state) {
                continue;
            }
            on_apply(a.node);
            let mut next = state.clone();
            c.apply(n, args, &mut next);
            let mut next_chain = chain;
            if opts.check_edges {
                next_chain.after_step(a.node, semantic);
            }
            let key = (next_chain, next);
            if seen.contains_key(&key) {
                continue;
            }
            let next = key.1.clone();
            seen.insert(key, ());
            let hit = goal(&next, next_chain);
            let depth = arena[ix].depth + 1;
            arena.push(Entry {
                state: next,
                chain: next_chain,
                parent: ix as u32,
                action: ai as u32,
                depth,
            });
            let new = arena.len() - 1;
            if hit {
                return Ok((arena, new));
            }
            queue.push_back(new);
        }
    }
    Err((
        if depth_cut {
            NoPathReason::DepthLimit
        } else {
            NoPathReason::Exhausted
        },
        expanded,
    ))
}

fn path(space: &Space<'_>, arena: &[Entry], mut ix: usize) -> Plan {
    let mut steps = Vec::new();
    while arena[ix].parent != u32::MAX {
        steps.push(space.step(&space.actions[arena[ix].action as usize]));
        ix = arena[ix].parent as usize;
    }
    steps.reverse();
    Plan(steps)
}

impl SkillGraph {
    /// The edge rules' state before the first step.
    fn start_chain(&self, opts: &SearchOptions) -> Chain {
        if !opts.check_edges {
            return Chain {
                prev: NONE,
                moving: true,
            };
        }
        let prev = match &opts.after {
            Some(a) => match self.index_of(a.as_str()) {
                Some(i) if self.compiled.nodes[i as usize].kind == SkillKind::Semantic => i,
                _ => NONE,
            },
            None => NONE,
        };
        Chain {
            prev,
            moving: opts.moving_actions,
        }
    }

    /// The shortest sequence of steps from `from` after which `target` can
    /// run: its precondition holds and the edge rules admit it — a
    /// semantic target is joined by an edge to the last semantic step of
    /// the bridge (or to `options.after` when the bridge has none, however
    /// many action steps it inserts), and a target that is a moving action
    /// needs a bridge of action steps only and `options.moving_actions`.
    /// The result does not include `target`; it is empty when `target` can
    /// run at once. `bridge ++ [target]` verifies with the matching
    /// [`VerifyOptions`](crate::VerifyOptions).
    ///
    /// # Errors
    /// [`Error::Unknown`] for an unknown target node or a target argument
    /// naming no parameter; [`Error::InvalidState`] for an inconsistent
    /// state; [`Error::NoPath`] when the bounded search finds nothing;
    /// [`Error::TooLarge`] when grounding explodes.
    pub fn bridge(
        &self,
        from: &RobotState,
        target: &PlanStep,
        options: &SearchOptions,
    ) -> Result<Plan> {
        let t = self
            .index_of(target.node.as_str())
            .ok_or_else(|| Error::Unknown {
                what: "skill",
                name: target.node.to_string(),
            })?;
        let c = &self.compiled;
        let tn = &c.nodes[t as usize];
        let mut objects = Extra::default();
        let mut regions = Extra::default();
        let mut targs = Vec::new();
        for (name, kind) in c.param_names(tn).iter().zip(c.param_kinds(tn)) {
            let a = target
                .args
                .iter()
                .find(|a| &a.name == name)
                .ok_or_else(|| Error::Unknown {
                    what: "argument",
                    name: format!("{name} of {}", target.node),
                })?;
            targs.push(match kind {
                ParameterKind::Object => objects.intern(&c.objects, &a.value),
                ParameterKind::Region => regions.intern(&c.regions, &a.value),
            });
        }
        let (cs, _ctx) = self.search_state(from, &mut objects, &mut regions)?;
        let space = Space::new(self, options.semantic, options.actions, objects, regions)?;
        let goal = |s: &CState, chain: Chain| {
            (!options.check_edges || chain.admits(c, t)) && c.all_hold(tn, &targs, s)
        };
        let start = vec![(cs, self.start_chain(options))];
        match bfs(&space, start, options, goal, |_| {}) {
            Ok((arena, ix)) => Ok(path(&space, &arena, ix)),
            Err((reason, expanded)) => Err(Error::NoPath { reason, expanded }),
        }
    }

    /// The shortest plan from `from` to a state where every goal holds.
    ///
    /// # Errors
    /// [`Error::InvalidState`] for an inconsistent state; [`Error::NoPath`]
    /// when the bounded search finds nothing; [`Error::TooLarge`] when
    /// grounding explodes.
    pub fn plan_to_goals(
        &self,
        from: &RobotState,
        goals: &[Goal],
        options: &SearchOptions,
    ) -> Result<Plan> {
        let c = &self.compiled;
        let mut objects = Extra::default();
        let mut regions = Extra::default();
        // Goals as index tests; names the state and graph do not know can
        // still be goal values (they simply never hold unless already true).
        enum G {
            At(u32, u32),
            Grip(u32, u32),
            AllFree,
            Robot(u32),
            Flag(u32, bool),
            Const(bool),
        }
        let mut compiled_goals = Vec::new();
        for g in goals {
            compiled_goals.push(match g {
                Goal::ObjectAt(p) => G::At(
                    objects.intern(&c.objects, p.object.as_str()),
                    regions.intern(&c.regions, p.region.as_str()),
                ),
                Goal::RobotAt(r) => G::Robot(regions.intern(&c.regions, r.as_str())),
                Goal::AllGrippersFree => G::AllFree,
                Goal::Flag(f) => match c.flags.get(f.flag.as_str()) {
                    Some(fi) => G::Flag(fi, f.value),
                    None => G::Const(from.flag(&f.flag) == f.value),
                },
                Goal::Gripper(gs) => match gs.occupancy {
                    Occupancy::Free => G::Grip(u32::MAX, 0),
                    Occupancy::Holding(ref o) => {
                        G::Grip(u32::MAX, objects.intern(&c.objects, o.as_str()))
                    }
                },
            });
        }
        let (cs, ctx) = self.search_state(from, &mut objects, &mut regions)?;
        // Gripper goals need the state's gripper numbering.
        for (g, cg) in goals.iter().zip(compiled_goals.iter_mut()) {
            if let (Goal::Gripper(gs), G::Grip(slot, o)) = (g, cg) {
                match ctx.gripper_extra().get(&c.grippers, gs.gripper.as_str()) {
                    Some(gi) => {
                        *slot = gi;
                        if gs.occupancy == Occupancy::Free {
                            *o = NONE;
                        }
                    }
                    None => {
                        return Err(Error::Unknown {
                            what: "gripper",
                            name: gs.gripper.to_string(),
                        });
                    }
                }
            }
        }
        let space = Space::new(self, options.semantic, options.actions, objects, regions)?;
        let goal = |s: &CState, _chain: Chain| {
            compiled_goals.iter().all(|g| match *g {
                G::At(o, r) => s.placement(o) == r,
                G::Grip(gi, o) => s.gripper(gi) == o,
                G::AllFree => s.grippers.iter().all(|&h| h == NONE || h == ABSENT),
                G::Robot(r) => s.region() == r,
                G::Flag(f, v) => s.flag(f) == v,
                G::Const(b) => b,
            })
        };
        let start = vec![(cs, self.start_chain(options))];
        match bfs(&space, start, options, goal, |_| {}) {
            Ok((arena, ix)) => Ok(path(&space, &arena, ix)),
            Err((reason, expanded)) => Err(Error::NoPath { reason, expanded }),
        }
    }
}

/// Which nodes some plan from `initial` runs; `None` when more than
/// `max_states` states are reachable.
pub(crate) fn reachable_nodes(
    g: &SkillGraph,
    initial: &[RobotState],
    max_states: usize,
) -> Option<Vec<bool>> {
    let c = &g.compiled;
    let mut objects = Extra::default();
    let mut regions = Extra::default();
    let mut starts = Vec::new();
    for s in initial {
        let (cs, _) = g.search_state(s, &mut objects, &mut regions).ok()?;
        starts.push(cs);
    }
    // Compiled states must agree on vector sizes across starts.
    let n_obj = objects.len(&c.objects) as usize;
    for s in &mut starts {
        s.placements.resize(n_obj, NONE);
    }
    let space = Space::new(g, true, true, objects, regions).ok()?;
    // A recovery prefix may move the robot by action skills.
    let opts = SearchOptions {
        max_depth: usize::MAX,
        max_expansions: max_states,
        moving_actions: true,
        ..SearchOptions::default()
    };
    let start = g.start_chain(&opts);
    let mut reached = vec![false; c.nodes.len()];
    let result = bfs(
        &space,
        starts.into_iter().map(|s| (s, start)).collect(),
        &opts,
        |_, _| false,
        |n| reached[n as usize] = true,
    );
    match result {
        Err((NoPathReason::Exhausted, _)) => Some(reached),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::id::{ObjectId, RegionId};
    use crate::state::Placement;
    use crate::verify::VerifyOptions;
    use crate::verify::tests::{at_cupboard, graph, kitchen, left};

    fn sid(s: &str) -> SkillId {
        SkillId::new(s).expect("valid")
    }

    fn holding_cup(region: Option<&str>) -> RobotState {
        let mut s = at_cupboard();
        s.region = region.map(|r| RegionId::new(r).expect("r"));
        s.placements.clear();
        s.set_occupancy(
            &left(),
            Occupancy::Holding(ObjectId::new("cup").expect("o")),
        );
        s
    }

    /// An inserted action step does not reset the last semantic step: the
    /// bridge to `place` after `pick-cup` must drive, not lift.
    #[test]
    fn a_bridge_joins_its_target_to_the_last_semantic_step() {
        let g = graph();
        let from = holding_cup(Some("table"));
        let target = PlanStep::new(sid("place")).with_arg("object", "cup");
        for opts in [
            SearchOptions::default(),
            SearchOptions::default().allow_moving_actions(),
        ] {
            let opts = opts.after(sid("pick-cup"));
            let b = g.bridge(&from, &target, &opts).expect("bridge");
            assert_eq!(
                b.to_string(),
                "navigate-from-table-to-cupboard\nnavigate-from-cupboard-to-table"
            );
            let mut full = b.0;
            full.push(target.clone());
            let v = VerifyOptions {
                moving_actions: opts.moving_actions,
                ..VerifyOptions::default()
            }
            .after(sid("pick-cup"));
            g.verify_with(&from, &full, &v).expect("verifies");
        }
        // Without `after` the target runs at once.
        assert!(
            g.bridge(&from, &target, &SearchOptions::default())
                .expect("empty")
                .is_empty()
        );
    }

    #[test]
    fn moving_actions_only_where_the_options_allow() {
        let g = graph();
        let lost = holding_cup(None);
        let goals = [Goal::ObjectAt(Placement {
            object: ObjectId::new("cup").expect("o"),
            region: RegionId::new("table").expect("r"),
        })];
        let e = g.plan_to_goals(&lost, &goals, &SearchOptions::default());
        assert!(
            matches!(
                e,
                Err(Error::NoPath {
                    reason: NoPathReason::Exhausted,
                    ..
                })
            ),
            "{e:?}"
        );
        let p = g
            .plan_to_goals(
                &lost,
                &goals,
                &SearchOptions::default().allow_moving_actions(),
            )
            .expect("a recovery prefix");
        assert_eq!(p.to_string(), "return-to(region=table)\nplace(object=cup)");
        let allow = VerifyOptions::default().allow_moving_actions();
        g.verify_with(&lost, &p, &allow).expect("verifies");
        // A moving action as the target: only with the option, and only
        // while no semantic step has run.
        let target = PlanStep::new(sid("return-to-cupboard"));
        let c0 = at_cupboard();
        assert!(matches!(
            g.bridge(&c0, &target, &SearchOptions::default()),
            Err(Error::NoPath { .. })
        ));
        let opts = SearchOptions::default().allow_moving_actions();
        assert!(g.bridge(&c0, &target, &opts).expect("at once").is_empty());
    }

    #[test]
    fn search_opens_the_receptacle_it_reaches_into() {
        use crate::plan::Goal;
        let (g, c0) = kitchen();
        let goal = Goal::ObjectAt(Placement {
            object: ObjectId::new("milk").expect("o"),
            region: RegionId::new("table").expect("r"),
        });
        let plan = g
            .plan_to_goals(&c0, &[goal], &SearchOptions::default())
            .expect("a plan");
        let text: Vec<String> = plan.iter().map(ToString::to_string).collect();
        assert_eq!(
            text,
            [
                "navigate(to=fridge-front)",
                "open-fridge",
                "navigate(to=fridge)",
                "pick(object=milk)",
                "navigate(to=table)",
                "place(object=milk)"
            ]
        );
    }
}
