//! # The `gemini` adapter
//!
//! Carries the host's prompt to Google's Gemini API (`generateContent`):
//!
//! ```toml
//! [adapters.gemini]
//! endpoint = "https://generativelanguage.googleapis.com/v1beta"   # the default
//! model = "gemini-2.5-flash"
//! api-key-env = "GEMINI_API_KEY"   # the host adds `x-goog-api-key`
//! ```
//!
//! ## Request
//! `POST {endpoint}/models/{model}:generateContent` with
//! `{"systemInstruction": {"parts": [{"text"}]}, "contents": [{"role":
//! "user", "parts": [{"text"}, {"inline_data": {"mime_type", "data"}}…]}],
//! "generationConfig": {"temperature", "maxOutputTokens", "seed",
//! "responseMimeType": "application/json", "responseSchema"}}`. Images go
//! inline as base64; the schema (with `structured-output = true`, the
//! default) is the plan, verdict or subgoal list in Gemini's OpenAPI subset.
//!
//! ## Reply
//! The text parts of `candidates[0].content` (thought parts skipped) are
//! parsed as the plan, verdict or subgoal list; `usageMetadata` gives
//! `promptTokenCount`, `candidatesTokenCount`, `thoughtsTokenCount` and
//! `totalTokenCount`. A blocked prompt or candidate is `refused`.

use momastage_sdk::caps::log::{Level, log};
use momastage_sdk::chat::{Chat, ChatApi, Reply, Wanted, count, count_opt, malformed};
use momastage_sdk::prelude::*;
use momastage_sdk::reply;
use momastage_sdk::settings::ModelSettings;
use momastage_sdk::types::{Image, Prompt};
use serde_json::{Value, json};

/// Google's endpoint, used when `endpoint` is not set.
const DEFAULT_ENDPOINT: &str = "https://generativelanguage.googleapis.com/v1beta";

/// Gemini's `generateContent` API.
struct Gemini;

/// Token usage from `usageMetadata`.
fn usage(envelope: &Value) -> Usage {
    let u = &envelope["usageMetadata"];
    let prompt_tokens = count(&u["promptTokenCount"]);
    let completion_tokens = count(&u["candidatesTokenCount"]);
    let reasoning_tokens = count_opt(&u["thoughtsTokenCount"]);
    let total = count(&u["totalTokenCount"]);
    Usage {
        prompt_tokens,
        completion_tokens,
        reasoning_tokens,
        total_tokens: if total == 0 {
            prompt_tokens
                .saturating_add(completion_tokens)
                .saturating_add(reasoning_tokens.unwrap_or(0))
        } else {
            total
        },
    }
}

impl ChatApi for Gemini {
    const DEFAULT_ENDPOINT: Option<&'static str> = Some(DEFAULT_ENDPOINT);

    fn url(s: &ModelSettings) -> String {
        format!("{}/models/{}:generateContent", s.endpoint, s.model)
    }

    fn body(
        s: &ModelSettings,
        prompt: &Prompt,
        images: &[Image],
        wanted: Wanted<'_>,
    ) -> Result<Value, AdapterError> {
        let mut parts = vec![json!({ "text": prompt.user })];
        for image in images {
            let (mime, bytes) = momastage_sdk::media::encoded(image).map_err(|why| {
                AdapterError::Refused(format!("image from {}: {why}", image.camera))
            })?;
            parts.push(json!({
                "inline_data": { "mime_type": mime, "data": momastage_sdk::media::base64(&bytes) }
            }));
        }
        let mut config = json!({});
        if let Some(t) = s.temperature {
            config["temperature"] = json!(t);
        }
        if let Some(m) = s.max_tokens {
            config["maxOutputTokens"] = json!(m);
        }
        if let Some(seed) = s.seed {
            config["seed"] = json!(seed);
        }
        if s.structured_output {
            config["responseMimeType"] = json!("application/json");
            config["responseSchema"] = match wanted {
                Wanted::Plan {
                    vocabulary,
                    enumerate,
                } => reply::plan_openapi_schema(vocabulary, enumerate),
                Wanted::Verdict => reply::verdict_openapi_schema(),
                Wanted::Subgoals => reply::subgoals_openapi_schema(),
            };
        }
        let mut body = json!({
            "contents": [{ "role": "user", "parts": parts }],
            "generationConfig": config,
        });
        if !prompt.system.is_empty() {
            body["systemInstruction"] = json!({ "parts": [{ "text": prompt.system }] });
        }
        Ok(body)
    }

    fn reply(s: &ModelSettings, envelope: &Value, text: &str) -> Result<Reply, AdapterError> {
        if let Some(reason) = envelope["promptFeedback"]["blockReason"].as_str() {
            return Err(AdapterError::Refused(format!(
                "the prompt was blocked: {reason}"
            )));
        }
        let usage = usage(envelope);
        let model = envelope["modelVersion"]
            .as_str()
            .unwrap_or(&s.model)
            .to_owned();
        let candidate = &envelope["candidates"][0];
        if candidate.is_null() {
            return Err(malformed("the response has no candidates", text));
        }
        let finish = candidate["finishReason"].as_str().unwrap_or("");
        if matches!(
            finish,
            "SAFETY" | "RECITATION" | "BLOCKLIST" | "PROHIBITED_CONTENT"
        ) {
            return Err(AdapterError::Refused(format!(
                "the reply was blocked: {finish}"
            )));
        }
        let Some(parts) = candidate["content"]["parts"].as_array() else {
            return Err(malformed("the candidate has no content parts", text));
        };
        let content: String = parts
            .iter()
            .filter(|p| p["thought"].as_bool() != Some(true))
            .filter_map(|p| p["text"].as_str())
            .collect();
        let truncated = finish == "MAX_TOKENS";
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

momastage_sdk::export_adapter!(Chat<Gemini>);
