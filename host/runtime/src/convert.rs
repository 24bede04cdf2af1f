//! Conversion between the WIT types components speak and the SSG's types.
//!
//! Names are validated on the way in; a bad name becomes an error naming
//! the node and the field, like every other metadata problem.

use anyhow::{Result, anyhow};
use momastage_ssg as ssg;

use crate::bindings::wit;

fn name<T>(
    node: &str,
    field: &str,
    value: &str,
    make: impl FnOnce(String) -> ssg::Result<T>,
) -> Result<T> {
    make(value.to_owned()).map_err(|e| anyhow!("{node} {field}: {e}"))
}

fn term(t: &wit::Term) -> ssg::Term {
    match t {
        wit::Term::Named(n) => ssg::Term::Named(n.clone()),
        wit::Term::Param(p) => ssg::Term::Param(p.clone()),
    }
}

/// A WIT skill node as an SSG node.
///
/// # Errors
/// A malformed id or name, naming the node and the field.
pub fn node_from_wit(n: &wit::SkillNode) -> Result<ssg::SkillNode> {
    let id = name(&n.id, "id", &n.id, ssg::SkillId::new)?;
    let label = n.id.as_str();
    let kind = match n.kind {
        wit::SkillKind::Semantic => ssg::SkillKind::Semantic,
        wit::SkillKind::Action => ssg::SkillKind::Action,
    };
    let mut node = ssg::SkillNode::new(id, kind, n.description.clone());
    for p in &n.parameters {
        let k = match p.kind {
            wit::ParameterKind::Object => ssg::ParameterKind::Object,
            wit::ParameterKind::Region => ssg::ParameterKind::Region,
        };
        node = node.with_parameter(p.name.clone(), k);
    }
    let precondition = precondition_from_wit(label, &n.precondition)?;
    let delta = delta_from_wit(label, &n.delta)?;
    node = node
        .with_precondition(precondition)
        .with_delta(delta)
        .with_time_budget_ms(n.time_budget_ms);
    if let Some(succ) = &n.successors {
        let ids = succ
            .iter()
            .enumerate()
            .map(|(i, s)| name(label, &format!("successors[{i}]"), s, ssg::SkillId::new))
            .collect::<Result<Vec<_>>>()?;
        node = node.with_successors(ids);
    }
    Ok(node)
}

/// The precondition of node `label`.
fn precondition_from_wit(label: &str, pre: &wit::Precondition) -> Result<ssg::Precondition> {
    let mut precondition = ssg::Precondition {
        region: match &pre.region {
            wit::RegionCondition::Any => ssg::RegionCondition::Any,
            wit::RegionCondition::Equals(t) => ssg::RegionCondition::Equals(term(t)),
            wit::RegionCondition::OneOf(ts) => {
                ssg::RegionCondition::OneOf(ts.iter().map(term).collect())
            }
        },
        ..ssg::Precondition::default()
    };
    for (i, g) in pre.grippers.iter().enumerate() {
        let gripper = name(
            label,
            &format!("precondition.grippers[{i}].gripper"),
            &g.gripper,
            ssg::GripperId::new,
        )?;
        let condition = match &g.condition {
            wit::GripperCondition::Any => ssg::GripperCondition::Any,
            wit::GripperCondition::Free => ssg::GripperCondition::Free,
            wit::GripperCondition::Holding(t) => ssg::GripperCondition::Holding(term(t)),
            wit::GripperCondition::HoldingAny => ssg::GripperCondition::HoldingAny,
        };
        precondition = precondition.gripper(gripper, condition);
    }
    for (i, f) in pre.flags.iter().enumerate() {
        let flag = name(
            label,
            &format!("precondition.flags[{i}].flag"),
            &f.flag,
            ssg::FlagId::new,
        )?;
        precondition = precondition.flag(flag, f.value);
    }
    for o in &pre.objects_here {
        precondition = precondition.here(term(o));
    }
    Ok(precondition)
}

/// The delta of node `label`.
fn delta_from_wit(label: &str, d: &wit::Delta) -> Result<ssg::Delta> {
    let mut delta = ssg::Delta::default();
    if let Some(m) = &d.region {
        delta = delta.moving(m.from.as_ref().map(term), term(&m.to));
    }
    for (i, g) in d.grippers.iter().enumerate() {
        let gripper = name(
            label,
            &format!("delta.grippers[{i}].gripper"),
            &g.gripper,
            ssg::GripperId::new,
        )?;
        let change = match &g.change {
            wit::GripperChange::Add(t) => ssg::GripperChange::Add(term(t)),
            wit::GripperChange::Sub(t) => ssg::GripperChange::Sub(term(t)),
            wit::GripperChange::Clear => ssg::GripperChange::Clear,
        };
        delta = delta.change(gripper, change);
    }
    for (i, f) in d.flags.iter().enumerate() {
        let flag = name(
            label,
            &format!("delta.flags[{i}].flag"),
            &f.flag,
            ssg::FlagId::new,
        )?;
        delta = delta.flag(flag, f.value);
    }
    Ok(delta)
}
