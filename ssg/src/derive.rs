//! Edge derivation: `a → b` exists when some consistent state satisfying
//! `pre(a)` leads through `Δ(a)` to a state satisfying `pre(b)`.
//!
//! Preconditions and deltas only compare names for equality, so a witness
//! exists iff one exists over a small universe: the names `a` and `b`
//! mention, one fresh name per parameter, one fresh object per gripper and
//! one fresh region. Parameters range over that universe; the region and
//! the mentioned grippers are enumerated; flags and placements are then
//! fixed directly (each has one best choice). The search is exact for the
//! precondition language; it only gives up (and keeps the edge) when the
//! product of parameter bindings exceeds [`MAX_BINDINGS`], or when the
//! states it probes for one pair exceed [`MAX_PROBES`] (regions times every
//! combination of gripper contents, per binding).
//!
//! Flag requirements resolved through the receptacles ("the receptacle the
//! object is in is open") are taken as satisfiable: some state has the
//! receptacle open, so they never remove an edge.

use crate::compile::{CNode, Compiled, NONE, Op, PARAM, SmallState, View, term};
use crate::node::ParameterKind;

/// Above this many parameter bindings for one pair the edge is kept
/// without proof.
pub(crate) const MAX_BINDINGS: usize = 4096;

/// Above this many probed states for one pair the edge is kept without
/// proof, so hostile node descriptions cannot stall a graph build. No edge
/// of the bundled graphs reaches it (their golden prompts, which list the
/// edges, are unchanged).
pub(crate) const MAX_PROBES: usize = 1 << 18;

#[derive(Default)]
struct Mentions {
    regions: Vec<u32>,
    objects: Vec<u32>,
    grippers: Vec<u32>,
}

fn push(v: &mut Vec<u32>, x: u32) {
    if x & PARAM == 0 && x != NONE && !v.contains(&x) {
        v.push(x);
    }
}

fn mentions(c: &Compiled, n: &CNode, m: &mut Mentions) {
    for &op in c.checks(n).iter().chain(c.effects(n)) {
        match op {
            Op::RegionEq(t) | Op::Move(t) => push(&mut m.regions, t),
            Op::RegionIn { start, len } => {
                for &t in &c.terms[start as usize..(start + len) as usize] {
                    push(&mut m.regions, t);
                }
            }
            Op::Free(g) | Op::HoldingAny(g) | Op::Present(g) | Op::Clear(g) => {
                push(&mut m.grippers, g);
            }
            Op::Holding(g, t) | Op::Add(g, t) | Op::Sub(g, t) => {
                push(&mut m.grippers, g);
                push(&mut m.objects, t);
            }
            Op::Here(t) => push(&mut m.objects, t),
            Op::FlagOf(t, _) => push(&mut m.objects, t),
            Op::Flag(..) | Op::SetFlag(..) | Op::FlagHere(_) => {}
        }
    }
}

/// Is there a state in which `a` can run and `b` can run right after?
/// With `b = None`: can `a` run in any state at all?
pub(crate) fn derives(c: &Compiled, a: u32, b: Option<u32>) -> bool {
    let Some(na) = c.nodes.get(a as usize) else {
        return false;
    };
    let nb = match b {
        Some(b) => match c.nodes.get(b as usize) {
            Some(n) => Some(n),
            None => return false,
        },
        None => None,
    };
    let mut m = Mentions::default();
    mentions(c, na, &mut m);
    if let Some(nb) = nb {
        mentions(c, nb, &mut m);
    }
    let ka = c.param_kinds(na);
    let kb = nb.map_or(&[][..], |n| c.param_kinds(n));
    let kinds: Vec<ParameterKind> = ka.iter().chain(kb).copied().collect();
    // Fresh names, numbered after the graph's tables.
    let mut next_obj = c.objects.len();
    let mut next_reg = c.regions.len();
    let mut domains: Vec<Vec<u32>> = Vec::with_capacity(kinds.len());
    let obj_fresh: Vec<u32> = kinds
        .iter()
        .filter(|k| **k == ParameterKind::Object)
        .map(|_| {
            next_obj += 1;
            next_obj - 1
        })
        .collect();
    let reg_fresh: Vec<u32> = kinds
        .iter()
        .filter(|k| **k == ParameterKind::Region)
        .map(|_| {
            next_reg += 1;
            next_reg - 1
        })
        .collect();
    for k in &kinds {
        let mut d = match k {
            ParameterKind::Object => m.objects.clone(),
            ParameterKind::Region => m.regions.clone(),
        };
        d.extend(match k {
            ParameterKind::Object => &obj_fresh,
            ParameterKind::Region => &reg_fresh,
        });
        domains.push(d);
    }
    let total: usize = domains
        .iter()
        .try_fold(1usize, |acc, d| acc.checked_mul(d.len()))
        .unwrap_or(usize::MAX);
    if total > MAX_BINDINGS {
        return true;
    }
    if domains.iter().any(Vec::is_empty) {
        return false;
    }
    let gripper_fresh: Vec<u32> = m
        .grippers
        .iter()
        .map(|_| {
            next_obj += 1;
            next_obj - 1
        })
        .collect();
    let extra_region = next_reg;
    let mut idx = vec![0usize; domains.len()];
    let mut budget = MAX_PROBES;
    loop {
        let binding: Vec<u32> = idx.iter().zip(&domains).map(|(&i, d)| d[i]).collect();
        let (args_a, args_b) = binding.split_at(ka.len());
        if witness(
            c,
            na,
            args_a,
            nb.map(|n| (n, args_b)),
            &m,
            &gripper_fresh,
            extra_region,
            &mut budget,
        ) {
            return true;
        }
        // Next binding (odometer).
        let mut k = 0;
        loop {
            if k == idx.len() {
                return false;
            }
            idx[k] += 1;
            if idx[k] < domains[k].len() {
                break;
            }
            idx[k] = 0;
            k += 1;
        }
    }
}

#[allow(
    clippy::too_many_arguments,
    reason = "one call site, the parts of one derivation"
)]
fn witness(
    c: &Compiled,
    na: &CNode,
    args_a: &[u32],
    nb: Option<(&CNode, &[u32])>,
    m: &Mentions,
    gripper_fresh: &[u32],
    extra_region: u32,
    budget: &mut usize,
) -> bool {
    let mut regions: Vec<u32> = m.regions.clone();
    let mut objects: Vec<u32> = m.objects.clone();
    for (&t, k) in args_a.iter().zip(c.param_kinds(na)).chain(
        nb.into_iter()
            .flat_map(|(n, a)| a.iter().zip(c.param_kinds(n))),
    ) {
        match k {
            ParameterKind::Region => push(&mut regions, t),
            ParameterKind::Object => push(&mut objects, t),
        }
    }
    regions.push(extra_region);
    regions.push(NONE);
    let checks_a = c.checks(na);
    let checks_b = nb.map_or(&[][..], |(n, _)| c.checks(n));
    // Objects whose placement matters.
    let here_a: Vec<u32> = checks_a
        .iter()
        .filter_map(|op| match op {
            Op::Here(t) => Some(term(*t, args_a)),
            _ => None,
        })
        .collect();
    let here_b: Vec<u32> = nb.map_or(Vec::new(), |(n, args)| {
        c.checks(n)
            .iter()
            .filter_map(|op| match op {
                Op::Here(t) => Some(term(*t, args)),
                _ => None,
            })
            .collect()
    });
    let move_to = c.effects(na).iter().find_map(|op| match op {
        Op::Move(t) => Some(term(*t, args_a)),
        _ => None,
    });
    // Per gripper: free, each mentioned object, or a fresh one; less what
    // `a`'s checks on that gripper alone rule out. Those checks read only
    // the gripper's own content, so a content they refuse fails them in
    // every combination: dropping it first changes no answer, and spares
    // the probes of every combination it would have been part of.
    let mut cands: Vec<Vec<u32>> = Vec::with_capacity(m.grippers.len());
    for (&g, &fresh) in m.grippers.iter().zip(gripper_fresh) {
        let mut v = vec![NONE];
        v.extend(objects.iter().copied());
        v.push(fresh);
        v.retain(|&o| {
            let alone = SmallState {
                region: NONE,
                grippers: vec![(g, o)],
                ..SmallState::default()
            };
            checks_a.iter().all(|&op| match op {
                Op::Free(h) | Op::HoldingAny(h) | Op::Present(h) | Op::Holding(h, _) if h == g => {
                    c.holds(op, args_a, &alone)
                }
                _ => true,
            })
        });
        if v.is_empty() {
            return false;
        }
        cands.push(v);
    }
    for &l in &regions {
        let mut probe = SmallState {
            region: l,
            ..SmallState::default()
        };
        let region_ok = checks_a.iter().all(|&op| match op {
            Op::RegionEq(_) | Op::RegionIn { .. } => c.holds(op, args_a, &probe),
            _ => true,
        });
        if !region_ok {
            continue;
        }
        let mut gi = vec![0usize; cands.len()];
        loop {
            // Out of probes: keep the edge without proof.
            let Some(left) = budget.checked_sub(1) else {
                return true;
            };
            *budget = left;
            probe.grippers.clear();
            let mut consistent = true;
            for (k, &g) in m.grippers.iter().enumerate() {
                let o = cands[k][gi[k]];
                if o != NONE && probe.grippers.iter().any(|&(_, h)| h == o) {
                    consistent = false;
                }
                probe.grippers.push((g, o));
            }
            if consistent
                && try_state(
                    c, na, args_a, nb, &mut probe, &here_a, &here_b, move_to, checks_a, checks_b,
                )
            {
                return true;
            }
            let mut k = 0;
            loop {
                if k == gi.len() {
                    break;
                }
                gi[k] += 1;
                if gi[k] < cands[k].len() {
                    break;
                }
                gi[k] = 0;
                k += 1;
            }
            if k == gi.len() {
                break;
            }
        }
    }
    false
}

#[allow(
    clippy::too_many_arguments,
    reason = "one call site, all parts of one witness"
)]
fn try_state(
    c: &Compiled,
    na: &CNode,
    args_a: &[u32],
    nb: Option<(&CNode, &[u32])>,
    s: &mut SmallState,
    here_a: &[u32],
    here_b: &[u32],
    move_to: Option<u32>,
    checks_a: &[Op],
    checks_b: &[Op],
) -> bool {
    let l = s.region;
    let held = |s: &SmallState, o: u32| s.grippers.iter().any(|&(_, h)| h == o);
    s.placements.clear();
    s.flags.clear();
    let after = move_to.unwrap_or(l);
    for &o in here_b {
        if !held(s, o) && after != NONE {
            s.set_placement(o, after);
        }
    }
    for &o in here_a {
        if !held(s, o) && l != NONE {
            s.set_placement(o, l);
        }
    }
    // Flags: what `a` demands, else what `b` demands unless `a` sets it.
    let sets = |f: u32| {
        c.effects(na)
            .iter()
            .any(|op| matches!(op, Op::SetFlag(g, _) if *g == f))
    };
    for op in checks_b {
        if let Op::Flag(f, v) = *op
            && !sets(f)
        {
            s.set_flag(f, v);
        }
    }
    for op in checks_a {
        if let Op::Flag(f, v) = *op {
            s.set_flag(f, v);
        }
    }
    let holds = |op: Op, args: &[u32], s: &SmallState| {
        matches!(op, Op::FlagOf(..) | Op::FlagHere(_)) || c.holds(op, args, s)
    };
    if !checks_a.iter().all(|&op| holds(op, args_a, s)) {
        return false;
    }
    let Some((_, args_b)) = nb else { return true };
    let mut next = s.clone();
    c.apply(na, args_a, &mut next);
    checks_b.iter().all(|&op| holds(op, args_b, &next))
}
