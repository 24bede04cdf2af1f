//! Runs started through the API: each on a thread of its own, its events
//! kept for late subscribers and fanned out to live ones through a bounded
//! broadcast channel, so neither a slow nor a vanished client holds the
//! run up.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, Weak};

use axum::Json;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use futures_util::Stream;
use momastage_core::executor::{Event, EventSink, Unrecorded};
use momastage_core::session::{CancelHandle, RunOptions, Task};
use momastage_runtime::caps::Robot;
use serde::{Deserialize, Serialize};
use tokio::sync::broadcast;
use utoipa::ToSchema;

use super::App;
use crate::api::planning::{adapter_of, json, options_of, task_of};
use crate::body::{ApiError, Body, ErrorBody};
use crate::{RobotRequest, SessionRequest, SessionSource};

/// Events a live client may fall behind by before it is dropped.
const FAN_OUT: usize = 512;

/// A run to start.
#[derive(Debug, Clone, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunRequest {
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
    /// Outcome noise of the simulation: `off` (default), `on` or a TOML
    /// table such as `grasp-miss = 0.2`.
    pub noise: Option<String>,
    /// The simulation's seed (default 0).
    pub seed: Option<u64>,
    /// Proposals verified per planning round (default 3).
    pub max_attempts: Option<usize>,
}

/// A run as the API reports it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunView {
    /// The API's id of the run.
    pub id: u64,
    /// Its id in the run log, once it is recorded there.
    pub log_id: Option<i64>,
    /// `starting`, `planning`, `executing`, then how it ended: a run-log
    /// status (`succeeded`, `cancelled`, `failed`, …), `no-plan` or
    /// `error`.
    pub status: String,
    pub ended: bool,
    pub task: Option<String>,
    pub instruction: String,
    pub method: String,
    pub adapter: String,
    pub seed: u64,
    pub noise: String,
    /// The plan being executed.
    pub plan: Option<Vec<String>>,
    /// The step under way (its place in the plan, 1-based) and its node.
    pub position: Option<usize>,
    pub node: Option<String>,
    /// Events so far.
    pub events: usize,
    /// The run's summary, once it has ended.
    #[schema(value_type = Object)]
    pub report: Option<serde_json::Value>,
    /// Why the run could not go on, when it ended in `error`.
    pub error: Option<String>,
}

/// One event of a run's stream.
#[derive(Debug)]
pub struct Streamed {
    pub seq: usize,
    pub kind: String,
    pub data: String,
}

#[derive(Debug, Default)]
struct Progress {
    status: String,
    ended: bool,
    log_id: Option<i64>,
    events: Vec<Arc<Streamed>>,
    cancel: Option<CancelHandle>,
    cancel_requested: bool,
    /// Held weakly: the run's session owns the robot, and its drop makes
    /// it safe once more.
    robot: Option<Weak<dyn Robot>>,
    plan: Option<Vec<String>>,
    position: Option<usize>,
    node: Option<String>,
    report: Option<serde_json::Value>,
    error: Option<String>,
}

/// One run's record in the server.
#[derive(Debug)]
pub struct RunSlot {
    id: u64,
    request: Started,
    progress: Mutex<Progress>,
    tx: broadcast::Sender<Arc<Streamed>>,
}

/// What a run was started with.
#[derive(Debug, Clone)]
struct Started {
    task: Task,
    options: RunOptions,
    adapter: String,
    robot: RobotRequest,
}

impl RunSlot {
    fn lock(&self) -> MutexGuard<'_, Progress> {
        self.progress.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Keep `data` as the next event and send it to the live clients
    /// (never waiting for one).
    fn publish(&self, kind: &str, data: &serde_json::Value) {
        let mut p = self.lock();
        let e = Arc::new(Streamed {
            seq: p.events.len(),
            kind: kind.to_owned(),
            data: data.to_string(),
        });
        p.events.push(e.clone());
        // No receiver is no error: nobody watches.
        let _ = self.tx.send(e);
    }

    fn set_status(&self, status: &str) {
        self.lock().status = status.to_owned();
    }

    /// The run is ending: record how, and tell the clients.
    fn finish(&self, status: &str, report: Option<serde_json::Value>, error: Option<String>) {
        {
            let mut p = self.lock();
            p.status = status.to_owned();
            p.ended = true;
            p.report.clone_from(&report);
            p.error.clone_from(&error);
            p.cancel = None;
        }
        self.publish(
            "end",
            &serde_json::json!({ "status": status, "report": report, "error": error }),
        );
    }

    /// The events so far and a receiver of the rest, with none lost or
    /// repeated between them.
    fn subscribe(&self) -> (Vec<Arc<Streamed>>, broadcast::Receiver<Arc<Streamed>>) {
        let p = self.lock();
        (p.events.clone(), self.tx.subscribe())
    }

    /// Ask the run to stop; returns its robot while the run goes on.
    fn cancel(&self) -> Option<Arc<dyn Robot>> {
        let mut p = self.lock();
        p.cancel_requested = true;
        if let Some(c) = &p.cancel {
            c.cancel();
        }
        if p.ended {
            return None;
        }
        p.robot.as_ref().and_then(Weak::upgrade)
    }

    fn view(&self) -> RunView {
        let p = self.lock();
        let r = &self.request;
        RunView {
            id: self.id,
            log_id: p.log_id,
            status: p.status.clone(),
            ended: p.ended,
            task: r.task.id.clone(),
            instruction: r.task.instruction.clone(),
            method: r.options.method.as_str().to_owned(),
            adapter: r.adapter.clone(),
            seed: r.robot.seed,
            noise: r.robot.noise.clone(),
            plan: p.plan.clone(),
            position: p.position,
            node: p.node.clone(),
            events: p.events.len(),
            report: p.report.clone(),
            error: p.error.clone(),
        }
    }
}

/// Every run the server started.
#[derive(Debug, Default)]
pub struct Runs {
    next: AtomicU64,
    table: Mutex<BTreeMap<u64, Arc<RunSlot>>>,
}

impl Runs {
    fn table(&self) -> MutexGuard<'_, BTreeMap<u64, Arc<RunSlot>>> {
        self.table.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn get(&self, id: u64) -> Result<Arc<RunSlot>, ApiError> {
        self.table()
            .get(&id)
            .cloned()
            .ok_or_else(|| ApiError::not_found(format!("no run {id}")).field("id"))
    }

    /// Cancel every run that has not ended; returns their robots (the
    /// caller makes them safe, away from this lock).
    pub fn cancel_all(&self) -> Vec<(u64, Arc<dyn Robot>)> {
        let slots: Vec<Arc<RunSlot>> = self.table().values().cloned().collect();
        slots
            .iter()
            .filter_map(|s| s.cancel().map(|r| (s.id, r)))
            .collect()
    }
}

/// Sends a run's events to its slot.
struct SlotSink<'a>(&'a RunSlot);

impl EventSink for SlotSink<'_> {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        let data = json(event);
        let kind = data
            .get("event")
            .and_then(|k| k.as_str())
            .unwrap_or("event")
            .to_owned();
        self.0.publish(&kind, &data);
        match event {
            Event::StepStarted { position, node, .. } => {
                let mut p = self.0.lock();
                p.position = Some(*position);
                p.node = Some(node.clone());
            }
            Event::StepFinished {
                index,
                node,
                observed,
                ..
            } => self.0.publish(
                "state",
                &serde_json::json!({ "index": index, "node": node, "state": observed }),
            ),
            Event::Replanned { prefix, plan, .. } => {
                self.0.lock().plan = Some(prefix.iter().chain(plan).cloned().collect());
            }
            _ => {}
        }
        Ok(())
    }
}

/// Makes the robot safe when dropped: every way out of a run's thread
/// leaves it stopped.
struct SafeOnDrop(Arc<dyn Robot>);

impl Drop for SafeOnDrop {
    fn drop(&mut self) {
        let stop = self.0.make_safe();
        if !stop.ok() {
            tracing::error!(report = %stop, "the robot could not be made safe after a served run");
        }
    }
}

/// The run on its thread: open the session, start, plan, execute.
fn drive(slot: &RunSlot, source: &dyn SessionSource) -> Result<(), String> {
    let r = &slot.request;
    let session = source
        .open(&SessionRequest {
            adapter: r.adapter.clone(),
            robot: Some(r.robot.clone()),
        })
        .map_err(|e| format!("the run's session did not open: {e}"))?;
    let robot = session
        .robot()
        .cloned()
        .ok_or("the run's session has no robot")?;
    let _safe = SafeOnDrop(robot.clone());
    slot.lock().robot = Some(Arc::downgrade(&robot));
    let mut run = session
        .start_run(&r.task, r.options.clone())
        .map_err(|e| format!("the run did not start: {e}"))?;
    let cancelled = {
        let mut p = slot.lock();
        p.log_id = run.id();
        let c = run.cancel_handle();
        if p.cancel_requested {
            c.cancel();
        }
        p.cancel = Some(c);
        p.cancel_requested
    };
    slot.publish("initial-state", &json(run.initial_state()));
    if cancelled {
        if let (Some(db), Some(id)) = (session.run_log(), run.id()) {
            db.end_run(
                id,
                "cancelled",
                &serde_json::json!({ "reason": "cancelled before planning" }),
            )
            .map_err(|e| format!("the run log could not be written: {e}"))?;
        }
        slot.finish("cancelled", None, None);
        return Ok(());
    }
    slot.set_status("planning");
    let planned = run.plan().map_err(|e| format!("planning failed: {e}"))?;
    let steps: Option<Vec<String>> = planned
        .plan
        .as_ref()
        .map(|s| s.iter().map(ToString::to_string).collect());
    slot.lock().plan.clone_from(&steps);
    slot.publish(
        "plan",
        &serde_json::json!({
            "plan": steps,
            "verified": planned.verified,
            "trace": planned.trace,
            "attempts": planned.attempts.iter().map(crate::api::planning::AttemptView::of).map(|a| json(&a)).collect::<Vec<_>>(),
        }),
    );
    if steps.is_none() {
        slot.finish("no-plan", None, None);
        return Ok(());
    }
    slot.set_status("executing");
    let report = run
        .execute(&mut SlotSink(slot))
        .map_err(|e| format!("the run did not execute: {e}"))?;
    slot.finish(report.end.status(), Some(json(&report)), None);
    Ok(())
}

/// Start a run; it goes on on its own thread.
#[utoipa::path(
    post,
    path = "/runs",
    operation_id = "start_run",
    request_body = RunRequest,
    responses(
        (status = 202, description = "The run has started", body = RunView),
        (status = 422, description = "A field is wrong", body = ErrorBody),
    )
)]
pub async fn start(
    State(app): State<Arc<App>>,
    Body(req): Body<RunRequest>,
) -> Result<(StatusCode, Json<RunView>), ApiError> {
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
    let robot = RobotRequest {
        seed: req.seed.unwrap_or(0),
        noise: req.noise.unwrap_or_else(|| "off".to_owned()),
    };
    app.source
        .check_robot(&robot)
        .map_err(|(field, why)| ApiError::invalid(field, format!("{field}: {why}")))?;
    let id = app.runs.next.fetch_add(1, Ordering::SeqCst) + 1;
    let slot = Arc::new(RunSlot {
        id,
        request: Started {
            task,
            options,
            adapter,
            robot,
        },
        progress: Mutex::new(Progress {
            status: "starting".to_owned(),
            ..Progress::default()
        }),
        tx: broadcast::channel(FAN_OUT).0,
    });
    app.runs.table().insert(id, slot.clone());
    let source = app.source.clone();
    let on_thread = slot.clone();
    let spawned = std::thread::Builder::new()
        .name(format!("momastage-run-{id}"))
        .spawn(move || {
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                drive(&on_thread, source.as_ref())
            }));
            let error = match outcome {
                Ok(Ok(())) => return,
                Ok(Err(e)) => e,
                Err(_) => "the run's thread panicked; the robot was made safe".to_owned(),
            };
            tracing::warn!(run = on_thread.id, error = %error, "a served run ended in error");
            on_thread.finish("error", None, Some(error));
        });
    if let Err(e) = spawned {
        slot.finish("error", None, Some(format!("no thread for the run: {e}")));
        return Err(ApiError::internal(format!("no thread for the run: {e}")));
    }
    Ok((StatusCode::ACCEPTED, Json(slot.view())))
}

/// The runs this server started, newest first.
#[utoipa::path(get, path = "/runs", operation_id = "list_runs", responses((status = 200, body = Vec<RunView>)))]
pub async fn list(State(app): State<Arc<App>>) -> Json<Vec<RunView>> {
    let slots: Vec<Arc<RunSlot>> = app.runs.table().values().rev().cloned().collect();
    Json(slots.iter().map(|s| s.view()).collect())
}

/// One run.
#[utoipa::path(
    get,
    path = "/runs/{id}",
    operation_id = "get_run",
    params(("id" = u64, Path, description = "The run's id")),
    responses((status = 200, body = RunView), (status = 404, body = ErrorBody))
)]
pub async fn get(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Json<RunView>, ApiError> {
    Ok(Json(app.runs.get(ApiError::path_id::<u64>(&id)?)?.view()))
}

/// Cancel a run: the running skill is preempted and the robot stopped.
#[utoipa::path(
    post,
    path = "/runs/{id}/cancel",
    operation_id = "cancel_run",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 200, description = "Cancelled; the run ends `cancelled`", body = RunView),
        (status = 404, body = ErrorBody),
        (status = 409, description = "The run has ended", body = ErrorBody),
    )
)]
pub async fn cancel(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Json<RunView>, ApiError> {
    let slot = app.runs.get(ApiError::path_id::<u64>(&id)?)?;
    let view = slot.view();
    if view.ended {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("run {} has ended ({})", view.id, view.status),
        ));
    }
    let _ = slot.cancel();
    Ok(Json(slot.view()))
}

/// The run's events as Server-Sent Events, from its first: `initial-state`,
/// `plan`, `step-started`, `step-finished`, `state`, `semantic-check`,
/// `deviation`, `retry`, `replanned`, `finished`, … and last `end`. A
/// client that falls behind by more than the server buffers gets `lagged`
/// and is disconnected; the run is never held up.
#[utoipa::path(
    get,
    path = "/runs/{id}/events",
    operation_id = "run_events",
    params(("id" = u64, Path, description = "The run's id")),
    responses(
        (status = 200, description = "text/event-stream", content_type = "text/event-stream", body = String),
        (status = 404, body = ErrorBody),
    )
)]
pub async fn events(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Sse<impl Stream<Item = Result<SseEvent, Infallible>>>, ApiError> {
    let slot = app.runs.get(ApiError::path_id::<u64>(&id)?)?;
    let (history, rx) = slot.subscribe();
    let feed = Feed {
        history: history.into_iter(),
        rx,
        done: false,
    };
    let stream = futures_util::stream::unfold(feed, |mut feed| async move {
        let e = feed.next().await?;
        Some((Ok(e), feed))
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}

struct Feed {
    history: std::vec::IntoIter<Arc<Streamed>>,
    rx: broadcast::Receiver<Arc<Streamed>>,
    done: bool,
}

impl Feed {
    async fn next(&mut self) -> Option<SseEvent> {
        if self.done {
            return None;
        }
        let e = match self.history.next() {
            Some(e) => e,
            None => match self.rx.recv().await {
                Ok(e) => e,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    self.done = true;
                    return Some(
                        SseEvent::default()
                            .event("lagged")
                            .data(format!(r#"{{"missed":{n}}}"#)),
                    );
                }
                Err(broadcast::error::RecvError::Closed) => return None,
            },
        };
        if e.kind == "end" {
            self.done = true;
        }
        Some(
            SseEvent::default()
                .event(e.kind.as_str())
                .id(e.seq.to_string())
                .data(e.data.as_str()),
        )
    }
}
