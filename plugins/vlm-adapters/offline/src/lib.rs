//! # The `offline` adapter
//!
//! The embedded default's planner: symbolic, deterministic, no network.
//! It says `wants-full-graph`, so the host sends every node's precondition
//! and delta, and plans with the SSG's breadth-first search
//! (`SkillGraph::plan_to_goals`) toward the request's structured goals —
//! a shortest plan, ties broken by node order, so the same request always
//! gets the same plan, and every plan it returns verifies.
//!
//! Without structured goals it reads simple instructions ("bring the X to
//! the Y", "put the X in/on the Y", "go to the Y"; see [`instruction`]).
//! Anything else is `needs-language-model`, never a guess.
//!
//! Scene checks are answered from the structured observation the
//! simulator provides (its JSON shape is documented in [`observe`]); a
//! check without one is `needs-language-model`.
//!
//! The search uses the semantic skills, and the action skills too when the
//! request's vocabulary includes them (repair). Edges in the request are
//! the graph's semantic edges; without any, they are derived from the
//! preconditions and deltas.

pub mod convert;
pub mod instruction;
pub mod observe;

use momastage_sdk::prelude::*;
use momastage_sdk::types::{GraphForm, Setting, SkillKind};
use momastage_ssg as ssg;

/// The model name proposals carry.
const MODEL: &str = "offline-search";
/// The model name decompositions carry: derived from the structured
/// goals, an oracle's answer.
const DECOMPOSE_MODEL: &str = "offline-oracle-goals";

#[derive(Default)]
struct Offline {
    options: ssg::SearchOptions,
}

fn zero_usage() -> Usage {
    Usage {
        prompt_tokens: 0,
        completion_tokens: 0,
        reasoning_tokens: None,
        total_tokens: 0,
    }
}

fn refused(what: &str) -> impl Fn(String) -> AdapterError + '_ {
    move |why| AdapterError::Refused(format!("{what}: {why}"))
}

impl Offline {
    fn graph(request: &PlanRequest) -> Result<ssg::SkillGraph, AdapterError> {
        if request.nodes.is_empty() {
            return Err(AdapterError::Refused(format!(
                "the offline planner needs the full graph (every node's precondition and delta); \
                 the request carries the {} form without nodes",
                match request.graph_form {
                    GraphForm::Topology => "topology",
                    GraphForm::Full => "full",
                    GraphForm::Flat => "flat",
                }
            )));
        }
        let wanted: std::collections::BTreeSet<&str> =
            request.vocabulary.iter().map(|v| v.id.as_str()).collect();
        let mut nodes = Vec::with_capacity(request.nodes.len());
        for n in &request.nodes {
            if wanted.is_empty() || wanted.contains(n.id.as_str()) {
                nodes.push(convert::node(n).map_err(refused("invalid node"))?);
            }
        }
        let mut builder = ssg::SkillGraph::builder();
        if !request.edges.is_empty() {
            let ids: std::collections::BTreeSet<&str> =
                nodes.iter().map(|n| n.id.as_str()).collect();
            let mut edges = Vec::new();
            for e in &request.edges {
                if !(ids.contains(e.from.as_str()) && ids.contains(e.to.as_str())) {
                    continue;
                }
                let from = ssg::SkillId::new(e.from.clone())
                    .map_err(|x| refused("invalid edge")(x.to_string()))?;
                let to = ssg::SkillId::new(e.to.clone())
                    .map_err(|x| refused("invalid edge")(x.to_string()))?;
                edges.push(ssg::Edge::new(from, to));
            }
            builder = builder.scene_edges(edges);
        }
        if !request.receptacles.is_empty() {
            let state = convert::state(&request.state).map_err(refused("invalid state"))?;
            let mut names = instruction::Names::collect(&nodes, &state);
            names.receptacles = receptacle_flags(request);
            builder = builder.vocabulary(
                convert::vocabulary(&request.receptacles, &names)
                    .map_err(refused("invalid receptacle"))?,
            );
        }
        builder
            .nodes(nodes)
            .build()
            .map_err(|e| AdapterError::Refused(format!("cannot build the graph: {e}")))
    }
}

/// The request's receptacles and their flags.
fn receptacle_flags(request: &PlanRequest) -> std::collections::BTreeMap<String, String> {
    request
        .receptacles
        .iter()
        .map(|r| (r.name.clone(), r.flag.clone()))
        .collect()
}

/// A goal as an instruction the planner reads back (see [`instruction`]).
fn subgoal(g: &momastage_sdk::types::Goal) -> Option<String> {
    use momastage_sdk::types::Goal;
    let words = |s: &str| s.replace('-', " ");
    match g {
        Goal::ObjectAt(p) => Some(format!(
            "bring the {} to the {}",
            words(&p.object),
            words(&p.region)
        )),
        Goal::RobotAt(r) => Some(format!("go to the {}", words(r))),
        Goal::Flag(f) => {
            let receptacle = f.flag.strip_suffix("-open")?;
            let verb = if f.value { "open" } else { "close" };
            Some(format!("{verb} the {}", words(receptacle)))
        }
        // Grippers end free when every object is put down: no subgoal.
        Goal::Gripper(_) | Goal::AllGrippersFree => None,
    }
}

impl VlmAdapter for Offline {
    fn wants_full_graph(&self) -> bool {
        true
    }

    /// Settings: `max-depth` and `max-expansions` bound the search.
    fn configure(&mut self, settings: &[Setting]) -> Result<(), AdapterError> {
        let s = momastage_sdk::settings::Settings::new(settings);
        let mut options = ssg::SearchOptions::default();
        if let Some(d) = s.parse::<usize>("max-depth")? {
            options = options.max_depth(d);
        }
        if let Some(n) = s.parse::<usize>("max-expansions")? {
            options = options.max_expansions(n);
        }
        self.options = options;
        Ok(())
    }

    fn plan(&mut self, request: &PlanRequest) -> Result<Proposal, AdapterError> {
        let graph = Self::graph(request)?;
        let state = convert::state(&request.state).map_err(refused("invalid state"))?;
        let goals = if request.goals.is_empty() {
            let mut names = instruction::Names::collect(graph.nodes(), &state);
            names.receptacles = receptacle_flags(request);
            instruction::goals(&request.instruction, &names).map_err(|why| {
                AdapterError::NeedsLanguageModel(format!(
                    "the offline planner cannot map {:?} to goals ({}); it reads \"bring the X \
                     to the Y\", \"put the X in/on the Y\" and \"go to the Y\", or a task's \
                     structured goals; configure a language-model adapter for other instructions",
                    request.instruction, why.0
                ))
            })?
        } else {
            request
                .goals
                .iter()
                .map(convert::goal)
                .collect::<Result<Vec<_>, _>>()
                .map_err(refused("invalid goal"))?
        };
        let mut options = self.options.clone();
        options.actions = request
            .vocabulary
            .iter()
            .any(|v| v.kind == SkillKind::Action);
        let plan = graph
            .plan_to_goals(&state, &goals, &options)
            .map_err(|e| AdapterError::Refused(format!("no plan reaches the goals: {e}")))?;
        let steps: Vec<PlanStep> = plan.iter().map(convert::step).collect();
        let reply = serde_json::json!({
            "steps": plan.iter().map(|s| {
                let args: serde_json::Map<String, serde_json::Value> = s
                    .args
                    .iter()
                    .map(|a| (a.name.clone(), serde_json::Value::String(a.value.clone())))
                    .collect();
                serde_json::json!({ "node": s.node.as_str(), "args": args })
            }).collect::<Vec<_>>()
        })
        .to_string();
        Ok(Proposal {
            steps,
            usage: zero_usage(),
            reply,
            model: MODEL.to_owned(),
        })
    }

    /// An oracle's decomposition: one subgoal per structured goal, in the
    /// goals' order, phrased as instructions this planner reads back. The
    /// model name says `oracle` so the run log cannot take it for a
    /// model's decomposition.
    fn decompose(
        &mut self,
        request: &momastage_sdk::types::DecomposeRequest,
    ) -> Result<momastage_sdk::types::Decomposition, AdapterError> {
        if request.goals.is_empty() {
            return Err(AdapterError::NeedsLanguageModel(format!(
                "the offline planner decomposes only a task's structured goals; {:?} has none                  (decomposing free text needs a language-model adapter)",
                request.instruction
            )));
        }
        let subgoals: Vec<String> = request.goals.iter().filter_map(subgoal).collect();
        if subgoals.is_empty() {
            return Err(AdapterError::EmptyPlan);
        }
        Ok(momastage_sdk::types::Decomposition {
            reply: serde_json::json!({ "subgoals": subgoals }).to_string(),
            subgoals,
            usage: zero_usage(),
            model: DECOMPOSE_MODEL.to_owned(),
        })
    }

    fn check(&mut self, request: &CheckRequest) -> Result<Verdict, AdapterError> {
        let Some(observation) = &request.observation else {
            return Err(AdapterError::NeedsLanguageModel(
                "the offline planner answers scene checks only from a structured observation; \
                 this check has none (judging images needs a language-model adapter)"
                    .into(),
            ));
        };
        let (holds, explanation) = observe::check(&request.expected, observation)
            .map_err(|why| AdapterError::Refused(format!("cannot read the observation: {why}")))?;
        Ok(Verdict {
            holds,
            explanation,
            usage: zero_usage(),
        })
    }
}

momastage_sdk::export_adapter!(Offline);
