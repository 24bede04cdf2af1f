//! Reading a model's reply as a plan or a verdict, and the JSON schemas
//! that ask a back end for exactly that shape.
//!
//! The plan shape is `{"steps":[{"node":"…","args":{"name":"value",…}}]}`
//! and the verdict shape `{"holds":true,"explanation":"…"}`. Parsing tries
//! the whole reply as that JSON first (strict), then the first JSON object
//! inside code fences or prose (tolerant). Either way the JSON must match
//! the shape exactly: unknown keys, wrong types, truncated JSON and an
//! empty step list become [`AdapterError`]s the planner can act on.
//!
//! ```ignore
//! use momastage_sdk::reply;
//!
//! let steps = reply::parse_plan("```json\n{\"steps\":[{\"node\":\"go\",\"args\":{}}]}\n```")?;
//! assert_eq!(steps[0].node, "go");
//! ```

use serde_json::{Map, Value, json};

use crate::bindings::adapter::exports::momastage::platform::adapter::{
    AdapterError, Malformed, PlanStep, VocabularyEntry,
};
use crate::bindings::adapter::momastage::platform::types::Argument;

/// How much of a reply an error keeps, bytes.
pub const MAX_REPLY_IN_ERROR: usize = 16 * 1024;

fn malformed(reason: impl Into<String>, reply: &str) -> AdapterError {
    AdapterError::MalformedReply(Malformed {
        reason: reason.into(),
        reply: crate::http::prefix(reply, MAX_REPLY_IN_ERROR),
    })
}

/// Read `reply` as a plan.
///
/// # Errors
/// `malformed-reply` with the reason (no JSON, truncated JSON at a byte,
/// an unknown key, a wrong type); `empty-plan` for an empty step list.
pub fn parse_plan(reply: &str) -> Result<Vec<PlanStep>, AdapterError> {
    let value = find_json(reply)?;
    let steps = plan_from_value(&value).map_err(|why| malformed(why, reply))?;
    if steps.is_empty() {
        return Err(AdapterError::EmptyPlan);
    }
    Ok(steps)
}

/// Read `reply` as a verdict: whether the scene shows the expected outcome
/// and why.
///
/// # Errors
/// `malformed-reply` as for [`parse_plan`].
pub fn parse_verdict(reply: &str) -> Result<(bool, String), AdapterError> {
    let value = find_json(reply)?;
    verdict_from_value(&value).map_err(|why| malformed(why, reply))
}

/// Read `reply` as a decomposition: `{"subgoals": ["…", …]}` or a bare
/// JSON list of strings, each a subgoal instruction, in order.
///
/// # Errors
/// `malformed-reply` as for [`parse_plan`] (a subgoal that is no string or
/// is empty, too); `empty-plan` for no subgoals.
pub fn parse_subgoals(reply: &str) -> Result<Vec<String>, AdapterError> {
    // An object (`{"subgoals": [...]}`), or else a bare list in the text.
    let value = match find_json(reply) {
        Ok(v) => v,
        Err(e) => find_list(reply).ok_or(e)?,
    };
    let list = match &value {
        Value::Array(a) => a,
        Value::Object(o) => match o.get("subgoals") {
            Some(Value::Array(a)) => a,
            Some(_) => return Err(malformed("\"subgoals\" is not a list", reply)),
            None => return Err(malformed("no \"subgoals\" key in the reply", reply)),
        },
        _ => {
            return Err(malformed(
                "the reply is neither an object nor a list",
                reply,
            ));
        }
    };
    let mut out = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        match item.as_str().map(str::trim) {
            Some(s) if !s.is_empty() => out.push(s.to_owned()),
            Some(_) => return Err(malformed(format!("subgoal {} is empty", i + 1), reply)),
            None => {
                return Err(malformed(
                    format!("subgoal {} is not a string", i + 1),
                    reply,
                ));
            }
        }
    }
    if out.is_empty() {
        return Err(AdapterError::EmptyPlan);
    }
    Ok(out)
}

/// The decomposition schema in the style of [`plan_json_schema`].
#[must_use]
pub fn subgoals_json_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "subgoals": { "type": "array", "items": { "type": "string" } }
        },
        "required": ["subgoals"],
        "additionalProperties": false
    })
}

/// The decomposition schema in Gemini's OpenAPI subset.
#[must_use]
pub fn subgoals_openapi_schema() -> Value {
    json!({
        "type": "OBJECT",
        "properties": {
            "subgoals": { "type": "ARRAY", "items": { "type": "STRING" } }
        },
        "required": ["subgoals"]
    })
}

/// The JSON value of the reply: all of it when it is JSON, else the first
/// complete JSON object inside it.
/// The first JSON list in `reply` (prose around it allowed).
fn find_list(reply: &str) -> Option<Value> {
    reply.match_indices('[').find_map(|(i, _)| {
        serde_json::Deserializer::from_str(&reply[i..])
            .into_iter::<Value>()
            .next()
            .and_then(Result::ok)
            .filter(Value::is_array)
    })
}

fn find_json(reply: &str) -> Result<Value, AdapterError> {
    let trimmed = reply.trim();
    if trimmed.is_empty() {
        return Err(malformed("the reply is empty", reply));
    }
    let strict = serde_json::from_str::<Value>(trimmed);
    let strict_err = match strict {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    // Tolerant: fenced blocks first, then any `{` in the text.
    let offset = reply.len() - reply.trim_start().len();
    let mut candidates: Vec<usize> = Vec::new();
    let mut search = 0;
    while let Some(i) = reply[search..].find("```") {
        let start = search + i + 3;
        let body = reply[start..].find('\n').map_or(start, |n| start + n + 1);
        candidates.push(body);
        search = match reply[body..].find("```") {
            Some(end) => body + end + 3,
            None => break,
        };
    }
    candidates.extend(reply.match_indices('{').map(|(i, _)| i));
    let mut truncated = strict_err.is_eof();
    for start in candidates {
        let text = reply[start..].trim_start();
        if !text.starts_with('{') {
            continue;
        }
        let mut values = serde_json::Deserializer::from_str(text).into_iter::<Value>();
        match values.next() {
            Some(Ok(v)) if v.is_object() => return Ok(v),
            Some(Err(e)) if e.is_eof() => truncated = true,
            _ => {}
        }
    }
    if truncated {
        // The input ran out inside a JSON value: it ends at the reply's end.
        let at = offset + trimmed.len();
        return Err(malformed(format!("truncated JSON at byte {at}"), reply));
    }
    if trimmed.starts_with(['{', '[']) {
        return Err(malformed(
            format!(
                "invalid JSON at line {} column {}: {strict_err}",
                strict_err.line(),
                strict_err.column()
            ),
            reply,
        ));
    }
    Err(malformed("the reply contains no JSON object", reply))
}

fn only_keys(obj: &Map<String, Value>, allowed: &[&str], what: &str) -> Result<(), String> {
    for k in obj.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(format!(
                "unknown key {k:?} in {what} (expected {})",
                allowed.join(", ")
            ));
        }
    }
    Ok(())
}

fn plan_from_value(v: &Value) -> Result<Vec<PlanStep>, String> {
    let obj = v
        .as_object()
        .ok_or("the reply is not a JSON object with \"steps\"")?;
    only_keys(obj, &["steps"], "the plan")?;
    let steps = obj
        .get("steps")
        .ok_or("the plan has no \"steps\"")?
        .as_array()
        .ok_or("\"steps\" is not a list")?;
    let mut out = Vec::with_capacity(steps.len());
    for (i, s) in steps.iter().enumerate() {
        let n = i + 1;
        let s = s
            .as_object()
            .ok_or_else(|| format!("step {n} is not an object"))?;
        only_keys(s, &["node", "args"], &format!("step {n}"))?;
        let node = s
            .get("node")
            .and_then(Value::as_str)
            .ok_or_else(|| format!("step {n} has no \"node\" string"))?;
        let mut args = Vec::new();
        match s.get("args") {
            None | Some(Value::Null) => {}
            Some(Value::Object(a)) => {
                for (name, value) in a {
                    match value {
                        Value::String(v) => args.push(Argument {
                            name: name.clone(),
                            value: v.clone(),
                        }),
                        // Strict schemas make unused parameters nullable.
                        Value::Null => {}
                        _ => {
                            return Err(format!("argument {name:?} of step {n} is not a string"));
                        }
                    }
                }
            }
            Some(_) => return Err(format!("\"args\" of step {n} is not an object")),
        }
        out.push(PlanStep {
            node: node.to_owned(),
            args,
        });
    }
    Ok(out)
}

fn verdict_from_value(v: &Value) -> Result<(bool, String), String> {
    let obj = v
        .as_object()
        .ok_or("the reply is not a JSON object with \"holds\"")?;
    only_keys(obj, &["holds", "explanation"], "the verdict")?;
    let holds = obj
        .get("holds")
        .and_then(Value::as_bool)
        .ok_or("the verdict has no \"holds\" boolean")?;
    let explanation = match obj.get("explanation") {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(_) => return Err("\"explanation\" is not a string".into()),
    };
    Ok((holds, explanation))
}

/// Every parameter name the vocabulary uses, sorted, without repeats.
fn parameter_names(vocabulary: &[VocabularyEntry]) -> Vec<String> {
    let mut names: Vec<String> = vocabulary
        .iter()
        .flat_map(|e| e.parameters.iter().map(|p| p.name.clone()))
        .collect();
    names.sort();
    names.dedup();
    names
}

/// A strict JSON Schema (OpenAI `response_format` style: every property
/// required, no extra properties) for a plan over `vocabulary`. Node ids
/// are an enum; each parameter name is a nullable string.
#[must_use]
pub fn plan_json_schema(vocabulary: &[VocabularyEntry], enumerate: bool) -> Value {
    let params = parameter_names(vocabulary);
    let mut props = Map::new();
    for p in &params {
        props.insert(p.clone(), json!({ "type": ["string", "null"] }));
    }
    let ids: Vec<&str> = vocabulary.iter().map(|e| e.id.as_str()).collect();
    let mut node = json!({ "type": "string" });
    if enumerate && !ids.is_empty() {
        node["enum"] = json!(ids);
    }
    json!({
        "type": "object",
        "properties": {
            "steps": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "node": node,
                        "args": {
                            "type": "object",
                            "properties": props,
                            "required": params,
                            "additionalProperties": false
                        }
                    },
                    "required": ["node", "args"],
                    "additionalProperties": false
                }
            }
        },
        "required": ["steps"],
        "additionalProperties": false
    })
}

/// The verdict schema in the same style as [`plan_json_schema`].
#[must_use]
pub fn verdict_json_schema() -> Value {
    json!({
        "type": "object",
        "properties": {
            "holds": { "type": "boolean" },
            "explanation": { "type": "string" }
        },
        "required": ["holds", "explanation"],
        "additionalProperties": false
    })
}

/// A plan schema in the OpenAPI subset Gemini's `responseSchema` takes.
#[must_use]
pub fn plan_openapi_schema(vocabulary: &[VocabularyEntry], enumerate: bool) -> Value {
    let params = parameter_names(vocabulary);
    let ids: Vec<&str> = vocabulary.iter().map(|e| e.id.as_str()).collect();
    let mut node = json!({ "type": "STRING" });
    if enumerate && !ids.is_empty() {
        node["format"] = json!("enum");
        node["enum"] = json!(ids);
    }
    let mut step_props = Map::new();
    step_props.insert("node".into(), node);
    if !params.is_empty() {
        let mut props = Map::new();
        for p in &params {
            props.insert(p.clone(), json!({ "type": "STRING", "nullable": true }));
        }
        step_props.insert(
            "args".into(),
            json!({ "type": "OBJECT", "properties": props }),
        );
    }
    json!({
        "type": "OBJECT",
        "properties": {
            "steps": {
                "type": "ARRAY",
                "items": {
                    "type": "OBJECT",
                    "properties": step_props,
                    "required": ["node"]
                }
            }
        },
        "required": ["steps"]
    })
}

/// The verdict schema in Gemini's OpenAPI subset.
#[must_use]
pub fn verdict_openapi_schema() -> Value {
    json!({
        "type": "OBJECT",
        "properties": {
            "holds": { "type": "BOOLEAN" },
            "explanation": { "type": "STRING" }
        },
        "required": ["holds", "explanation"]
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn subgoals_are_read_from_an_object_or_a_list() {
        let two = vec!["open the fridge".to_owned(), "bring the yogurt".to_owned()];
        assert_eq!(
            parse_subgoals(r#"{"subgoals": ["open the fridge", " bring the yogurt "]}"#).unwrap(),
            two
        );
        assert_eq!(
            parse_subgoals("Here you go: [\"open the fridge\", \"bring the yogurt\"]").unwrap(),
            two
        );
        assert_eq!(
            reason(parse_subgoals(r#"{"subgoals": ["a", 3]}"#).unwrap_err()),
            "subgoal 2 is not a string"
        );
        assert!(matches!(
            parse_subgoals(r#"{"subgoals": []}"#),
            Err(AdapterError::EmptyPlan)
        ));
        assert_eq!(
            reason(parse_subgoals(r#"{"steps": []}"#).unwrap_err()),
            "no \"subgoals\" key in the reply"
        );
    }

    fn reason(e: AdapterError) -> String {
        match e {
            AdapterError::MalformedReply(m) => m.reason,
            other => format!("{other:?}"),
        }
    }

    #[test]
    fn strict_then_tolerant() {
        let steps = parse_plan(r#"{"steps":[{"node":"a","args":{"object":"cup","region":null}}]}"#)
            .unwrap();
        assert_eq!(steps.len(), 1);
        assert_eq!(
            steps[0].args,
            vec![Argument {
                name: "object".into(),
                value: "cup".into()
            }]
        );
        let fenced = "Here is the plan:\n```json\n{\"steps\":[{\"node\":\"b\"}]}\n```\nDone.";
        assert_eq!(parse_plan(fenced).unwrap()[0].node, "b");
        let prose = "I would do {\"steps\":[{\"node\":\"c\",\"args\":{}}]} and stop.";
        assert_eq!(parse_plan(prose).unwrap()[0].node, "c");
    }

    #[test]
    fn errors_are_structured() {
        assert_eq!(parse_plan(r#"{"steps":[]}"#), Err(AdapterError::EmptyPlan));
        let r = reason(parse_plan(r#"{"steps":[{"node":"a","args":{"obj"#).unwrap_err());
        assert!(r.starts_with("truncated JSON at byte"), "{r}");
        let r = reason(parse_plan(r#"{"steps":[{"node":"a","why":"x"}]}"#).unwrap_err());
        assert!(r.contains("unknown key \"why\" in step 1"), "{r}");
        let r = reason(parse_plan("I cannot help with that.").unwrap_err());
        assert_eq!(r, "the reply contains no JSON object");
        let r = reason(parse_plan(r#"{"plan":[]}"#).unwrap_err());
        assert!(r.contains("unknown key \"plan\""), "{r}");
    }

    #[test]
    fn verdicts() {
        assert_eq!(
            parse_verdict(r#"{"holds":true,"explanation":"on the counter"}"#).unwrap(),
            (true, "on the counter".into())
        );
        assert!(parse_verdict(r#"{"holds":"yes"}"#).is_err());
    }
}
