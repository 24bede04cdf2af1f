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

#[derive(Debug, Arbitrary)]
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

#[derive(Debug, Arbitrary)]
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

#[derive(Debug, Arbitrary)]
enum WitRegion {
    Any,
    Equals(WitTerm),
    OneOf(Vec<WitTerm>),
}

#[derive(Debug, Arbitrary)]
enum WitGripper {
    Any,
    Free,
    Holding(WitTerm),
    HoldingAny,
}

#[derive(Debug, Arbitrary)]
enum WitFlagRef {
    Named(Name),
    ReceptacleOf(WitTerm),
    ReceptacleHere,
}

#[derive(Debug, Arbitrary)]
enum WitChange {
    Add(WitTerm),
    Sub(WitTerm),
    Clear,
}

#[derive(Debug, Arbitrary)]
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

#[derive(Debug, Arbitrary)]
struct WitVocabulary {
    regions: Vec<Name>,
    objects: Vec<Name>,
    grippers: Vec<Name>,
    flags: Vec<Name>,
}

#[derive(Debug, Arbitrary)]
struct Described {
    nodes: Vec<WitNode>,
    vocabulary: Option<WitVocabulary>,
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
