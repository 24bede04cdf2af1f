//! The bundled scenes with the real built skill components: node lists,
//! graph sizes, and every task's ground truth verified from the scene's
//! initial state.

use std::path::Path;
use std::sync::OnceLock;

use momastage_runtime::engine::Runtime;
use momastage_runtime::plugin::{LoadReport, Loader};
use momastage_scene::{BUILTIN, Scene, Tier};
use momastage_ssg::{GraphStats, LintKind, SkillGraph, SkillKind, SkillNode};
use momastage_tests::plugins_dir;

fn cache() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| tempfile::tempdir().expect("tempdir"))
        .path()
}

fn load(scene: &Scene) -> LoadReport {
    let runtime = Runtime::new(Some(cache().to_owned())).expect("runtime");
    let loader = Loader::new(&runtime).expect("loader");
    let report = loader
        .load_dir(&plugins_dir(), Some(scene))
        .expect("plugin folder readable");
    assert!(
        report.failures.is_empty(),
        "{}: {:?}",
        scene.name,
        report.failures
    );
    // The bundled Rust skill library and the adapters; the Python and
    // JavaScript examples beside them add nodes of their own.
    let examples: Vec<String> = ["plugins/skills-py", "plugins/skills-js"]
        .iter()
        .filter_map(|d| std::fs::read_dir(momastage_tests::root().join(d)).ok())
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let mut report = report;
    report.plugins.retain(|p| {
        let stem = p.file.file_stem().map(|s| s.to_string_lossy().into_owned());
        !stem.is_some_and(|s| examples.contains(&s))
    });
    report
}

/// The scene's graph over the nodes the real components declare.
fn graph(scene: &Scene) -> SkillGraph {
    scene
        .graph_builder(load(scene).nodes())
        .expect("builder")
        .build()
        .unwrap_or_else(|e| panic!("{}: graph does not build: {e}", scene.name))
}

fn ids(graph: &SkillGraph, kind: SkillKind) -> Vec<String> {
    graph
        .nodes()
        .iter()
        .filter(|n| n.kind == kind)
        .map(|n| n.id.to_string())
        .collect()
}

fn node<'a>(graph: &'a SkillGraph, id: &str) -> &'a SkillNode {
    graph.node(id).unwrap_or_else(|| panic!("no node {id}"))
}

fn builtin(name: &str) -> Scene {
    Scene::load(name).expect("built-in scene")
}

/// Every ground truth verifies from the initial state, reaches its goals,
/// and its semantic transitions are edges of the graph.
fn check_tasks(scene: &Scene, graph: &SkillGraph) {
    let c0 = scene.initial_state().expect("initial state");
    for task in scene.tasks() {
        let plan = task.ground_truth().expect("ground truth");
        let verified = graph
            .verify(&c0, &plan)
            .unwrap_or_else(|r| panic!("{} {}: {r:?}", scene.name, task.id));
        assert!(
            task.reached(&verified.final_state).expect("goals"),
            "{} {}: the ground truth ends in {:?}, short of the goals",
            scene.name,
            task.id,
            verified.final_state
        );
        assert!(
            !task.reached(&c0).expect("goals"),
            "{} {}: the goals hold before anything runs",
            scene.name,
            task.id
        );
        for pair in plan.windows(2) {
            assert!(
                graph.has_edge(pair[0].node.as_str(), pair[1].node.as_str()),
                "{} {}: {} -> {} is no edge",
                scene.name,
                task.id,
                pair[0].node,
                pair[1].node
            );
        }
    }
}

/// Declared edges are all derivable and every semantic node can run.
fn check_lint(scene: &Scene, graph: &SkillGraph) {
    let c0 = scene.initial_state().expect("initial state");
    let findings: Vec<String> = graph
        .lint_from(&[c0], 200_000)
        .into_iter()
        .filter(|l| {
            matches!(
                l.kind,
                LintKind::EdgeNeverTaken | LintKind::UnsatisfiablePrecondition
            ) || (l.kind == LintKind::Unreachable
                && graph.node(l.node.as_str()).map(|n| n.kind) == Some(SkillKind::Semantic))
        })
        .map(|l| l.message)
        .collect();
    assert!(findings.is_empty(), "{}: {findings:#?}", scene.name);
}

#[test]
fn kitchen_has_the_published_graph() {
    let scene = builtin("cobot-magic-kitchen");
    let g = graph(&scene);
    let semantic = ids(&g, SkillKind::Semantic);
    let picks = semantic.iter().filter(|i| i.contains("-arm-pick-")).count();
    let places = semantic
        .iter()
        .filter(|i| i.contains("-arm-place-"))
        .count();
    let navs = semantic
        .iter()
        .filter(|i| i.starts_with("navigate-from-"))
        .count();
    assert_eq!((picks, places, navs), (6, 6, 4), "{semantic:?}");
    let actions = ids(&g, SkillKind::Action);
    assert_eq!(actions.len(), 22, "{actions:?}");
    let stats: GraphStats = g.stats();
    assert_eq!(stats.nodes, 38);
    assert_eq!(stats.semantic_edges, 63);
    assert_eq!(stats.declared_edges, 63);

    // Derivation alone, over the same nodes, admits every feasible
    // transition; the published graph is a subset of it.
    let derived = SkillGraph::builder()
        .nodes(g.nodes().to_vec())
        .vocabulary(scene.vocabulary().expect("vocabulary"))
        .build()
        .expect("derived graph");
    assert_eq!(derived.stats().semantic_edges, 186);
    for (from, to, _) in g.edges() {
        assert!(
            derived.has_edge(from.as_str(), to.as_str()),
            "{from} -> {to}"
        );
    }

    let pick = node(&g, "left-arm-pick-blue-plate");
    assert_eq!(
        pick.precondition.to_string(),
        "free(left), here(blue-plate)"
    );
    assert_eq!(pick.delta.to_string(), "ADD(left, blue-plate)");
    assert_eq!(
        node(&g, "right-arm-place-cup").precondition.to_string(),
        "holding(right, cup)"
    );
    assert!(
        g.node("right-arm-pick-blue-plate").is_none(),
        "the plate is a left-arm object"
    );
    assert_eq!(
        node(&g, "left-arm-release-held-object")
            .precondition
            .to_string(),
        "holding(left, *)"
    );
    assert_eq!(
        node(&g, "return-to-pantry").delta.to_string(),
        "MOVE(* -> pantry)"
    );

    let tiers = |t: Tier| scene.tasks().iter().filter(|x| x.tier == t).count();
    assert!(tiers(Tier::Easy) >= 3 && tiers(Tier::Medium) >= 3 && tiers(Tier::Hard) >= 3);
    for task in scene.tasks() {
        let n = task.ground_truth.len();
        let range = match task.tier {
            Tier::Easy => 3..=6,
            Tier::Medium => 8..=13,
            Tier::Hard => 14..=20,
        };
        assert!(range.contains(&n), "{} has {n} steps", task.id);
    }
    check_tasks(&scene, &g);
    check_lint(&scene, &g);
}

#[test]
fn hard_kitchen_tasks_use_both_arms_and_cross_regions() {
    let scene = builtin("cobot-magic-kitchen");
    for task in scene.tasks().iter().filter(|t| t.tier == Tier::Hard) {
        let steps = &task.ground_truth;
        assert!(
            steps.iter().any(|s| s.starts_with("left-arm-")),
            "{}",
            task.id
        );
        assert!(
            steps.iter().any(|s| s.starts_with("right-arm-")),
            "{}",
            task.id
        );
        // Both stores are visited, and something crosses between regions.
        for store in ["cupboard", "pantry"] {
            assert!(
                steps.iter().any(|s| s.ends_with(&format!("-to-{store}"))),
                "{} never goes to the {store}",
                task.id
            );
        }
        assert!(steps.len() >= 14, "{}", task.id);
    }
}

/// A simulation setup: scene, semantic-node range, semantic-edge range,
/// the full task and its number of subtasks.
type Setup = (
    &'static str,
    (usize, usize),
    (usize, usize),
    &'static str,
    usize,
);

const SIMULATION: &[Setup] = &[
    ("tidy-house-per-object", (1, 19), (1, 36), "tidy-house", 20),
    ("tidy-house-agnostic", (3, 7), (4, 12), "tidy-house", 20),
    (
        "prepare-groceries-per-object",
        (1, 19),
        (1, 36),
        "prepare-groceries",
        12,
    ),
    (
        "prepare-groceries-agnostic",
        (3, 7),
        (4, 12),
        "prepare-groceries",
        12,
    ),
    ("set-table-per-object", (1, 19), (1, 36), "set-table", 16),
    ("set-table-agnostic", (3, 7), (4, 12), "set-table", 16),
];

#[test]
fn simulation_graphs_are_within_the_stated_sizes() {
    for &(name, nodes, edges, full, subtasks) in SIMULATION {
        let scene = builtin(name);
        let g = graph(&scene);
        let s = g.stats();
        assert!(
            (nodes.0..=nodes.1).contains(&s.semantic_nodes),
            "{name}: {} semantic nodes {:?}",
            s.semantic_nodes,
            ids(&g, SkillKind::Semantic)
        );
        assert!(
            (edges.0..=edges.1).contains(&s.semantic_edges),
            "{name}: {} semantic edges",
            s.semantic_edges
        );
        assert_eq!(
            scene.task(full).map(|t| t.ground_truth.len()),
            Some(subtasks),
            "{name}"
        );
        check_tasks(&scene, &g);
        check_lint(&scene, &g);
    }
}

#[test]
fn simulation_structures_follow_the_reference_tasks() {
    let kind = |step: &str| {
        let node = step.split('(').next().unwrap_or(step);
        ["navigate", "pick", "place", "open", "close"]
            .into_iter()
            .find(|k| node.starts_with(k))
            .unwrap_or("other")
    };
    for (name, pattern, times) in [
        (
            "tidy-house-per-object",
            &["navigate", "pick", "navigate", "place"][..],
            5,
        ),
        (
            "tidy-house-agnostic",
            &["navigate", "pick", "navigate", "place"][..],
            5,
        ),
        (
            "prepare-groceries-agnostic",
            &["navigate", "pick", "navigate", "place"][..],
            3,
        ),
        (
            "set-table-per-object",
            &[
                "navigate", "open", "navigate", "pick", "navigate", "place", "navigate", "close",
            ][..],
            2,
        ),
        (
            "set-table-agnostic",
            &[
                "navigate", "open", "navigate", "pick", "navigate", "place", "navigate", "close",
            ][..],
            2,
        ),
    ] {
        let scene = builtin(name);
        let full = &scene.tasks()[0];
        let kinds: Vec<&str> = full.ground_truth.iter().map(|s| kind(s)).collect();
        assert_eq!(kinds, pattern.repeat(times), "{name}");
    }
}

#[test]
fn set_table_picks_need_the_receptacle_open() {
    let g = graph(&builtin("set-table-per-object"));
    let pre = node(&g, "pick-yogurt").precondition.to_string();
    for part in ["free(right)", "set(fridge-open)", "here(yogurt)"] {
        assert!(pre.contains(part), "{pre}");
    }
    assert_eq!(
        node(&g, "open-fridge").precondition.to_string(),
        "at(fridge-front), free(right), unset(fridge-open)"
    );
    assert_eq!(
        node(&g, "close-kitchen-drawer").delta.to_string(),
        "UNSET(kitchen-drawer-open)"
    );

    // Skipping the open is caught at the pick.
    let scene = builtin("set-table-per-object");
    let c0 = scene.initial_state().expect("c0");
    let plan = momastage_ssg::parse_plan(
        "navigate-from-dining-table-to-fridge-front\nnavigate-from-fridge-front-to-fridge\npick-yogurt",
    )
    .expect("plan");
    let unchecked = SkillGraph::builder()
        .nodes(g.nodes().to_vec())
        .vocabulary(scene.vocabulary().expect("vocabulary"))
        .build()
        .expect("derived graph");
    let rejection = unchecked.verify(&c0, &plan).expect_err("fridge closed");
    assert!(
        rejection.conflicts[0].message.contains("fridge-open"),
        "{}",
        rejection.conflicts[0].message
    );
}

/// `set-table-agnostic` with pick-place's `receptacle-picks =
/// "per-receptacle"`: the ground truths reach into the fridge and the
/// drawer with `pick-from-<receptacle>`, which requires it open.
fn guarded_set_table() -> Scene {
    let (_, text) = BUILTIN
        .iter()
        .find(|(n, _)| *n == "set-table-agnostic")
        .expect("built-in scene");
    let text = text
        .replace(
            "[plugins.pick-place]\nmode = \"agnostic\"\n",
            "[plugins.pick-place]\nmode = \"agnostic\"\nreceptacle-picks = \"per-receptacle\"\n",
        )
        .replace(
            "\"pick(object=yogurt)\"",
            "\"pick-from-fridge(object=yogurt)\"",
        )
        .replace(
            "\"pick(object=spoon)\"",
            "\"pick-from-kitchen-drawer(object=spoon)\"",
        )
        .replace(
            "\"navigate\" = [\"open-fridge\", \"pick\",",
            "\"navigate\" = [\"open-fridge\", \"pick\", \"pick-from-fridge\", \"pick-from-kitchen-drawer\",",
        )
        .replace(
            "\"pick\" = [\"navigate\"]\n",
            "\"pick\" = [\"navigate\"]\n\"pick-from-fridge\" = [\"navigate\"]\n\"pick-from-kitchen-drawer\" = [\"navigate\"]\n",
        );
    assert!(
        text.contains("per-receptacle")
            && text.contains("\"pick-from-kitchen-drawer\" = [")
            && text.contains("pick-from-kitchen-drawer(object=spoon)"),
        "the bundled scene changed shape"
    );
    Scene::parse(&text, "set-table-agnostic with per-receptacle picks").expect("scene")
}

#[test]
fn the_shared_agnostic_pick_needs_the_receptacle_its_object_is_in_open() {
    // The bundled agnostic scene keeps one shared pick (7 semantic nodes),
    // which declares the receptacle requirement of contract 0.2.0; the
    // host resolves it through the scene's receptacles.
    let shared = builtin("set-table-agnostic");
    let g = graph(&shared);
    assert_eq!(
        node(&g, "pick").precondition.to_string(),
        "free(right), set(receptacle-of($object)), here($object)"
    );
    assert_eq!(
        node(&g, "place").precondition.to_string(),
        "holding(right, $object), set(receptacle-here())"
    );
    let c0 = shared.initial_state().expect("c0");
    let reject = |text: &str| {
        let plan = momastage_ssg::parse_plan(text).expect("plan");
        let r = g.verify(&c0, &plan).expect_err("rejected");
        r.conflicts[0].clone()
    };
    let c = reject("navigate(to=fridge)\npick(object=yogurt)");
    assert_eq!(
        c.message,
        "step 2 pick: flag fridge-open is clear, requires set (yogurt is in the fridge)"
    );
    assert_eq!(
        (c.variable.as_str(), c.required.as_str(), c.held.as_str()),
        ("flag:fridge-open", "set", "clear")
    );
    let c = reject("navigate(to=drawer)\npick(object=spoon)");
    assert!(
        c.message.contains("(spoon is in the kitchen drawer)"),
        "{}",
        c.message
    );
    // Opened first, it verifies.
    let opened = momastage_ssg::parse_plan(
        "navigate(to=fridge-front)\nopen-fridge\nnavigate(to=fridge)\npick(object=yogurt)",
    )
    .expect("plan");
    g.verify(&c0, &opened)
        .expect("verifies with the fridge open");
    assert_eq!(ids(&g, SkillKind::Semantic).len(), 7);
}

#[test]
fn agnostic_picks_can_require_the_receptacle_open() {
    let scene = guarded_set_table();
    let g = graph(&scene);
    assert_eq!(
        node(&g, "pick-from-fridge").precondition.to_string(),
        "at(fridge), free(right), set(fridge-open), here($object)"
    );
    assert_eq!(
        node(&g, "pick-from-kitchen-drawer")
            .precondition
            .to_string(),
        "at(drawer), free(right), set(kitchen-drawer-open), here($object)"
    );
    assert_eq!(
        node(&g, "pick").precondition.to_string(),
        "in(dining-table | fridge-front | drawer-front), free(right), here($object)"
    );
    assert_eq!(
        node(&g, "regrasp-from-fridge").precondition.to_string(),
        "at(fridge), free(right), set(fridge-open), here($object)"
    );
    // One pick per receptacle more than the shared configuration.
    assert_eq!(ids(&g, SkillKind::Semantic).len(), 9);
    check_tasks(&scene, &g);
    check_lint(&scene, &g);

    // Skipping the open is caught at the pick; the shared pick no longer
    // reaches inside.
    let c0 = scene.initial_state().expect("c0");
    for plan in [
        "navigate(to=fridge)\npick-from-fridge(object=yogurt)",
        "navigate(to=fridge)\npick(object=yogurt)",
        "navigate(to=fridge)\nregrasp-from-fridge(object=yogurt)",
    ] {
        let plan = momastage_ssg::parse_plan(plan).expect("plan");
        let rejection = g.verify(&c0, &plan).expect_err("the fridge is closed");
        let message = &rejection.conflicts[0].message;
        assert!(
            message.contains("fridge-open") || message.contains("fridge"),
            "{message}"
        );
    }
}

#[test]
fn every_builtin_scene_loads_every_plugin() {
    for (name, _) in BUILTIN {
        let scene = builtin(name);
        let g = graph(&scene);
        assert!(g.stats().action_nodes >= 10, "{name}: {:?}", g.stats());
    }
}

/// Topology extraction keeps what each task needs: for every task of
/// every bundled scene, the semantic steps of its ground truth lie inside
/// the subgraph extracted from its instruction, and the ground truth
/// verifies on a graph of the extracted nodes (with every action skill)
/// alone.
#[test]
fn every_ground_truth_lies_inside_its_extracted_topology() {
    for (name, _) in BUILTIN {
        let scene = builtin(name);
        let g = graph(&scene);
        let vocabulary = scene.vocabulary().expect("vocabulary");
        let c0 = scene.initial_state().expect("initial state");
        for task in scene.tasks() {
            let topology = g.extract_topology(&task.instruction, &vocabulary, c0.region.as_ref());
            let kept: std::collections::BTreeSet<&str> =
                topology.nodes.iter().map(|n| n.as_str()).collect();
            let plan = task.ground_truth().expect("ground truth");
            let missing: Vec<&str> = plan
                .iter()
                .map(|s| s.node.as_str())
                .filter(|n| node(&g, n).kind == SkillKind::Semantic && !kept.contains(n))
                .collect();
            assert!(
                missing.is_empty(),
                "{name} {}: {missing:?} are outside the topology extracted from {:?}",
                task.id,
                task.instruction
            );
            let sub: Vec<SkillNode> = g
                .nodes()
                .iter()
                .filter(|n| n.kind == SkillKind::Action || kept.contains(n.id.as_str()))
                .cloned()
                .collect();
            let sub = scene
                .graph_builder(sub)
                .expect("builder")
                .build()
                .unwrap_or_else(|e| panic!("{name} {}: the subgraph does not build: {e}", task.id));
            sub.verify(&c0, &plan)
                .unwrap_or_else(|r| panic!("{name} {}: on the subgraph: {r}", task.id));
        }
    }
}

mod execution {
    //! Ground truths executed open loop on the simulated robot with the
    //! real skill components: the simulated world, not the symbolic
    //! replay, says where the objects end up.

    use std::sync::Arc;

    use momastage_backend::setup::{self, SimSetup};
    use momastage_backend::world::{Forced, ObjectLocation};
    use momastage_core::session;
    use momastage_runtime::caps::Robot;
    use momastage_runtime::engine::Runtime;
    use momastage_runtime::skills::{FailureKind, SkillRunner, StepOutcome};
    use momastage_scene::Scene;
    use momastage_ssg::{Goal, Occupancy, Plan, parse_plan};

    use super::{builtin, cache, plugins_dir};

    struct Episode {
        outcomes: Vec<(String, StepOutcome)>,
        objects: std::collections::BTreeMap<String, ObjectLocation>,
        flags: std::collections::BTreeMap<String, bool>,
        region: Option<String>,
    }

    /// With `drive_with_base_motion`, each `navigate-from-<a>-to-<b>` step
    /// runs as base-motion's `return-to-<b>` (same end region).
    fn execute(
        scene_name: &str,
        task: &str,
        forced: Vec<Forced>,
        drive_with_base_motion: bool,
        limit: usize,
    ) -> Episode {
        let scene = builtin(scene_name);
        let plan = scene
            .task(task)
            .expect("task")
            .ground_truth()
            .expect("ground truth");
        execute_plan(&scene, &plan, forced, drive_with_base_motion, limit)
    }

    /// Run `plan` step by step until a step fails.
    fn execute_plan(
        scene: &Scene,
        plan: &Plan,
        forced: Vec<Forced>,
        drive_with_base_motion: bool,
        limit: usize,
    ) -> Episode {
        let scene = scene.clone();
        // The runner instantiates the components loading compiled: one engine.
        let runtime = Runtime::new(Some(cache().to_owned())).expect("runtime");
        let report = session::load_plugins(&runtime, &plugins_dir(), &scene).expect("plugins");
        let graph = session::graph(&report, &scene).expect("graph");
        let sim = setup::simulated(&scene, &SimSetup::default()).expect("simulated robot");
        sim.world.force(forced);
        let robot: Arc<dyn Robot> = sim.robot.clone();
        let mut runner =
            SkillRunner::new(&runtime, &report.plugins, robot, Some(&scene)).expect("runner");
        let mut outcomes = Vec::new();
        for step in plan.iter().take(limit) {
            let id = match (
                drive_with_base_motion,
                step.node.as_str().split_once("-to-"),
            ) {
                (true, Some((_, to))) if step.node.as_str().starts_with("navigate-from-") => {
                    format!("return-to-{to}")
                }
                _ => step.node.to_string(),
            };
            let node = graph.node(&id).expect("node").clone();
            sim.world.begin_step(&node, &step.args);
            let outcome = runner.execute(&node, &step.args);
            let ok = outcome.ok();
            sim.world.end_step(ok);
            outcomes.push((id, outcome));
            if !ok {
                break;
            }
        }
        Episode {
            outcomes,
            objects: sim.world.objects(),
            flags: sim.world.flags(),
            region: sim.world.true_region(),
        }
    }

    /// Every step succeeds and the world meets the task's goals.
    fn reaches_goals(scene_name: &str, task: &str, drive_with_base_motion: bool) {
        reaches_goals_in(&builtin(scene_name), task, drive_with_base_motion);
    }

    fn reaches_goals_in(scene: &Scene, task: &str, drive_with_base_motion: bool) {
        let scene_name = &scene.name;
        let t = scene.task(task).expect("task");
        let plan = t.ground_truth().expect("ground truth");
        let ep = execute_plan(scene, &plan, Vec::new(), drive_with_base_motion, usize::MAX);
        for (node, o) in &ep.outcomes {
            assert!(o.ok(), "{scene_name} {task}: {node} failed: {o:?}");
        }
        assert_eq!(ep.outcomes.len(), t.ground_truth.len());
        for goal in t.goals().expect("goals") {
            match goal {
                Goal::ObjectAt(p) => assert_eq!(
                    ep.objects.get(p.object.as_str()),
                    Some(&ObjectLocation::Resting(p.region.to_string())),
                    "{scene_name} {task}: {}",
                    p.object
                ),
                Goal::RobotAt(r) => assert_eq!(ep.region.as_deref(), Some(r.as_str())),
                Goal::AllGrippersFree => assert!(
                    !ep.objects
                        .values()
                        .any(|l| matches!(l, ObjectLocation::Held(_))),
                    "{scene_name} {task}: {:?}",
                    ep.objects
                ),
                Goal::Flag(f) => assert_eq!(
                    ep.flags.get(f.flag.as_str()).copied().unwrap_or(false),
                    f.value,
                    "{scene_name} {task}: {}",
                    f.flag
                ),
                Goal::Gripper(g) => {
                    let held = ep.objects.iter().find_map(|(o, l)| {
                        (*l == ObjectLocation::Held(g.gripper.to_string())).then_some(o.as_str())
                    });
                    match &g.occupancy {
                        Occupancy::Free => assert_eq!(held, None, "{scene_name} {task}"),
                        Occupancy::Holding(o) => {
                            assert_eq!(held, Some(o.as_str()), "{scene_name} {task}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn kitchen_easy_task_reaches_its_goals() {
        reaches_goals("cobot-magic-kitchen", "easy-clear-table-to-cupboard", false);
    }

    #[test]
    fn kitchen_hard_task_reaches_its_goals() {
        reaches_goals("cobot-magic-kitchen", "hard-hand-over-bread", false);
    }

    /// Open the fridge, reach in and take the yogurt: receptacle and pick
    /// skills on the single arm.
    #[test]
    fn single_arm_opens_the_fridge_and_picks() {
        let ep = execute("set-table-per-object", "fetch-yogurt", Vec::new(), true, 4);
        for (node, o) in &ep.outcomes {
            assert!(o.ok(), "{node} failed: {o:?}");
        }
        assert_eq!(ep.outcomes.len(), 4);
        assert_eq!(
            ep.objects.get("yogurt"),
            Some(&ObjectLocation::Held("right".to_owned()))
        );
    }

    /// The long drives of the house scenes, by base-motion's controller
    /// (`return-to-<region>` in place of each route): after the drive back
    /// to the table the base turns about 160 degrees in place to the goal
    /// heading, longer than the stall window.
    #[test]
    fn single_arm_tasks_reach_their_goals() {
        reaches_goals("set-table-per-object", "fetch-yogurt", true);
        reaches_goals("prepare-groceries-per-object", "put-milk-away", true);
        reaches_goals("tidy-house-per-object", "tidy-mug", true);
    }

    /// The same drives by the route controller of `navigate`.
    #[test]
    fn single_arm_tasks_reach_their_goals_on_routes() {
        reaches_goals("set-table-per-object", "fetch-yogurt", false);
        reaches_goals("prepare-groceries-per-object", "put-milk-away", false);
        reaches_goals("tidy-house-per-object", "tidy-mug", false);
    }

    /// The world keeps what is in a closed receptacle out of reach: the
    /// shared agnostic pick, which verification lets reach into the closed
    /// fridge, closes on nothing.
    #[test]
    fn a_pick_inside_a_closed_fridge_closes_on_nothing() {
        let scene = builtin("set-table-agnostic");
        let plan = parse_plan("navigate(to=fridge)\npick(object=yogurt)").expect("plan");
        let ep = execute_plan(&scene, &plan, Vec::new(), false, usize::MAX);
        let (node, outcome) = ep.outcomes.last().expect("a step ran");
        assert_eq!(node, "pick");
        assert_eq!(
            outcome.failure,
            Some(FailureKind::GraspMissed),
            "{outcome:?}"
        );
        assert_eq!(
            ep.objects.get("yogurt"),
            Some(&ObjectLocation::Resting("fridge".to_owned()))
        );
        assert_eq!(ep.flags.get("fridge-open"), Some(&false));
    }

    /// The per-receptacle agnostic picks run the ground truth to its goals.
    #[test]
    fn agnostic_per_receptacle_picks_reach_their_goals() {
        reaches_goals_in(&super::guarded_set_table(), "fetch-yogurt", false);
    }

    #[test]
    fn a_missed_grasp_is_reported_and_loses_nothing() {
        let ep = execute(
            "cobot-magic-kitchen",
            "easy-plate-to-cupboard",
            vec![Forced::GraspMiss { step: 0 }],
            false,
            usize::MAX,
        );
        let (node, outcome) = ep.outcomes.last().expect("a step ran");
        assert_eq!(node, "left-arm-pick-blue-plate");
        assert_eq!(
            outcome.failure,
            Some(FailureKind::GraspMissed),
            "{outcome:?}"
        );
        assert!(
            outcome.message.contains("closed on nothing"),
            "{}",
            outcome.message
        );
        assert_eq!(
            ep.objects.get("blue-plate"),
            Some(&ObjectLocation::Resting("dining-table".to_owned()))
        );
        assert_eq!(ep.objects.len(), 4, "nothing duplicated or lost");
    }

    #[test]
    fn a_force_limit_ends_the_pick_as_fle() {
        let ep = execute(
            "cobot-magic-kitchen",
            "easy-bread-to-table",
            vec![Forced::ForceLimit { step: 1 }],
            false,
            usize::MAX,
        );
        let (node, outcome) = ep.outcomes.last().expect("a step ran");
        assert_eq!(node, "left-arm-pick-bread");
        assert_eq!(
            outcome.failure,
            Some(FailureKind::ForceLimit),
            "{outcome:?}"
        );
    }
}
