//! A vision-language-model adapter of contract 0.1.0, built from the
//! frozen WIT in `wit/since_v0.1.0/`: the host must still load it, plan
//! with it, and answer for it what 0.1 cannot do (decompose).
//!
//! It plans by script: the `plan` setting (`node-a; node-b; …`) is the
//! proposal to every plan request; scene checks always hold.

#[allow(unsafe_code, reason = "generated bindings")]
mod bindings {
    wit_bindgen::generate!({
        path: "../../../wit/since_v0.1.0",
        world: "momastage:platform/vlm-adapter@0.1.0",
        generate_all,
        pub_export_macro: true,
    });
}

use std::cell::RefCell;

use bindings::exports::momastage::platform::adapter::{
    AdapterError, AdapterInfo, CheckRequest, Guest, PlanRequest, PlanStep, Proposal, Setting,
    Usage, Verdict,
};

thread_local! {
    static PLAN: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

fn usage(prompt: &str) -> Usage {
    let prompt_tokens = u32::try_from(prompt.split_whitespace().count()).unwrap_or(u32::MAX);
    Usage {
        prompt_tokens,
        completion_tokens: 1,
        reasoning_tokens: None,
        total_tokens: prompt_tokens.saturating_add(1),
    }
}

struct Legacy;

impl Guest for Legacy {
    fn describe() -> AdapterInfo {
        AdapterInfo {
            name: "legacy-adapter".to_owned(),
            version: "0.1.0".to_owned(),
            description: "answers with its configured plan (contract 0.1.0)".to_owned(),
            accepts_images: false,
            wants_full_graph: false,
        }
    }

    fn configure(settings: Vec<Setting>) -> Result<(), AdapterError> {
        for s in settings {
            if s.key == "plan" {
                let steps: Vec<String> = s
                    .value
                    .split(';')
                    .map(|x| x.trim().to_owned())
                    .filter(|x| !x.is_empty())
                    .collect();
                PLAN.with(|p| *p.borrow_mut() = steps);
            }
        }
        Ok(())
    }

    fn plan(request: PlanRequest) -> Result<Proposal, AdapterError> {
        let steps = PLAN.with(|p| p.borrow().clone());
        if steps.is_empty() {
            return Err(AdapterError::NotConfigured(
                "no `plan` setting: configure the plan to answer with".to_owned(),
            ));
        }
        Ok(Proposal {
            reply: steps.join("; "),
            steps: steps
                .into_iter()
                .map(|node| PlanStep {
                    node,
                    args: Vec::new(),
                })
                .collect(),
            usage: usage(&request.prompt.user),
            model: "legacy-script".to_owned(),
        })
    }

    fn check(request: CheckRequest) -> Result<Verdict, AdapterError> {
        Ok(Verdict {
            holds: true,
            explanation: "a scripted adapter trusts the robot".to_owned(),
            usage: usage(&request.prompt.user),
        })
    }
}

#[allow(unsafe_code, reason = "generated exports")]
mod exported {
    use crate::Legacy;
    crate::bindings::export!(Legacy with_types_in crate::bindings);
}
