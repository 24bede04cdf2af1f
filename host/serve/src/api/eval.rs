//! The evaluation report (of the results database given to `serve --eval`):
//! its tables as JSON, the HTML page and each SVG plot. The report is
//! computed from the database at each request, so an evaluation still
//! running shows its episodes so far.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Path, State};
use axum::http::header::CONTENT_TYPE;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use super::App;
use crate::body::{ApiError, ErrorBody};

/// An evaluation's report as the server shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Provenance, per-cell metrics and tables, JSON.
    pub report: serde_json::Value,
    /// The HTML page.
    pub page: String,
    /// Each plot: file name, SVG.
    pub plots: Vec<(String, String)>,
}

/// Where `/eval` reports come from (the CLI reads a results database).
pub trait EvalSource: Send + Sync + 'static {
    /// The report as the results stand now.
    ///
    /// # Errors
    /// The results cannot be read or hold no protocol; the message
    /// reaches the client.
    fn report(&self) -> Result<EvalReport, String>;
}

/// The report, on a blocking thread.
async fn report_of(app: &App) -> Result<EvalReport, ApiError> {
    let source = app.eval.clone().ok_or_else(|| {
        ApiError::not_found(
            "no evaluation results are served: start the server with `serve --eval <results.sqlite>`",
        )
    })?;
    tokio::task::spawn_blocking(move || source.report().map_err(ApiError::internal))
        .await
        .map_err(|e| ApiError::internal(format!("reading the results failed: {e}")))?
}

/// The evaluation's report and the plots it draws.
#[derive(Debug, Serialize, ToSchema)]
pub struct EvalView {
    /// Provenance, per-cell metrics and the paper's tables.
    #[schema(value_type = Object)]
    pub report: serde_json::Value,
    /// The plots' names, each served at `/eval/plots/{name}`.
    pub plots: Vec<String>,
}

/// The evaluation's tables and metrics, and the names of its plots.
#[utoipa::path(
    get,
    path = "/eval",
    responses(
        (status = 200, body = EvalView),
        (status = 404, description = "The server was started without `--eval`", body = ErrorBody),
    )
)]
pub async fn tables(State(app): State<Arc<App>>) -> Result<Json<EvalView>, ApiError> {
    let report = report_of(&app).await?;
    let plots = report.plots.into_iter().map(|(n, _)| n).collect();
    Ok(Json(EvalView {
        report: report.report,
        plots,
    }))
}

/// The evaluation's HTML page: provenance, tables, plots inline.
#[utoipa::path(
    get,
    path = "/eval/report.html",
    responses(
        (status = 200, content_type = "text/html", body = String),
        (status = 404, body = ErrorBody),
    )
)]
pub async fn page(State(app): State<Arc<App>>) -> Result<Response, ApiError> {
    let report = report_of(&app).await?;
    Ok(([(CONTENT_TYPE, "text/html; charset=utf-8")], report.page).into_response())
}

/// One plot of the evaluation, SVG.
#[utoipa::path(
    get,
    path = "/eval/plots/{name}",
    params(("name" = String, Path, description = "A plot's name, as `/eval` lists them")),
    responses(
        (status = 200, content_type = "image/svg+xml", body = String),
        (status = 404, body = ErrorBody),
    )
)]
pub async fn plot(
    State(app): State<Arc<App>>,
    Path(name): Path<String>,
) -> Result<Response, ApiError> {
    let report = report_of(&app).await?;
    let plots = report.plots;
    let names: Vec<&str> = plots.iter().map(|(n, _)| n.as_str()).collect();
    let Some((_, svg)) = plots.iter().find(|(n, _)| *n == name) else {
        return Err(ApiError::not_found(format!(
            "no plot {name:?} (plots: {})",
            if names.is_empty() {
                "none yet".to_owned()
            } else {
                names.join(", ")
            }
        ))
        .field("name"));
    };
    Ok(([(CONTENT_TYPE, "image/svg+xml")], svg.clone()).into_response())
}
