//! The kitchen reference scene: regions cupboard, dining-table, pantry;
//! grippers left and right; 16 semantic skills (6 pick, 6 place,
//! 4 navigate) with 63 declared edges; 6 action skills.

#![allow(dead_code, reason = "shared by tests and benches; each uses a part")]

use momastage_ssg::{
    Delta, Edge, FlagId, GripperId, ObjectId, ParameterKind, Precondition, RegionCondition,
    RegionId, RobotState, SceneVocabulary, SkillGraph, SkillId, SkillKind, SkillNode, Term,
};

pub const OBJECTS: [&str; 3] = ["blue-plate", "cup", "bowl"];
pub const ARMS: [&str; 2] = ["left", "right"];

pub fn sid(s: &str) -> SkillId {
    SkillId::new(s).expect("valid skill id")
}
pub fn rid(s: &str) -> RegionId {
    RegionId::new(s).expect("valid region")
}
pub fn oid(s: &str) -> ObjectId {
    ObjectId::new(s).expect("valid object")
}
pub fn gid(s: &str) -> GripperId {
    GripperId::new(s).expect("valid gripper")
}
pub fn fid(s: &str) -> FlagId {
    FlagId::new(s).expect("valid flag")
}

fn words(s: &str) -> String {
    s.replace('-', " ")
}

pub fn pick(arm: &str, object: &str) -> String {
    format!("{arm}-arm-pick-{object}")
}
pub fn place(arm: &str, object: &str) -> String {
    format!("{arm}-arm-place-{object}")
}
pub fn nav(from: &str, to: &str) -> String {
    format!("navigate-from-{from}-to-{to}")
}
fn other(arm: &str) -> &'static str {
    if arm == "left" { "right" } else { "left" }
}
fn home(object: &str) -> &'static str {
    if object == "blue-plate" {
        "cupboard"
    } else {
        "pantry"
    }
}

pub fn vocabulary() -> SceneVocabulary {
    SceneVocabulary::default()
        .region(rid("cupboard"), &["cabinet"])
        .region(rid("dining-table"), &["table"])
        .region(rid("pantry"), &["larder"])
        .object(oid("blue-plate"), &["plate"], Some(rid("cupboard")))
        .object(oid("cup"), &["mug"], Some(rid("pantry")))
        .object(oid("bowl"), &[], Some(rid("pantry")))
        .gripper(gid("left"))
        .gripper(gid("right"))
}

/// The declared successors (63 edges in all).
fn successors(id: &str) -> Vec<String> {
    let mut out = Vec::new();
    for arm in ARMS {
        for o in OBJECTS {
            if id == pick(arm, o) {
                out.push(place(arm, o));
                for p in OBJECTS {
                    if p != o && home(p) == home(o) {
                        out.push(pick(other(arm), p));
                    }
                }
                out.push(nav(home(o), "dining-table"));
            }
            if id == place(arm, o) {
                for p in OBJECTS {
                    if p != o {
                        out.push(place(other(arm), p));
                    }
                }
                out.push(nav("dining-table", "cupboard"));
                out.push(nav("dining-table", "pantry"));
            }
        }
    }
    for from in ["cupboard", "pantry"] {
        if id == nav(from, "dining-table") {
            for arm in ARMS {
                for o in OBJECTS {
                    out.push(place(arm, o));
                }
            }
            out.push(nav("dining-table", "cupboard"));
            out.push(nav("dining-table", "pantry"));
        }
        if id == nav("dining-table", from) {
            for arm in ARMS {
                for o in OBJECTS {
                    if home(o) == from {
                        out.push(pick(arm, o));
                    }
                }
            }
            if from == "pantry" {
                out.push(nav("pantry", "dining-table"));
            }
        }
    }
    out
}

pub fn semantic_nodes() -> Vec<SkillNode> {
    let mut nodes = Vec::new();
    for arm in ARMS {
        for o in OBJECTS {
            nodes.push(
                SkillNode::new(
                    sid(&pick(arm, o)),
                    SkillKind::Semantic,
                    format!("pick the {} with the {arm} arm", words(o)),
                )
                .with_precondition(Precondition::default().free(gid(arm)).here(Term::named(o)))
                .with_delta(Delta::default().add(gid(arm), Term::named(o)))
                .with_time_budget_ms(20_000),
            );
        }
    }
    for arm in ARMS {
        for o in OBJECTS {
            nodes.push(
                SkillNode::new(
                    sid(&place(arm, o)),
                    SkillKind::Semantic,
                    format!("place the {} with the {arm} arm", words(o)),
                )
                .with_precondition(Precondition::default().holding(gid(arm), Term::named(o)))
                .with_delta(Delta::default().sub(gid(arm), Term::named(o)))
                .with_time_budget_ms(20_000),
            );
        }
    }
    for (from, to) in [
        ("cupboard", "dining-table"),
        ("dining-table", "cupboard"),
        ("pantry", "dining-table"),
        ("dining-table", "pantry"),
    ] {
        nodes.push(
            SkillNode::new(
                sid(&nav(from, to)),
                SkillKind::Semantic,
                format!("drive from the {} to the {}", words(from), words(to)),
            )
            .with_precondition(Precondition::default().at(Term::named(from)))
            .with_delta(Delta::default().moving(Some(Term::named(from)), Term::named(to)))
            .with_time_budget_ms(60_000),
        );
    }
    for n in &mut nodes {
        n.successors = Some(successors(n.id.as_str()).iter().map(|s| sid(s)).collect());
    }
    nodes
}

pub fn action_nodes() -> Vec<SkillNode> {
    let mut nodes = Vec::new();
    for arm in ARMS {
        nodes.push(
            SkillNode::new(
                sid(&format!("open-gripper-{arm}")),
                SkillKind::Action,
                format!("open the {arm} gripper, releasing whatever it holds"),
            )
            .with_delta(Delta::default().clear(gid(arm)))
            .with_time_budget_ms(2_000),
        );
        nodes.push(
            SkillNode::new(
                sid(&format!("retract-arm-{arm}")),
                SkillKind::Action,
                format!("retract the {arm} arm to its home pose"),
            )
            .with_time_budget_ms(5_000),
        );
    }
    nodes.push(
        SkillNode::new(
            sid("rotate-base-in-place"),
            SkillKind::Action,
            "rotate the base in place",
        )
        .with_time_budget_ms(5_000),
    );
    nodes.push(
        SkillNode::new(
            sid("return-to-dining-table"),
            SkillKind::Action,
            "drive back to the dining table from wherever the robot is",
        )
        .with_delta(Delta::default().moving(None, Term::named("dining-table")))
        .with_time_budget_ms(90_000),
    );
    nodes
}

pub fn graph() -> SkillGraph {
    SkillGraph::builder()
        .nodes(semantic_nodes())
        .nodes(action_nodes())
        .vocabulary(vocabulary())
        .build()
        .expect("kitchen graph builds")
}

pub fn semantic_graph() -> SkillGraph {
    SkillGraph::builder()
        .nodes(semantic_nodes())
        .vocabulary(vocabulary())
        .build()
        .expect("kitchen graph builds")
}

/// The scene's initial state with the robot at `region`.
pub fn start(region: &str) -> RobotState {
    vocabulary().initial_state(Some(rid(region)))
}

/// An object-agnostic single-arm graph (pick, place, navigate, open and
/// close the fridge), with derived edges.
pub fn agnostic_graph() -> SkillGraph {
    let arm = gid("arm");
    let vocab = SceneVocabulary::default()
        .region(rid("kitchen"), &[])
        .region(rid("living-room"), &["lounge"])
        .region(rid("fridge"), &[])
        .object(oid("apple"), &[], Some(rid("fridge")))
        .object(oid("can"), &["soda"], Some(rid("kitchen")))
        .object(oid("book"), &[], Some(rid("living-room")))
        .gripper(arm.clone())
        .flag(fid("fridge-open"));
    let nodes = vec![
        SkillNode::new(sid("navigate"), SkillKind::Semantic, "drive to a region")
            .with_parameter("region", ParameterKind::Region)
            .with_delta(Delta::default().moving(None, Term::param("region"))),
        SkillNode::new(sid("pick"), SkillKind::Semantic, "pick an object here")
            .with_parameter("object", ParameterKind::Object)
            .with_precondition(Precondition {
                region: RegionCondition::OneOf(vec![
                    Term::named("kitchen"),
                    Term::named("living-room"),
                ]),
                ..Precondition::default()
                    .free(arm.clone())
                    .here(Term::param("object"))
            })
            .with_delta(Delta::default().add(arm.clone(), Term::param("object"))),
        SkillNode::new(
            sid("place"),
            SkillKind::Semantic,
            "place the held object here",
        )
        .with_parameter("object", ParameterKind::Object)
        .with_precondition(Precondition::default().holding(arm.clone(), Term::param("object")))
        .with_delta(Delta::default().sub(arm.clone(), Term::param("object"))),
        SkillNode::new(
            sid("pick-from-fridge"),
            SkillKind::Semantic,
            "pick an object from the open fridge",
        )
        .with_parameter("object", ParameterKind::Object)
        .with_precondition(
            Precondition::default()
                .at(Term::named("fridge"))
                .free(arm.clone())
                .flag(fid("fridge-open"), true)
                .here(Term::param("object")),
        )
        .with_delta(Delta::default().add(arm.clone(), Term::param("object"))),
        SkillNode::new(
            sid("open-fridge"),
            SkillKind::Semantic,
            "open the fridge door",
        )
        .with_precondition(
            Precondition::default()
                .at(Term::named("fridge"))
                .free(arm.clone())
                .flag(fid("fridge-open"), false),
        )
        .with_delta(Delta::default().flag(fid("fridge-open"), true)),
        SkillNode::new(
            sid("close-fridge"),
            SkillKind::Semantic,
            "close the fridge door",
        )
        .with_precondition(
            Precondition::default()
                .at(Term::named("fridge"))
                .free(arm.clone())
                .flag(fid("fridge-open"), true),
        )
        .with_delta(Delta::default().flag(fid("fridge-open"), false)),
        SkillNode::new(sid("release"), SkillKind::Action, "open the gripper")
            .with_delta(Delta::default().clear(arm)),
    ];
    SkillGraph::builder()
        .nodes(nodes)
        .vocabulary(vocab)
        .build()
        .expect("agnostic graph builds")
}

/// Scene edges equal to the declared successors, for tests that need them.
pub fn declared_edges() -> Vec<Edge> {
    semantic_nodes()
        .iter()
        .flat_map(|n| {
            let from = n.id.clone();
            n.successors
                .clone()
                .unwrap_or_default()
                .into_iter()
                .map(move |to| Edge::new(from.clone(), to))
        })
        .collect()
}
