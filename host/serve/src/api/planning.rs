//! `POST /plan` and `POST /verify`, and the request fields they share with
//! `POST /runs`.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use momastage_core::planner::{Attempt, Method};
use momastage_core::prompt::PromptProfile;
use momastage_core::session::{RunOptions, Task};
use momastage_ssg as ssg;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::App;
use crate::SessionRequest;
use crate::body::{ApiError, Body, ErrorBody};
use crate::catalog::Catalog;

/// The most proposals a request may ask to verify per planning round.
const MAX_ATTEMPTS: usize = 20;

/// What to plan: a task of the scene or a free instruction, and how.
#[derive(Debug, Clone, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// A task of the scene, by id (or give `instruction`).
    pub task: Option<String>,
    /// A free instruction instead of a task.
    pub instruction: Option<String>,
    /// The planning strategy (default `momastage`).
    pub method: Option<String>,
    /// `paper` (default) or `enriched`.
    pub profile: Option<String>,
    /// The adapter that plans (default `offline`).
    pub adapter: Option<String>,
    /// Proposals verified per planning round (default 3, at most 20).
    pub max_attempts: Option<usize>,
}

/// One model call (or bridge) of a planning round.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct AttemptView {
    pub purpose: String,
    /// `accepted`, or the verification or adapter error.
    pub verdict: String,
    /// The adapter read the full graph: this says nothing of a model.
    pub oracle: bool,
    pub latency_ms: f64,
    pub prompt_tokens: Option<u32>,
    pub completion_tokens: Option<u32>,
}

impl AttemptView {
    pub fn of(a: &Attempt) -> AttemptView {
        AttemptView {
            purpose: a.purpose.clone(),
            verdict: a.verdict.clone(),
            oracle: a.oracle,
            latency_ms: a.latency_ms,
            prompt_tokens: a.prompt_tokens,
            completion_tokens: a.completion_tokens,
        }
    }
}

/// A planning round's outcome.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PlanResponse {
    pub instruction: String,
    /// The state planned from.
    #[schema(value_type = Object)]
    pub initial: serde_json::Value,
    /// The plan, one step a string; `null` when every attempt was refused.
    pub plan: Option<Vec<String>>,
    /// The plan passed verification from `initial`.
    pub verified: bool,
    /// `c0 … cn` of a verified plan.
    #[schema(value_type = Vec<Object>)]
    pub trace: Vec<serde_json::Value>,
    pub attempts: Vec<AttemptView>,
    /// The task's goals, and how many hold at the end of the trace.
    pub goals: usize,
    pub goals_met: usize,
}

/// The task a request names.
pub fn task_of(
    catalog: &Catalog,
    task: Option<&str>,
    instruction: Option<&str>,
) -> Result<Task, ApiError> {
    match (task, instruction) {
        (Some(_), Some(_)) => Err(ApiError::invalid(
            "instruction",
            "give `task` or `instruction`, not both",
        )),
        (Some(id), None) => {
            if catalog.task(id).is_none() {
                return Err(ApiError::invalid(
                    "task",
                    format!(
                        "task: no task {id:?} in scene {} (tasks: {})",
                        catalog.scene.name,
                        catalog.task_ids()
                    ),
                ));
            }
            Task::from_scene(&catalog.scene, id)
                .map_err(|e| ApiError::invalid("task", e.to_string()))
        }
        (None, Some(text)) if text.trim().is_empty() => {
            Err(ApiError::invalid("instruction", "instruction: empty"))
        }
        (None, Some(text)) => Ok(Task::instruction(text)),
        (None, None) => Err(ApiError::invalid(
            "task",
            "task: give `task` (a task id) or `instruction`",
        )),
    }
}

/// The run options of a request's `method`, `profile` and `max_attempts`.
pub fn options_of(
    method: Option<&str>,
    profile: Option<&str>,
    max_attempts: Option<usize>,
) -> Result<RunOptions, ApiError> {
    let mut options = RunOptions::default();
    if let Some(m) = method {
        options.method = m
            .parse::<Method>()
            .map_err(|e| ApiError::invalid("method", format!("method: {e}")))?;
    }
    if let Some(p) = profile {
        options.profile = p
            .parse::<PromptProfile>()
            .map_err(|e| ApiError::invalid("profile", format!("profile: {e}")))?;
    }
    if let Some(n) = max_attempts {
        if n == 0 || n > MAX_ATTEMPTS {
            return Err(ApiError::invalid(
                "max_attempts",
                format!("max_attempts: {n} is not between 1 and {MAX_ATTEMPTS}"),
            ));
        }
        options.max_attempts = n;
    }
    Ok(options)
}

/// The adapter a request names, checked against the known ones.
pub fn adapter_of(catalog: &Catalog, adapter: Option<&str>) -> Result<String, ApiError> {
    let name = adapter.unwrap_or("offline");
    if catalog.adapters.iter().any(|a| a == name) {
        Ok(name.to_owned())
    } else {
        Err(ApiError::invalid(
            "adapter",
            format!(
                "adapter: no adapter {name:?} (adapters: {})",
                catalog.adapters.join(", ")
            ),
        ))
    }
}

pub fn json<T: Serialize>(value: &T) -> serde_json::Value {
    serde_json::to_value(value)
        .unwrap_or_else(|e| serde_json::json!({ "unserialisable": e.to_string() }))
}

/// Propose, verify and repair a plan, without a robot.
#[utoipa::path(
    post,
    path = "/plan",
    request_body = PlanRequest,
    responses(
        (status = 200, description = "The planning round", body = PlanResponse),
        (status = 422, description = "A field is wrong", body = ErrorBody),
    )
)]
pub async fn plan(
    State(app): State<Arc<App>>,
    Body(req): Body<PlanRequest>,
) -> Result<Json<PlanResponse>, ApiError> {
    let task = task_of(
        &app.catalog,
        req.task.as_deref(),
        req.instruction.as_deref(),
    )?;
    let options = options_of(
        req.method.as_deref(),
        req.profile.as_deref(),
        req.max_attempts,
    )?;
    let adapter = adapter_of(&app.catalog, req.adapter.as_deref())?;
    let source = app.source.clone();
    let out = tokio::task::spawn_blocking(move || {
        let session = source
            .open(&SessionRequest {
                adapter,
                robot: None,
            })
            .map_err(|e| ApiError::internal(format!("the planning session did not open: {e}")))?;
        let out = session
            .plan(&task, &options)
            .map_err(|e| ApiError::internal(format!("planning failed: {e}")))?;
        Ok::<_, ApiError>((task, out))
    })
    .await
    .map_err(|e| ApiError::internal(format!("the planning thread ended: {e}")))??;
    let (task, out) = out;
    let p = out.planned;
    let goals_met = p.trace.last().map_or(0, |last| {
        task.goals.iter().filter(|g| g.holds(last)).count()
    });
    Ok(Json(PlanResponse {
        instruction: task.instruction.clone(),
        initial: json(&out.initial),
        plan: p
            .plan
            .as_ref()
            .map(|steps| steps.iter().map(ToString::to_string).collect()),
        verified: p.verified,
        trace: p.trace.iter().map(json).collect(),
        attempts: p.attempts.iter().map(AttemptView::of).collect(),
        goals: task.goals.len(),
        goals_met,
    }))
}

/// A plan to verify: its text (one step a line, or separated by `;` or
/// `->`), or a JSON array of steps; from the scene's initial state unless
/// `initial` is given.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VerifyRequest {
    #[schema(value_type = Value)]
    pub plan: serde_json::Value,
    /// The state to verify from (default: the scene's initial state).
    #[schema(value_type = Object)]
    pub initial: Option<serde_json::Value>,
}

/// The verdict: the trace of a plan that holds, or the structured error.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct VerifyResponse {
    pub ok: bool,
    /// The plan as read, one step a string.
    pub plan: Vec<String>,
    /// `c0 … cn`, when the plan holds.
    #[schema(value_type = Vec<Object>)]
    pub trace: Vec<serde_json::Value>,
    /// The first conflict (step, skill, variable, required, held) and the
    /// state before it, when it does not.
    #[schema(value_type = Object)]
    pub rejection: Option<serde_json::Value>,
    /// The first conflict in words.
    pub message: Option<String>,
}

/// Verify `plan_text` (as [`ssg::parse_plan`] reads it) from `initial`.
///
/// # Errors
/// The text is not a plan.
pub fn verify_text(
    graph: &ssg::SkillGraph,
    initial: &ssg::RobotState,
    plan_text: &str,
) -> Result<VerifyResponse, String> {
    let plan = ssg::parse_plan(plan_text).map_err(|e| e.to_string())?;
    let steps = plan.steps();
    let names = steps.iter().map(ToString::to_string).collect();
    Ok(match graph.verify(initial, steps) {
        Ok(v) => VerifyResponse {
            ok: true,
            plan: names,
            trace: v.trace.iter().map(json).collect(),
            rejection: None,
            message: None,
        },
        Err(r) => VerifyResponse {
            ok: false,
            plan: names,
            trace: Vec::new(),
            message: r.first().map(ToString::to_string),
            rejection: Some(json(&r)),
        },
    })
}

/// Verify a given plan against the graph.
#[utoipa::path(
    post,
    path = "/verify",
    request_body = VerifyRequest,
    responses(
        (status = 200, description = "The verdict (a refused plan is `ok: false`)", body = VerifyResponse),
        (status = 422, description = "The plan or the state does not read", body = ErrorBody),
    )
)]
pub async fn verify(
    State(app): State<Arc<App>>,
    Body(req): Body<VerifyRequest>,
) -> Result<Json<VerifyResponse>, ApiError> {
    let text = match &req.plan {
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(_) => req.plan.to_string(),
        _ => {
            return Err(ApiError::invalid(
                "plan",
                "plan: expected the plan's text or an array of steps",
            ));
        }
    };
    let initial = match req.initial {
        None => app.catalog.initial.clone(),
        Some(v) => serde_json::from_value::<ssg::RobotState>(v)
            .map_err(|e| ApiError::invalid("initial", format!("initial: {e}")))?,
    };
    verify_text(&app.catalog.graph, &initial, &text)
        .map(Json)
        .map_err(|e| ApiError::invalid("plan", format!("plan: {e}")))
}
