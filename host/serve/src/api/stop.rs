//! `POST /stop`: every run is cancelled and its robot made safe now. The
//! handler takes no lock a slow request holds (the run table's lock is
//! held only to copy it) and makes the robots safe on a thread of its own,
//! so it is never queued behind other work.

use std::sync::Arc;

use axum::Json;
use axum::extract::State;
use serde::Serialize;
use utoipa::ToSchema;

use super::App;
use crate::body::{ApiError, ErrorBody};

/// What making one device safe did.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct DeviceStop {
    pub device: String,
    pub action: String,
    /// Why it failed, if it did.
    pub error: Option<String>,
}

/// A run stopped, and what was done to its robot.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct RunStop {
    pub run: u64,
    pub ok: bool,
    pub devices: Vec<DeviceStop>,
}

/// What `POST /stop` did.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StopReport {
    /// Every device was made safe.
    pub ok: bool,
    /// The runs cancelled, with their robots' stops (empty when nothing
    /// was running).
    pub stopped: Vec<RunStop>,
}

/// Stop the robot now: cancel every run and make its robot safe.
#[utoipa::path(
    post,
    path = "/stop",
    responses(
        (status = 200, description = "What was stopped", body = StopReport),
        (status = 500, description = "No thread could be started for the stop", body = ErrorBody),
    )
)]
pub async fn stop(State(app): State<Arc<App>>) -> Result<Json<StopReport>, ApiError> {
    let targets = app.runs.cancel_all();
    let (tx, rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("momastage-serve-stop".to_owned())
        .spawn(move || {
            let stopped: Vec<RunStop> = targets
                .into_iter()
                .map(|(run, robot)| {
                    let s = robot.make_safe();
                    RunStop {
                        run,
                        ok: s.ok(),
                        devices: s
                            .devices
                            .iter()
                            .map(|d| DeviceStop {
                                device: d.device.clone(),
                                action: d.action.clone(),
                                error: d.error.clone(),
                            })
                            .collect(),
                    }
                })
                .collect();
            let _ = tx.send(stopped);
        })
        .map_err(|e| ApiError::internal(format!("no thread to stop the robot: {e}")))?;
    let stopped = rx
        .await
        .map_err(|_| ApiError::internal("making the robot safe panicked"))?;
    Ok(Json(StopReport {
        ok: stopped.iter().all(|s| s.ok),
        stopped,
    }))
}
