//! Conversions between the host's adapter contract ([`super::contract`])
//! and the generated WIT types, at the call.

use momastage_ssg as ssg;

use super::contract as host;
use crate::bindings::adapter::exports::momastage::platform::adapter as w;
use crate::bindings::wit;
use crate::convert::{kind_to_wit, node_to_wit, occupancy_to_wit, parameters_to_wit, state_to_wit};

fn form(f: host::GraphForm) -> w::GraphForm {
    match f {
        host::GraphForm::Topology => w::GraphForm::Topology,
        host::GraphForm::Full => w::GraphForm::Full,
        host::GraphForm::Flat => w::GraphForm::Flat,
    }
}

fn prompt(p: &host::Prompt) -> w::Prompt {
    w::Prompt {
        system: p.system.clone(),
        user: p.user.clone(),
    }
}

fn arguments(args: &[ssg::Argument]) -> Vec<wit::Argument> {
    args.iter()
        .map(|a| wit::Argument {
            name: a.name.clone(),
            value: a.value.clone(),
        })
        .collect()
}

fn step(s: &host::PlanStep) -> w::PlanStep {
    w::PlanStep {
        node: s.node.clone(),
        args: arguments(&s.args),
    }
}

fn placement(p: &ssg::Placement) -> wit::Placement {
    wit::Placement {
        object: p.object.to_string(),
        region: p.region.to_string(),
    }
}

fn goal(g: &ssg::Goal) -> w::Goal {
    match g {
        ssg::Goal::ObjectAt(p) => w::Goal::ObjectAt(placement(p)),
        ssg::Goal::Gripper(gs) => w::Goal::Gripper(wit::GripperState {
            gripper: gs.gripper.to_string(),
            occupancy: occupancy_to_wit(&gs.occupancy),
        }),
        ssg::Goal::AllGrippersFree => w::Goal::AllGrippersFree,
        ssg::Goal::RobotAt(r) => w::Goal::RobotAt(r.to_string()),
        ssg::Goal::Flag(f) => w::Goal::Flag(wit::FlagValue {
            flag: f.flag.to_string(),
            value: f.value,
        }),
    }
}

fn rejected(r: &host::Rejected) -> w::Rejected {
    w::Rejected {
        steps: r.steps.iter().map(step).collect(),
        conflicts: r
            .conflicts
            .iter()
            .map(|c| w::Conflict {
                step: c.step,
                node: c.node.clone(),
                kind: c.kind.as_str().to_owned(),
                variable: c.variable.clone(),
                required: c.required.clone(),
                held: c.held.clone(),
                message: c.message.clone(),
            })
            .collect(),
    }
}

/// A planning request in the contract's form.
pub(crate) fn plan_request(r: &host::PlanRequest) -> w::PlanRequest {
    w::PlanRequest {
        instruction: r.instruction.clone(),
        prompt: prompt(&r.prompt),
        graph_form: form(r.graph_form),
        vocabulary: r
            .vocabulary
            .iter()
            .map(|v| w::VocabularyEntry {
                id: v.id.clone(),
                kind: kind_to_wit(v.kind),
                description: v.description.clone(),
                parameters: parameters_to_wit(&v.parameters),
            })
            .collect(),
        edges: r
            .edges
            .iter()
            .map(|e| w::Edge {
                from: e.from.clone(),
                to: e.to.clone(),
            })
            .collect(),
        nodes: r.nodes.iter().map(node_to_wit).collect(),
        receptacles: r
            .receptacles
            .iter()
            .map(|x| w::Receptacle {
                name: x.id.to_string(),
                flag: x.flag.to_string(),
                reach_region: x.region.as_ref().map(ToString::to_string),
            })
            .collect(),
        state: state_to_wit(&r.state),
        goals: r.goals.iter().map(goal).collect(),
        rejected: r.rejected.iter().map(rejected).collect(),
        images: r.images.iter().cloned().map(Into::into).collect(),
    }
}

/// A check request in the contract's form.
pub(crate) fn check_request(r: &host::CheckRequest) -> w::CheckRequest {
    w::CheckRequest {
        node: r.node.clone(),
        question: r.question.clone(),
        prompt: prompt(&r.prompt),
        expected: state_to_wit(&r.expected),
        observation: r.observation.clone(),
        images: r.images.iter().cloned().map(Into::into).collect(),
    }
}

/// A decomposition request in the contract's form.
pub(crate) fn decompose_request(r: &host::DecomposeRequest) -> w::DecomposeRequest {
    w::DecomposeRequest {
        instruction: r.instruction.clone(),
        prompt: prompt(&r.prompt),
        goals: r.goals.iter().map(goal).collect(),
        images: r.images.iter().cloned().map(Into::into).collect(),
    }
}

/// An adapter's decomposition as the host's.
pub(crate) fn decomposition(d: w::Decomposition) -> host::Decomposition {
    host::Decomposition {
        subgoals: d.subgoals,
        usage: usage(d.usage),
        reply: d.reply,
        model: d.model,
    }
}

fn usage(u: w::Usage) -> host::Usage {
    host::Usage {
        prompt_tokens: u.prompt_tokens,
        completion_tokens: u.completion_tokens,
        reasoning_tokens: u.reasoning_tokens,
        total_tokens: u.total_tokens,
    }
}

/// An adapter's proposal as the host's.
pub(crate) fn proposal(p: w::Proposal) -> host::Proposal {
    host::Proposal {
        steps: p
            .steps
            .into_iter()
            .map(|s| host::PlanStep {
                node: s.node,
                args: s
                    .args
                    .into_iter()
                    .map(|a| ssg::Argument {
                        name: a.name,
                        value: a.value,
                    })
                    .collect(),
            })
            .collect(),
        usage: usage(p.usage),
        reply: p.reply,
        model: p.model,
    }
}

/// An adapter's verdict as the host's.
pub(crate) fn verdict(v: w::Verdict) -> host::Verdict {
    host::Verdict {
        holds: v.holds,
        explanation: v.explanation,
        usage: usage(v.usage),
    }
}

/// An adapter's error as the host's.
pub(crate) fn error(e: w::AdapterError) -> host::AdapterError {
    use host::AdapterError as H;
    match e {
        w::AdapterError::NotConfigured(m) => H::NotConfigured(m),
        w::AdapterError::NeedsLanguageModel(m) => H::NeedsLanguageModel(m),
        w::AdapterError::Network(m) => H::Network(m),
        w::AdapterError::HttpStatus(f) => H::HttpStatus(host::HttpFailure {
            status: f.status,
            body: f.body,
        }),
        w::AdapterError::RateLimited(s) => H::RateLimited(s),
        w::AdapterError::Timeout => H::Timeout,
        w::AdapterError::MalformedReply(m) => H::MalformedReply(host::Malformed {
            reason: m.reason,
            reply: m.reply,
        }),
        w::AdapterError::EmptyPlan => H::EmptyPlan,
        w::AdapterError::Refused(m) => H::Refused(m),
    }
}
