//! The contract's types as the SSG's, names checked on the way in.

use momastage_sdk::types as wit;
use momastage_ssg as ssg;

type Result<T> = std::result::Result<T, String>;

fn named<T>(what: &str, value: &str, make: impl FnOnce(String) -> ssg::Result<T>) -> Result<T> {
    make(value.to_owned()).map_err(|e| format!("{what}: {e}"))
}

fn term(t: &wit::Term) -> ssg::Term {
    match t {
        wit::Term::Named(n) => ssg::Term::Named(n.clone()),
        wit::Term::Param(p) => ssg::Term::Param(p.clone()),
    }
}

/// A skill node from the request.
pub fn node(n: &wit::SkillNode) -> Result<ssg::SkillNode> {
    let id = named("node id", &n.id, ssg::SkillId::new)?;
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
    let pre = &n.precondition;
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
    for g in &pre.grippers {
        let gripper = named("gripper", &g.gripper, ssg::GripperId::new)?;
        let condition = match &g.condition {
            wit::GripperCondition::Any => ssg::GripperCondition::Any,
            wit::GripperCondition::Free => ssg::GripperCondition::Free,
            wit::GripperCondition::Holding(t) => ssg::GripperCondition::Holding(term(t)),
            wit::GripperCondition::HoldingAny => ssg::GripperCondition::HoldingAny,
        };
        precondition = precondition.gripper(gripper, condition);
    }
    for f in &pre.flags {
        let flag = match &f.flag {
            wit::FlagRef::Named(n) => ssg::FlagRef::Named(named("flag", n, ssg::FlagId::new)?),
            wit::FlagRef::ReceptacleOf(t) => ssg::FlagRef::ReceptacleOf(term(t)),
            wit::FlagRef::ReceptacleHere => ssg::FlagRef::ReceptacleHere,
        };
        precondition = precondition.flag_ref(flag, f.value);
    }
    for o in &pre.objects_here {
        precondition = precondition.here(term(o));
    }
    let mut delta = ssg::Delta::default();
    if let Some(m) = &n.delta.region {
        delta = delta.moving(m.from.as_ref().map(term), term(&m.to));
    }
    for g in &n.delta.grippers {
        let gripper = named("gripper", &g.gripper, ssg::GripperId::new)?;
        let change = match &g.change {
            wit::GripperChange::Add(t) => ssg::GripperChange::Add(term(t)),
            wit::GripperChange::Sub(t) => ssg::GripperChange::Sub(term(t)),
            wit::GripperChange::Clear => ssg::GripperChange::Clear,
        };
        delta = delta.change(gripper, change);
    }
    for f in &n.delta.flags {
        delta = delta.flag(named("flag", &f.flag, ssg::FlagId::new)?, f.value);
    }
    node = node
        .with_precondition(precondition)
        .with_delta(delta)
        .with_time_budget_ms(n.time_budget_ms);
    if let Some(succ) = &n.successors {
        let succ = succ
            .iter()
            .map(|s| named("successor", s, ssg::SkillId::new))
            .collect::<Result<Vec<_>>>()?;
        node = node.with_successors(succ);
    }
    Ok(node)
}

/// The robot state from the request.
pub fn state(s: &wit::RobotState) -> Result<ssg::RobotState> {
    let region = s
        .region
        .as_ref()
        .map(|r| named("region", r, ssg::RegionId::new))
        .transpose()?;
    let mut out = ssg::RobotState::new(region, Vec::new());
    for g in &s.grippers {
        out.grippers.push(ssg::GripperState {
            gripper: named("gripper", &g.gripper, ssg::GripperId::new)?,
            occupancy: occupancy(&g.occupancy)?,
        });
    }
    for f in &s.flags {
        out.flags
            .insert(named("flag", &f.flag, ssg::FlagId::new)?, f.value);
    }
    for p in &s.placements {
        out.placements.insert(
            named("object", &p.object, ssg::ObjectId::new)?,
            named("region", &p.region, ssg::RegionId::new)?,
        );
    }
    Ok(out)
}

fn occupancy(o: &wit::Occupancy) -> Result<ssg::Occupancy> {
    Ok(match o {
        wit::Occupancy::Free => ssg::Occupancy::Free,
        wit::Occupancy::Holding(obj) => {
            ssg::Occupancy::Holding(named("object", obj, ssg::ObjectId::new)?)
        }
    })
}

/// A structured goal from the request.
pub fn goal(g: &wit::Goal) -> Result<ssg::Goal> {
    Ok(match g {
        wit::Goal::ObjectAt(p) => ssg::Goal::ObjectAt(ssg::Placement {
            object: named("object", &p.object, ssg::ObjectId::new)?,
            region: named("region", &p.region, ssg::RegionId::new)?,
        }),
        wit::Goal::Gripper(gs) => ssg::Goal::Gripper(ssg::GripperState {
            gripper: named("gripper", &gs.gripper, ssg::GripperId::new)?,
            occupancy: occupancy(&gs.occupancy)?,
        }),
        wit::Goal::AllGrippersFree => ssg::Goal::AllGrippersFree,
        wit::Goal::RobotAt(r) => ssg::Goal::RobotAt(named("region", r, ssg::RegionId::new)?),
        wit::Goal::Flag(f) => ssg::Goal::Flag(ssg::FlagValue {
            flag: named("flag", &f.flag, ssg::FlagId::new)?,
            value: f.value,
        }),
    })
}

/// A plan step for the reply.
pub fn step(s: &ssg::PlanStep) -> wit::PlanStep {
    wit::PlanStep {
        node: s.node.to_string(),
        args: s
            .args
            .iter()
            .map(|a| wit::Argument {
                name: a.name.clone(),
                value: a.value.clone(),
            })
            .collect(),
    }
}

/// The receptacles of the request, and the regions and objects it names,
/// as a scene vocabulary: receptacle flag references resolve through it.
pub fn vocabulary(
    receptacles: &[wit::Receptacle],
    names: &crate::instruction::Names,
) -> Result<ssg::SceneVocabulary> {
    let mut v = ssg::SceneVocabulary::default();
    let mut regions = names.regions.clone();
    for r in receptacles {
        let reach = r
            .reach_region
            .as_ref()
            .map(|x| named("region", x, ssg::RegionId::new))
            .transpose()?;
        if let Some(x) = &reach {
            regions.insert(x.to_string());
        }
        v = v.receptacle(
            named("receptacle", &r.name, ssg::ReceptacleId::new)?,
            &[],
            named("flag", &r.flag, ssg::FlagId::new)?,
            reach,
        );
    }
    for r in regions {
        v = v.region(named("region", &r, ssg::RegionId::new)?, &[]);
    }
    for o in &names.objects {
        v = v.object(named("object", o, ssg::ObjectId::new)?, &[], None);
    }
    Ok(v)
}
