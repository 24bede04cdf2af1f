//! # The `openai-compatible` adapter
//!
//! Carries the host's prompt to any server that speaks the OpenAI Chat
//! Completions API — OpenAI, Qwen in its OpenAI-compatible mode, vLLM,
//! llama.cpp's server, Ollama — chosen by configuration alone:
//!
//! ```toml
//! [adapters.local]
//! plugin = "openai-compatible"
//! endpoint = "http://127.0.0.1:8080/v1"   # POST {endpoint}/chat/completions
//! model = "qwen2.5-vl-7b-instruct"
//! api-key-env = "LOCAL_LLM_KEY"            # optional; the host adds `Authorization: Bearer …`
//! ```
//!
//! ## Request
//! `{"model", "messages": [system, user], "temperature", "max_tokens",
//! "seed", "response_format"}`. The user message is plain text, or, with
//! images, a list of a `text` part and `image_url` parts holding base64
//! `data:` URLs. With `structured-output = true` (the default)
//! `response_format` is `{"type": "json_schema", "json_schema": {"name",
//! "strict": true, "schema"}}` for the plan (node ids as an enum), the
//! verdict, or the subgoal list of a decomposition (`{"subgoals": [...]}`).
//!
//! ## Reply
//! `choices[0].message.content` is parsed as the plan, verdict or subgoal
//! list (strict,
//! then tolerant, see `momastage_sdk::reply`); `usage` gives
//! `prompt_tokens`, `completion_tokens`, `total_tokens` and
//! `completion_tokens_details.reasoning_tokens`. HTTP 429 is
//! `rate-limited` with `Retry-After`, other error statuses `http-status`.
//!
//! The adapter never sees an API key: it logs the headers it sets, and
//! the host adds the credential after the request has left the component.

use momastage_sdk::caps::log::{Level, log};
use momastage_sdk::chat::{Chat, ChatApi, Reply, Wanted, count, count_opt, malformed};
use momastage_sdk::prelude::*;
use momastage_sdk::reply;
use momastage_sdk::settings::ModelSettings;
use momastage_sdk::types::{Image, Prompt};
use serde_json::{Value, json};

/// The OpenAI Chat Completions API.
struct OpenAiCompatible;

impl ChatApi for OpenAiCompatible {
    fn url(s: &ModelSettings) -> String {
        format!("{}/chat/completions", s.endpoint)
    }

    /// The request body for `prompt` and `images`.
    fn body(
        s: &ModelSettings,
        prompt: &Prompt,
        images: &[Image],
        wanted: Wanted<'_>,
    ) -> Result<Value, AdapterError> {
        let user = if images.is_empty() {
            json!(prompt.user)
        } else {
            let mut parts = vec![json!({ "type": "text", "text": prompt.user })];
            for image in images {
                let url = momastage_sdk::media::data_url(image).map_err(|why| {
                    AdapterError::Refused(format!("image from {}: {why}", image.camera))
                })?;
                parts.push(json!({ "type": "image_url", "image_url": { "url": url } }));
            }
            Value::Array(parts)
        };
        let mut body = json!({
            "model": s.model,
            "messages": [
                { "role": "system", "content": prompt.system },
                { "role": "user", "content": user },
            ],
        });
        if let Some(t) = s.temperature {
            body["temperature"] = json!(t);
        }
        if let Some(m) = s.max_tokens {
            body["max_tokens"] = json!(m);
        }
        if let Some(seed) = s.seed {
            body["seed"] = json!(seed);
        }
        if s.structured_output {
            let (name, schema) = match wanted {
                Wanted::Plan {
                    vocabulary,
                    enumerate,
                } => ("plan", reply::plan_json_schema(vocabulary, enumerate)),
                Wanted::Verdict => ("verdict", reply::verdict_json_schema()),
                Wanted::Subgoals => ("subgoals", reply::subgoals_json_schema()),
            };
            body["response_format"] = json!({
                "type": "json_schema",
                "json_schema": { "name": name, "strict": true, "schema": schema },
            });
        }
        Ok(body)
    }

    fn reply(s: &ModelSettings, envelope: &Value, text: &str) -> Result<Reply, AdapterError> {
        let usage = usage(envelope);
        let model = envelope["model"].as_str().unwrap_or(&s.model).to_owned();
        let choice = &envelope["choices"][0];
        if choice.is_null() {
            return Err(malformed("the response has no choices", text));
        }
        let message = &choice["message"];
        if let Some(refusal) = message["refusal"].as_str() {
            return Err(AdapterError::Refused(format!(
                "the model refused: {refusal}"
            )));
        }
        let content = match &message["content"] {
            Value::String(c) => c.clone(),
            // Some servers send the content as a list of text parts.
            Value::Array(parts) => parts
                .iter()
                .filter_map(|p| p["text"].as_str())
                .collect::<Vec<_>>()
                .join(""),
            _ => return Err(malformed("the reply has no message content", text)),
        };
        let truncated = choice["finish_reason"].as_str() == Some("length");
        if truncated {
            log(
                Level::Warn,
                "the reply stopped at max-tokens; it may be truncated",
            );
        }
        Ok(Reply {
            text: content,
            usage,
            model,
            truncated,
        })
    }
}

/// Token usage from a Chat Completions response.
fn usage(envelope: &Value) -> Usage {
    let u = &envelope["usage"];
    let prompt_tokens = count(&u["prompt_tokens"]);
    let completion_tokens = count(&u["completion_tokens"]);
    let total = count(&u["total_tokens"]);
    Usage {
        prompt_tokens,
        completion_tokens,
        reasoning_tokens: count_opt(&u["completion_tokens_details"]["reasoning_tokens"]),
        total_tokens: if total == 0 {
            prompt_tokens.saturating_add(completion_tokens)
        } else {
            total
        },
    }
}

momastage_sdk::export_adapter!(Chat<OpenAiCompatible>);
