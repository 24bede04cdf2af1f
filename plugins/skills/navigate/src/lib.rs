//! Semantic navigation skills: `navigate-from-<a>-to-<b>` for each route
//! between scene regions.
//!
//! Routes come from the scene's `routes` setting for this plugin
//! (`"a>b, b>a"`); without it, every ordered pair of regions is a route.
//! Each node requires the robot in `a` and moves it to `b`.
//!
//! Execution drives the base to the region's goal pose on odometry: turn
//! toward the goal, drive with a proportional controller, turn to the goal
//! heading once within the position tolerance (and keep turning unless the
//! base drifts to three times the tolerance). The velocity is re-sent every
//! 50 ms; the base is stopped on every way out. A robot that stops making
//! progress for 3 s within a phase (distance while driving, heading error
//! while turning to the goal heading) is `blocked`; one that runs out of
//! its time budget reports `timeout`.

use momastage_sdk::drive;
use momastage_sdk::prelude::*;

#[derive(Default)]
struct Navigate {
    routes: Vec<(String, String)>,
}

fn node_id(from: &str, to: &str) -> String {
    format!("navigate-from-{from}-to-{to}")
}

fn parse_routes(text: &str, regions: &[String]) -> Result<Vec<(String, String)>, String> {
    let mut routes = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let Some((a, b)) = part.split_once('>') else {
            return Err(format!("routes: {part:?} is not of the form from>to"));
        };
        let (a, b) = (a.trim(), b.trim());
        for r in [a, b] {
            if !regions.iter().any(|x| x == r) {
                return Err(format!("routes: {r} is not a region of the scene"));
            }
        }
        if a == b {
            return Err(format!("routes: {part:?} goes nowhere"));
        }
        routes.push((a.to_owned(), b.to_owned()));
    }
    Ok(routes)
}

impl Skill for Navigate {
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        let regions: Vec<String> = scene.regions.iter().map(|r| r.name.clone()).collect();
        self.routes = match scene.settings.iter().find(|s| s.key == "routes") {
            Some(s) => parse_routes(&s.value, &regions)?,
            None => regions
                .iter()
                .flat_map(|a| {
                    regions
                        .iter()
                        .filter(move |b| *b != a)
                        .map(move |b| (a.clone(), b.clone()))
                })
                .collect(),
        };
        Ok(self
            .routes
            .iter()
            .map(|(a, b)| {
                node::semantic(
                    node_id(a, b),
                    format!("drive the base from the {a} to the {b}"),
                )
                .in_region(a)
                .moves(a, b)
                .budget_ms(60_000)
                .build()
            })
            .collect())
    }

    fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
        let Some((_, to)) = self
            .routes
            .iter()
            .find(|(a, b)| node_id(a, b) == node.as_str())
        else {
            return Err(Failure::new(
                FailureKind::Other,
                format!("{node} is not a route of this scene"),
            ));
        };
        let goal = base::region_goal(to)?;
        log::info(&format!(
            "{node}: driving to ({:.2}, {:.2})",
            goal.x, goal.y
        ));
        let odom = drive::to_pose(&goal)?;
        Ok(Success::new(format!("arrived at the {to}"))
            .observed("base-x", odom.pose.x, "m")
            .observed("base-y", odom.pose.y, "m")
            .observed("base-theta", odom.pose.theta, "rad"))
    }
}

momastage_sdk::export_skill!(Navigate);
