//! The adapter interface as the host sees it: what a planning or check
//! request carries, and what an adapter answers.
//!
//! These are host-owned types over the SSG's own (nodes, states, goals,
//! conflicts); the generated WIT types stay private to this crate and the
//! `wire` module converts at the call.

use momastage_ssg as ssg;

use crate::caps::Image;

/// Which form of the Skill-State Graph a request carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraphForm {
    /// Task-relevant nodes and their adjacency only (no P, no Δ).
    Topology,
    /// Every node with its precondition and delta.
    Full,
    /// A flat list of skills, no adjacency.
    Flat,
}

impl GraphForm {
    /// Its name, as in prompts and run logs.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            GraphForm::Topology => "topology",
            GraphForm::Full => "full",
            GraphForm::Flat => "flat",
        }
    }
}

/// The prompt the host built, for adapters that talk to a model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prompt {
    pub system: String,
    pub user: String,
}

/// One entry of the vocabulary the model may use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VocabularyEntry {
    pub id: String,
    pub kind: ssg::SkillKind,
    pub description: String,
    pub parameters: Vec<ssg::Parameter>,
}

/// An edge among the vocabulary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Edge {
    pub from: String,
    pub to: String,
}

/// One step of a plan as an adapter proposed it: a node name (not yet
/// known to be a skill id) and the values of its parameters.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PlanStep {
    pub node: String,
    pub args: Vec<ssg::Argument>,
}

impl From<&ssg::PlanStep> for PlanStep {
    fn from(s: &ssg::PlanStep) -> PlanStep {
        PlanStep {
            node: s.node.to_string(),
            args: s.args.clone(),
        }
    }
}

/// A rejected proposal and why, for repair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rejected {
    pub steps: Vec<PlanStep>,
    pub conflicts: Vec<ssg::Conflict>,
}

/// A planning request.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRequest {
    pub instruction: String,
    pub prompt: Prompt,
    pub graph_form: GraphForm,
    /// The vocabulary the plan may use.
    pub vocabulary: Vec<VocabularyEntry>,
    /// Adjacency among the vocabulary (empty for `flat`).
    pub edges: Vec<Edge>,
    /// Every vocabulary node's full metadata; only for `full`.
    pub nodes: Vec<ssg::SkillNode>,
    /// The scene's receptacles, through which flag requirements such as
    /// "the receptacle the object is in is open" resolve; only for `full`.
    pub receptacles: Vec<ssg::ReceptacleEntry>,
    /// The state to plan from.
    pub state: ssg::RobotState,
    /// The task's structured goals, when it has them.
    pub goals: Vec<ssg::Goal>,
    /// Earlier rejected proposals of this planning round, oldest first.
    pub rejected: Vec<Rejected>,
    /// Observation images (dropped for adapters that take none).
    pub images: Vec<Image>,
}

/// Tokens the back end reports for one call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Usage {
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
    /// Reasoning ("thinking") tokens, when the back end reports them.
    pub reasoning_tokens: Option<u32>,
    pub total_tokens: u32,
}

/// An adapter's plan.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Proposal {
    pub steps: Vec<PlanStep>,
    pub usage: Usage,
    /// The model's reply as text.
    pub reply: String,
    /// The model that answered, as the back end names it.
    pub model: String,
}

/// A request to split an instruction into subgoal instructions (the
/// `deco` baseline).
#[derive(Debug, Clone, PartialEq)]
pub struct DecomposeRequest {
    pub instruction: String,
    pub prompt: Prompt,
    /// The task's structured goals, for oracle adapters; a model is shown
    /// only the prompt.
    pub goals: Vec<ssg::Goal>,
    pub images: Vec<Image>,
}

/// An adapter's decomposition.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Decomposition {
    /// Subgoal instructions, in order.
    pub subgoals: Vec<String>,
    pub usage: Usage,
    /// The model's reply as text.
    pub reply: String,
    /// The model that answered.
    pub model: String,
}

/// A semantic scene check: does the scene show what `node` was expected
/// to achieve?
#[derive(Debug, Clone, PartialEq)]
pub struct CheckRequest {
    pub node: String,
    /// The question in words, e.g. "Is the blue plate on the counter?".
    pub question: String,
    pub prompt: Prompt,
    /// The state the node's delta should have produced.
    pub expected: ssg::RobotState,
    /// A structured observation of the scene as JSON text, when the robot
    /// has one.
    pub observation: Option<String>,
    pub images: Vec<Image>,
}

/// An adapter's answer to a scene check.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Verdict {
    /// The scene shows the expected outcome.
    pub holds: bool,
    /// Why, in a sentence.
    pub explanation: String,
    pub usage: Usage,
}

/// An error status from the back end.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HttpFailure {
    pub status: u16,
    /// The start of the response body.
    pub body: String,
}

/// A reply that could not be read as a plan or verdict.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Malformed {
    /// What was wrong, e.g. "truncated JSON at byte 812".
    pub reason: String,
    /// The reply text as received.
    pub reply: String,
}

/// An adapter's own error (the call ran; the adapter says why it has no
/// answer).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize)]
pub enum AdapterError {
    /// A required setting is missing or invalid.
    #[error("not configured: {0}")]
    NotConfigured(String),
    /// The instruction needs a language model this adapter is not.
    #[error("needs a language model: {0}")]
    NeedsLanguageModel(String),
    /// The request could not be sent or the connection failed.
    #[error("network: {0}")]
    Network(String),
    /// The back end answered with an error status.
    #[error("HTTP {}: {}", .0.status, .0.body.trim())]
    HttpStatus(HttpFailure),
    /// Rate-limited; retry after the given seconds when the back end said.
    #[error("rate-limited{}", match .0 { Some(s) => format!(": retry after {s} s"), None => String::new() })]
    RateLimited(Option<u32>),
    /// No reply within the configured time.
    #[error("timeout")]
    Timeout,
    /// The reply could not be read as a plan or verdict.
    #[error("malformed reply: {}", .0.reason)]
    MalformedReply(Malformed),
    /// The reply was a valid but empty plan.
    #[error("empty plan")]
    EmptyPlan,
    /// The request is beyond the adapter, e.g. no plan exists.
    #[error("refused: {0}")]
    Refused(String),
}
