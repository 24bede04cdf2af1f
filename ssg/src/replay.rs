//! The verification fast path: each node's checks and effects compiled to
//! fixed-size integer records, replayed on a compact state.
//!
//! The region and the first [`GRIPPER_SLOTS`] grippers live in a small
//! array of slots. A node's checks on them are one cyclic range per slot
//! (`value - lo <= span`, wrapping): a point for "equals", the whole range
//! for "anything", and two fixed ranges for "holds something" and "the
//! gripper exists". Its effects on them are one value per slot
//! ([`ABSENT`] keeps the slot). The first 64 flags are one word kept in a
//! register, checked and written with masks; "object rests here" is one
//! indexed compare, and placement changes are at most two indexed writes.
//! Placements are stored one place up so that index 0 is a scratch entry:
//! a record without a placement check or write points there, and the hot
//! loop has no branch per operation.
//!
//! A node the records cannot express (parameters, several allowed regions,
//! CLEAR, more checks or writes than fit, grippers past the slots, flags
//! past the first 64) is marked generic and replayed by the [`Op`]
//! interpreter on the same state, so every node keeps its exact meaning.
//!
//! The edge rules of `verify` ride along as a [`Chain`]. The hot loop keeps
//! the previous step's record fields in registers for the common case, two
//! semantic steps in a row, and the last semantic step's index for a
//! semantic step after action steps, which looks its edge up in the
//! compiled graph. Keeping the previous step's fields unconditionally,
//! rather than only on semantic steps, keeps the semantic-only loop as fast
//! as before the edge rules crossed action steps (about 7% in the bench
//! otherwise). "An action skill that moves the robot is refused here" is
//! one mask tested against each record's bits.

use crate::compile::{ABSENT, CState, Compiled, NONE, Op, PARAM, View};
use crate::node::SkillKind;

/// The region and the first grippers: slot 0 is the region, slot `1 + g`
/// gripper `g`.
const LANES: usize = 4;
/// Grippers held in slots; the others live in [`Hot::more`].
const GRIPPER_SLOTS: usize = LANES - 1;
/// Successors copied into a record; more are looked up in the pool.
const FAST_SUCC: usize = 4;

const SEMANTIC: u8 = 1;
const GENERIC: u8 = 2;
const MANY_SUCC: u8 = 4;
/// An action skill whose delta moves the robot.
const MOVING_ACTION: u8 = 8;

/// "Any value": the whole cyclic range.
const ANY: (u32, u32) = (0, u32::MAX);
/// Holds an object: `0 ..= ABSENT - 1`.
const HOLDING_ANY: (u32, u32) = (0, ABSENT - 1);
/// The gripper exists: `NONE, 0, 1, … ABSENT - 1`.
const PRESENT: (u32, u32) = (NONE, ABSENT);

/// One node, compiled for the fast path.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
pub(crate) struct Fast {
    /// Slot `j` passes when `slot[j] - lo[j] <= span[j]` (wrapping).
    lo: [u32; LANES],
    span: [u32; LANES],
    /// The new value of slot `j`; [`ABSENT`] keeps it.
    set: [u32; LANES],
    /// The first successors, padded with [`NONE`].
    succ: [u32; FAST_SUCC],
    /// Flags checked and written, all in word 0 (flags 0 to 63).
    flag_mask: u64,
    flag_want: u64,
    set_mask: u64,
    set_bits: u64,
    /// Object that must rest in the robot's region, plus one; 0 for none.
    here: u32,
    /// Objects whose placement is written, plus one; 0 for none.
    put: [u32; 2],
    /// Placement write `k` stores `region | put_or[k]`: 0 writes the
    /// robot's region, [`NONE`] writes "no known place".
    put_or: [u32; 2],
    bits: u8,
}

impl Fast {
    /// The records of every node of `c`, by node index; `c` has its
    /// adjacency installed.
    pub(crate) fn table(c: &Compiled) -> Vec<Fast> {
        c.nodes
            .iter()
            .map(|n| {
                let mut f = Fast::new(n.kind, c.checks(n), c.effects(n));
                let s = n.succ_start as usize;
                f.set_successors(&c.succ[s..s + n.succ_len as usize]);
                f
            })
            .collect()
    }

    /// Compiles a node from its checks and effects.
    fn new(kind: SkillKind, checks: &[Op], effects: &[Op]) -> Fast {
        let mut f = Fast {
            lo: [ANY.0; LANES],
            span: [ANY.1; LANES],
            set: [ABSENT; LANES],
            succ: [NONE; FAST_SUCC],
            flag_mask: 0,
            flag_want: 0,
            set_mask: 0,
            set_bits: 0,
            here: 0,
            put: [0; 2],
            put_or: [NONE; 2],
            bits: match kind {
                SkillKind::Semantic => SEMANTIC,
                SkillKind::Action if effects.iter().any(|op| matches!(op, Op::Move(_))) => {
                    MOVING_ACTION
                }
                SkillKind::Action => 0,
            },
        };
        if f.fill(checks, effects).is_none() {
            f.bits |= GENERIC;
        }
        f
    }

    /// Sets the successors (sorted).
    fn set_successors(&mut self, succ: &[u32]) {
        self.succ = [NONE; FAST_SUCC];
        let k = succ.len().min(FAST_SUCC);
        self.succ[..k].copy_from_slice(&succ[..k]);
        if succ.len() > FAST_SUCC {
            self.bits |= MANY_SUCC;
        } else {
            self.bits &= !MANY_SUCC;
        }
    }

    fn fill(&mut self, checks: &[Op], effects: &[Op]) -> Option<()> {
        for &op in checks {
            match op {
                Op::RegionEq(t) => self.narrow(0, (named(t)?, 0))?,
                Op::Free(g) => self.narrow(slot(g)?, (NONE, 0))?,
                Op::Holding(g, t) => self.narrow(slot(g)?, (named(t)?, 0))?,
                Op::HoldingAny(g) => self.narrow(slot(g)?, HOLDING_ANY)?,
                Op::Present(g) => self.narrow(slot(g)?, PRESENT)?,
                Op::Flag(f, v) => {
                    let bit = word0_bit(f)?;
                    if self.flag_mask & bit != 0 && (self.flag_want & bit != 0) != v {
                        return None;
                    }
                    self.flag_mask |= bit;
                    if v {
                        self.flag_want |= bit;
                    }
                }
                Op::Here(t) => {
                    if self.here != 0 {
                        return None;
                    }
                    self.here = named(t)? + 1;
                }
                _ => return None,
            }
        }
        let mut written = [false; LANES];
        let mut puts = 0;
        for &op in effects {
            match op {
                Op::Add(g, t) | Op::Sub(g, t) => {
                    let j = slot(g)?;
                    // The delta applies only to a gripper the robot has;
                    // the checks must already rule out a missing one.
                    if written[j] || contains((self.lo[j], self.span[j]), ABSENT) || puts == 2 {
                        return None;
                    }
                    written[j] = true;
                    let o = named(t)?;
                    self.put[puts] = o + 1;
                    if let Op::Add(..) = op {
                        self.set[j] = o;
                    } else {
                        self.set[j] = NONE;
                        self.put_or[puts] = 0;
                    }
                    puts += 1;
                }
                Op::SetFlag(f, v) => {
                    let bit = word0_bit(f)?;
                    self.set_mask |= bit;
                    if v {
                        self.set_bits |= bit;
                    } else {
                        self.set_bits &= !bit;
                    }
                }
                Op::Move(t) => {
                    if written[0] {
                        return None;
                    }
                    written[0] = true;
                    self.set[0] = named(t)?;
                }
                _ => return None,
            }
        }
        Some(())
    }

    /// Adds the check `r` on slot `j`: the intersection when one range
    /// contains the other.
    fn narrow(&mut self, j: usize, r: (u32, u32)) -> Option<()> {
        let old = (self.lo[j], self.span[j]);
        let new = if subset(r, old) {
            r
        } else if subset(old, r) {
            old
        } else {
            return None;
        };
        (self.lo[j], self.span[j]) = new;
        Some(())
    }
}

fn named(t: u32) -> Option<u32> {
    (t & PARAM == 0).then_some(t)
}

fn slot(g: u32) -> Option<usize> {
    let g = g as usize;
    (g < GRIPPER_SLOTS).then_some(g + 1)
}

fn word0_bit(f: u32) -> Option<u64> {
    (f < 64).then(|| 1u64 << f)
}

fn flag_bit(f: u32) -> (u32, u64) {
    (f / 64, 1u64 << (f % 64))
}

fn contains(r: (u32, u32), v: u32) -> bool {
    v.wrapping_sub(r.0) <= r.1
}

/// Is the cyclic range `a` inside `b`?
fn subset(a: (u32, u32), b: (u32, u32)) -> bool {
    u64::from(a.0.wrapping_sub(b.0)) + u64::from(a.1) <= u64::from(b.1)
}

/// The state the fast path runs on; see the module documentation.
#[derive(Debug, Clone)]
pub(crate) struct Hot {
    /// The region and grippers `0 .. GRIPPER_SLOTS`.
    slots: [u32; LANES],
    /// Grippers from `GRIPPER_SLOTS` on.
    more: Vec<u32>,
    grippers: usize,
    flags: Vec<u64>,
    known: Vec<u64>,
    /// `places[o + 1]` is where object `o` rests; `places[0]` is scratch.
    places: Vec<u32>,
}

impl Hot {
    /// Moves the state out of `cs`, which is not to be read until
    /// [`store`](Self::store) puts it back.
    pub(crate) fn load(cs: &mut CState) -> Hot {
        let mut slots = [ABSENT; LANES];
        slots[0] = cs.region;
        let k = cs.grippers.len().min(GRIPPER_SLOTS);
        slots[1..=k].copy_from_slice(&cs.grippers[..k]);
        let more = cs.grippers.split_off(k);
        let mut flags = std::mem::take(&mut cs.flags);
        let mut known = std::mem::take(&mut cs.known);
        if flags.is_empty() {
            flags.push(0);
        }
        known.resize(flags.len(), 0);
        let mut places = Vec::with_capacity(cs.placements.len() + 1);
        places.push(NONE);
        places.extend_from_slice(&cs.placements);
        Hot {
            slots,
            more,
            grippers: k,
            flags,
            known,
            places,
        }
    }

    /// Puts the state back into `cs`; `words` is the length its flag words
    /// had.
    pub(crate) fn store(self, cs: &mut CState, words: usize) {
        cs.region = self.slots[0];
        cs.grippers.clear();
        cs.grippers
            .extend_from_slice(&self.slots[1..=self.grippers]);
        cs.grippers.extend_from_slice(&self.more);
        let (mut flags, mut known) = (self.flags, self.known);
        while flags.len() > words && flags.last() == Some(&0) && known.last() == Some(&0) {
            flags.pop();
            known.pop();
        }
        cs.flags = flags;
        cs.known = known;
        cs.placements.clear();
        cs.placements.extend_from_slice(&self.places[1..]);
    }

    fn gripper_ix(&self, g: u32) -> Option<usize> {
        let g = g as usize;
        (g < self.grippers + self.more.len()).then_some(g)
    }
}

impl View for Hot {
    #[inline]
    fn region(&self) -> u32 {
        self.slots[0]
    }
    #[inline]
    fn set_region(&mut self, r: u32) {
        self.slots[0] = r;
    }
    #[inline]
    fn gripper(&self, g: u32) -> u32 {
        match self.gripper_ix(g) {
            Some(g) if g < GRIPPER_SLOTS => self.slots[g + 1],
            Some(g) => self.more[g - GRIPPER_SLOTS],
            None => ABSENT,
        }
    }
    #[inline]
    fn set_gripper(&mut self, g: u32, o: u32) {
        match self.gripper_ix(g) {
            Some(g) if g < GRIPPER_SLOTS => self.slots[g + 1] = o,
            Some(g) => self.more[g - GRIPPER_SLOTS] = o,
            None => {}
        }
    }
    #[inline]
    fn flag(&self, f: u32) -> bool {
        let (w, bit) = flag_bit(f);
        self.flags.get(w as usize).is_some_and(|x| x & bit != 0)
    }
    #[inline]
    fn set_flag(&mut self, f: u32, v: bool) {
        let (w, bit) = flag_bit(f);
        let w = w as usize;
        if w >= self.flags.len() {
            self.flags.resize(w + 1, 0);
            self.known.resize(w + 1, 0);
        }
        if v {
            self.flags[w] |= bit;
        } else {
            self.flags[w] &= !bit;
        }
        self.known[w] |= bit;
    }
    #[inline]
    fn placement(&self, o: u32) -> u32 {
        (o as usize)
            .checked_add(1)
            .and_then(|i| self.places.get(i))
            .copied()
            .unwrap_or(NONE)
    }
    #[inline]
    fn set_placement(&mut self, o: u32, r: u32) {
        let i = o as usize + 1;
        if let Some(x) = self.places.get_mut(i) {
            *x = r;
        } else if o != NONE && r != NONE {
            self.places.resize(i + 1, NONE);
            self.places[i] = r;
        }
    }
}

/// A plan step resolved to indices: the node (or [`NONE`] when it could
/// not be resolved) and where its arguments start.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RStep {
    pub node: u32,
    pub args: u32,
}

/// What the edge rules carry from one step to the next (see `verify`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) struct Chain {
    /// The last semantic step so far, or `VerifyOptions::after`; [`NONE`]
    /// when there is none. Action steps leave it alone.
    pub prev: u32,
    /// Whether an action skill that moves the robot may run here: the
    /// option allows it and no semantic step has run yet in this plan.
    pub moving: bool,
}

impl Chain {
    /// Do the edge rules admit a step of `node` here? A semantic step
    /// needs an edge from the last semantic one, a moving action needs
    /// `moving`. Used by search; the replay loops test the same inline.
    pub(crate) fn admits(self, c: &Compiled, node: u32) -> bool {
        let n = &c.nodes[node as usize];
        match n.kind {
            SkillKind::Semantic => self.prev == NONE || c.has_edge(self.prev, node),
            SkillKind::Action => self.moving || !n.moves,
        }
    }

    /// The chain after a step of `node` has run.
    #[inline]
    pub(crate) fn after_step(&mut self, node: u32, semantic: bool) {
        if semantic {
            self.prev = node;
            self.moving = false;
        }
    }
}

/// Replays `steps` from `hot` up to the first step that fails, which is
/// returned; `hot` and `chain` are then as they were just before it.
/// `fast` is [`Fast::table`] of `c`.
///
/// Per step, when `check_edges`: a moving action outside a recovery
/// prefix fails, and a semantic step must be a successor of the last
/// semantic one; then every check, then the delta, as the general loop in
/// `verify` does.
pub(crate) fn replay(
    c: &Compiled,
    fast: &[Fast],
    steps: &[RStep],
    args: &[u32],
    hot: &mut Hot,
    chain: &mut Chain,
    check_edges: bool,
) -> Option<usize> {
    let mut r = Regs {
        slots: hot.slots,
        flags: hot.flags[0],
        known: hot.known[0],
        prev: chain.prev,
        forbid: if chain.moving { 0 } else { MOVING_ACTION },
    };
    let mut i = 0;
    let failed = loop {
        let rest = &steps[i..];
        i += if check_edges {
            run::<true>(c, fast, rest, &mut hot.places, &mut r)
        } else {
            run::<false>(c, fast, rest, &mut hot.places, &mut r)
        };
        let Some(st) = steps.get(i) else {
            break None;
        };
        // `run` stops at a step that fails and at a generic node.
        let ix = st.node;
        let f = match fast.get(ix as usize) {
            Some(f) if f.bits & GENERIC != 0 => f,
            _ => break Some(i),
        };
        let semantic = f.bits & SEMANTIC != 0;
        if check_edges
            && (f.bits & r.forbid != 0 || (semantic && r.prev != NONE && !c.has_edge(r.prev, ix)))
        {
            break Some(i);
        }
        (hot.slots, hot.flags[0], hot.known[0]) = (r.slots, r.flags, r.known);
        let n = &c.nodes[ix as usize];
        let a = args
            .get(st.args as usize..st.args as usize + n.params as usize)
            .unwrap_or(&[]);
        let (checks, effects) = c.ops_of(n);
        if !checks.iter().all(|&op| c.holds(op, a, hot)) {
            break Some(i);
        }
        c.apply_ops(effects, a, hot);
        (r.slots, r.flags, r.known) = (hot.slots, hot.flags[0], hot.known[0]);
        if check_edges && semantic {
            r.prev = ix;
            r.forbid = MOVING_ACTION;
        }
        i += 1;
    };
    (hot.slots, hot.flags[0], hot.known[0]) = (r.slots, r.flags, r.known);
    *chain = Chain {
        prev: r.prev,
        moving: r.forbid == 0,
    };
    failed
}

/// What the hot loop keeps in registers: the slots, flag word 0, the last
/// semantic node and the bits refused (moving actions, once a semantic
/// step has run or when the option is off).
#[derive(Debug)]
struct Regs {
    slots: [u32; LANES],
    flags: u64,
    known: u64,
    prev: u32,
    forbid: u8,
}

/// Replays records until a step fails or names a generic node; returns the
/// number of steps replayed. `EDGES`: whether the edge rules apply.
#[inline(never)]
fn run<const EDGES: bool>(
    c: &Compiled,
    fast: &[Fast],
    steps: &[RStep],
    places: &mut [u32],
    r: &mut Regs,
) -> usize {
    let mut s = r.slots;
    let (mut flags, mut known) = (r.flags, r.known);
    // The previous step: its node, its bits (0 when there is none) and its
    // successors, carried from step to step for the edge check of the
    // common case, two semantic steps in a row. `last` is the last
    // semantic step, for the rare case of one after action steps.
    let (mut prev, mut prev_bits, mut succ) = match fast.get(r.prev as usize) {
        Some(pf) => (r.prev, pf.bits, pf.succ),
        None => (NONE, 0, [NONE; FAST_SUCC]),
    };
    let mut last = r.prev;
    let mut forbid = r.forbid;
    let mut done = steps.len();
    for (i, st) in steps.iter().enumerate() {
        let ix = st.node;
        let Some(f) = fast.get(ix as usize) else {
            done = i;
            break;
        };
        if f.bits & GENERIC != 0 {
            done = i;
            break;
        }
        if EDGES {
            if f.bits & forbid != 0 {
                done = i;
                break;
            }
            if f.bits & prev_bits & SEMANTIC != 0 {
                let listed = succ.iter().fold(false, |a, &x| a | (x == ix));
                if !listed && (prev_bits & MANY_SUCC == 0 || !c.has_edge(prev, ix)) {
                    done = i;
                    break;
                }
            } else if f.bits & SEMANTIC != 0 && last != NONE && !c.has_edge(last, ix) {
                done = i;
                break;
            }
        }
        let mut bad = s
            .iter()
            .zip(&f.lo)
            .zip(&f.span)
            .fold(false, |b, ((&v, &lo), &span)| {
                b | (v.wrapping_sub(lo) > span)
            });
        bad |= (flags ^ f.flag_want) & f.flag_mask != 0;
        let rests = places[f.here as usize];
        bad |= (f.here != 0) & ((s[0] == NONE) | (rests != s[0]));
        if bad {
            done = i;
            break;
        }
        for (&at, &or) in f.put.iter().zip(&f.put_or) {
            places[at as usize] = s[0] | or;
        }
        for (v, &x) in s.iter_mut().zip(&f.set) {
            *v = if x == ABSENT { *v } else { x };
        }
        flags = (flags & !f.set_mask) | f.set_bits;
        known |= f.set_mask;
        (prev, prev_bits, succ) = (ix, f.bits, f.succ);
        if EDGES {
            let semantic = f.bits & SEMANTIC != 0;
            last = if semantic { ix } else { last };
            forbid |= if semantic { MOVING_ACTION } else { 0 };
        }
    }
    if EDGES {
        (r.prev, r.forbid) = (last, forbid);
    }
    (r.slots, r.flags, r.known) = (s, flags, known);
    done
}
