//! Metadata validation: what the host checks when plugins load.

use std::collections::HashSet;

use crate::finding::{Finding, FindingKind};
use crate::id::name_problem;
use crate::node::{
    GripperChange, GripperCondition, ParameterKind, RegionCondition, SkillNode, Term,
};
use crate::vocab::SceneVocabulary;

/// The longest description the contract allows.
pub const MAX_DESCRIPTION_LEN: usize = 200;

/// Validates a set of nodes together: every per-node check of
/// [`validate_node`], plus duplicate ids and unknown successors.
#[must_use]
pub fn validate_nodes(nodes: &[SkillNode], vocabulary: Option<&SceneVocabulary>) -> Vec<Finding> {
    let mut out = Vec::new();
    let mut seen: HashSet<&str> = HashSet::new();
    for n in nodes {
        if !seen.insert(n.id.as_str()) {
            out.push(Finding {
                node: n.id.clone(),
                field: "id".into(),
                kind: FindingKind::DuplicateId,
                message: format!("node id {} is declared more than once", n.id),
            });
        }
    }
    for n in nodes {
        out.extend(validate_node(n, vocabulary));
        if let Some(succ) = &n.successors {
            for (i, s) in succ.iter().enumerate() {
                if !seen.contains(s.as_str()) {
                    out.push(Finding {
                        node: n.id.clone(),
                        field: format!("successors[{i}]"),
                        kind: FindingKind::UnknownSuccessor,
                        message: format!("successor {s} is not a node"),
                    });
                }
            }
        }
    }
    out
}

/// Validates one node on its own: names, description, parameters, terms,
/// self-contradictions and, when a vocabulary is given, unknown regions,
/// objects, grippers and flags (grippers and flags only when the vocabulary
/// lists any).
#[must_use]
pub fn validate_node(node: &SkillNode, vocabulary: Option<&SceneVocabulary>) -> Vec<Finding> {
    let mut v = NodeCheck {
        node,
        vocabulary,
        out: Vec::new(),
    };
    v.run();
    v.out
}

struct NodeCheck<'a> {
    node: &'a SkillNode,
    vocabulary: Option<&'a SceneVocabulary>,
    out: Vec<Finding>,
}

/// True when two terms can never denote the same name.
fn surely_differ(a: &Term, b: &Term) -> bool {
    matches!((a, b), (Term::Named(x), Term::Named(y)) if x != y)
}

impl NodeCheck<'_> {
    fn push(&mut self, field: impl Into<String>, kind: FindingKind, message: impl Into<String>) {
        self.out.push(Finding {
            node: self.node.id.clone(),
            field: field.into(),
            kind,
            message: message.into(),
        });
    }

    fn run(&mut self) {
        let n = self.node;
        if n.description.contains(['\n', '\r']) {
            self.push("description", FindingKind::BadDescription, "has a newline");
        }
        if n.description.chars().count() > MAX_DESCRIPTION_LEN {
            self.push(
                "description",
                FindingKind::BadDescription,
                "is longer than 200 characters",
            );
        }
        for (i, p) in n.parameters.iter().enumerate() {
            if let Some(reason) = name_problem(&p.name) {
                self.push(
                    format!("parameters[{i}].name"),
                    FindingKind::MalformedName,
                    format!("parameter name {:?} {reason}", cut(&p.name)),
                );
            }
            if n.parameters[..i].iter().any(|q| q.name == p.name) {
                self.push(
                    format!("parameters[{i}].name"),
                    FindingKind::DuplicateParameter,
                    format!("parameter {} is declared twice", p.name),
                );
            }
        }
        self.terms();
        self.grippers_and_flags();
        self.contradictions();
    }

    fn terms(&mut self) {
        let n = self.node;
        let pre = &n.precondition;
        match &pre.region {
            RegionCondition::Any => {}
            RegionCondition::Equals(t) => {
                self.term("precondition.region", t, ParameterKind::Region);
            }
            RegionCondition::OneOf(ts) => {
                for (i, t) in ts.iter().enumerate() {
                    self.term(
                        format!("precondition.region[{i}]"),
                        t,
                        ParameterKind::Region,
                    );
                }
            }
        }
        for (i, g) in pre.grippers.iter().enumerate() {
            if let GripperCondition::Holding(t) = &g.condition {
                self.term(
                    format!("precondition.grippers[{i}].condition"),
                    t,
                    ParameterKind::Object,
                );
            }
        }
        for (i, f) in pre.flags.iter().enumerate() {
            if let crate::node::FlagRef::ReceptacleOf(t) = &f.flag {
                self.term(
                    format!("precondition.flags[{i}].flag"),
                    t,
                    ParameterKind::Object,
                );
            }
        }
        for (i, t) in pre.objects_here.iter().enumerate() {
            self.term(
                format!("precondition.objects-here[{i}]"),
                t,
                ParameterKind::Object,
            );
        }
        if let Some(m) = &n.delta.region {
            if let Some(from) = &m.from {
                self.term("delta.region.from", from, ParameterKind::Region);
            }
            self.term("delta.region.to", &m.to, ParameterKind::Region);
        }
        for (i, g) in n.delta.grippers.iter().enumerate() {
            if let GripperChange::Add(t) | GripperChange::Sub(t) = &g.change {
                self.term(
                    format!("delta.grippers[{i}].change"),
                    t,
                    ParameterKind::Object,
                );
            }
        }
    }

    fn term(&mut self, field: impl Into<String>, t: &Term, kind: ParameterKind) {
        let field = field.into();
        match t {
            Term::Named(name) => {
                if let Some(reason) = name_problem(name) {
                    self.push(
                        field,
                        FindingKind::MalformedName,
                        format!("{} name {:?} {reason}", kind.as_str(), cut(name)),
                    );
                    return;
                }
                if let Some(v) = self.vocabulary {
                    let known = match kind {
                        ParameterKind::Region => v.has_region(name),
                        ParameterKind::Object => v.has_object(name),
                    };
                    if !known {
                        self.push(
                            field,
                            FindingKind::UnknownName,
                            format!("the scene has no {} {name}", kind.as_str()),
                        );
                    }
                }
            }
            Term::Param(p) => match self.node.parameters.iter().find(|q| &q.name == p) {
                None => self.push(
                    field,
                    FindingKind::UndeclaredParameter,
                    format!("parameter {:?} is not declared", cut(p)),
                ),
                Some(q) if q.kind != kind => self.push(
                    field,
                    FindingKind::ParameterKind,
                    format!(
                        "parameter {p} is a {}, used as a {}",
                        q.kind.as_str(),
                        kind.as_str()
                    ),
                ),
                Some(_) => {}
            },
        }
    }

    fn grippers_and_flags(&mut self) {
        let Some(v) = self.vocabulary else { return };
        let n = self.node;
        let mut unknown = Vec::new();
        if !v.grippers.is_empty() {
            for (i, g) in n.precondition.grippers.iter().enumerate() {
                if !v.grippers.contains(&g.gripper) {
                    unknown.push((
                        format!("precondition.grippers[{i}].gripper"),
                        "gripper",
                        g.gripper.to_string(),
                    ));
                }
            }
            for (i, g) in n.delta.grippers.iter().enumerate() {
                if !v.grippers.contains(&g.gripper) {
                    unknown.push((
                        format!("delta.grippers[{i}].gripper"),
                        "gripper",
                        g.gripper.to_string(),
                    ));
                }
            }
        }
        if !v.flags.is_empty() {
            for (i, f) in n.precondition.flags.iter().enumerate() {
                if let Some(flag) = f.flag.named()
                    && !v.flags.contains(flag)
                {
                    unknown.push((
                        format!("precondition.flags[{i}].flag"),
                        "flag",
                        flag.to_string(),
                    ));
                }
            }
            for (i, f) in n.delta.flags.iter().enumerate() {
                if !v.flags.contains(&f.flag) {
                    unknown.push((format!("delta.flags[{i}].flag"), "flag", f.flag.to_string()));
                }
            }
        }
        for (field, what, name) in unknown {
            self.push(
                field,
                FindingKind::UnknownName,
                format!("the scene has no {what} {name}"),
            );
        }
    }

    fn contradictions(&mut self) {
        let n = self.node;
        let pre = &n.precondition;
        let mut found: Vec<(String, String)> = Vec::new();
        // Two demands on one gripper that cannot both hold.
        for (i, a) in pre.grippers.iter().enumerate() {
            for b in &pre.grippers[..i] {
                if a.gripper == b.gripper && conditions_clash(&a.condition, &b.condition) {
                    found.push((
                        format!("precondition.grippers[{i}]"),
                        format!(
                            "gripper {} has two demands that cannot both hold",
                            a.gripper
                        ),
                    ));
                }
                if a.gripper != b.gripper
                    && let (GripperCondition::Holding(x), GripperCondition::Holding(y)) =
                        (&a.condition, &b.condition)
                    && matches!((x, y), (Term::Named(p), Term::Named(q)) if p == q)
                {
                    found.push((
                        format!("precondition.grippers[{i}]"),
                        format!("object {x} cannot be held by two grippers"),
                    ));
                }
            }
        }
        for (i, a) in pre.flags.iter().enumerate() {
            if pre.flags[..i]
                .iter()
                .any(|b| b.flag == a.flag && b.value != a.value)
            {
                found.push((
                    format!("precondition.flags[{i}]"),
                    format!("flag {} is required both set and clear", a.flag),
                ));
            }
        }
        for (i, a) in n.delta.flags.iter().enumerate() {
            if n.delta.flags[..i]
                .iter()
                .any(|b| b.flag == a.flag && b.value != a.value)
            {
                found.push((
                    format!("delta.flags[{i}]"),
                    format!("flag {} is both set and cleared", a.flag),
                ));
            }
        }
        // A delta its own precondition rules out.
        for (i, d) in n.delta.grippers.iter().enumerate() {
            if n.delta.grippers[..i].iter().any(|e| e.gripper == d.gripper) {
                found.push((
                    format!("delta.grippers[{i}]"),
                    format!("gripper {} changes twice", d.gripper),
                ));
            }
            for r in pre.grippers.iter().filter(|r| r.gripper == d.gripper) {
                let clash = match (&d.change, &r.condition) {
                    (GripperChange::Add(_), GripperCondition::Holding(_) | GripperCondition::HoldingAny) => {
                        Some("ADD needs a free gripper, the precondition requires it to hold an object".to_owned())
                    }
                    (GripperChange::Sub(_), GripperCondition::Free) => Some(
                        "SUB needs the gripper to hold the object, the precondition requires it free"
                            .to_owned(),
                    ),
                    (GripperChange::Sub(o), GripperCondition::Holding(h)) if surely_differ(o, h) => {
                        Some(format!("SUB({o}) but the precondition requires holding {h}"))
                    }
                    _ => None,
                };
                if let Some(msg) = clash {
                    found.push((format!("delta.grippers[{i}].change"), msg));
                }
            }
        }
        if let Some(m) = &n.delta.region
            && let Some(from) = &m.from
        {
            let clash = match &pre.region {
                RegionCondition::Any => false,
                RegionCondition::Equals(r) => surely_differ(from, r),
                RegionCondition::OneOf(rs) => rs.iter().all(|r| surely_differ(from, r)),
            };
            if clash {
                found.push((
                    "delta.region.from".into(),
                    format!(
                        "MOVE from {from} but the precondition requires {}",
                        region_words(&pre.region)
                    ),
                ));
            }
        }
        for (field, message) in found {
            self.push(field, FindingKind::Contradiction, message);
        }
    }
}

fn conditions_clash(a: &GripperCondition, b: &GripperCondition) -> bool {
    use GripperCondition as C;
    match (a, b) {
        (C::Any, _) | (_, C::Any) => false,
        (C::Free, C::Free) | (C::HoldingAny, C::HoldingAny) => false,
        (C::Free, _) | (_, C::Free) => true,
        (C::Holding(x), C::Holding(y)) => surely_differ(x, y),
        _ => false,
    }
}

fn region_words(r: &RegionCondition) -> String {
    match r {
        RegionCondition::Any => "any region".into(),
        RegionCondition::Equals(t) => t.to_string(),
        RegionCondition::OneOf(ts) => {
            let v: Vec<String> = ts.iter().map(ToString::to_string).collect();
            format!("one of {}", v.join(", "))
        }
    }
}

fn cut(s: &str) -> String {
    s.chars().take(80).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::id::{GripperId, RegionId, SkillId};
    use crate::node::{Delta, Precondition, SkillKind};

    fn gid(s: &str) -> GripperId {
        GripperId::new(s).expect("valid")
    }

    fn node(id: &str, pre: &str, delta: &str) -> SkillNode {
        SkillNode::new(SkillId::new(id).expect("valid"), SkillKind::Semantic, "d")
            .with_precondition(pre.parse::<Precondition>().expect("pre"))
            .with_delta(delta.parse::<Delta>().expect("delta"))
    }

    fn kinds(f: &[Finding]) -> Vec<(String, FindingKind)> {
        f.iter().map(|f| (f.field.clone(), f.kind)).collect()
    }

    #[test]
    fn clean_node_has_no_findings() {
        let n = node(
            "pick-cup",
            "at(table), free(left), here(cup)",
            "ADD(left, cup)",
        );
        assert!(validate_node(&n, None).is_empty());
    }

    #[test]
    fn contradictions_name_the_field() {
        let n = node("a", "holding(left, *)", "ADD(left, cup)");
        assert_eq!(
            kinds(&validate_node(&n, None)),
            vec![(
                "delta.grippers[0].change".into(),
                FindingKind::Contradiction
            )]
        );
        let n = node("b", "holding(left, bowl)", "SUB(left, cup)");
        assert_eq!(validate_node(&n, None).len(), 1);
        let n = node("c", "free(left)", "SUB(left, cup)");
        assert_eq!(validate_node(&n, None).len(), 1);
        let n = node("d", "at(pantry)", "MOVE(table -> pantry)");
        let f = validate_node(&n, None);
        assert_eq!(f.len(), 1);
        assert_eq!(
            f[0].to_string(),
            "d delta.region.from: MOVE from table but the precondition requires pantry"
        );
        let n = node("e", "free(left), holding(left, cup)", "none");
        assert_eq!(validate_node(&n, None).len(), 1);
    }

    #[test]
    fn params_must_be_declared_with_the_right_kind() {
        let mut n = node("pick", "here($object)", "ADD(left, $object)");
        assert_eq!(validate_node(&n, None).len(), 2);
        n = n.with_parameter("object", ParameterKind::Region);
        let f = validate_node(&n, None);
        assert!(
            f.iter().all(|f| f.kind == FindingKind::ParameterKind),
            "{f:?}"
        );
    }

    #[test]
    fn vocabulary_and_duplicates() {
        let vocab = SceneVocabulary::default()
            .region(RegionId::new("table").expect("valid"), &[])
            .gripper(gid("left"));
        let a = node("a", "at(kitchen), free(right)", "ADD(left, cup)");
        let b = node("a", "true", "none").with_successors(vec![SkillId::new("zz").expect("valid")]);
        let f = validate_nodes(&[a, b], Some(&vocab));
        let got: Vec<FindingKind> = f.iter().map(|f| f.kind).collect();
        assert_eq!(
            got,
            vec![
                FindingKind::DuplicateId,
                FindingKind::UnknownName,
                FindingKind::UnknownName,
                FindingKind::UnknownName,
                FindingKind::UnknownSuccessor
            ]
        );
    }

    #[test]
    fn malformed_terms() {
        let mut n = node("a", "true", "none");
        n.precondition
            .objects_here
            .push(Term::Named("Bad Name".into()));
        n.description = "two\nlines".into();
        let f = validate_node(&n, None);
        assert_eq!(f.len(), 2);
    }
}
