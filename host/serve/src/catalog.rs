//! What the server describes without a robot: the plugins and their
//! nodes, the graph, the scene and its tasks. Read once from a session
//! opened at start, so these requests never wait for a session.

use std::sync::Arc;

use momastage_core::session::Session;
use momastage_runtime::world::PluginKind;
use momastage_scene::Scene;
use momastage_ssg as ssg;
use serde::Serialize;
use utoipa::ToSchema;

/// A loaded plugin and the nodes it serves.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct PluginView {
    pub name: String,
    pub version: String,
    pub description: String,
    /// `skill` or `vlm-adapter`.
    pub kind: String,
    pub file: String,
    /// BLAKE3 of the component's bytes.
    pub digest: String,
    /// The node ids it serves (skills only).
    pub nodes: Vec<String>,
}

/// A task of the scene.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TaskView {
    pub id: String,
    /// `easy`, `medium` or `hard`.
    pub tier: String,
    pub instruction: String,
    /// The human-authored reference sequence.
    pub ground_truth: Vec<String>,
}

/// The scene the server plans and runs in.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SceneView {
    pub name: String,
    pub description: String,
    pub grippers: Vec<String>,
    pub regions: Vec<String>,
    pub objects: Vec<String>,
    pub receptacles: Vec<String>,
    pub tasks: Vec<TaskView>,
}

/// The scene served, and the scenes built into the host.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ScenesView {
    /// The scene this server plans and runs in.
    pub current: String,
    /// The built-in scene names.
    pub builtin: Vec<String>,
}

/// Everything the catalogue routes answer from.
#[derive(Debug)]
pub struct Catalog {
    pub scene: Scene,
    pub graph: Arc<ssg::SkillGraph>,
    pub initial: ssg::RobotState,
    pub plugins: Vec<PluginView>,
    /// Every node of the graph, as the graph's JSON document has it.
    pub graph_json: serde_json::Value,
    pub dot: String,
    pub scene_view: SceneView,
    /// Adapter plugins by name, and the configuration's adapters.
    pub adapters: Vec<String>,
}

impl Catalog {
    /// Read the catalogue of `session`; `configured` are the
    /// configuration's adapter names.
    ///
    /// # Errors
    /// The scene's initial state or the graph's JSON cannot be made.
    pub fn of(session: &Session, configured: Vec<String>) -> Result<Catalog, String> {
        let scene = session.scene().clone();
        let graph = session.graph().clone();
        let initial = scene.initial_state().map_err(|e| e.to_string())?;
        let plugins: Vec<PluginView> = session
            .plugins()
            .plugins
            .iter()
            .map(|p| PluginView {
                name: p.info.name.clone(),
                version: p.info.version.clone(),
                description: p.info.description.clone(),
                kind: p.kind.world().to_owned(),
                file: p.file.display().to_string(),
                digest: p.digest.clone(),
                nodes: p.nodes.iter().map(|n| n.id.to_string()).collect(),
            })
            .collect();
        let mut adapters: Vec<String> = session
            .plugins()
            .plugins
            .iter()
            .filter(|p| p.kind == PluginKind::Adapter)
            .map(|p| p.info.name.clone())
            .chain(configured)
            .collect();
        adapters.sort();
        adapters.dedup();
        let graph_json = serde_json::to_value(graph.document()).map_err(|e| e.to_string())?;
        let dot = graph.to_dot(None);
        let scene_view = scene_view(&scene);
        Ok(Catalog {
            scene,
            graph,
            initial,
            plugins,
            graph_json,
            dot,
            scene_view,
            adapters,
        })
    }

    /// The scene's task `id`.
    pub fn task(&self, id: &str) -> Option<&TaskView> {
        self.scene_view.tasks.iter().find(|t| t.id == id)
    }

    /// The scene's task ids, for error messages.
    pub fn task_ids(&self) -> String {
        let ids: Vec<&str> = self
            .scene_view
            .tasks
            .iter()
            .map(|t| t.id.as_str())
            .collect();
        ids.join(", ")
    }
}

fn scene_view(scene: &Scene) -> SceneView {
    SceneView {
        name: scene.name.clone(),
        description: scene.description.clone(),
        grippers: scene.embodiment.grippers.clone(),
        regions: scene.regions.iter().map(|r| r.name.clone()).collect(),
        objects: scene.objects.iter().map(|o| o.name.clone()).collect(),
        receptacles: scene.receptacles.iter().map(|r| r.name.clone()).collect(),
        tasks: scene
            .tasks()
            .iter()
            .map(|t| TaskView {
                id: t.id.clone(),
                tier: t.tier.as_str().to_owned(),
                instruction: t.instruction.clone(),
                ground_truth: t.ground_truth.clone(),
            })
            .collect(),
    }
}
