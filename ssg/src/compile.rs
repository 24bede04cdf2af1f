//! The interned, index-based form of a graph that verification, derivation
//! and search run on.
//!
//! Names become small integers, preconditions (explicit and implied by the
//! delta) and deltas become short runs of [`Op`]s in one shared pool, and
//! adjacency is a sorted successor pool. Nothing here builds a string; the
//! error path in `verify` turns indices back into names. The records of
//! the verification fast path are built from this form in `replay`.

use rustc_hash::FxHashMap;

use crate::error::{Error, Result};
use crate::node::{
    FlagRef, GripperChange, GripperCondition, ParameterKind, RegionCondition, SkillKind, SkillNode,
    Term,
};

/// "No value": a free gripper, an object with no known place, the robot in
/// no known region, an unbound argument.
pub(crate) const NONE: u32 = u32::MAX;
/// A gripper the embodiment does not have.
pub(crate) const ABSENT: u32 = u32::MAX - 1;
/// Marks a term as a parameter reference; the low bits are its index.
pub(crate) const PARAM: u32 = 1 << 31;

/// A name table: index ↔ name.
#[derive(Debug, Clone, Default)]
pub(crate) struct Names {
    pub list: Vec<String>,
    pub map: FxHashMap<String, u32>,
}

impl Names {
    pub fn intern(&mut self, name: &str) -> Result<u32> {
        if let Some(&i) = self.map.get(name) {
            return Ok(i);
        }
        let i = u32::try_from(self.list.len())
            .ok()
            .filter(|&i| i < PARAM)
            .ok_or(Error::TooLarge("more than 2^31 names of one kind"))?;
        self.list.push(name.to_owned());
        self.map.insert(name.to_owned(), i);
        Ok(i)
    }

    pub fn get(&self, name: &str) -> Option<u32> {
        self.map.get(name).copied()
    }

    pub fn len(&self) -> u32 {
        // Bounded by `intern`.
        self.list.len() as u32
    }
}

/// Names first seen in one plan or state, numbered after a graph table.
#[derive(Debug, Clone, Default)]
pub(crate) struct Extra {
    pub list: Vec<String>,
    pub map: FxHashMap<String, u32>,
}

impl Extra {
    pub fn intern(&mut self, base: &Names, name: &str) -> u32 {
        if let Some(i) = base.get(name) {
            return i;
        }
        if let Some(&i) = self.map.get(name) {
            return i;
        }
        let i = base.len().saturating_add(self.list.len() as u32);
        self.list.push(name.to_owned());
        self.map.insert(name.to_owned(), i);
        i
    }

    pub fn get(&self, base: &Names, name: &str) -> Option<u32> {
        base.get(name).or_else(|| self.map.get(name).copied())
    }

    pub fn len(&self, base: &Names) -> u32 {
        base.len().saturating_add(self.list.len() as u32)
    }

    pub fn name<'a>(&'a self, base: &'a Names, i: u32) -> Option<&'a str> {
        let b = base.len();
        if i < b {
            base.list.get(i as usize).map(String::as_str)
        } else {
            self.list.get((i - b) as usize).map(String::as_str)
        }
    }
}

/// One check or effect. Terms are name indices or `PARAM | index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Op {
    // Checks.
    RegionEq(u32),
    RegionIn {
        start: u32,
        len: u32,
    },
    Free(u32),
    Holding(u32, u32),
    HoldingAny(u32),
    Present(u32),
    Flag(u32, bool),
    /// The flag of the receptacle the object term rests in (see
    /// [`Compiled::receptacle_at`]) has the value; nothing when it rests in
    /// none.
    FlagOf(u32, bool),
    /// The flag of the receptacle the robot's region reaches into has the
    /// value; nothing when there is none.
    FlagHere(bool),
    Here(u32),
    // Effects.
    Add(u32, u32),
    Sub(u32, u32),
    Clear(u32),
    SetFlag(u32, bool),
    Move(u32),
}

/// Where a check came from, for the error path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Origin {
    Precondition,
    /// Implied by the delta (MOVE from, ADD, SUB, CLEAR).
    Delta,
}

/// Ops and successors that fit are copied into the node itself, so the
/// replay loop touches one cache line per step.
pub(crate) const INLINE_OPS: usize = 4;
pub(crate) const INLINE_SUCC: usize = 4;

#[derive(Debug, Clone)]
pub(crate) struct CNode {
    pub inline_ops: [Op; INLINE_OPS],
    pub inline_succ: [u32; INLINE_SUCC],
    pub kind: SkillKind,
    /// The delta moves the robot (a MOVE).
    pub moves: bool,
    pub ops_start: u32,
    pub checks: u32,
    pub effects: u32,
    pub params_start: u32,
    pub params: u32,
    pub succ_start: u32,
    pub succ_len: u32,
}

impl CNode {
    /// An action skill whose delta moves the robot: allowed only in a
    /// recovery prefix (see `verify`).
    #[inline]
    pub fn moving_action(&self) -> bool {
        self.moves && self.kind == SkillKind::Action
    }
}

/// The compiled graph.
#[derive(Debug, Clone, Default)]
pub(crate) struct Compiled {
    pub regions: Names,
    pub objects: Names,
    pub grippers: Names,
    pub flags: Names,
    pub nodes: Vec<CNode>,
    pub ops: Vec<Op>,
    pub origins: Vec<Origin>,
    pub terms: Vec<u32>,
    pub params: Vec<ParameterKind>,
    pub param_names: Vec<String>,
    pub succ: Vec<u32>,
    /// By region index: the receptacle whose reach region it is, as
    /// `(flag, receptacle)` indices, or `(NONE, NONE)`. Shorter than the
    /// region table when the last regions reach into nothing.
    pub reach: Vec<(u32, u32)>,
    /// Receptacle names, indexed by the second half of [`reach`](Self::reach).
    pub receptacles: Vec<String>,
}

impl Compiled {
    /// Compiles validated nodes. `extra_regions`/`extra_objects` (from a
    /// scene vocabulary) are interned first so their order is stable.
    pub fn new(nodes: &[SkillNode], vocab: Option<&crate::vocab::SceneVocabulary>) -> Result<Self> {
        let mut c = Compiled::default();
        if let Some(v) = vocab {
            for r in &v.regions {
                c.regions.intern(r.id.as_str())?;
            }
            for o in &v.objects {
                c.objects.intern(o.id.as_str())?;
                if let Some(r) = &o.initial_region {
                    c.regions.intern(r.as_str())?;
                }
            }
            for g in &v.grippers {
                c.grippers.intern(g.as_str())?;
            }
            for f in &v.flags {
                c.flags.intern(f.as_str())?;
            }
            for r in &v.receptacles {
                let Some(region) = &r.region else { continue };
                let ri = c.regions.intern(region.as_str())? as usize;
                let fi = c.flags.intern(r.flag.as_str())?;
                if c.reach.len() <= ri {
                    c.reach.resize(ri + 1, (NONE, NONE));
                }
                c.reach[ri] = (fi, c.receptacles.len() as u32);
                c.receptacles.push(r.id.to_string());
            }
        }
        for n in nodes {
            c.compile_node(n)?;
        }
        Ok(c)
    }

    fn term(&mut self, node: &SkillNode, t: &Term, kind: ParameterKind) -> Result<u32> {
        match t {
            Term::Named(n) => match kind {
                ParameterKind::Region => self.regions.intern(n),
                ParameterKind::Object => self.objects.intern(n),
            },
            Term::Param(p) => {
                let i = node
                    .parameters
                    .iter()
                    .position(|q| &q.name == p)
                    .ok_or_else(|| Error::Unknown {
                        what: "parameter",
                        name: format!("{} of {}", p, node.id),
                    })?;
                Ok(PARAM | i as u32)
            }
        }
    }

    fn push_check(&mut self, op: Op, origin: Origin, start: usize) {
        // Implied checks that repeat an explicit one are dropped.
        if !self.ops[start..].contains(&op) {
            self.ops.push(op);
            self.origins.push(origin);
        }
    }

    fn compile_node(&mut self, n: &SkillNode) -> Result<()> {
        use ParameterKind::{Object as O, Region as R};
        let ops_start = self.ops.len();
        let pre = &n.precondition;
        match &pre.region {
            RegionCondition::Any => {}
            RegionCondition::Equals(t) => {
                let t = self.term(n, t, R)?;
                self.push_check(Op::RegionEq(t), Origin::Precondition, ops_start);
            }
            RegionCondition::OneOf(ts) => {
                let start = self.terms.len() as u32;
                for t in ts {
                    let t = self.term(n, t, R)?;
                    self.terms.push(t);
                }
                let op = Op::RegionIn {
                    start,
                    len: ts.len() as u32,
                };
                self.ops.push(op);
                self.origins.push(Origin::Precondition);
            }
        }
        if let Some(m) = &n.delta.region
            && let Some(from) = &m.from
        {
            let t = self.term(n, from, R)?;
            self.push_check(Op::RegionEq(t), Origin::Delta, ops_start);
        }
        for g in &pre.grippers {
            let gi = self.grippers.intern(g.gripper.as_str())?;
            let op = match &g.condition {
                GripperCondition::Any => continue,
                GripperCondition::Free => Op::Free(gi),
                GripperCondition::Holding(t) => Op::Holding(gi, self.term(n, t, O)?),
                GripperCondition::HoldingAny => Op::HoldingAny(gi),
            };
            self.push_check(op, Origin::Precondition, ops_start);
        }
        for g in &n.delta.grippers {
            let gi = self.grippers.intern(g.gripper.as_str())?;
            let op = match &g.change {
                GripperChange::Add(_) => Op::Free(gi),
                GripperChange::Sub(t) => Op::Holding(gi, self.term(n, t, O)?),
                GripperChange::Clear => Op::Present(gi),
            };
            let explicit = self.ops[ops_start..].iter().any(|o| match (o, op) {
                (Op::Free(a) | Op::HoldingAny(a) | Op::Holding(a, _), Op::Present(b)) => *a == b,
                _ => false,
            });
            if !explicit {
                self.push_check(op, Origin::Delta, ops_start);
            }
        }
        for f in &pre.flags {
            if let FlagRef::Named(flag) = &f.flag {
                let fi = self.flags.intern(flag.as_str())?;
                self.push_check(Op::Flag(fi, f.value), Origin::Precondition, ops_start);
            }
        }
        for o in &pre.objects_here {
            let t = self.term(n, o, O)?;
            self.push_check(Op::Here(t), Origin::Precondition, ops_start);
        }
        // After `here`, so a pick far from its object is told where to go
        // before it is told the receptacle is closed.
        for f in &pre.flags {
            let op = match &f.flag {
                FlagRef::Named(_) => continue,
                FlagRef::ReceptacleOf(t) => Op::FlagOf(self.term(n, t, O)?, f.value),
                FlagRef::ReceptacleHere => Op::FlagHere(f.value),
            };
            self.push_check(op, Origin::Precondition, ops_start);
        }
        let checks = self.ops.len() - ops_start;
        // Effects: gripper changes happen where the skill starts, then flags,
        // then the move.
        for g in &n.delta.grippers {
            let gi = self.grippers.intern(g.gripper.as_str())?;
            let op = match &g.change {
                GripperChange::Add(t) => Op::Add(gi, self.term(n, t, O)?),
                GripperChange::Sub(t) => Op::Sub(gi, self.term(n, t, O)?),
                GripperChange::Clear => Op::Clear(gi),
            };
            self.ops.push(op);
            self.origins.push(Origin::Delta);
        }
        for f in &n.delta.flags {
            let fi = self.flags.intern(f.flag.as_str())?;
            self.ops.push(Op::SetFlag(fi, f.value));
            self.origins.push(Origin::Delta);
        }
        if let Some(m) = &n.delta.region {
            let t = self.term(n, &m.to, R)?;
            self.ops.push(Op::Move(t));
            self.origins.push(Origin::Delta);
        }
        let effects = self.ops.len() - ops_start - checks;
        let params_start = self.params.len() as u32;
        for p in &n.parameters {
            self.params.push(p.kind);
            self.param_names.push(p.name.clone());
        }
        let mut inline_ops = [Op::Present(NONE); INLINE_OPS];
        if checks + effects <= INLINE_OPS {
            inline_ops[..checks + effects].copy_from_slice(&self.ops[ops_start..]);
        }
        self.nodes.push(CNode {
            inline_ops,
            inline_succ: [NONE; INLINE_SUCC],
            kind: n.kind,
            moves: n.delta.region.is_some(),
            ops_start: u32::try_from(ops_start).map_err(|_| Error::TooLarge("too many ops"))?,
            checks: checks as u32,
            effects: effects as u32,
            params_start,
            params: n.parameters.len() as u32,
            succ_start: 0,
            succ_len: 0,
        });
        Ok(())
    }

    /// Installs adjacency: `succ[a]` are the successors of node `a`.
    pub fn set_adjacency(&mut self, succ: Vec<Vec<u32>>) {
        self.succ.clear();
        for (i, mut s) in succ.into_iter().enumerate() {
            s.sort_unstable();
            s.dedup();
            if let Some(n) = self.nodes.get_mut(i) {
                n.succ_start = self.succ.len() as u32;
                n.succ_len = s.len() as u32;
                if s.len() <= INLINE_SUCC {
                    n.inline_succ[..s.len()].copy_from_slice(&s);
                }
            }
            self.succ.extend(s);
        }
    }

    #[inline]
    pub fn has_edge(&self, a: u32, b: u32) -> bool {
        let n = &self.nodes[a as usize];
        if n.succ_len as usize <= INLINE_SUCC {
            return n.inline_succ[..n.succ_len as usize].contains(&b);
        }
        let s = &self.succ[n.succ_start as usize..(n.succ_start + n.succ_len) as usize];
        if s.len() <= 8 {
            s.contains(&b)
        } else {
            s.binary_search(&b).is_ok()
        }
    }

    /// Checks and effects of `n`, split.
    #[inline(always)]
    pub fn ops_of<'a>(&'a self, n: &'a CNode) -> (&'a [Op], &'a [Op]) {
        let (c, e) = (n.checks as usize, n.effects as usize);
        let ops = if c + e <= INLINE_OPS {
            &n.inline_ops[..c + e]
        } else {
            let s = n.ops_start as usize;
            self.ops.get(s..s + c + e).unwrap_or(&[])
        };
        ops.split_at(c.min(ops.len()))
    }

    /// Applies `effects` (from [`ops_of`](Self::ops_of)).
    #[inline(always)]
    pub fn apply_ops<V: View>(&self, effects: &[Op], args: &[u32], s: &mut V) {
        for &op in effects {
            self.apply_op(op, args, s);
        }
    }

    #[inline]
    pub fn checks<'a>(&'a self, n: &'a CNode) -> &'a [Op] {
        let (c, e) = (n.checks as usize, n.effects as usize);
        if c + e <= INLINE_OPS {
            return &n.inline_ops[..c];
        }
        let s = n.ops_start as usize;
        &self.ops[s..s + c]
    }

    #[inline]
    pub fn effects<'a>(&'a self, n: &'a CNode) -> &'a [Op] {
        let (c, e) = (n.checks as usize, n.effects as usize);
        if c + e <= INLINE_OPS {
            return &n.inline_ops[c..c + e];
        }
        let s = n.ops_start as usize + c;
        &self.ops[s..s + e]
    }

    pub fn param_kinds(&self, n: &CNode) -> &[ParameterKind] {
        let s = n.params_start as usize;
        &self.params[s..s + n.params as usize]
    }

    pub fn param_names(&self, n: &CNode) -> &[String] {
        let s = n.params_start as usize;
        &self.param_names[s..s + n.params as usize]
    }

    /// Does `op` hold in `s` with `args` bound?
    #[inline(always)]
    pub fn holds<V: View>(&self, op: Op, args: &[u32], s: &V) -> bool {
        match op {
            Op::RegionEq(t) => {
                let r = s.region();
                r != NONE && r == term(t, args)
            }
            Op::RegionIn { start, len } => {
                let r = s.region();
                r != NONE
                    && self.terms[start as usize..(start + len) as usize]
                        .iter()
                        .any(|&t| term(t, args) == r)
            }
            Op::Free(g) => s.gripper(g) == NONE,
            Op::Holding(g, t) => {
                let h = s.gripper(g);
                h != ABSENT && h != NONE && h == term(t, args)
            }
            Op::HoldingAny(g) => {
                let h = s.gripper(g);
                h != NONE && h != ABSENT
            }
            Op::Present(g) => s.gripper(g) != ABSENT,
            Op::Flag(f, v) => s.flag(f) == v,
            Op::FlagOf(t, v) => {
                let f = self.receptacle_at(s.placement(term(t, args))).0;
                f == NONE || s.flag(f) == v
            }
            Op::FlagHere(v) => {
                let f = self.receptacle_at(s.region()).0;
                f == NONE || s.flag(f) == v
            }
            Op::Here(t) => {
                let r = s.region();
                r != NONE && s.placement(term(t, args)) == r
            }
            _ => true,
        }
    }

    /// The receptacle whose reach region is `region`: `(flag, receptacle)`
    /// indices, or `(NONE, NONE)`.
    #[inline]
    pub fn receptacle_at(&self, region: u32) -> (u32, u32) {
        self.reach
            .get(region as usize)
            .copied()
            .unwrap_or((NONE, NONE))
    }

    /// Do all checks of `n` hold?
    #[inline]
    pub fn all_hold<V: View>(&self, n: &CNode, args: &[u32], s: &V) -> bool {
        self.checks(n).iter().all(|&op| self.holds(op, args, s))
    }

    /// Applies the delta of `n`.
    #[inline]
    pub fn apply<V: View>(&self, n: &CNode, args: &[u32], s: &mut V) {
        for &op in self.effects(n) {
            self.apply_op(op, args, s);
        }
    }

    #[inline(always)]
    fn apply_op<V: View>(&self, op: Op, args: &[u32], s: &mut V) {
        {
            match op {
                Op::Add(g, t) if s.gripper(g) != ABSENT => {
                    let o = term(t, args);
                    s.set_gripper(g, o);
                    s.set_placement(o, NONE);
                }
                Op::Sub(g, t) if s.gripper(g) != ABSENT => {
                    s.set_gripper(g, NONE);
                    let r = s.region();
                    s.set_placement(term(t, args), r);
                }
                Op::Clear(g) => {
                    let h = s.gripper(g);
                    if h != ABSENT && h != NONE {
                        let r = s.region();
                        s.set_placement(h, r);
                        s.set_gripper(g, NONE);
                    }
                }
                Op::SetFlag(f, v) => s.set_flag(f, v),
                Op::Move(t) => s.set_region(term(t, args)),
                _ => {}
            }
        }
    }
}

/// The value of a term under `args`.
#[inline(always)]
pub(crate) fn term(t: u32, args: &[u32]) -> u32 {
    if t & PARAM == 0 {
        t
    } else {
        args.get((t & !PARAM) as usize).copied().unwrap_or(NONE)
    }
}

/// Read and write access to a compiled state.
pub(crate) trait View {
    fn region(&self) -> u32;
    fn set_region(&mut self, r: u32);
    /// `NONE` for free, `ABSENT` for no such gripper, else the object.
    fn gripper(&self, g: u32) -> u32;
    fn set_gripper(&mut self, g: u32, o: u32);
    fn flag(&self, f: u32) -> bool;
    fn set_flag(&mut self, f: u32, v: bool);
    fn placement(&self, o: u32) -> u32;
    fn set_placement(&mut self, o: u32, r: u32);
}

/// A dense state: vectors indexed by name index.
#[derive(Debug, Clone)]
pub(crate) struct CState {
    pub region: u32,
    pub grippers: Vec<u32>,
    pub placements: Vec<u32>,
    pub flags: Vec<u64>,
    /// Flags whose value is known (given initially or set by a delta); not
    /// part of equality, since an absent flag is clear.
    pub known: Vec<u64>,
}

impl PartialEq for CState {
    fn eq(&self, o: &Self) -> bool {
        self.region == o.region
            && self.grippers == o.grippers
            && self.placements == o.placements
            && self.flags == o.flags
    }
}

impl Eq for CState {}

impl std::hash::Hash for CState {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.region.hash(h);
        self.grippers.hash(h);
        self.placements.hash(h);
        self.flags.hash(h);
    }
}

impl CState {
    pub fn new(grippers: u32, objects: u32, flags: u32) -> Self {
        let words = (flags as usize).div_ceil(64);
        CState {
            region: NONE,
            grippers: vec![ABSENT; grippers as usize],
            placements: vec![NONE; objects as usize],
            flags: vec![0; words],
            known: vec![0; words],
        }
    }

    pub fn known(&self, f: u32) -> bool {
        self.known
            .get((f / 64) as usize)
            .is_some_and(|w| w & (1 << (f % 64)) != 0)
    }
}

impl View for CState {
    #[inline]
    fn region(&self) -> u32 {
        self.region
    }
    #[inline]
    fn set_region(&mut self, r: u32) {
        self.region = r;
    }
    #[inline]
    fn gripper(&self, g: u32) -> u32 {
        self.grippers.get(g as usize).copied().unwrap_or(ABSENT)
    }
    #[inline]
    fn set_gripper(&mut self, g: u32, o: u32) {
        if let Some(x) = self.grippers.get_mut(g as usize) {
            *x = o;
        }
    }
    #[inline]
    fn flag(&self, f: u32) -> bool {
        self.flags
            .get((f / 64) as usize)
            .is_some_and(|w| w & (1 << (f % 64)) != 0)
    }
    #[inline]
    fn set_flag(&mut self, f: u32, v: bool) {
        let w = (f / 64) as usize;
        if w >= self.flags.len() {
            self.flags.resize(w + 1, 0);
            self.known.resize(w + 1, 0);
        }
        let bit = 1u64 << (f % 64);
        if v {
            self.flags[w] |= bit;
        } else {
            self.flags[w] &= !bit;
        }
        self.known[w] |= bit;
    }
    #[inline]
    fn placement(&self, o: u32) -> u32 {
        self.placements.get(o as usize).copied().unwrap_or(NONE)
    }
    #[inline]
    fn set_placement(&mut self, o: u32, r: u32) {
        let i = o as usize;
        if let Some(x) = self.placements.get_mut(i) {
            *x = r;
        } else if o != NONE && r != NONE {
            self.placements.resize(i + 1, NONE);
            self.placements[i] = r;
        }
    }
}

/// A sparse state over a handful of variables, for derivation.
#[derive(Debug, Clone, Default)]
pub(crate) struct SmallState {
    pub region: u32,
    pub grippers: Vec<(u32, u32)>,
    pub flags: Vec<(u32, bool)>,
    pub placements: Vec<(u32, u32)>,
}

impl View for SmallState {
    fn region(&self) -> u32 {
        self.region
    }
    fn set_region(&mut self, r: u32) {
        self.region = r;
    }
    fn gripper(&self, g: u32) -> u32 {
        // Derivation assumes every gripper it mentions exists.
        self.grippers
            .iter()
            .find(|x| x.0 == g)
            .map_or(NONE, |x| x.1)
    }
    fn set_gripper(&mut self, g: u32, o: u32) {
        match self.grippers.iter_mut().find(|x| x.0 == g) {
            Some(x) => x.1 = o,
            None => self.grippers.push((g, o)),
        }
    }
    fn flag(&self, f: u32) -> bool {
        self.flags.iter().find(|x| x.0 == f).is_some_and(|x| x.1)
    }
    fn set_flag(&mut self, f: u32, v: bool) {
        match self.flags.iter_mut().find(|x| x.0 == f) {
            Some(x) => x.1 = v,
            None => self.flags.push((f, v)),
        }
    }
    fn placement(&self, o: u32) -> u32 {
        self.placements
            .iter()
            .find(|x| x.0 == o)
            .map_or(NONE, |x| x.1)
    }
    fn set_placement(&mut self, o: u32, r: u32) {
        match self.placements.iter_mut().find(|x| x.0 == o) {
            Some(x) => x.1 = r,
            None => self.placements.push((o, r)),
        }
    }
}
