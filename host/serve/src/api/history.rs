//! The run log read back: every recorded run, and one run's record with
//! its stored events, so the dashboard replays a finished run through the
//! same rendering as a live one.
//!
//! The log is opened per request, on a blocking thread: runs write to it
//! from their own threads, and a read never holds one of them up.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use axum::Json;
use axum::extract::{Path, Query, State};
use momastage_core::db::{RunDb, RunFilter, RunRow};
use momastage_core::telemetry::Frame;
use serde::Serialize;
use utoipa::ToSchema;

use super::App;
use crate::body::{ApiError, ErrorBody};

/// Runs listed when the request sets no `limit`.
const DEFAULT_LIMIT: usize = 50;

/// One stored event of a run.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StoredEvent {
    pub seq: i64,
    /// The event's name (`step-started`, `deviation`, …), as in the live
    /// stream.
    pub kind: String,
    /// When it was recorded: Unix seconds with milliseconds.
    pub at: Option<String>,
    /// The robot's clock then, ms.
    pub robot_ms: Option<i64>,
    /// The event as the live stream carries it (a frame with its image).
    #[schema(value_type = Object)]
    pub data: serde_json::Value,
}

/// A labelled state the run recorded (the initial and final state).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Snapshot {
    pub label: String,
    #[schema(value_type = Object)]
    pub state: serde_json::Value,
}

/// One recorded run: its row of the run log, its events, its snapshots.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct HistoryRun {
    /// The run's row: task, method, status, seed, plugins, totals.
    #[schema(value_type = Object)]
    pub run: RunRow,
    /// The run's summary, once it has ended.
    #[schema(value_type = Object)]
    pub summary: Option<serde_json::Value>,
    pub events: Vec<StoredEvent>,
    pub snapshots: Vec<Snapshot>,
}

fn log_path(app: &App) -> Result<PathBuf, ApiError> {
    app.source.run_log().ok_or_else(|| {
        ApiError::not_found("this server records no run log, so it has no history to show")
    })
}

/// Open the log at `path` and call `f` with it, on a blocking thread.
async fn with_log<T: Send + 'static>(
    path: PathBuf,
    f: impl FnOnce(&RunDb) -> Result<T, ApiError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(move || {
        if !path.exists() {
            return Err(ApiError::not_found(format!(
                "the run log {} does not exist yet: no run has been recorded",
                path.display()
            )));
        }
        let db = RunDb::open(&path).map_err(|e| {
            ApiError::internal(format!(
                "the run log {} cannot be read: {e}",
                path.display()
            ))
        })?;
        f(&db)
    })
    .await
    .map_err(|e| ApiError::internal(format!("reading the run log failed: {e}")))?
}

/// What `GET /history` lists, from its query.
fn filter_of(query: &BTreeMap<String, String>) -> Result<RunFilter, ApiError> {
    let mut filter = RunFilter {
        limit: Some(DEFAULT_LIMIT),
        ..RunFilter::default()
    };
    for (key, value) in query {
        match key.as_str() {
            "limit" => {
                let n: usize = value.parse().map_err(|_| {
                    ApiError::invalid("limit", format!("limit: {value:?} is not a count"))
                })?;
                filter.limit = Some(n);
            }
            "status" => filter.status = Some(value.clone()),
            "task" => filter.task = Some(value.clone()),
            "method" => filter.method = Some(value.clone()),
            "scene" => filter.scene = Some(value.clone()),
            other => {
                return Err(ApiError::invalid(
                    other,
                    format!("{other}: not a filter (limit, status, task, method, scene)"),
                ));
            }
        }
    }
    Ok(filter)
}

/// The runs of the run log, newest first: every run, not only this
/// server's.
#[utoipa::path(
    get,
    path = "/history",
    operation_id = "list_history",
    params(
        ("limit" = Option<usize>, Query, description = "At most this many (default 50)"),
        ("status" = Option<String>, Query, description = "Only runs that ended so"),
        ("task" = Option<String>, Query, description = "Only runs of this task"),
        ("method" = Option<String>, Query, description = "Only runs of this method"),
        ("scene" = Option<String>, Query, description = "Only runs in this scene"),
    ),
    responses(
        (status = 200, description = "The runs' rows", body = Vec<Object>),
        (status = 404, description = "No run log", body = ErrorBody),
        (status = 422, description = "A filter is wrong", body = ErrorBody),
    )
)]
pub async fn list(
    State(app): State<Arc<App>>,
    Query(query): Query<BTreeMap<String, String>>,
) -> Result<Json<Vec<RunRow>>, ApiError> {
    let filter = filter_of(&query)?;
    let path = log_path(&app)?;
    let rows = with_log(path, move |db| {
        db.runs_where(&filter)
            .map_err(|e| ApiError::internal(format!("the run log cannot be listed: {e}")))
    })
    .await?;
    Ok(Json(rows))
}

/// One recorded run with its events, in order, ready to replay.
#[utoipa::path(
    get,
    path = "/history/{id}",
    operation_id = "get_history",
    params(("id" = i64, Path, description = "The run's id in the run log")),
    responses(
        (status = 200, body = HistoryRun),
        (status = 404, body = ErrorBody),
        (status = 422, description = "Not a run id", body = ErrorBody),
    )
)]
pub async fn get(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Json<HistoryRun>, ApiError> {
    let id: i64 = ApiError::path_id(&id)?;
    let path = log_path(&app)?;
    let run = with_log(path, move |db| read_run(db, id)).await?;
    Ok(Json(run))
}

fn read_run(db: &RunDb, id: i64) -> Result<HistoryRun, ApiError> {
    let unreadable = |e: momastage_core::Error| {
        ApiError::internal(format!("run {id} cannot be read from the run log: {e}"))
    };
    let run = db
        .run(id)
        .map_err(unreadable)?
        .ok_or_else(|| ApiError::not_found(format!("no run {id} in the run log")).field("id"))?;
    let summary = db.summary(id).map_err(unreadable)?;
    let events = db
        .events(id)
        .map_err(unreadable)?
        .into_iter()
        .map(|e| -> Result<StoredEvent, ApiError> {
            let data = event_data(db, id, e.seq, &e.kind, &e.body)?;
            Ok(StoredEvent {
                seq: e.seq,
                kind: e.kind,
                at: e.at,
                robot_ms: e.robot_ms,
                data,
            })
        })
        .collect::<Result<Vec<_>, ApiError>>()?;
    let snapshots = db
        .snapshots(id)
        .map_err(unreadable)?
        .into_iter()
        .map(|(label, state)| Snapshot {
            state: serde_json::from_str(&state).unwrap_or(serde_json::Value::String(state)),
            label,
        })
        .collect();
    Ok(HistoryRun {
        run,
        summary,
        events,
        snapshots,
    })
}

/// A stored event's JSON as the live stream carried it: a frame's image,
/// kept apart in the log, is put back.
fn event_data(
    db: &RunDb,
    run: i64,
    seq: i64,
    kind: &str,
    body: &str,
) -> Result<serde_json::Value, ApiError> {
    let value: serde_json::Value = serde_json::from_str(body)
        .map_err(|e| ApiError::internal(format!("event {seq} of run {run} is not JSON: {e}")))?;
    if kind != "frame" {
        return Ok(value);
    }
    let Ok(mut frame) = serde_json::from_value::<Frame>(value.clone()) else {
        return Ok(value);
    };
    if let Some(bytes) = db
        .frame(run, seq)
        .map_err(|e| ApiError::internal(format!("frame {seq} of run {run}: {e}")))?
    {
        frame.data = bytes;
    }
    let mut out = serde_json::to_value(&frame)
        .map_err(|e| ApiError::internal(format!("frame {seq} of run {run}: {e}")))?;
    if let Some(o) = out.as_object_mut() {
        o.insert("event".to_owned(), serde_json::Value::from("frame"));
    }
    Ok(out)
}
