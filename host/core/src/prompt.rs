//! The request content every adapter gets, built from the SSG: the
//! instruction, the graph as text (task-relevant topology, the full SSG for
//! the ablation, or a flat skill list), the vocabulary, earlier
//! verification errors when repairing, and the images.
//!
//! # Prompt profiles
//!
//! - [`PromptProfile::Paper`] (the default) gives the model what the paper
//!   gives it: the instruction, the visual observation and the method's
//!   skill representation — and, when repairing, the structured errors
//!   (step, variable, required, held). Neither the symbolic state nor the
//!   task's goals appear in the text.
//! - [`PromptProfile::Enriched`] adds the symbolic current state, the
//!   structured goals and a repair hint from the SSG search: more than the
//!   paper's model sees, offered as an option and recorded as such.
//!
//! The text is the same for every adapter. The structured fields carry the
//! vocabulary and edges of the method's representation; the symbolic
//! fields — every node's P and Δ, the state and the goals — go only where
//! the text has them (the full-graph form, the enriched profile) or to an
//! oracle adapter (one that says `wants-full-graph`, like the offline
//! planner): an oracle reads the full SSG through the host, but the prompt
//! of the method under test is never changed for it, and its attempts are
//! recorded as `oracle`.

use std::fmt::Write as _;

use momastage_ssg as ssg;

use momastage_runtime::adapter::contract::{
    CheckRequest, DecomposeRequest, Edge, GraphForm, PlanRequest, PlanStep, Prompt, Rejected,
    VocabularyEntry,
};
use momastage_runtime::caps::Image;

/// The system prompt of a planning request.
pub const PLAN_SYSTEM: &str = "You are the task planner of a mobile manipulator. \
Propose the sequence of skills that carries out the instruction from the current state. \
Use only the skills listed, with the arguments their parameters name; consecutive skills \
must be connected by an edge of the graph. Reply with JSON only, of the form \
{\"steps\":[{\"node\":\"<skill id>\",\"args\":{\"<parameter>\":\"<value>\"}}]}.";

/// The system prompt of a planning request over a flat skill list (no
/// graph edges to follow).
pub const PLAN_SYSTEM_FLAT: &str = "You are the task planner of a mobile manipulator. \
Propose the sequence of skills that carries out the instruction from the current state. \
Use only the skills listed, with the arguments their parameters name. Reply with JSON only, \
of the form {\"steps\":[{\"node\":\"<skill id>\",\"args\":{\"<parameter>\":\"<value>\"}}]}.";

/// The system prompt of a scene check.
pub const CHECK_SYSTEM: &str = "You check whether a robot skill achieved its expected outcome, \
judging from the observation. Reply with JSON only, of the form \
{\"holds\":true|false,\"explanation\":\"<one sentence>\"}.";

/// What the model is told beyond the method's skill representation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PromptProfile {
    /// The paper's inputs: instruction, visual observation, the skill
    /// representation, and structured errors when repairing.
    #[default]
    Paper,
    /// The paper's inputs plus the symbolic state, the goals and a repair
    /// hint from the SSG search.
    Enriched,
}

impl PromptProfile {
    /// Every profile.
    pub const ALL: [PromptProfile; 2] = [PromptProfile::Paper, PromptProfile::Enriched];

    /// Its name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            PromptProfile::Paper => "paper",
            PromptProfile::Enriched => "enriched",
        }
    }
}

impl std::fmt::Display for PromptProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for PromptProfile {
    type Err = String;

    fn from_str(s: &str) -> Result<PromptProfile, String> {
        PromptProfile::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| format!("unknown prompt profile {s:?} (profiles: paper, enriched)"))
    }
}

/// A proposal verification rejected, with its conflicts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RejectedProposal {
    pub steps: Vec<ssg::PlanStep>,
    pub conflicts: Vec<ssg::Conflict>,
    /// A repair hint from the SSG search, e.g. "insert
    /// navigate-to-pantry before step 2"; shown only in the enriched
    /// profile.
    pub suggestion: Option<String>,
}

/// Everything a planning request is built from.
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    pub graph: &'a ssg::SkillGraph,
    /// For the task-relevant topology; without it the whole semantic
    /// topology is given.
    pub vocabulary: Option<&'a ssg::SceneVocabulary>,
    pub form: GraphForm,
    pub instruction: &'a str,
    pub goals: &'a [ssg::Goal],
    pub state: &'a ssg::RobotState,
    /// Earlier rejected proposals of this round, oldest first.
    pub rejected: &'a [RejectedProposal],
    /// Add the action skills to the vocabulary (repair and recovery).
    pub repair: bool,
    pub images: &'a [Image],
    /// A scene-graph description to include (`sayplan`); its rejections
    /// then come from the scene-graph simulator rather than verification.
    pub scene_graph: Option<&'a str>,
    pub profile: PromptProfile,
    /// The adapter is an oracle: it gets the symbolic fields whatever the
    /// text shows.
    pub oracle: bool,
}

/// Build the planning request.
#[must_use]
pub fn plan_request(ctx: &PlanContext<'_>) -> PlanRequest {
    let (mut ids, mut text) = graph_for_form(ctx);
    if ctx.repair {
        add_action_skills(ctx, &mut ids, &mut text);
    }
    let vocabulary = vocabulary_entries(ctx.graph, &ids);
    let edges = vocabulary_edges(ctx, &ids);
    let nodes = vocabulary_nodes(ctx, &ids);
    let user = plan_user_prompt(ctx, &text);

    PlanRequest {
        instruction: ctx.instruction.to_owned(),
        prompt: Prompt {
            system: if ctx.form == GraphForm::Flat {
                PLAN_SYSTEM_FLAT
            } else {
                PLAN_SYSTEM
            }
            .to_owned(),
            user,
        },
        graph_form: ctx.form,
        vocabulary,
        edges,
        receptacles: if nodes.is_empty() {
            Vec::new()
        } else {
            ctx.vocabulary
                .or(ctx.graph.vocabulary())
                .map(|v| v.receptacles.clone())
                .unwrap_or_default()
        },
        nodes,
        state: if symbolic(ctx) {
            ctx.state.clone()
        } else {
            ssg::RobotState::default()
        },
        goals: if symbolic(ctx) {
            ctx.goals.to_vec()
        } else {
            Vec::new()
        },
        rejected: ctx.rejected.iter().map(rejected).collect(),
        images: ctx.images.to_vec(),
    }
}

/// Whether the structured state and goals go with the request: when the
/// text shows them, or to an oracle.
fn symbolic(ctx: &PlanContext<'_>) -> bool {
    ctx.oracle || ctx.profile == PromptProfile::Enriched
}

fn is_semantic(n: &ssg::SkillNode) -> bool {
    n.kind == ssg::SkillKind::Semantic
}

/// The nodes the model may use, and the graph as text, for the context's
/// graph form.
fn graph_for_form<'a>(ctx: &PlanContext<'a>) -> (Vec<&'a ssg::SkillId>, String) {
    let g = ctx.graph;
    match ctx.form {
        GraphForm::Topology => {
            let t = match ctx.vocabulary {
                Some(v) => g.extract_topology(ctx.instruction, v, ctx.state.region.as_ref()),
                None => g.topology(),
            };
            let ids = t
                .nodes
                .iter()
                .filter_map(|id| g.node(id.as_str()).map(|n| &n.id))
                .collect();
            (ids, g.render_topology(&t))
        }
        GraphForm::Full => (
            g.nodes()
                .iter()
                .filter(|n| is_semantic(n))
                .map(|n| &n.id)
                .collect(),
            g.render_full(),
        ),
        GraphForm::Flat => (
            g.nodes()
                .iter()
                .filter(|n| is_semantic(n))
                .map(|n| &n.id)
                .collect(),
            g.render_flat(),
        ),
    }
}

/// Adds the action skills to the vocabulary, and to the text unless the
/// full graph already lists them.
fn add_action_skills<'a>(
    ctx: &PlanContext<'a>,
    ids: &mut Vec<&'a ssg::SkillId>,
    text: &mut String,
) {
    let actions: Vec<&ssg::SkillNode> = ctx
        .graph
        .nodes()
        .iter()
        .filter(|n| !is_semantic(n))
        .collect();
    if !actions.is_empty() && ctx.form != GraphForm::Full {
        text.push_str("action skills (may run between any skills whose state they bridge):\n");
        for n in &actions {
            let _ = writeln!(text, "{}: {}", signature(n), n.description);
        }
    }
    ids.extend(actions.iter().map(|n| &n.id));
}

fn in_vocabulary(ids: &[&ssg::SkillId], id: &str) -> bool {
    ids.iter().any(|i| i.as_str() == id)
}

fn vocabulary_entries(g: &ssg::SkillGraph, ids: &[&ssg::SkillId]) -> Vec<VocabularyEntry> {
    ids.iter()
        .filter_map(|id| g.node(id.as_str()))
        .map(|n| VocabularyEntry {
            id: n.id.to_string(),
            kind: n.kind,
            description: n.description.clone(),
            parameters: n.parameters.clone(),
        })
        .collect()
}

/// The edges between semantic skills of the vocabulary; none for the flat
/// list.
fn vocabulary_edges(ctx: &PlanContext<'_>, ids: &[&ssg::SkillId]) -> Vec<Edge> {
    let g = ctx.graph;
    if ctx.form == GraphForm::Flat {
        return Vec::new();
    }
    g.edges()
        .filter(|(a, b, _)| {
            in_vocabulary(ids, a.as_str())
                && in_vocabulary(ids, b.as_str())
                && g.node(a.as_str()).is_some_and(is_semantic)
                && g.node(b.as_str()).is_some_and(is_semantic)
        })
        .map(|(a, b, _)| Edge {
            from: a.to_string(),
            to: b.to_string(),
        })
        .collect()
}

/// The vocabulary's nodes in full, for the full graph form and oracles.
fn vocabulary_nodes(ctx: &PlanContext<'_>, ids: &[&ssg::SkillId]) -> Vec<ssg::SkillNode> {
    if ctx.form != GraphForm::Full && !ctx.oracle {
        return Vec::new();
    }
    ctx.graph
        .nodes()
        .iter()
        .filter(|n| in_vocabulary(ids, n.id.as_str()))
        .cloned()
        .collect()
}

/// The user prompt: instruction, scene graph, the graph text and the
/// earlier rejected proposals; the state and goals in the enriched
/// profile.
fn plan_user_prompt(ctx: &PlanContext<'_>, text: &str) -> String {
    let enriched = ctx.profile == PromptProfile::Enriched;
    let mut user = String::new();
    let _ = writeln!(user, "Instruction: {}\n", ctx.instruction.trim());
    if enriched {
        let _ = writeln!(user, "Current state: {}\n", describe_state(ctx.state));
    }
    if let Some(sg) = ctx.scene_graph {
        let _ = writeln!(user, "{}\n", sg.trim_end());
    }
    if enriched && !ctx.goals.is_empty() {
        let goals: Vec<String> = ctx.goals.iter().map(describe_goal).collect();
        let _ = writeln!(user, "Goals: {}\n", goals.join("; "));
    }
    let _ = writeln!(
        user,
        "Skill graph ({}):\n{}",
        ctx.form.as_str(),
        text.trim_end()
    );
    if !ctx.rejected.is_empty() {
        write_rejected(ctx, &mut user);
    }
    user.push_str("\nReply with the JSON plan only.");
    user
}

fn write_rejected(ctx: &PlanContext<'_>, user: &mut String) {
    user.push_str(if ctx.scene_graph.is_some() {
        "\nEarlier proposals failed in the scene-graph simulator; revise them:\n"
    } else {
        "\nEarlier proposals were rejected by verification; repair them:\n"
    });
    for (i, r) in ctx.rejected.iter().enumerate() {
        let steps: Vec<String> = r.steps.iter().map(ToString::to_string).collect();
        let _ = writeln!(user, "attempt {}: {}", i + 1, steps.join(", "));
        for c in &r.conflicts {
            let _ = writeln!(user, "  - {}", c.message);
        }
        if let Some(hint) = r
            .suggestion
            .as_ref()
            .filter(|_| ctx.profile == PromptProfile::Enriched)
        {
            let _ = writeln!(user, "  suggestion: {hint}");
        }
    }
}

/// The system prompt of a decomposition request (`deco`).
pub const DECOMPOSE_SYSTEM: &str = "You decompose the instruction given to a mobile \
manipulator into subgoals, in the order they are to be carried out. Each subgoal is one short \
instruction that can be planned on its own, such as \"bring the cup to the dining table\" or \
\"close the fridge\". Reply with JSON only, of the form {\"subgoals\":[\"<subgoal>\", ...]}.";

/// Build the decomposition request of `deco`: the model is asked to split
/// the instruction into subgoal instructions, each then planned on its
/// own from c0 (with [`plan_request`], the subgoal as the instruction).
///
/// In the `paper` profile the text is the instruction alone (and the
/// images, for adapters that take them); `enriched` adds the structured
/// goals in words. The structured goals go in the request's `goals` field
/// only for an oracle adapter or the enriched profile, as for plans, so an
/// oracle can derive the subgoals while the prompt of the method under
/// test stays the same.
#[must_use]
pub fn decompose_request(
    instruction: &str,
    goals: &[ssg::Goal],
    images: &[Image],
    profile: PromptProfile,
    oracle: bool,
) -> DecomposeRequest {
    let mut user = String::new();
    let _ = writeln!(user, "Instruction: {}", instruction.trim());
    if profile == PromptProfile::Enriched && !goals.is_empty() {
        let words: Vec<String> = goals.iter().map(describe_goal).collect();
        let _ = writeln!(user, "Goals: {}", words.join("; "));
    }
    user.push_str("Reply with the JSON list of subgoals only.");
    DecomposeRequest {
        instruction: instruction.to_owned(),
        prompt: Prompt {
            system: DECOMPOSE_SYSTEM.to_owned(),
            user,
        },
        goals: if oracle || profile == PromptProfile::Enriched {
            goals.to_vec()
        } else {
            Vec::new()
        },
        images: images.to_vec(),
    }
}

/// Build a scene-check request: did `node` produce `expected`?
#[must_use]
pub fn check_request(
    node: &ssg::SkillId,
    question: &str,
    expected: &ssg::RobotState,
    observation: Option<&str>,
    images: &[Image],
) -> CheckRequest {
    let mut user = String::new();
    let _ = writeln!(user, "Skill just run: {node}");
    let _ = writeln!(user, "Question: {}", question.trim());
    let _ = writeln!(user, "Expected state: {}", describe_state(expected));
    if let Some(o) = observation {
        let _ = writeln!(user, "Observation: {o}");
    }
    user.push_str("Reply with the JSON verdict only.");
    CheckRequest {
        node: node.to_string(),
        question: question.to_owned(),
        prompt: Prompt {
            system: CHECK_SYSTEM.to_owned(),
            user,
        },
        expected: expected.clone(),
        observation: observation.map(str::to_owned),
        images: images.to_vec(),
    }
}

fn signature(n: &ssg::SkillNode) -> String {
    if n.parameters.is_empty() {
        n.id.to_string()
    } else {
        let ps: Vec<&str> = n.parameters.iter().map(|p| p.name.as_str()).collect();
        format!("{}({})", n.id, ps.join(", "))
    }
}

/// The state in words, e.g. "robot at dining-table; left gripper free;
/// right gripper holds cup; blue-plate at pantry; fridge-open set".
#[must_use]
pub fn describe_state(s: &ssg::RobotState) -> String {
    let mut parts = vec![match &s.region {
        Some(r) => format!("robot at {r}"),
        None => "robot in no known region".to_owned(),
    }];
    for g in &s.grippers {
        parts.push(match &g.occupancy {
            ssg::Occupancy::Free => format!("{} gripper free", g.gripper),
            ssg::Occupancy::Holding(o) => format!("{} gripper holds {o}", g.gripper),
        });
    }
    for (o, r) in &s.placements {
        parts.push(format!("{o} at {r}"));
    }
    for (f, v) in &s.flags {
        parts.push(format!("{f} {}", if *v { "set" } else { "clear" }));
    }
    parts.join("; ")
}

/// A goal in words, for prompts.
#[must_use]
pub fn describe_goal(g: &ssg::Goal) -> String {
    match g {
        ssg::Goal::ObjectAt(p) => format!("{} at {}", p.object, p.region),
        ssg::Goal::Gripper(gs) => match &gs.occupancy {
            ssg::Occupancy::Free => format!("{} gripper free", gs.gripper),
            ssg::Occupancy::Holding(o) => format!("{} gripper holds {o}", gs.gripper),
        },
        ssg::Goal::AllGrippersFree => "every gripper free".to_owned(),
        ssg::Goal::RobotAt(r) => format!("robot at {r}"),
        ssg::Goal::Flag(f) => format!("{} {}", f.flag, if f.value { "set" } else { "clear" }),
    }
}

fn rejected(r: &RejectedProposal) -> Rejected {
    Rejected {
        steps: r.steps.iter().map(PlanStep::from).collect(),
        conflicts: r.conflicts.clone(),
    }
}

/// A proposal's steps as SSG plan steps, for verification.
///
/// # Errors
/// A step whose node id is not a well-formed name, naming the step.
pub fn proposed_steps(steps: &[PlanStep]) -> crate::Result<Vec<ssg::PlanStep>> {
    steps
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let id = ssg::SkillId::new(s.node.clone()).map_err(|source| crate::Error::BadStep {
                step: i + 1,
                node: s.node.clone(),
                source,
            })?;
            Ok(s.args.iter().fold(ssg::PlanStep::new(id), |st, a| {
                st.with_arg(a.name.clone(), a.value.clone())
            }))
        })
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn a_paper_decomposition_prompt_is_the_instruction_alone() {
        let goal = ssg::Goal::Flag(ssg::FlagValue {
            flag: ssg::FlagId::new("fridge-open").unwrap(),
            value: false,
        });
        let r = decompose_request(
            "Set the table.",
            std::slice::from_ref(&goal),
            &[],
            PromptProfile::Paper,
            false,
        );
        assert_eq!(
            r.prompt.user,
            "Instruction: Set the table.\nReply with the JSON list of subgoals only."
        );
        assert_eq!(r.prompt.system, DECOMPOSE_SYSTEM);
        assert!(r.goals.is_empty());
        // An oracle reads the goals; the text it is sent is the same.
        let oracle = decompose_request(
            "Set the table.",
            std::slice::from_ref(&goal),
            &[],
            PromptProfile::Paper,
            true,
        );
        assert_eq!(oracle.goals, vec![goal.clone()]);
        assert_eq!(oracle.prompt, r.prompt);
        let enriched = decompose_request(
            "Set the table.",
            std::slice::from_ref(&goal),
            &[],
            PromptProfile::Enriched,
            false,
        );
        assert!(
            enriched.prompt.user.contains("Goals: "),
            "{}",
            enriched.prompt.user
        );
    }

    fn graph() -> ssg::SkillGraph {
        let left = ssg::GripperId::new("left").unwrap();
        let nav = ssg::SkillNode::new(
            ssg::SkillId::new("navigate-to-pantry").unwrap(),
            ssg::SkillKind::Semantic,
            "drive to the pantry",
        )
        .with_delta(ssg::Delta::default().moving(None, ssg::Term::named("pantry")));
        let pick = ssg::SkillNode::new(
            ssg::SkillId::new("left-arm-pick-cup").unwrap(),
            ssg::SkillKind::Semantic,
            "pick the cup with the left arm",
        )
        .with_precondition(
            ssg::Precondition::default()
                .at(ssg::Term::named("pantry"))
                .free(left.clone()),
        )
        .with_delta(ssg::Delta::default().add(left.clone(), ssg::Term::named("cup")));
        let open = ssg::SkillNode::new(
            ssg::SkillId::new("open-left-gripper").unwrap(),
            ssg::SkillKind::Action,
            "open the left gripper",
        )
        .with_delta(ssg::Delta::default().clear(left));
        ssg::SkillGraph::new(vec![nav, pick, open]).unwrap()
    }

    #[test]
    fn plan_request_carries_text_and_structure() {
        let g = graph();
        let state = ssg::RobotState::new(
            Some(ssg::RegionId::new("kitchen").unwrap()),
            [ssg::GripperId::new("left").unwrap()],
        );
        let rejected = [RejectedProposal {
            steps: vec![ssg::PlanStep::new(
                ssg::SkillId::new("left-arm-pick-cup").unwrap(),
            )],
            conflicts: Vec::new(),
            suggestion: Some("insert navigate-to-pantry before step 1".into()),
        }];
        let ctx = PlanContext {
            graph: &g,
            vocabulary: None,
            form: GraphForm::Topology,
            instruction: "pick the cup",
            goals: &[],
            state: &state,
            rejected: &rejected,
            repair: false,
            images: &[],
            scene_graph: None,
            profile: PromptProfile::Enriched,
            oracle: false,
        };
        let r = plan_request(&ctx);
        assert!(r.prompt.user.contains("Instruction: pick the cup"));
        assert!(
            r.prompt
                .user
                .contains("robot at kitchen; left gripper free")
        );
        assert!(r.prompt.user.contains("attempt 1: left-arm-pick-cup"));
        assert!(
            r.prompt
                .user
                .contains("  suggestion: insert navigate-to-pantry before step 1")
        );
        assert_eq!(r.vocabulary.len(), 2);
        assert!(r.nodes.is_empty());
        assert!(
            r.edges
                .iter()
                .any(|e| e.from == "navigate-to-pantry" && e.to == "left-arm-pick-cup")
        );

        let full = plan_request(&PlanContext {
            form: GraphForm::Full,
            repair: true,
            ..ctx
        });
        assert_eq!(full.nodes.len(), 3);
        assert_eq!(full.vocabulary.len(), 3);
        assert!(full.prompt.user.contains("\u{394}"));
        assert_eq!(full.nodes, g.nodes());
    }
}
