//! What the baseline planning strategies need beyond the adapter: the
//! scene-graph description and the scene-graph simulator of `sayplan`,
//! and the subgoal split of `deco`.
//!
//! The scene-graph simulator models what a scene graph holds: where the
//! robot is, where each object is (in a region or in the robot's hands),
//! and receptacle states. It checks the conditions a scene graph can state
//! — the robot is where a skill must run, an object to pick is in the
//! robot's region and not already held, an object to place is held, a
//! receptacle is open or closed as required — and applies each skill's
//! effect. What it does not model is the embodiment: which gripper holds
//! what, that a gripper is free before a pick, and the skill graph's
//! edges. Those are exactly the cumulative-state constraints the SSG adds.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use momastage_ssg as ssg;
use ssg::{Conflict, ConflictKind};

/// Where an object is, as the scene graph knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Location {
    In(String),
    Held,
}

/// The scene graph's state.
#[derive(Debug, Clone, PartialEq, Eq)]
struct SceneGraphState {
    robot: Option<String>,
    objects: BTreeMap<String, Location>,
    flags: BTreeMap<String, bool>,
}

impl SceneGraphState {
    fn from_robot_state(s: &ssg::RobotState) -> SceneGraphState {
        let mut objects: BTreeMap<String, Location> = s
            .placements
            .iter()
            .map(|(o, r)| (o.to_string(), Location::In(r.to_string())))
            .collect();
        for g in &s.grippers {
            if let Some(o) = g.occupancy.held() {
                objects.insert(o.to_string(), Location::Held);
            }
        }
        SceneGraphState {
            robot: s.region.as_ref().map(ToString::to_string),
            objects,
            flags: s.flags.iter().map(|(f, v)| (f.to_string(), *v)).collect(),
        }
    }
}

/// A scene graph of `state` for the prompt: regions with the objects in
/// them, the robot and what it holds, and receptacle states.
#[must_use]
pub fn scene_graph_text(vocabulary: &ssg::SceneVocabulary, state: &ssg::RobotState) -> String {
    let sg = SceneGraphState::from_robot_state(state);
    let mut out = String::from("scene graph:\n");
    for r in &vocabulary.regions {
        let name = r.id.as_str();
        let objects: Vec<&str> = sg
            .objects
            .iter()
            .filter(|(_, l)| **l == Location::In(name.to_owned()))
            .map(|(o, _)| o.as_str())
            .collect();
        let robot = if sg.robot.as_deref() == Some(name) {
            " [robot]"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "  region {name}{robot}: {}",
            if objects.is_empty() {
                "no objects".to_owned()
            } else {
                objects.join(", ")
            }
        );
    }
    let held: Vec<&str> = sg
        .objects
        .iter()
        .filter(|(_, l)| **l == Location::Held)
        .map(|(o, _)| o.as_str())
        .collect();
    let _ = writeln!(
        out,
        "  robot holds: {}",
        if held.is_empty() {
            "nothing".to_owned()
        } else {
            held.join(", ")
        }
    );
    for (f, v) in &sg.flags {
        let _ = writeln!(out, "  state {f}: {v}");
    }
    if sg.robot.is_none() {
        out.push_str("  the robot is in no known region\n");
    }
    out
}

fn resolve<'a>(term: &'a ssg::Term, step: &'a ssg::PlanStep) -> Option<&'a str> {
    match term {
        ssg::Term::Named(n) => Some(n),
        ssg::Term::Param(p) => step
            .args
            .iter()
            .find(|a| &a.name == p)
            .map(|a| a.value.as_str()),
    }
}

fn finding(
    step: usize,
    node: &str,
    kind: ConflictKind,
    variable: String,
    required: String,
    held: String,
    message: String,
) -> Conflict {
    Conflict {
        step: u32::try_from(step).unwrap_or(u32::MAX),
        node: node.to_owned(),
        kind,
        variable,
        required,
        held,
        nearest: Vec::new(),
        message: format!("step {step} {node}: {message}"),
    }
}

/// Simulates `steps` on the scene graph of `state`; returns every problem
/// found (empty when the plan is feasible on the scene graph).
#[must_use]
pub fn simulate_on_scene_graph(
    graph: &ssg::SkillGraph,
    state: &ssg::RobotState,
    steps: &[ssg::PlanStep],
) -> Vec<Conflict> {
    let mut sg = SceneGraphState::from_robot_state(state);
    let mut found = Vec::new();
    for (i, step) in steps.iter().enumerate() {
        let k = i + 1;
        let name = step.node.as_str();
        let Some(node) = graph.node(name) else {
            found.push(unknown_skill(graph, k, name));
            continue;
        };
        check_region(&sg, node, step, k, &mut found);
        check_flags(&sg, graph.vocabulary(), node, step, k, &mut found);
        let not_here = check_objects_here(&sg, node, step, k, &mut found);
        apply_effects(&mut sg, node, step, k, &not_here, &mut found);
    }
    found
}

fn unknown_skill(graph: &ssg::SkillGraph, k: usize, name: &str) -> Conflict {
    let nearest = graph.nearest(name, 3);
    let mut c = finding(
        k,
        name,
        ConflictKind::UnknownSkill,
        "skill".into(),
        "a skill of the list".into(),
        name.into(),
        format!("there is no skill {name}"),
    );
    c.nearest = nearest;
    c
}

/// Records a parameter of step `k` that has no value.
fn bad_arg(k: usize, step: &ssg::PlanStep, t: &ssg::Term, found: &mut Vec<Conflict>) {
    if let ssg::Term::Param(p) = t {
        found.push(finding(
            k,
            step.node.as_str(),
            ConflictKind::BadArgument,
            format!("arg:{p}"),
            "a value".into(),
            "none".into(),
            format!("no value for parameter {p}"),
        ));
    }
}

/// Where the skill must run.
fn check_region(
    sg: &SceneGraphState,
    node: &ssg::SkillNode,
    step: &ssg::PlanStep,
    k: usize,
    found: &mut Vec<Conflict>,
) {
    let required: Vec<&str> = match &node.precondition.region {
        ssg::RegionCondition::Any => Vec::new(),
        ssg::RegionCondition::Equals(t) => resolve(t, step).into_iter().collect(),
        ssg::RegionCondition::OneOf(ts) => ts.iter().filter_map(|t| resolve(t, step)).collect(),
    };
    if !required.is_empty() && !required.iter().any(|r| sg.robot.as_deref() == Some(*r)) {
        let at = sg.robot.clone().unwrap_or_else(|| "nowhere known".into());
        found.push(finding(
            k,
            step.node.as_str(),
            ConflictKind::RegionMismatch,
            "region".into(),
            required.join(" or "),
            at.clone(),
            format!(
                "the robot is at {at}, the skill runs at {}",
                required.join(" or ")
            ),
        ));
    }
}

fn check_flags(
    sg: &SceneGraphState,
    vocabulary: Option<&ssg::SceneVocabulary>,
    node: &ssg::SkillNode,
    step: &ssg::PlanStep,
    k: usize,
    found: &mut Vec<Conflict>,
) {
    // A receptacle reference names the flag of the receptacle whose reach
    // region holds the object (or the robot); none, no demand.
    let receptacle_in = |region: Option<&str>| {
        vocabulary?
            .receptacles
            .iter()
            .find(|r| r.region.as_ref().map(ssg::RegionId::as_str) == region && region.is_some())
            .map(|r| r.flag.to_string())
    };
    for f in &node.precondition.flags {
        let flag = match &f.flag {
            ssg::FlagRef::Named(n) => Some(n.to_string()),
            ssg::FlagRef::ReceptacleOf(t) => {
                let at = resolve(t, step).and_then(|o| match sg.objects.get(o) {
                    Some(Location::In(r)) => Some(r.as_str()),
                    _ => None,
                });
                receptacle_in(at)
            }
            ssg::FlagRef::ReceptacleHere => receptacle_in(sg.robot.as_deref()),
        };
        let Some(flag) = flag else { continue };
        let have = sg.flags.get(flag.as_str()).copied();
        if have != Some(f.value) {
            found.push(finding(
                k,
                step.node.as_str(),
                ConflictKind::Flag,
                format!("flag:{flag}"),
                f.value.to_string(),
                have.map_or_else(|| "unknown".to_owned(), |v| v.to_string()),
                format!("{flag} must be {}", f.value),
            ));
        }
    }
}

/// The objects the skill needs in the robot's region that are not there.
fn check_objects_here(
    sg: &SceneGraphState,
    node: &ssg::SkillNode,
    step: &ssg::PlanStep,
    k: usize,
    found: &mut Vec<Conflict>,
) -> Vec<String> {
    let mut not_here: Vec<String> = Vec::new();
    for t in &node.precondition.objects_here {
        let Some(o) = resolve(t, step) else {
            bad_arg(k, step, t, found);
            continue;
        };
        let here = sg.robot.as_ref().map(|r| Location::In(r.clone()));
        if sg.objects.get(o) != here.as_ref() {
            not_here.push(o.to_owned());
            found.push(finding(
                k,
                step.node.as_str(),
                ConflictKind::ObjectNotHere,
                format!("object:{o}"),
                "here".into(),
                location_text(sg.objects.get(o)),
                format!(
                    "{o} is {}, not in the robot's region",
                    location_text(sg.objects.get(o))
                ),
            ));
        }
    }
    not_here
}

/// Effects, with the conditions the scene graph states for them.
fn apply_effects(
    sg: &mut SceneGraphState,
    node: &ssg::SkillNode,
    step: &ssg::PlanStep,
    k: usize,
    not_here: &[String],
    found: &mut Vec<Conflict>,
) {
    let (picked, placed) = gripper_changes(node, step, k, found);
    pick(sg, &picked, step, k, not_here, found);
    if let Some(m) = &node.delta.region
        && let Some(to) = resolve(&m.to, step)
    {
        sg.robot = Some(to.to_owned());
    }
    place(sg, &placed, step, k, found);
    for f in &node.delta.flags {
        sg.flags.insert(f.flag.to_string(), f.value);
    }
}

/// The objects the step picks and places.
fn gripper_changes(
    node: &ssg::SkillNode,
    step: &ssg::PlanStep,
    k: usize,
    found: &mut Vec<Conflict>,
) -> (Vec<String>, Vec<String>) {
    let mut picked = Vec::new();
    let mut placed = Vec::new();
    for g in &node.delta.grippers {
        match &g.change {
            ssg::GripperChange::Add(t) => match resolve(t, step) {
                Some(o) => picked.push(o.to_owned()),
                None => bad_arg(k, step, t, found),
            },
            ssg::GripperChange::Sub(t) => match resolve(t, step) {
                Some(o) => placed.push(o.to_owned()),
                None => bad_arg(k, step, t, found),
            },
            ssg::GripperChange::Clear => {}
        }
    }
    (picked, placed)
}

fn pick(
    sg: &mut SceneGraphState,
    picked: &[String],
    step: &ssg::PlanStep,
    k: usize,
    not_here: &[String],
    found: &mut Vec<Conflict>,
) {
    for o in picked {
        let here = sg.robot.as_ref().map(|r| Location::In(r.clone()));
        let at = sg.objects.get(o.as_str());
        if (at.is_none() || at != here.as_ref()) && !not_here.contains(o) {
            found.push(finding(
                k,
                step.node.as_str(),
                ConflictKind::ObjectNotHere,
                format!("object:{o}"),
                "in the robot's region".into(),
                location_text(at),
                format!("{o} is {}, not in the robot's region", location_text(at)),
            ));
        }
        sg.objects.insert(o.clone(), Location::Held);
    }
}

fn place(
    sg: &mut SceneGraphState,
    placed: &[String],
    step: &ssg::PlanStep,
    k: usize,
    found: &mut Vec<Conflict>,
) {
    for o in placed {
        if sg.objects.get(o.as_str()) != Some(&Location::Held) {
            found.push(finding(
                k,
                step.node.as_str(),
                ConflictKind::GripperEmpty,
                format!("object:{o}"),
                "held".into(),
                location_text(sg.objects.get(o.as_str())),
                format!("the robot does not hold {o}"),
            ));
        }
        match &sg.robot {
            Some(r) => sg.objects.insert(o.clone(), Location::In(r.clone())),
            None => sg.objects.remove(o.as_str()),
        };
    }
}

fn location_text(l: Option<&Location>) -> String {
    match l {
        Some(Location::In(r)) => format!("in {r}"),
        Some(Location::Held) => "held".to_owned(),
        None => "nowhere known".to_owned(),
    }
}

/// The fragments `deco` plans one by one from c0, as (instruction,
/// structured goals) pairs: the adapter's own decomposition when it gave
/// one (each subgoal instruction alone, with no structured goals — only the
/// model's words), else [`subgoals`], split by the task's structured goals
/// (the fallback for adapters of contract 0.1, which have no `decompose`,
/// and for adapters that refuse it).
#[must_use]
pub fn deco_fragments(
    decomposition: Option<&[String]>,
    instruction: &str,
    goals: &[ssg::Goal],
) -> Vec<(String, Vec<ssg::Goal>)> {
    match decomposition {
        Some(subgoals) if !subgoals.is_empty() => {
            subgoals.iter().map(|s| (s.clone(), Vec::new())).collect()
        }
        _ => subgoals(instruction, goals),
    }
}

/// The subgoals `deco` plans one by one when the adapter does not
/// decompose: one per goal, in the task's order, each with its
/// instruction text.
#[must_use]
pub fn subgoals(instruction: &str, goals: &[ssg::Goal]) -> Vec<(String, Vec<ssg::Goal>)> {
    if goals.len() <= 1 {
        return vec![(instruction.to_owned(), goals.to_vec())];
    }
    goals
        .iter()
        .map(|g| (crate::prompt::describe_goal(g), vec![g.clone()]))
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn deco_takes_the_adapters_subgoals_else_the_goals() {
        let at = |o: &str, r: &str| {
            ssg::Goal::ObjectAt(ssg::Placement {
                object: ssg::ObjectId::new(o).unwrap(),
                region: ssg::RegionId::new(r).unwrap(),
            })
        };
        let goals = [at("cup", "pantry"), at("plate", "pantry")];
        let model = ["open the fridge".to_owned(), "bring the cup".to_owned()];
        let f = deco_fragments(Some(&model), "tidy up", &goals);
        assert_eq!(
            f,
            [
                ("open the fridge".to_owned(), Vec::new()),
                ("bring the cup".to_owned(), Vec::new())
            ]
        );
        let fallback = deco_fragments(None, "tidy up", &goals);
        assert_eq!(fallback, subgoals("tidy up", &goals));
        assert_eq!(fallback.len(), 2);
        assert_eq!(fallback[1].1, vec![goals[1].clone()]);
        assert_eq!(deco_fragments(Some(&[]), "tidy up", &goals), fallback);
    }

    fn id(s: &str) -> ssg::SkillId {
        ssg::SkillId::new(s).unwrap()
    }

    /// Two objects on the table, one gripper, a pantry to drive to.
    fn graph() -> ssg::SkillGraph {
        let left = ssg::GripperId::new("left").unwrap();
        let nav = |to: &str| {
            ssg::SkillNode::new(
                id(&format!("navigate-to-{to}")),
                ssg::SkillKind::Semantic,
                "",
            )
            .with_delta(ssg::Delta::default().moving(None, ssg::Term::named(to)))
        };
        let pick = |o: &str| {
            ssg::SkillNode::new(id(&format!("pick-{o}")), ssg::SkillKind::Semantic, "")
                .with_precondition(
                    ssg::Precondition::default()
                        .free(left.clone())
                        .here(ssg::Term::named(o)),
                )
                .with_delta(ssg::Delta::default().add(left.clone(), ssg::Term::named(o)))
        };
        let place = |o: &str| {
            ssg::SkillNode::new(id(&format!("place-{o}")), ssg::SkillKind::Semantic, "")
                .with_precondition(
                    ssg::Precondition::default().holding(left.clone(), ssg::Term::named(o)),
                )
                .with_delta(ssg::Delta::default().sub(left.clone(), ssg::Term::named(o)))
        };
        ssg::SkillGraph::new(vec![
            nav("pantry"),
            nav("table"),
            pick("cup"),
            pick("plate"),
            place("cup"),
            place("plate"),
        ])
        .unwrap()
    }

    fn state() -> ssg::RobotState {
        let mut s = ssg::RobotState::new(
            Some(ssg::RegionId::new("table").unwrap()),
            [ssg::GripperId::new("left").unwrap()],
        );
        for o in ["cup", "plate"] {
            s.placements.insert(
                ssg::ObjectId::new(o).unwrap(),
                ssg::RegionId::new("table").unwrap(),
            );
        }
        s
    }

    fn plan(nodes: &[&str]) -> Vec<ssg::PlanStep> {
        nodes.iter().map(|n| ssg::PlanStep::new(id(n))).collect()
    }

    #[test]
    fn the_scene_graph_sees_locations_but_not_the_embodiment() {
        let g = graph();
        let s = state();
        // Two objects in one gripper: feasible on the scene graph, not on
        // the robot.
        let two = plan(&["pick-cup", "pick-plate", "navigate-to-pantry", "place-cup"]);
        assert!(simulate_on_scene_graph(&g, &s, &two).is_empty());
        let all = ssg::VerifyOptions::default().collect_all();
        let rej = g.verify_with(&s, &two, &all).unwrap_err();
        assert!(
            rej.conflicts
                .iter()
                .any(|c| c.step == 2 && c.kind == ConflictKind::GripperOccupied),
            "{rej}"
        );

        // Picking at the wrong place, placing what is not held, an
        // unknown skill: all seen, each with its step.
        let bad = plan(&["navigate-to-pantry", "pick-cup", "place-plate", "pick-cupp"]);
        let found = simulate_on_scene_graph(&g, &s, &bad);
        let kinds: Vec<(u32, ConflictKind)> = found.iter().map(|c| (c.step, c.kind)).collect();
        assert_eq!(
            kinds,
            [
                (2, ConflictKind::ObjectNotHere),
                (3, ConflictKind::GripperEmpty),
                (4, ConflictKind::UnknownSkill),
            ]
        );
        assert_eq!(
            found[1].message,
            "step 3 place-plate: the robot does not hold plate"
        );
        assert_eq!(found[2].nearest[0].as_str(), "pick-cup");
    }

    #[test]
    fn the_scene_graph_text_lists_regions_objects_and_the_robot() {
        let v = ssg::SceneVocabulary::default()
            .region(ssg::RegionId::new("table").unwrap(), &[])
            .region(ssg::RegionId::new("pantry").unwrap(), &[]);
        let text = scene_graph_text(&v, &state());
        assert_eq!(
            text,
            "scene graph:\n  region table [robot]: cup, plate\n  region pantry: no objects\n  robot holds: nothing\n"
        );
    }

    #[test]
    fn deco_splits_one_subgoal_per_goal() {
        let goals = [
            ssg::Goal::RobotAt(ssg::RegionId::new("table").unwrap()),
            ssg::Goal::AllGrippersFree,
        ];
        let subs = subgoals("do it", &goals);
        assert_eq!(subs.len(), 2);
        assert_eq!(subs[1].1, [ssg::Goal::AllGrippersFree]);
        assert_eq!(subgoals("do it", &goals[..1])[0].0, "do it");
    }
}
