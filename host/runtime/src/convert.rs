//! Conversion between the WIT types components speak and the SSG's types.
//!
//! Names are validated on the way in; a bad name becomes an error naming
//! the node and the field, like every other metadata problem.

use momastage_ssg as ssg;

use crate::bindings::wit;

/// A name the skill-state graph refuses, naming the node and the field;
/// the loader reports it as [`crate::Error::Metadata`].
#[derive(Debug, thiserror::Error)]
#[error("{node} {field}: {error}")]
pub(crate) struct BadName {
    node: String,
    field: String,
    error: ssg::Error,
}

type Result<T, E = BadName> = std::result::Result<T, E>;

fn name<T>(
    node: &str,
    field: &str,
    value: &str,
    make: impl FnOnce(String) -> ssg::Result<T>,
) -> Result<T> {
    make(value.to_owned()).map_err(|error| BadName {
        node: node.to_owned(),
        field: field.to_owned(),
        error,
    })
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
pub(crate) fn node_from_wit(n: &wit::SkillNode) -> Result<ssg::SkillNode> {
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
        let flag = match &f.flag {
            wit::FlagRef::Named(n) => ssg::FlagRef::Named(name(
                label,
                &format!("precondition.flags[{i}].flag"),
                n,
                ssg::FlagId::new,
            )?),
            wit::FlagRef::ReceptacleOf(t) => ssg::FlagRef::ReceptacleOf(term(t)),
            wit::FlagRef::ReceptacleHere => ssg::FlagRef::ReceptacleHere,
        };
        precondition = precondition.flag_ref(flag, f.value);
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

pub(crate) fn kind_to_wit(k: ssg::SkillKind) -> wit::SkillKind {
    match k {
        ssg::SkillKind::Semantic => wit::SkillKind::Semantic,
        ssg::SkillKind::Action => wit::SkillKind::Action,
    }
}

pub(crate) fn parameters_to_wit(ps: &[ssg::Parameter]) -> Vec<wit::Parameter> {
    ps.iter()
        .map(|p| wit::Parameter {
            name: p.name.clone(),
            kind: match p.kind {
                ssg::ParameterKind::Object => wit::ParameterKind::Object,
                ssg::ParameterKind::Region => wit::ParameterKind::Region,
            },
        })
        .collect()
}

fn term_to_wit(t: &ssg::Term) -> wit::Term {
    match t {
        ssg::Term::Named(n) => wit::Term::Named(n.clone()),
        ssg::Term::Param(p) => wit::Term::Param(p.clone()),
    }
}

pub(crate) fn occupancy_to_wit(o: &ssg::Occupancy) -> wit::Occupancy {
    match o {
        ssg::Occupancy::Free => wit::Occupancy::Free,
        ssg::Occupancy::Holding(x) => wit::Occupancy::Holding(x.to_string()),
    }
}

/// An SSG node in the contract's form (the inverse of [`node_from_wit`]).
#[must_use]
pub(crate) fn node_to_wit(n: &ssg::SkillNode) -> wit::SkillNode {
    let p = &n.precondition;
    let d = &n.delta;
    wit::SkillNode {
        id: n.id.to_string(),
        kind: kind_to_wit(n.kind),
        description: n.description.clone(),
        parameters: parameters_to_wit(&n.parameters),
        precondition: wit::Precondition {
            region: match &p.region {
                ssg::RegionCondition::Any => wit::RegionCondition::Any,
                ssg::RegionCondition::Equals(t) => wit::RegionCondition::Equals(term_to_wit(t)),
                ssg::RegionCondition::OneOf(ts) => {
                    wit::RegionCondition::OneOf(ts.iter().map(term_to_wit).collect())
                }
            },
            grippers: p
                .grippers
                .iter()
                .map(|g| wit::GripperRequirement {
                    gripper: g.gripper.to_string(),
                    condition: match &g.condition {
                        ssg::GripperCondition::Any => wit::GripperCondition::Any,
                        ssg::GripperCondition::Free => wit::GripperCondition::Free,
                        ssg::GripperCondition::Holding(t) => {
                            wit::GripperCondition::Holding(term_to_wit(t))
                        }
                        ssg::GripperCondition::HoldingAny => wit::GripperCondition::HoldingAny,
                    },
                })
                .collect(),
            flags: p
                .flags
                .iter()
                .map(|f| wit::FlagRequirement {
                    flag: match &f.flag {
                        ssg::FlagRef::Named(n) => wit::FlagRef::Named(n.to_string()),
                        ssg::FlagRef::ReceptacleOf(t) => wit::FlagRef::ReceptacleOf(term_to_wit(t)),
                        ssg::FlagRef::ReceptacleHere => wit::FlagRef::ReceptacleHere,
                    },
                    value: f.value,
                })
                .collect(),
            objects_here: p.objects_here.iter().map(term_to_wit).collect(),
        },
        delta: wit::Delta {
            region: d.region.as_ref().map(|m| wit::RegionMove {
                from: m.from.as_ref().map(term_to_wit),
                to: term_to_wit(&m.to),
            }),
            grippers: d
                .grippers
                .iter()
                .map(|g| wit::GripperDelta {
                    gripper: g.gripper.to_string(),
                    change: match &g.change {
                        ssg::GripperChange::Add(t) => wit::GripperChange::Add(term_to_wit(t)),
                        ssg::GripperChange::Sub(t) => wit::GripperChange::Sub(term_to_wit(t)),
                        ssg::GripperChange::Clear => wit::GripperChange::Clear,
                    },
                })
                .collect(),
            flags: d
                .flags
                .iter()
                .map(|f| wit::FlagValue {
                    flag: f.flag.to_string(),
                    value: f.value,
                })
                .collect(),
        },
        time_budget_ms: n.time_budget_ms,
        successors: n
            .successors
            .as_ref()
            .map(|s| s.iter().map(ToString::to_string).collect()),
    }
}

/// A robot state in the contract's form.
#[must_use]
pub(crate) fn state_to_wit(s: &ssg::RobotState) -> wit::RobotState {
    wit::RobotState {
        region: s.region.as_ref().map(ToString::to_string),
        grippers: s
            .grippers
            .iter()
            .map(|g| wit::GripperState {
                gripper: g.gripper.to_string(),
                occupancy: occupancy_to_wit(&g.occupancy),
            })
            .collect(),
        flags: s
            .flags
            .iter()
            .map(|(f, v)| wit::FlagValue {
                flag: f.to_string(),
                value: *v,
            })
            .collect(),
        placements: s
            .placements
            .iter()
            .map(|(o, r)| wit::Placement {
                object: o.to_string(),
                region: r.to_string(),
            })
            .collect(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    /// A node that uses every form the contract has survives the trip to
    /// WIT and back unchanged.
    #[test]
    fn nodes_round_trip_through_the_contract() {
        let left = ssg::GripperId::new("left").unwrap();
        let right = ssg::GripperId::new("right").unwrap();
        let open = ssg::FlagId::new("fridge-open").unwrap();
        let mut precondition = ssg::Precondition::default()
            .holding(left.clone(), ssg::Term::param("object"))
            .gripper(right.clone(), ssg::GripperCondition::HoldingAny)
            .flag(open.clone(), true)
            .here(ssg::Term::named("cup"));
        precondition.region = ssg::RegionCondition::OneOf(vec![
            ssg::Term::named("kitchen"),
            ssg::Term::param("region"),
        ]);
        let node = ssg::SkillNode::new(
            ssg::SkillId::new("left-arm-place").unwrap(),
            ssg::SkillKind::Semantic,
            "place what the left gripper holds",
        )
        .with_parameter("object", ssg::ParameterKind::Object)
        .with_parameter("region", ssg::ParameterKind::Region)
        .with_precondition(precondition)
        .with_delta(
            ssg::Delta::default()
                .moving(
                    Some(ssg::Term::named("kitchen")),
                    ssg::Term::param("region"),
                )
                .sub(left, ssg::Term::param("object"))
                .clear(right)
                .flag(open, false),
        )
        .with_time_budget_ms(12_000)
        .with_successors(vec![ssg::SkillId::new("navigate-to-pantry").unwrap()]);
        let back = node_from_wit(&node_to_wit(&node)).unwrap();
        assert_eq!(back, node);
    }

    #[test]
    fn a_malformed_name_names_the_node_and_the_field() {
        let node = ssg::SkillNode::new(
            ssg::SkillId::new("pick").unwrap(),
            ssg::SkillKind::Action,
            "pick",
        );
        let mut w = node_to_wit(&node);
        w.successors = Some(vec!["Not A Name".to_owned()]);
        let e = node_from_wit(&w).unwrap_err().to_string();
        assert!(e.starts_with("pick successors[0]:"), "{e}");
    }
}
