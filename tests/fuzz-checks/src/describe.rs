//! Skill descriptions as a component's `describe` returns them.
//!
//! The host converts each WIT node into an SSG node, refusing bad names,
//! then validates the set (`momastage_ssg::validate_nodes`) before it builds
//! the scene's graph. The input here is a structured description with the
//! WIT node's shape, built by `arbitrary` from the fuzz bytes, whose names
//! come mostly from a small pool of valid names (so that whole nodes get
//! through conversion) and sometimes are any string. It is checked against
//! the SSG crate, which holds the validation, rather than the runtime crate,
//! which would link the component engine into every fuzz build for a
//! conversion that only forwards names to the same constructors.

use arbitrary::{Arbitrary, Unstructured};
use momastage_ssg::{
    Delta, FlagId, FlagRef, GripperChange, GripperCondition, GripperId, ObjectId, ParameterKind,
    Precondition, RegionCondition, RegionId, SceneVocabulary, SkillGraph, SkillId, SkillKind,
    SkillNode, Term, validate_nodes,
};

const POOL: &[&str] = &[
    "navigate",
    "pick",
    "place",
    "counter",
    "table",
    "left",
    "right",
    "plate",
    "cup",
    "door-open",
    "x",
    "r",
    "o",
    "a-b",
    "Bad Name",
    "",
    "-x",
];

#[derive(Debug)]
enum Name {
    Pool(u8),
    Raw(String),
}

impl Name {
    fn text(&self) -> String {
        match self {
            Name::Pool(i) => POOL[usize::from(*i) % POOL.len()].to_owned(),
            Name::Raw(s) => s.clone(),
        }
    }
}

#[derive(Debug)]
enum WitTerm {
    Named(Name),
    Param(Name),
}

impl WitTerm {
    fn term(&self) -> Term {
        match self {
            WitTerm::Named(n) => Term::Named(n.text()),
            WitTerm::Param(p) => Term::Param(p.text()),
        }
    }
}

#[derive(Debug)]
enum WitRegion {
    Any,
    Equals(WitTerm),
    OneOf(Vec<WitTerm>),
}

#[derive(Debug)]
enum WitGripper {
    Any,
    Free,
    Holding(WitTerm),
    HoldingAny,
}

#[derive(Debug)]
enum WitFlagRef {
    Named(Name),
    ReceptacleOf(WitTerm),
    ReceptacleHere,
}

#[derive(Debug)]
enum WitChange {
    Add(WitTerm),
    Sub(WitTerm),
    Clear,
}

#[derive(Debug)]
struct WitNode {
    id: Name,
    semantic: bool,
    description: String,
    parameters: Vec<(Name, bool)>,
    region: WitRegion,
    grippers: Vec<(Name, WitGripper)>,
    flags: Vec<(WitFlagRef, bool)>,
    objects_here: Vec<WitTerm>,
    region_move: Option<(Option<WitTerm>, WitTerm)>,
    changes: Vec<(Name, WitChange)>,
    flag_changes: Vec<(Name, bool)>,
    time_budget_ms: u32,
    successors: Option<Vec<Name>>,
}

#[derive(Debug)]
struct WitVocabulary {
    regions: Vec<Name>,
    objects: Vec<Name>,
    grippers: Vec<Name>,
    flags: Vec<Name>,
}

#[derive(Debug)]
struct Described {
    nodes: Vec<WitNode>,
    vocabulary: Option<WitVocabulary>,
}

// `Arbitrary` by hand, reading the bytes exactly as `arbitrary`'s derive
// macro would (a `u32` scaled to the variant count picks a variant, fields
// in order, the last one of the outermost struct taking the rest): the
// corpus and the regression cases keep their meaning. The derive needs the
// `derive` feature of `arbitrary`, and cranelift depends on `arbitrary`
// too, so that feature would make the workspace's test build compile
// cranelift and wasmtime again instead of sharing the host's.

type Got<T> = arbitrary::Result<T>;

/// The variant of `count` that the derive macro would pick.
fn variant(u: &mut Unstructured<'_>, count: u64) -> Got<u64> {
    Ok((u64::from(u32::arbitrary(u)?) * count) >> 32)
}

impl<'a> Arbitrary<'a> for Name {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 2)? {
            0 => Name::Pool(u.arbitrary()?),
            _ => Name::Raw(u.arbitrary()?),
        })
    }
}

impl<'a> Arbitrary<'a> for WitTerm {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 2)? {
            0 => WitTerm::Named(u.arbitrary()?),
            _ => WitTerm::Param(u.arbitrary()?),
        })
    }
}

impl<'a> Arbitrary<'a> for WitRegion {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 3)? {
            0 => WitRegion::Any,
            1 => WitRegion::Equals(u.arbitrary()?),
            _ => WitRegion::OneOf(u.arbitrary()?),
        })
    }
}

impl<'a> Arbitrary<'a> for WitGripper {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 4)? {
            0 => WitGripper::Any,
            1 => WitGripper::Free,
            2 => WitGripper::Holding(u.arbitrary()?),
            _ => WitGripper::HoldingAny,
        })
    }
}

impl<'a> Arbitrary<'a> for WitFlagRef {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 3)? {
            0 => WitFlagRef::Named(u.arbitrary()?),
            1 => WitFlagRef::ReceptacleOf(u.arbitrary()?),
            _ => WitFlagRef::ReceptacleHere,
        })
    }
}

impl<'a> Arbitrary<'a> for WitChange {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(match variant(u, 3)? {
            0 => WitChange::Add(u.arbitrary()?),
            1 => WitChange::Sub(u.arbitrary()?),
            _ => WitChange::Clear,
        })
    }
}

impl<'a> Arbitrary<'a> for WitNode {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(WitNode {
            id: u.arbitrary()?,
            semantic: u.arbitrary()?,
            description: u.arbitrary()?,
            parameters: u.arbitrary()?,
            region: u.arbitrary()?,
            grippers: u.arbitrary()?,
            flags: u.arbitrary()?,
            objects_here: u.arbitrary()?,
            region_move: u.arbitrary()?,
            changes: u.arbitrary()?,
            flag_changes: u.arbitrary()?,
            time_budget_ms: u.arbitrary()?,
            successors: u.arbitrary()?,
        })
    }
}

impl<'a> Arbitrary<'a> for WitVocabulary {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(WitVocabulary {
            regions: u.arbitrary()?,
            objects: u.arbitrary()?,
            grippers: u.arbitrary()?,
            flags: u.arbitrary()?,
        })
    }
}

impl<'a> Arbitrary<'a> for Described {
    fn arbitrary(u: &mut Unstructured<'a>) -> Got<Self> {
        Ok(Described {
            nodes: u.arbitrary()?,
            vocabulary: u.arbitrary()?,
        })
    }

    fn arbitrary_take_rest(mut u: Unstructured<'a>) -> Got<Self> {
        Ok(Described {
            nodes: u.arbitrary()?,
            vocabulary: Arbitrary::arbitrary_take_rest(u)?,
        })
    }
}

/// The precondition, or `None` when a name is refused.
fn precondition(n: &WitNode) -> Option<Precondition> {
    let mut p = Precondition {
        region: match &n.region {
            WitRegion::Any => RegionCondition::Any,
            WitRegion::Equals(t) => RegionCondition::Equals(t.term()),
            WitRegion::OneOf(ts) => RegionCondition::OneOf(ts.iter().map(WitTerm::term).collect()),
        },
        ..Precondition::default()
    };
    for (g, c) in &n.grippers {
        let condition = match c {
            WitGripper::Any => GripperCondition::Any,
            WitGripper::Free => GripperCondition::Free,
            WitGripper::Holding(t) => GripperCondition::Holding(t.term()),
            WitGripper::HoldingAny => GripperCondition::HoldingAny,
        };
        p = p.gripper(GripperId::new(g.text()).ok()?, condition);
    }
    for (f, value) in &n.flags {
        let flag = match f {
            WitFlagRef::Named(name) => FlagRef::Named(FlagId::new(name.text()).ok()?),
            WitFlagRef::ReceptacleOf(t) => FlagRef::ReceptacleOf(t.term()),
            WitFlagRef::ReceptacleHere => FlagRef::ReceptacleHere,
        };
        p = p.flag_ref(flag, *value);
    }
    for o in &n.objects_here {
        p = p.here(o.term());
    }
    Some(p)
}

/// The delta, or `None` when a name is refused.
fn delta(n: &WitNode) -> Option<Delta> {
    let mut d = Delta::default();
    if let Some((from, to)) = &n.region_move {
        d = d.moving(from.as_ref().map(WitTerm::term), to.term());
    }
    for (g, c) in &n.changes {
        let change = match c {
            WitChange::Add(t) => GripperChange::Add(t.term()),
            WitChange::Sub(t) => GripperChange::Sub(t.term()),
            WitChange::Clear => GripperChange::Clear,
        };
        d = d.change(GripperId::new(g.text()).ok()?, change);
    }
    for (f, value) in &n.flag_changes {
        d = d.flag(FlagId::new(f.text()).ok()?, *value);
    }
    Some(d)
}

/// The SSG node, or `None` when a name is refused (the host's metadata error).
fn node(n: &WitNode) -> Option<SkillNode> {
    let kind = if n.semantic {
        SkillKind::Semantic
    } else {
        SkillKind::Action
    };
    let mut node = SkillNode::new(SkillId::new(n.id.text()).ok()?, kind, n.description.clone());
    for (name, object) in &n.parameters {
        let kind = if *object {
            ParameterKind::Object
        } else {
            ParameterKind::Region
        };
        node = node.with_parameter(name.text(), kind);
    }
    node = node
        .with_precondition(precondition(n)?)
        .with_delta(delta(n)?)
        .with_time_budget_ms(n.time_budget_ms);
    if let Some(succ) = &n.successors {
        let ids = succ
            .iter()
            .map(|s| SkillId::new(s.text()).ok())
            .collect::<Option<Vec<_>>>()?;
        node = node.with_successors(ids);
    }
    Some(node)
}

/// The vocabulary, names that the SSG refuses left out.
fn vocabulary(v: &WitVocabulary) -> SceneVocabulary {
    let mut out = SceneVocabulary::default();
    for r in v
        .regions
        .iter()
        .filter_map(|r| RegionId::new(r.text()).ok())
    {
        out = out.region(r, &[]);
    }
    for o in v
        .objects
        .iter()
        .filter_map(|o| ObjectId::new(o.text()).ok())
    {
        out = out.object(o, &[], None);
    }
    for g in v
        .grippers
        .iter()
        .filter_map(|g| GripperId::new(g.text()).ok())
    {
        out = out.gripper(g);
    }
    for f in v.flags.iter().filter_map(|f| FlagId::new(f.text()).ok()) {
        out = out.flag(f);
    }
    out
}

/// A structured description: the nodes validate with no finding exactly
/// when the graph builds (and a refused graph reports those findings), and
/// the nodes of a graph that builds survive their JSON form.
///
/// # Panics
/// When validation or building panics or a property fails.
pub fn check_describe(data: &[u8]) {
    let Ok(described) = Described::arbitrary_take_rest(Unstructured::new(data)) else {
        return;
    };
    let Some(nodes) = described.nodes.iter().map(node).collect::<Option<Vec<_>>>() else {
        return;
    };
    let vocabulary = described.vocabulary.as_ref().map(vocabulary);
    let findings = validate_nodes(&nodes, vocabulary.as_ref());
    let mut builder = SkillGraph::builder().nodes(nodes.clone());
    if let Some(v) = vocabulary {
        builder = builder.vocabulary(v);
    }
    match builder.build() {
        Ok(graph) => {
            assert!(findings.is_empty(), "a graph built despite {findings:?}");
            assert_eq!(graph.nodes(), &nodes[..], "the graph keeps the nodes");
        }
        Err(momastage_ssg::Error::InvalidMetadata(refused)) => {
            assert_eq!(refused, findings, "the graph refuses with the findings");
            // Refused nodes never leave the loader, so they owe no JSON form.
            return;
        }
        Err(e) => panic!("nodes with findings {findings:?} fail to build: {e}"),
    }
    let json = serde_json::to_string(&nodes).expect("nodes serialise");
    let back: Vec<SkillNode> =
        serde_json::from_str(&json).unwrap_or_else(|e| panic!("node JSON {json} reads: {e}"));
    assert_eq!(back, nodes, "nodes survive their JSON form");
}
