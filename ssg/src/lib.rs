//! Placeholder doc, replaced below.

mod compile;
mod derive;
mod error;
mod graph;
mod id;
mod node;
mod plan;
mod render;
mod search;
mod state;
pub mod text;
mod tokens;
mod topology;
mod validate;
pub mod verify;
mod vocab;

pub use error::{Error, Result};
pub use graph::{Edge, EdgeOrigin, GraphBuilder, GraphStats, Lint, LintKind, SkillGraph};
pub use id::{FlagId, GripperId, MAX_NAME_LEN, ObjectId, RegionId, SkillId, check_name};
pub use node::{
    Delta, FlagRequirement, GripperChange, GripperCondition, GripperDelta, GripperRequirement,
    Parameter, ParameterKind, Precondition, RegionCondition, RegionMove, SkillKind, SkillNode,
    Term,
};
pub use plan::{Argument, Goal, Plan, PlanStep};
pub use render::{DocumentEdge, GraphDocument};
pub use search::{NoPathReason, SearchOptions};
pub use state::{FlagValue, GripperState, Occupancy, Placement, RobotState};
pub use text::parse_plan;
#[cfg(feature = "tokenizer")]
pub use tokens::count_tokens;
pub use tokens::{Encoding, PromptSizes, approx_tokens};
pub use topology::Topology;
pub use validate::{Finding, FindingKind, MAX_DESCRIPTION_LEN, validate_node, validate_nodes};
pub use verify::{
    Conflict, ConflictKind, Rejection, ResolvedPlan, Verified, VerifyMode, VerifyOptions,
};
pub use vocab::{ObjectEntry, RegionEntry, SceneVocabulary};
