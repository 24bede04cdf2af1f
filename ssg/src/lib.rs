//! The Skill-State Graph (SSG) of MoMaStage: robot state, skill
//! preconditions and deltas, plan verification, task-relevant topology
//! extraction, prompt serialisation and symbolic search.
//!
//! Pure logic: no I/O, no threads, no async. The crate builds for
//! `wasm32-wasip2` so the offline planner adapter can link it; the
//! `tokenizer` feature (native only) adds exact token counts.
//!
//! # The model
//!
//! The robot state `c = (L, grippers…, flags…)` is a [`RobotState`]: the
//! region, what each named gripper holds, scene flags and where loose
//! objects rest. Every [`SkillNode`] has a [`Precondition`] `pre(s)` and a
//! [`Delta`] `Δ(s)`: `MOVE(from, to)`, `ADD(o)` / `SUB(o)` / `CLEAR` per
//! gripper, flag changes. A delta also implies requirements (MOVE from `a`
//! needs the robot in `a`, ADD a free gripper, SUB(o) a gripper holding
//! `o`); verification checks those together with the explicit
//! precondition. Semantic nodes form the planning vocabulary, action nodes
//! the repair vocabulary. Object-agnostic nodes declare [`Parameter`]s and
//! refer to them with [`Term::Param`]; plan steps bind them with
//! [`Argument`]s.
//!
//! # Build → verify → read the error
//!
//! ```
//! use momastage_ssg::{
//!     ConflictKind, Delta, GripperId, Occupancy, ObjectId, Precondition, RegionId,
//!     RobotState, SkillGraph, SkillId, SkillKind, SkillNode, Term, parse_plan,
//! };
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let left = GripperId::new("left")?;
//! let pick = |object: &str| -> momastage_ssg::Result<SkillNode> {
//!     Ok(SkillNode::new(
//!         SkillId::new(format!("left-arm-pick-{object}"))?,
//!         SkillKind::Semantic,
//!         format!("pick the {object} with the left arm"),
//!     )
//!     .with_precondition(Precondition::default().free(left.clone()).here(Term::named(object)))
//!     .with_delta(Delta::default().add(left.clone(), Term::named(object))))
//! };
//! let navigate = SkillNode::new(
//!     SkillId::new("navigate-from-counter-to-dining-table")?,
//!     SkillKind::Semantic,
//!     "drive from the counter to the dining table",
//! )
//! .with_precondition("at(counter)".parse()?)
//! .with_delta("MOVE(counter -> dining-table)".parse()?);
//! // No declared successors: the edges are derived from P and Δ.
//! let graph = SkillGraph::new(vec![pick("cup")?, navigate, pick("blue-plate")?])?;
//!
//! // c0: at the counter, both objects within reach, the left gripper free.
//! let mut c0 = RobotState::new(Some(RegionId::new("counter")?), [left.clone()]);
//! c0.placements.insert(ObjectId::new("cup")?, RegionId::new("counter")?);
//! c0.placements.insert(ObjectId::new("blue-plate")?, RegionId::new("dining-table")?);
//!
//! // A proposal that forgets to put the cup down.
//! let plan = parse_plan(
//!     "1. left-arm-pick-cup\n\
//!      2. navigate-from-counter-to-dining-table\n\
//!      3. left-arm-pick-blue-plate",
//! )?;
//! let rejection = graph.verify(&c0, &plan).unwrap_err();
//! let conflict = &rejection.conflicts[0];
//! assert_eq!(
//!     conflict.message,
//!     "step 3 left-arm-pick-blue-plate: left gripper holds cup, requires free"
//! );
//! assert_eq!(conflict.kind, ConflictKind::GripperOccupied);
//! assert_eq!((conflict.variable.as_str(), conflict.required.as_str(), conflict.held.as_str()),
//!            ("gripper:left", "free", "cup"));
//! // The same conflict as JSON, for the repair prompt or the run log.
//! let json = serde_json::to_string(conflict)?;
//! assert!(json.contains(r#""kind":"gripper-occupied""#));
//!
//! // Without the cup the plan verifies, with the full state trace.
//! c0.placements.remove(&ObjectId::new("cup")?);
//! let ok = graph.verify(&c0, &parse_plan("navigate-from-counter-to-dining-table -> left-arm-pick-blue-plate")?)?;
//! assert_eq!(ok.trace.len(), 3);
//! assert_eq!(ok.final_state.occupancy(&left), Some(&Occupancy::Holding(ObjectId::new("blue-plate")?)));
//! # Ok(())
//! # }
//! ```
//!
//! # Where to go next
//!
//! - Building: [`SkillGraph::builder`] with a [`SceneVocabulary`] (names
//!   are validated against it) and optional scene edges; metadata checks
//!   alone: [`validate_nodes`]. Edges, and how action skills relate to
//!   declared semantic edges, are described on [`SkillGraph`] (module
//!   `graph`): transitions involving an action node are always derived, so
//!   repair plans can splice action skills between semantic ones — but the
//!   semantic steps on either side must still be joined by an edge, and an
//!   action skill that moves the robot may only open a recovery plan.
//!   [`SkillGraph::stats`] and [`SkillGraph::lint`] report on the graph.
//! - Verifying: [`SkillGraph::verify`], [`SkillGraph::verify_with`]
//!   ([`VerifyOptions`]: first conflict or all, trace, `after`,
//!   `moving_actions`), and [`SkillGraph::resolve`] +
//!   [`SkillGraph::verify_resolved`] for long plans. The rules are in
//!   [`verify`].
//! - Prompting: [`SkillGraph::extract_topology`] then
//!   [`SkillGraph::render_topology`]; [`SkillGraph::render_full`] (P and Δ),
//!   [`SkillGraph::render_flat`], [`SkillGraph::to_json`],
//!   [`SkillGraph::to_dot`]; sizes with [`approx_tokens`] or, with the
//!   `tokenizer` feature, `count_tokens`.
//! - Repairing and planning: [`SkillGraph::bridge`] and
//!   [`SkillGraph::plan_to_goals`] ([`SearchOptions`]); results always
//!   verify.
//! - Text forms: [`parse_plan`], `Precondition::from_str`,
//!   `Delta::from_str` (notation in [`text`]).

// The modules form a dependency order, each using only modules before it:
// id, finding, error, name, state, node, vocab, plan, text, validate,
// compile, replay, derive, graph, verify, search, lint, topology, render,
// tokens. `cargo xtask deps` rejects a cycle.
mod compile;
mod derive;
mod error;
mod finding;
mod graph;
mod id;
mod lint;
mod name;
mod node;
mod plan;
mod render;
mod replay;
mod search;
mod state;
pub mod text;
mod tokens;
mod topology;
mod validate;
pub mod verify;
mod vocab;

pub use error::{Error, NoPathReason, Result};
pub use finding::{Finding, FindingKind};
pub use graph::{Edge, EdgeOrigin, GraphBuilder, GraphStats, SkillGraph};
pub use id::{FlagId, GripperId, MAX_NAME_LEN, ObjectId, ReceptacleId, RegionId, SkillId};
pub use lint::{Lint, LintKind};
pub use name::check_name;
pub use node::{
    Delta, FlagRef, FlagRequirement, GripperChange, GripperCondition, GripperDelta,
    GripperRequirement, Parameter, ParameterKind, Precondition, RegionCondition, RegionMove,
    SkillKind, SkillNode, Term,
};
pub use plan::{Argument, Goal, Plan, PlanStep};
pub use render::{DocumentEdge, GraphDocument};
pub use search::SearchOptions;
pub use state::{FlagValue, GripperState, Occupancy, Placement, RobotState};
pub use text::parse_plan;
#[cfg(feature = "tokenizer")]
pub use tokens::count_tokens;
pub use tokens::{Encoding, PromptSizes, approx_tokens};
pub use topology::Topology;
pub use validate::{MAX_DESCRIPTION_LEN, validate_node, validate_nodes};
pub use verify::{
    Conflict, ConflictKind, Rejection, ResolvedPlan, Verified, VerifyMode, VerifyOptions,
};
pub use vocab::{ObjectEntry, ReceptacleEntry, RegionEntry, SceneVocabulary};
