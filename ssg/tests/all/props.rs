//! Property tests: verification against a plain reference simulation,
//! trace soundness, round trips, search soundness, derivation completeness
//! and no panics on hostile text.

use momastage_ssg::{
    ConflictKind, Delta, Goal, GripperChange, GripperCondition, Occupancy, ParameterKind,
    Placement, Plan, PlanStep, Precondition, RegionCondition, RobotState, SearchOptions,
    SkillGraph, SkillKind, SkillNode, Term, parse_plan, validate_nodes,
};
use proptest::prelude::*;

use crate::kitchen::{fid, gid, oid, rid, sid};

const REGIONS: [&str; 3] = ["r0", "r1", "r2"];
const OBJECTS: [&str; 3] = ["o0", "o1", "o2"];
const GRIPPERS: [&str; 2] = ["g0", "g1"];
const FLAGS: [&str; 2] = ["f0", "f1"];

/// Decodes bytes into a node that passes validation.
fn decode_node(i: usize, bytes: &[u8], n_nodes: usize) -> SkillNode {
    let mut k = 0usize;
    let mut next = || {
        let b = bytes[k % bytes.len()];
        k += 1;
        b as usize
    };
    let kind = if next() % 4 == 0 {
        SkillKind::Action
    } else {
        SkillKind::Semantic
    };
    let has_param = next() % 3 == 0;
    let obj = |x: usize| {
        if has_param && x.is_multiple_of(4) {
            Term::param("x")
        } else {
            Term::named(OBJECTS[x % 3])
        }
    };
    let mut node = SkillNode::new(sid(&format!("n{i}")), kind, format!("node {i}"));
    if has_param {
        node = node.with_parameter("x", ParameterKind::Object);
    }
    let mut pre = Precondition::default();
    let mut delta = Delta::default();
    let rsel = next();
    pre.region = match rsel % 4 {
        1 => RegionCondition::Equals(Term::named(REGIONS[next() % 3])),
        2 => RegionCondition::OneOf(vec![
            Term::named(REGIONS[next() % 3]),
            Term::named(REGIONS[next() % 3]),
        ]),
        _ => RegionCondition::Any,
    };
    if next() % 3 == 0 {
        let from = match (&pre.region, next() % 2) {
            (RegionCondition::Equals(t), 0) => Some(t.clone()),
            (RegionCondition::OneOf(ts), 0) => Some(ts[0].clone()),
            (RegionCondition::Any, 0) => Some(Term::named(REGIONS[next() % 3])),
            _ => None,
        };
        delta = delta.moving(from, Term::named(REGIONS[next() % 3]));
    }
    let mut held_named: Vec<Term> = Vec::new();
    for g in GRIPPERS {
        let c = next() % 6;
        let change = match c {
            0 => Some(GripperChange::Add(obj(next()))),
            1 => Some(GripperChange::Sub(obj(next()))),
            2 => Some(GripperChange::Clear),
            _ => None,
        };
        let req_sel = next() % 6;
        let req = match (&change, req_sel) {
            (Some(GripperChange::Add(_)), 0) => Some(GripperCondition::Free),
            (Some(GripperChange::Sub(t)), 0) => Some(GripperCondition::Holding(t.clone())),
            (Some(GripperChange::Clear), 0) => Some(GripperCondition::HoldingAny),
            (Some(_), _) => None,
            (None, 0) => Some(GripperCondition::Free),
            (None, 1) => Some(GripperCondition::Holding(obj(next()))),
            (None, 2) => Some(GripperCondition::HoldingAny),
            (None, 3) => Some(GripperCondition::Any),
            _ => None,
        };
        let req = match req {
            Some(GripperCondition::Holding(t))
                if matches!(t, Term::Named(_)) && held_named.contains(&t) =>
            {
                Some(GripperCondition::HoldingAny)
            }
            other => other,
        };
        if let Some(GripperCondition::Holding(t)) = &req {
            held_named.push(t.clone());
        }
        if let Some(r) = req {
            pre = pre.gripper(gid(g), r);
        }
        if let Some(ch) = change {
            delta = delta.change(gid(g), ch);
        }
    }
    for f in FLAGS {
        match next() % 3 {
            0 => pre = pre.flag(fid(f), true),
            1 => pre = pre.flag(fid(f), false),
            _ => {}
        }
        match next() % 4 {
            0 => delta = delta.flag(fid(f), true),
            1 => delta = delta.flag(fid(f), false),
            _ => {}
        }
    }
    if next() % 3 == 0 {
        pre = pre.here(obj(next()));
    }
    if next() % 2 == 1 {
        let mask = next();
        node = node.with_successors(
            (0..n_nodes)
                .filter(|j| mask & (1 << (j % 8)) != 0)
                .map(|j| sid(&format!("n{j}")))
                .collect(),
        );
    }
    node.with_precondition(pre).with_delta(delta)
}

fn arb_nodes(max: usize) -> impl Strategy<Value = Vec<SkillNode>> {
    prop::collection::vec(prop::collection::vec(any::<u8>(), 32), 1..=max).prop_map(|specs| {
        let n = specs.len();
        specs
            .iter()
            .enumerate()
            .map(|(i, b)| decode_node(i, b, n))
            .collect()
    })
}

fn arb_state() -> impl Strategy<Value = RobotState> {
    (
        0usize..4,
        1usize..=2,
        prop::collection::vec(0usize..5, 2),
        prop::collection::vec(0usize..5, 3),
        prop::collection::vec(0usize..3, 2),
    )
        .prop_map(|(region, ngrip, occ, places, flags)| {
            let mut s = RobotState::new(
                if region == 0 {
                    None
                } else {
                    Some(rid(REGIONS[region - 1]))
                },
                GRIPPERS[..ngrip].iter().map(|g| gid(g)),
            );
            let mut held = Vec::new();
            for (g, &o) in GRIPPERS[..ngrip].iter().zip(&occ) {
                if o < 3 && !held.contains(&o) {
                    held.push(o);
                    s.set_occupancy(&gid(g), Occupancy::Holding(oid(OBJECTS[o])));
                }
            }
            for (o, &p) in places.iter().enumerate() {
                if p < 3 && !held.contains(&o) {
                    s.placements.insert(oid(OBJECTS[o]), rid(REGIONS[p]));
                }
            }
            for (f, &v) in FLAGS.iter().zip(&flags) {
                if v < 2 {
                    s.flags.insert(fid(f), v == 1);
                }
            }
            s
        })
}

fn arb_plan(n_nodes: usize) -> impl Strategy<Value = Vec<(usize, usize)>> {
    prop::collection::vec((0..=n_nodes, 0usize..16), 0..10)
}

fn to_plan(nodes: &[SkillNode], raw: &[(usize, usize)]) -> Vec<PlanStep> {
    raw.iter()
        .map(|&(n, a)| {
            if n >= nodes.len() {
                return PlanStep::new(sid("zz-unknown"));
            }
            let mut s = PlanStep::new(nodes[n].id.clone());
            if !nodes[n].parameters.is_empty() && a % 5 != 0 {
                s = s.with_arg("x", OBJECTS[a % 3]);
            }
            s
        })
        .collect()
}

/// A plan that mostly runs: at each step, unless `a % 4 == 0`, a node whose
/// precondition holds in the reference replay is taken, so the plan gets
/// past the preconditions and the edge rules decide.
fn walk_plan(nodes: &[SkillNode], c0: &RobotState, raw: &[(usize, usize)]) -> Vec<PlanStep> {
    let mut s = c0.clone();
    let mut plan = Vec::with_capacity(raw.len());
    for &(n, a) in raw {
        let steps = to_plan(nodes, &[(n, a)]);
        // An argument for every parameter (`to_plan` leaves it out when
        // `a % 5 == 0`).
        let bound = if a % 5 == 0 { a + 1 } else { a };
        let runnable: Vec<(usize, PlanStep)> = (0..nodes.len())
            .map(|k| (k, to_plan(nodes, &[(k, bound)]).remove(0)))
            .filter(|(k, step)| ref_check(&nodes[*k], step, &s).is_none())
            .collect();
        let (node, step) = if a % 4 != 0 && !runnable.is_empty() {
            let (k, step) = runnable[n % runnable.len()].clone();
            (Some(k), step)
        } else {
            (Some(n).filter(|&n| n < nodes.len()), steps[0].clone())
        };
        if let Some(k) = node
            && step.args.len() == nodes[k].parameters.len()
            && ref_check(&nodes[k], &step, &s).is_none()
        {
            s = ref_apply(&nodes[k], &step, &s);
        }
        plan.push(step);
    }
    plan
}

/// `node` without what makes the fast path interpret it (a parameter,
/// several allowed regions, CLEAR), when the result is still valid: the
/// fast path's own loop then replays it.
fn as_record(node: &SkillNode) -> SkillNode {
    let pre = node.precondition.to_string().replace("$x", "o0");
    let pre = match (pre.find("in("), pre.find(" | ")) {
        (Some(a), Some(b)) if a < b => {
            let end = pre[a..].find(')').map_or(pre.len(), |e| a + e + 1);
            format!("{}at({}){}", &pre[..a], &pre[a + 3..b], &pre[end..])
        }
        _ => pre,
    };
    let delta = node.delta.to_string().replace("$x", "o0");
    let kept: Vec<&str> = delta
        .split(", ")
        .filter(|c| !c.starts_with("CLEAR(") && *c != "none")
        .collect();
    let delta = if kept.is_empty() {
        "none".to_owned()
    } else {
        kept.join(", ")
    };
    let mut out = node.clone();
    out.parameters.clear();
    match (pre.parse::<Precondition>(), delta.parse::<Delta>()) {
        (Ok(p), Ok(d)) => {
            out.precondition = p;
            out.delta = d;
        }
        _ => return node.clone(),
    }
    if validate_nodes(std::slice::from_ref(&out), None).is_empty() {
        out
    } else {
        node.clone()
    }
}

// ---- the reference simulation: the documented semantics, written plainly ----

fn resolve(t: &Term, step: &PlanStep) -> String {
    match t {
        Term::Named(n) => n.clone(),
        Term::Param(p) => step
            .args
            .iter()
            .find(|a| &a.name == p)
            .map(|a| a.value.clone())
            .unwrap_or_default(),
    }
}

fn holding(s: &RobotState, g: &str) -> Option<Option<String>> {
    s.occupancy(&gid(g))
        .map(|o| o.held().map(|h| h.to_string()))
}

fn ref_check(node: &SkillNode, step: &PlanStep, s: &RobotState) -> Option<ConflictKind> {
    let region = s.region.as_ref().map(|r| r.to_string());
    match &node.precondition.region {
        RegionCondition::Any => {}
        RegionCondition::Equals(t) => {
            if region.as_deref() != Some(resolve(t, step).as_str()) {
                return Some(ConflictKind::RegionMismatch);
            }
        }
        RegionCondition::OneOf(ts) => {
            if !ts
                .iter()
                .any(|t| region.as_deref() == Some(resolve(t, step).as_str()))
            {
                return Some(ConflictKind::RegionMismatch);
            }
        }
    }
    if let Some(m) = &node.delta.region
        && let Some(f) = &m.from
        && region.as_deref() != Some(resolve(f, step).as_str())
    {
        return Some(ConflictKind::RegionMismatch);
    }
    let grip = |g: &str, cond: &GripperCondition| -> Option<ConflictKind> {
        let Some(h) = holding(s, g) else {
            return Some(ConflictKind::UnknownGripper);
        };
        match (cond, h) {
            (GripperCondition::Any, _) => None,
            (GripperCondition::Free, None) => None,
            (GripperCondition::Free, Some(_)) => Some(ConflictKind::GripperOccupied),
            (GripperCondition::HoldingAny | GripperCondition::Holding(_), None) => {
                Some(ConflictKind::GripperEmpty)
            }
            (GripperCondition::HoldingAny, Some(_)) => None,
            (GripperCondition::Holding(t), Some(o)) => {
                (o != resolve(t, step)).then_some(ConflictKind::WrongObject)
            }
        }
    };
    for r in &node.precondition.grippers {
        if r.condition == GripperCondition::Any {
            continue;
        }
        if let Some(k) = grip(r.gripper.as_str(), &r.condition) {
            return Some(k);
        }
    }
    for d in &node.delta.grippers {
        let cond = match &d.change {
            GripperChange::Add(_) => GripperCondition::Free,
            GripperChange::Sub(t) => GripperCondition::Holding(t.clone()),
            GripperChange::Clear => {
                if holding(s, d.gripper.as_str()).is_none() {
                    return Some(ConflictKind::UnknownGripper);
                }
                continue;
            }
        };
        if let Some(k) = grip(d.gripper.as_str(), &cond) {
            return Some(k);
        }
    }
    // The generated graphs name their flags; receptacle references are
    // covered by the unit tests of `verify`.
    for f in &node.precondition.flags {
        if let Some(flag) = f.flag.named()
            && s.flag(flag) != f.value
        {
            return Some(ConflictKind::Flag);
        }
    }
    for o in &node.precondition.objects_here {
        let o = resolve(o, step);
        let here = s
            .placements
            .iter()
            .find(|(k, _)| k.as_str() == o)
            .map(|(_, r)| r.to_string());
        if region.is_none() || here != region {
            return Some(ConflictKind::ObjectNotHere);
        }
    }
    None
}

fn ref_apply(node: &SkillNode, step: &PlanStep, s: &RobotState) -> RobotState {
    let mut s = s.clone();
    for d in &node.delta.grippers {
        if s.occupancy(&d.gripper).is_none() {
            continue;
        }
        match &d.change {
            GripperChange::Add(t) => {
                let o = oid(&resolve(t, step));
                s.placements.remove(&o);
                s.set_occupancy(&d.gripper, Occupancy::Holding(o));
            }
            GripperChange::Sub(t) => {
                let o = oid(&resolve(t, step));
                s.set_occupancy(&d.gripper, Occupancy::Free);
                match s.region.clone() {
                    Some(r) => s.placements.insert(o, r),
                    None => s.placements.remove(&o),
                };
            }
            GripperChange::Clear => {
                if let Some(o) = s.occupancy(&d.gripper).and_then(|x| x.held().cloned()) {
                    match s.region.clone() {
                        Some(r) => s.placements.insert(o, r),
                        None => s.placements.remove(&o),
                    };
                    s.set_occupancy(&d.gripper, Occupancy::Free);
                }
            }
        }
    }
    for f in &node.delta.flags {
        s.flags.insert(f.flag.clone(), f.value);
    }
    if let Some(m) = &node.delta.region {
        s.region = Some(rid(&resolve(&m.to, step)));
    }
    s
}

/// The edge rules as the reference reads them: `after` seeds the last
/// semantic step, action steps leave it alone, and a moving action needs
/// `moving_actions` and no semantic step before it.
#[derive(Debug, Clone, Default)]
struct RefOptions {
    after: Option<usize>,
    moving_actions: bool,
    check_edges: bool,
}

fn is_moving_action(node: &SkillNode) -> bool {
    node.kind == SkillKind::Action && node.delta.region.is_some()
}

fn ref_verify(
    g: &SkillGraph,
    c0: &RobotState,
    plan: &[PlanStep],
    opts: &RefOptions,
    nodes: &[SkillNode],
) -> Result<Vec<RobotState>, (u32, ConflictKind)> {
    let mut s = c0.clone();
    let mut trace = vec![s.clone()];
    let mut prev: Option<&SkillNode> = opts
        .after
        .and_then(|a| nodes.get(a))
        .filter(|n| n.kind == SkillKind::Semantic);
    let mut semantic_seen = false;
    for (i, step) in plan.iter().enumerate() {
        let n = (i + 1) as u32;
        let Some(node) = g.node(step.node.as_str()) else {
            return Err((n, ConflictKind::UnknownSkill));
        };
        for p in &node.parameters {
            if step.args.iter().filter(|a| a.name == p.name).count() != 1 {
                return Err((n, ConflictKind::BadArgument));
            }
        }
        if opts.check_edges {
            if let Some(p) = prev
                && node.kind == SkillKind::Semantic
                && !g.has_edge(p.id.as_str(), node.id.as_str())
            {
                return Err((n, ConflictKind::NotAnEdge));
            }
            if is_moving_action(node) && (!opts.moving_actions || semantic_seen) {
                return Err((n, ConflictKind::MovingAction));
            }
        }
        if let Some(k) = ref_check(node, step, &s) {
            return Err((n, k));
        }
        s = ref_apply(node, step, &s);
        trace.push(s.clone());
        if node.kind == SkillKind::Semantic {
            prev = Some(node);
            semantic_seen = true;
        }
    }
    Ok(trace)
}

/// The verifier's options matching `opts`.
fn verify_options(opts: &RefOptions, nodes: &[SkillNode]) -> momastage_ssg::VerifyOptions {
    let mut v = momastage_ssg::VerifyOptions {
        check_edges: opts.check_edges,
        ..momastage_ssg::VerifyOptions::default()
    };
    if let Some(a) = opts.after.and_then(|a| nodes.get(a)) {
        v = v.after(a.id.clone());
    }
    if opts.moving_actions {
        v = v.allow_moving_actions();
    }
    v
}

/// Verification against the reference simulation, under every mix of the
/// edge options: the traced replay, the no-trace fast path and
/// collect-all agree with each other and with the reference.
fn agrees_with_reference(
    g: &SkillGraph,
    nodes: &[SkillNode],
    c0: &RobotState,
    raw: &[(usize, usize)],
    after: Option<usize>,
) -> Result<(), TestCaseError> {
    plan_agrees_with_reference(g, nodes, c0, &to_plan(nodes, raw), after)
}

fn plan_agrees_with_reference(
    g: &SkillGraph,
    nodes: &[SkillNode],
    c0: &RobotState,
    plan: &[PlanStep],
    after: Option<usize>,
) -> Result<(), TestCaseError> {
    for (check_edges, moving_actions, after) in [
        (true, false, None),
        (true, true, None),
        (true, false, after),
        (true, true, after),
        (false, false, after),
    ] {
        let opts = RefOptions {
            after,
            moving_actions,
            check_edges,
        };
        let v = verify_options(&opts, nodes);
        let traced = g.verify_with(c0, plan, &v);
        let fast = g.verify_with(c0, plan, &v.clone().without_trace());
        let all = g.verify_with(c0, plan, &v.clone().collect_all());
        let want = ref_verify(g, c0, plan, &opts, nodes);
        // The no-trace fast path must agree with the traced replay.
        match (&traced, &fast) {
            (Ok(a), Ok(b)) => prop_assert_eq!(&a.final_state, &b.final_state),
            (Err(a), Err(b)) => prop_assert_eq!(a, b),
            (a, b) => prop_assert!(false, "traced {:?} vs fast {:?} with {:?}", a, b, opts),
        }
        // Collect-all starts with the same conflict.
        match (&traced, &all) {
            (Ok(a), Ok(b)) => prop_assert_eq!(a, b),
            (Err(a), Err(b)) => {
                prop_assert_eq!(&a.conflicts[0], &b.conflicts[0], "{:?}", opts);
                prop_assert_eq!(&a.state_before, &b.state_before);
            }
            (a, b) => prop_assert!(false, "traced {:?} vs all {:?} with {:?}", a, b, opts),
        }
        match (traced, want) {
            (Ok(v), Ok(trace)) => {
                prop_assert_eq!(&v.trace, &trace);
                prop_assert_eq!(v.final_state, trace.last().cloned().unwrap_or_default());
            }
            (Err(r), Err((step, kind))) => {
                let c = &r.conflicts[0];
                prop_assert_eq!(
                    (c.step, c.kind),
                    (step, kind),
                    "{} with {:?}",
                    c.message,
                    opts
                );
                prop_assert_eq!(r.conflicts.len(), 1);
                if !check_edges {
                    prop_assert!(
                        c.kind != ConflictKind::NotAnEdge && c.kind != ConflictKind::MovingAction
                    );
                }
            }
            (got, want) => {
                prop_assert!(
                    false,
                    "verify {:?} vs reference {:?} with {:?}",
                    got,
                    want,
                    opts
                );
            }
        }
    }
    Ok(())
}

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: 256,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(cfg())]

    #[test]
    fn generated_nodes_are_valid(nodes in arb_nodes(6)) {
        let findings = validate_nodes(&nodes, None);
        prop_assert!(findings.is_empty(), "{findings:?}");
    }

    #[test]
    fn verification_agrees_with_reference(nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6), after in prop::option::of(0usize..6)) {
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        agrees_with_reference(&g, &nodes, &c0, &raw, after)?;
    }

    #[test]
    fn verification_agrees_with_reference_on_plans_that_run(mut nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6), after in prop::option::of(0usize..6), mask in any::<u64>(), records in any::<bool>()) {
        // Declared successors everywhere: on a plan that runs, derived
        // edges almost always exist, so the edge rules would rarely bite.
        // Half the graphs are all records of the fast path, whose loop
        // then replays the whole plan.
        let n = nodes.len();
        if records {
            nodes = nodes.iter().map(as_record).collect();
        }
        for (k, node) in nodes.iter_mut().enumerate() {
            node.successors = Some(
                (0..n)
                    .filter(|j| mask & (1 << ((k * 8 + j) % 64)) != 0)
                    .map(|j| sid(&format!("n{j}")))
                    .collect(),
            );
        }
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        let plan = walk_plan(&nodes, &c0, &raw);
        plan_agrees_with_reference(&g, &nodes, &c0, &plan, after)?;
    }

    #[test]
    fn verification_agrees_with_reference_past_the_first_grippers_and_flags(nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6), after in prop::option::of(0usize..6)) {
        // A first node naming two other grippers and 63 other flags puts
        // g0 in the last gripper slot of the verification fast path and g1
        // past it, f0 in the last bit of the first flag word and f1 past it.
        let mut pre = Precondition::default();
        for g in ["ga", "gb"] {
            pre = pre.gripper(gid(g), GripperCondition::Any);
        }
        for f in 0..63 {
            pre = pre.flag(fid(&format!("fx{f}")), false);
        }
        let filler = SkillNode::new(sid("filler"), SkillKind::Action, "filler").with_precondition(pre);
        let mut all = vec![filler];
        all.extend(nodes.iter().cloned());
        let g = SkillGraph::new(all).expect("valid");
        agrees_with_reference(&g, &nodes, &c0, &raw, after)?;
    }

    #[test]
    fn collect_all_starts_with_the_first_conflict(nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6)) {
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        let plan = to_plan(&nodes, &raw);
        let first = g.verify(&c0, &plan);
        let all = g.verify_with(&c0, &plan, &momastage_ssg::VerifyOptions::default().collect_all());
        match (first, all) {
            (Ok(a), Ok(b)) => prop_assert_eq!(a, b),
            (Err(a), Err(b)) => {
                prop_assert_eq!(&a.conflicts[0], &b.conflicts[0]);
                prop_assert!(b.conflicts.windows(2).all(|w| w[0].step <= w[1].step));
            }
            (a, b) => prop_assert!(false, "{:?} vs {:?}", a, b),
        }
    }

    #[test]
    fn accepted_traces_satisfy_every_precondition(nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6)) {
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        let plan = to_plan(&nodes, &raw);
        if let Ok(v) = g.verify(&c0, &plan) {
            prop_assert_eq!(v.trace.len(), plan.len() + 1);
            for (i, step) in plan.iter().enumerate() {
                let node = g.node(step.node.as_str()).expect("known");
                prop_assert_eq!(ref_check(node, step, &v.trace[i]), None);
                prop_assert_eq!(&ref_apply(node, step, &v.trace[i]), &v.trace[i + 1]);
            }
        }
    }

    #[test]
    fn serialisation_round_trips(nodes in arb_nodes(6), c0 in arb_state(), raw in arb_plan(6)) {
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        let back = SkillGraph::from_json(&g.to_json().expect("json")).expect("reads back");
        prop_assert_eq!(back.nodes(), g.nodes());
        prop_assert_eq!(back.edges().collect::<Vec<_>>(), g.edges().collect::<Vec<_>>());
        for n in &nodes {
            prop_assert_eq!(&n.precondition.to_string().parse::<Precondition>().expect("pre"), &n.precondition);
            prop_assert_eq!(&n.delta.to_string().parse::<Delta>().expect("delta"), &n.delta);
        }
        let plan = Plan(to_plan(&nodes, &raw));
        prop_assert_eq!(&parse_plan(&plan.to_string()).expect("plan"), &plan);
        let json = serde_json::to_string(&plan).expect("json");
        prop_assert_eq!(&serde_json::from_str::<Plan>(&json).expect("plan json"), &plan);
        let json = serde_json::to_string(&c0).expect("json");
        prop_assert_eq!(&serde_json::from_str::<RobotState>(&json).expect("state json"), &c0);
    }

    #[test]
    fn search_results_verify(nodes in arb_nodes(6), c0 in arb_state(), goal in 0usize..9, target in 0usize..6, after in prop::option::of(0usize..6), moving in any::<bool>()) {
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        // Search and verification under the same edge options.
        let mut opts = SearchOptions::default().max_depth(6).max_expansions(3_000);
        let mut vopts = momastage_ssg::VerifyOptions::default();
        if let Some(a) = after.and_then(|a| nodes.get(a)) {
            opts = opts.after(a.id.clone());
            vopts = vopts.after(a.id.clone());
        }
        if moving {
            opts = opts.allow_moving_actions();
            vopts = vopts.allow_moving_actions();
        }
        let goals = match goal {
            0..=2 => vec![Goal::RobotAt(rid(REGIONS[goal]))],
            3..=5 => vec![Goal::ObjectAt(Placement { object: oid(OBJECTS[goal - 3]), region: rid(REGIONS[0]) })],
            6 => vec![Goal::AllGrippersFree],
            _ => vec![Goal::Flag(momastage_ssg::FlagValue { flag: fid("f0"), value: true }), Goal::RobotAt(rid("r1"))],
        };
        if let Ok(p) = g.plan_to_goals(&c0, &goals, &opts) {
            let v = g.verify_with(&c0, &p, &vopts);
            prop_assert!(v.is_ok(), "{p}\n{:?}", v.err());
            let v = v.expect("ok");
            prop_assert!(goals.iter().all(|x| x.holds(&v.final_state)));
        }
        let t = &nodes[target % nodes.len()];
        let mut step = PlanStep::new(t.id.clone());
        if !t.parameters.is_empty() {
            step = step.with_arg("x", "o1");
        }
        if let Ok(b) = g.bridge(&c0, &step, &opts) {
            let mut full = b.0.clone();
            full.push(step);
            let v = g.verify_with(&c0, &full, &vopts);
            prop_assert!(v.is_ok(), "{}\n{:?}", Plan(full), v.err());
        }
    }

    #[test]
    fn derived_edges_are_complete(mut nodes in arb_nodes(6), c0 in arb_state()) {
        for n in &mut nodes {
            n.successors = None;
        }
        let g = SkillGraph::new(nodes.clone()).expect("valid");
        prop_assume!(c0.validate().is_ok());
        for a in &nodes {
            for b in &nodes {
                let sa = if a.parameters.is_empty() { PlanStep::new(a.id.clone()) } else { PlanStep::new(a.id.clone()).with_arg("x", "o0") };
                let sb = if b.parameters.is_empty() { PlanStep::new(b.id.clone()) } else { PlanStep::new(b.id.clone()).with_arg("x", "o2") };
                if ref_check(a, &sa, &c0).is_none() {
                    let after = ref_apply(a, &sa, &c0);
                    if ref_check(b, &sb, &after).is_none() {
                        prop_assert!(g.has_edge(a.id.as_str(), b.id.as_str()), "{} -> {} from {:?}", a.id, b.id, c0);
                    }
                }
            }
        }
    }

    #[test]
    fn hostile_text_never_panics(s in "\\PC{0,80}") {
        let _ = parse_plan(&s);
        let _ = s.parse::<Precondition>();
        let _ = s.parse::<Delta>();
        let _ = SkillGraph::from_json(&s);
    }

    #[test]
    fn structured_text_never_panics(s in "[a-z$*()|,=> -]{0,60}") {
        let _ = parse_plan(&s);
        let _ = s.parse::<Precondition>();
        let _ = s.parse::<Delta>();
    }
}
