//! The routes, the state they share, and the OpenAPI document generated
//! from the handlers' annotations.

pub(crate) mod dashboard;
pub(crate) mod eval;
pub(crate) mod history;
pub(crate) mod planning;
pub(crate) mod runs;
pub(crate) mod stop;

use std::sync::Arc;

use axum::Json;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Path, Request, State};
use axum::http::header::CONTENT_TYPE;
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use tracing::Instrument as _;
use utoipa::OpenApi;

use self::eval::{EvalSource, EvalView};
use self::history::{HistoryRun, Snapshot, StoredEvent};
use self::planning::{AttemptView, PlanRequest, PlanResponse, VerifyRequest, VerifyResponse};
use self::runs::{RunRequest, RunView, Runs};
use self::stop::{DeviceStop, RunStop, StopReport};
use crate::SessionSource;
use crate::auth::{self, Token};
use crate::body::{ApiError, ErrorBody};
use crate::catalog::{Catalog, PluginView, SceneView, ScenesView, TaskView};

/// What every handler shares. Nothing here is locked for longer than a
/// copy: slow work (planning, a run) happens on threads of its own.
pub struct App {
    pub catalog: Catalog,
    pub source: Arc<dyn SessionSource>,
    pub runs: Runs,
    /// The evaluation `/eval` reports, when one was given.
    pub eval: Option<Arc<dyn EvalSource>>,
}

impl std::fmt::Debug for App {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("App")
            .field("scene", &self.catalog.scene.name)
            .finish_non_exhaustive()
    }
}

#[derive(OpenApi)]
#[openapi(
    info(title = "MoMaStage host", description = "Plan, verify, run and stop tasks of a mobile manipulator constrained by a Skill-State Graph."),
    paths(
        plugins, nodes, graph, graph_dot, scenes, scene, tasks, task,
        planning::plan, planning::verify,
        runs::start, runs::list, runs::get, runs::cancel, runs::events,
        history::list, history::get, eval::tables, eval::page, eval::plot,
        stop::stop, openapi_json,
    ),
    components(schemas(
        ErrorBody, PluginView, SceneView, ScenesView, TaskView, PlanRequest, PlanResponse,
        AttemptView, VerifyRequest, VerifyResponse, RunRequest, RunView, StopReport, RunStop,
        DeviceStop, HistoryRun, StoredEvent, Snapshot, EvalView,
    )),
    modifiers(&BearerAuth),
    security(("bearer" = [])),
)]
struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

/// The OpenAPI 3 document of every route.
#[must_use]
pub fn openapi() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The router over `app`, every API request checked against `token` when
/// one is set, bodies past `body_limit` bytes refused. The dashboard's
/// page and assets (`/`, `/assets/…`) are not API routes and are left out
/// of the OpenAPI document; every other route is in it. The page and its
/// assets are the same bytes for everyone, compiled into the binary, with
/// no robot data and no control: they are served without the token, so a
/// browser can load the dashboard, which then asks for the token and sends
/// it with every API request it makes.
pub fn router(app: Arc<App>, token: Option<Token>, body_limit: usize) -> Router {
    let api = Router::new()
        .route("/plugins", get(plugins))
        .route("/nodes", get(nodes))
        .route("/graph", get(graph))
        .route("/graph/dot", get(graph_dot))
        .route("/scenes", get(scenes))
        .route("/scene", get(scene))
        .route("/tasks", get(tasks))
        .route("/tasks/{id}", get(task))
        .route("/plan", post(planning::plan))
        .route("/verify", post(planning::verify))
        .route("/runs", post(runs::start).get(runs::list))
        .route("/runs/{id}", get(runs::get))
        .route("/runs/{id}/cancel", post(runs::cancel))
        .route("/runs/{id}/events", get(runs::events))
        .route("/history", get(history::list))
        .route("/history/{id}", get(history::get))
        .route("/eval", get(eval::tables))
        .route("/eval/report.html", get(eval::page))
        .route("/eval/plots/{name}", get(eval::plot))
        .route("/stop", post(stop::stop))
        .route("/openapi.json", get(openapi_json))
        .fallback(not_found)
        .with_state(app.clone())
        .layer(DefaultBodyLimit::max(body_limit));
    let api = match token {
        Some(t) => api.layer(middleware::from_fn_with_state(t, auth::require)),
        None => api,
    };
    dashboard::routes()
        .with_state(app)
        .merge(api)
        .layer(middleware::from_fn(traced))
}

/// Each request in a span of the host's `tracing` subscriber.
async fn traced(request: Request, next: Next) -> Response {
    let span =
        tracing::info_span!("request", method = %request.method(), path = %request.uri().path());
    async move {
        let response = next.run(request).await;
        tracing::info!(status = response.status().as_u16(), "answered");
        response
    }
    .instrument(span)
    .await
}

async fn not_found(request: Request) -> ApiError {
    ApiError::not_found(format!(
        "no route {} {} (see /openapi.json)",
        request.method(),
        request.uri().path()
    ))
}

/// The loaded plugins and the node ids each serves.
#[utoipa::path(get, path = "/plugins", responses((status = 200, body = Vec<PluginView>)))]
async fn plugins(State(app): State<Arc<App>>) -> Json<Vec<PluginView>> {
    Json(app.catalog.plugins.clone())
}

/// Every node of the graph with its precondition and delta.
#[utoipa::path(get, path = "/nodes", responses((status = 200, body = Vec<Object>)))]
async fn nodes(State(app): State<Arc<App>>) -> Json<serde_json::Value> {
    Json(app.catalog.graph_json["nodes"].clone())
}

/// The Skill-State Graph as its JSON document (nodes, edges, vocabulary).
#[utoipa::path(get, path = "/graph", responses((status = 200, body = Object)))]
async fn graph(State(app): State<Arc<App>>) -> Json<serde_json::Value> {
    Json(app.catalog.graph_json.clone())
}

/// The Skill-State Graph in Graphviz DOT.
#[utoipa::path(
    get,
    path = "/graph/dot",
    responses((status = 200, content_type = "text/vnd.graphviz", body = String))
)]
async fn graph_dot(State(app): State<Arc<App>>) -> Response {
    (
        [(CONTENT_TYPE, "text/vnd.graphviz")],
        app.catalog.dot.clone(),
    )
        .into_response()
}

/// The scene served and the built-in scenes.
#[utoipa::path(get, path = "/scenes", responses((status = 200, body = ScenesView)))]
async fn scenes(State(app): State<Arc<App>>) -> Json<ScenesView> {
    Json(ScenesView {
        current: app.catalog.scene.name.clone(),
        builtin: momastage_scene::BUILTIN
            .iter()
            .map(|(n, _)| (*n).to_owned())
            .collect(),
    })
}

/// The scene served: regions, objects, receptacles, grippers, tasks.
#[utoipa::path(get, path = "/scene", responses((status = 200, body = SceneView)))]
async fn scene(State(app): State<Arc<App>>) -> Json<SceneView> {
    Json(app.catalog.scene_view.clone())
}

/// The scene's tasks.
#[utoipa::path(get, path = "/tasks", responses((status = 200, body = Vec<TaskView>)))]
async fn tasks(State(app): State<Arc<App>>) -> Json<Vec<TaskView>> {
    Json(app.catalog.scene_view.tasks.clone())
}

/// One task of the scene.
#[utoipa::path(
    get,
    path = "/tasks/{id}",
    params(("id" = String, Path, description = "The task's id")),
    responses((status = 200, body = TaskView), (status = 404, body = ErrorBody))
)]
async fn task(
    State(app): State<Arc<App>>,
    Path(id): Path<String>,
) -> Result<Json<TaskView>, ApiError> {
    app.catalog.task(&id).cloned().map(Json).ok_or_else(|| {
        ApiError::not_found(format!(
            "no task {id:?} in scene {} (tasks: {})",
            app.catalog.scene.name,
            app.catalog.task_ids()
        ))
        .field("id")
    })
}

/// This document.
#[utoipa::path(get, path = "/openapi.json", responses((status = 200, body = Object)))]
async fn openapi_json() -> Json<utoipa::openapi::OpenApi> {
    Json(openapi())
}
