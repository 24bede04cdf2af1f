//! Adapters for chat-model APIs over HTTP.
//!
//! Model APIs differ in how a request is written and how a reply is read.
//! Everything else is the same from one API to the next, and [`Chat`] does
//! it: the configuration, the plan, check and decompose calls, sending the request
//! with the configured timeout and reply cap, logging what was sent, and
//! reporting a reply that is not JSON. Describe the API with [`ChatApi`]
//! and export `Chat<YourApi>`:
//!
//! ```ignore
//! struct MyApi;
//! impl momastage_sdk::chat::ChatApi for MyApi { /* url, body, reply */ }
//! momastage_sdk::export_adapter!(momastage_sdk::chat::Chat<MyApi>);
//! ```

use std::marker::PhantomData;

use serde_json::Value;

use crate::VlmAdapter;
use crate::caps::log::{Level, log};
use crate::http::Request;
use crate::reply;
use crate::settings::ModelSettings;
use crate::types::{
    AdapterError, CheckRequest, DecomposeRequest, Decomposition, GraphForm, Image, Malformed,
    PlanRequest, Prompt, Proposal, Setting, Usage, Verdict, VocabularyEntry,
};

/// What the reply must hold: a plan over this vocabulary, a verdict, or a
/// list of subgoals.
#[derive(Debug, Clone, Copy)]
pub enum Wanted<'a> {
    /// A plan. `enumerate`: the reply schema lists the vocabulary's ids,
    /// so the model cannot name another skill — off for a flat skill list
    /// (`vlm-direct`, `sayplan`), whose unknown skills are failures the
    /// host counts.
    Plan {
        vocabulary: &'a [VocabularyEntry],
        enumerate: bool,
    },
    Verdict,
    /// `{"subgoals": ["…", …]}` (a decomposition, for `deco`).
    Subgoals,
}

/// What a reply says: its text (the plan or verdict, to be parsed), the
/// token usage and the model that answered.
#[derive(Debug, Clone)]
pub struct Reply {
    pub text: String,
    pub usage: Usage,
    pub model: String,
    /// The back end stopped the reply at max-tokens.
    pub truncated: bool,
}

/// One chat-model API.
pub trait ChatApi: 'static {
    /// Whether the API takes images.
    const ACCEPTS_IMAGES: bool = true;
    /// The endpoint when the configuration gives none; `None`: it must.
    const DEFAULT_ENDPOINT: Option<&'static str> = None;

    /// Where requests are posted.
    fn url(settings: &ModelSettings) -> String;

    /// The JSON request body for `prompt` and `images`.
    ///
    /// # Errors
    /// An image that cannot be encoded, say.
    fn body(
        settings: &ModelSettings,
        prompt: &Prompt,
        images: &[Image],
        wanted: Wanted<'_>,
    ) -> Result<Value, AdapterError>;

    /// Read the reply `envelope` (the JSON of `text`).
    ///
    /// # Errors
    /// A refusal or a reply without the content ([`malformed`]).
    fn reply(settings: &ModelSettings, envelope: &Value, text: &str)
    -> Result<Reply, AdapterError>;
}

/// An adapter over [`ChatApi`] `A`.
#[derive(Debug)]
pub struct Chat<A> {
    settings: Option<ModelSettings>,
    api: PhantomData<fn() -> A>,
}

impl<A> Default for Chat<A> {
    fn default() -> Self {
        Chat {
            settings: None,
            api: PhantomData,
        }
    }
}

impl<A: ChatApi> Chat<A> {
    fn settings(&self) -> Result<&ModelSettings, AdapterError> {
        self.settings.as_ref().ok_or_else(|| {
            AdapterError::NotConfigured(
                if A::DEFAULT_ENDPOINT.is_some() {
                    "configure was not called with a model"
                } else {
                    "configure was not called with endpoint and model"
                }
                .into(),
            )
        })
    }

    fn ask(
        &self,
        prompt: &Prompt,
        images: &[Image],
        wanted: Wanted<'_>,
    ) -> Result<Reply, AdapterError> {
        let s = self.settings()?;
        let body = A::body(s, prompt, images, wanted)?;
        let request = Request::post(A::url(s))
            .header("accept", "application/json")
            .json(&body)
            .timeout_ms(s.timeout_ms)
            .max_response_bytes(s.max_response_bytes);
        let headers: Vec<String> = request
            .headers()
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect();
        log(
            Level::Debug,
            &format!("POST {} headers [{}]", request.url(), headers.join(", ")),
        );
        let response = request.send()?.error_for_status()?;
        let text = response.text();
        let envelope: Value = serde_json::from_str(&text).map_err(|e| {
            malformed(
                if e.is_eof() {
                    format!("the response is truncated JSON at byte {}", text.len())
                } else {
                    format!("the response is not JSON: {e}")
                },
                &text,
            )
        })?;
        A::reply(s, &envelope, &text)
    }
}

impl<A: ChatApi> VlmAdapter for Chat<A> {
    fn accepts_images(&self) -> bool {
        A::ACCEPTS_IMAGES
    }

    fn configure(&mut self, settings: &[Setting]) -> Result<(), AdapterError> {
        self.settings = Some(ModelSettings::from_settings(settings, A::DEFAULT_ENDPOINT)?);
        Ok(())
    }

    fn plan(&mut self, request: &PlanRequest) -> Result<Proposal, AdapterError> {
        let r = self.ask(
            &request.prompt,
            &request.images,
            Wanted::Plan {
                vocabulary: &request.vocabulary,
                enumerate: request.graph_form != GraphForm::Flat,
            },
        )?;
        let steps = reply::parse_plan(&r.text).map_err(|e| truncation(e, &r))?;
        Ok(Proposal {
            steps,
            usage: r.usage,
            reply: r.text,
            model: r.model,
        })
    }

    fn check(&mut self, request: &CheckRequest) -> Result<Verdict, AdapterError> {
        let r = self.ask(&request.prompt, &request.images, Wanted::Verdict)?;
        let (holds, explanation) = reply::parse_verdict(&r.text).map_err(|e| truncation(e, &r))?;
        Ok(Verdict {
            holds,
            explanation,
            usage: r.usage,
        })
    }

    /// Asks the model with the host's decomposition prompt and reads a
    /// JSON list of subgoal instructions.
    fn decompose(&mut self, request: &DecomposeRequest) -> Result<Decomposition, AdapterError> {
        let r = self.ask(&request.prompt, &request.images, Wanted::Subgoals)?;
        let subgoals = reply::parse_subgoals(&r.text).map_err(|e| truncation(e, &r))?;
        Ok(Decomposition {
            subgoals,
            usage: r.usage,
            reply: r.text,
            model: r.model,
        })
    }
}

/// A reply that does not parse because the back end cut it off at
/// max-tokens says so, rather than what the cut left malformed.
fn truncation(e: AdapterError, r: &Reply) -> AdapterError {
    match e {
        AdapterError::MalformedReply(m) if r.truncated => malformed(
            format!(
                "truncated: the reply stopped at max-tokens before it ended ({})",
                m.reason
            ),
            &r.text,
        ),
        e => e,
    }
}

/// A `malformed-reply` error: `reason`, and the start of the reply.
#[must_use]
pub fn malformed(reason: impl Into<String>, reply: &str) -> AdapterError {
    AdapterError::MalformedReply(Malformed {
        reason: reason.into(),
        reply: crate::http::prefix(reply, reply::MAX_REPLY_IN_ERROR),
    })
}

/// A token count from a JSON number; 0 when absent or out of range.
#[must_use]
pub fn count(v: &Value) -> u32 {
    v.as_u64().and_then(|n| u32::try_from(n).ok()).unwrap_or(0)
}

/// A token count that may be absent.
#[must_use]
pub fn count_opt(v: &Value) -> Option<u32> {
    v.as_u64().and_then(|n| u32::try_from(n).ok())
}
