//! Model replies as the adapters read them (`momastage_sdk::reply`).

use momastage_sdk::reply::{self, MAX_REPLY_IN_ERROR};
use momastage_sdk::types::{AdapterError, PlanStep};
use serde_json::{Map, Value, json};

/// A plan step as plain values, to compare (the WIT records have no `PartialEq`).
fn plain(steps: &[PlanStep]) -> Vec<(String, Vec<(String, String)>)> {
    steps
        .iter()
        .map(|s| {
            let args = s
                .args
                .iter()
                .map(|a| (a.name.clone(), a.value.clone()))
                .collect();
            (s.node.clone(), args)
        })
        .collect()
}

/// The strict JSON form a schema-following model writes for `steps`.
fn strict_plan(steps: &[PlanStep]) -> String {
    let steps: Vec<Value> = steps
        .iter()
        .map(|s| {
            let args: Map<String, Value> = s
                .args
                .iter()
                .map(|a| (a.name.clone(), Value::String(a.value.clone())))
                .collect();
            json!({ "node": s.node, "args": args })
        })
        .collect();
    json!({ "steps": steps }).to_string()
}

/// An error keeps at most [`MAX_REPLY_IN_ERROR`] bytes of the reply, a prefix of it.
fn check_error(e: &AdapterError, text: &str) {
    if let AdapterError::MalformedReply(m) = e {
        assert!(
            m.reply.len() <= MAX_REPLY_IN_ERROR,
            "an error keeps {} bytes of the reply",
            m.reply.len()
        );
        assert!(
            text.starts_with(&m.reply),
            "an error keeps {:?}, not a prefix of the reply",
            m.reply
        );
        assert!(!m.reason.is_empty(), "a malformed reply says why");
    }
}

/// Any reply text, read as a plan, a verdict and a subgoal list: what reads
/// back, written as the strict JSON form, reads back the same, and errors
/// keep a bounded prefix of the reply.
///
/// # Panics
/// When reading panics or a property fails.
pub fn check_adapter_reply(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match reply::parse_plan(text) {
        Ok(steps) => {
            let strict = strict_plan(&steps);
            let back = reply::parse_plan(&strict)
                .unwrap_or_else(|e| panic!("strict plan {strict:?} reads: {e:?}"));
            assert_eq!(plain(&back), plain(&steps), "{text:?} → {strict:?}");
        }
        Err(e) => check_error(&e, text),
    }
    match reply::parse_verdict(text) {
        Ok((holds, explanation)) => {
            let strict = json!({ "holds": holds, "explanation": explanation }).to_string();
            let back = reply::parse_verdict(&strict)
                .unwrap_or_else(|e| panic!("strict verdict {strict:?} reads: {e:?}"));
            assert_eq!(back, (holds, explanation), "{text:?} → {strict:?}");
        }
        Err(e) => check_error(&e, text),
    }
    match reply::parse_subgoals(text) {
        Ok(subgoals) => {
            assert!(subgoals.iter().all(|s| !s.is_empty() && s.trim() == s));
            let strict = json!({ "subgoals": subgoals }).to_string();
            let back = reply::parse_subgoals(&strict)
                .unwrap_or_else(|e| panic!("strict subgoals {strict:?} read: {e:?}"));
            assert_eq!(back, subgoals, "{text:?} → {strict:?}");
        }
        Err(e) => check_error(&e, text),
    }
}
