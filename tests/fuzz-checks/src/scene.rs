//! Scene files (TOML).

use momastage_scene::Scene;

/// Any text: a scene that parses and validates answers every accessor
/// documented as never failing for a validated scene, and its tasks' goals,
/// ground-truth plans and goal checks on the initial state succeed.
///
/// # Panics
/// When parsing panics or a validated scene fails one of those accessors.
pub fn check_scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(scene) = Scene::parse(text, "fuzz") else {
        return;
    };
    scene
        .vocabulary()
        .unwrap_or_else(|e| panic!("vocabulary of a validated scene: {e}"));
    let state = scene
        .initial_state()
        .unwrap_or_else(|e| panic!("initial state of a validated scene: {e}"));
    scene
        .scene_edges()
        .unwrap_or_else(|e| panic!("edges of a validated scene: {e}"));
    for task in scene.tasks() {
        let goals = task
            .goals()
            .unwrap_or_else(|e| panic!("goals of a validated task: {e}"));
        for g in &goals {
            let _ = g.holds(&state);
        }
        task.ground_truth()
            .unwrap_or_else(|e| panic!("ground truth of a validated task: {e}"));
        task.reached(&state)
            .unwrap_or_else(|e| panic!("goal check of a validated task: {e}"));
    }
    scene
        .graph_builder(Vec::new())
        .unwrap_or_else(|e| panic!("graph builder of a validated scene: {e}"));
}
