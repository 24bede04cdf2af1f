//! Scene files: the regions of a workspace with their floor geometry, the
//! objects and receptacles in it, the embodiment, per-plugin settings,
//! optional edge overrides for the Skill-State Graph, and the tasks set in
//! the scene with their goals and ground-truth skill sequences.
//!
//! A scene is one TOML document; tasks live in the same file, so a scene
//! and its tasks always travel together (the bundled scenes are in
//! `scenes/`):
//!
//! ```toml
//! name = "my-kitchen"                     # kebab-case, unique
//! description = "one line"
//!
//! [embodiment]
//! name = "cobot-magic"
//! grippers = ["left", "right"]            # one or more, in order
//! arms = ["left", "right"]
//! start-region = "table"                  # where every task starts
//! gripper-stroke = 0.07                   # optional, metres: objects must be narrower
//!
//! [[regions]]
//! name = "table"
//! aliases = ["dining table"]
//! area = { min = [0.0, 0.0], max = [1.0, 1.0] }   # metres, map frame
//! goal = { x = 0.5, y = 0.5, theta = 0.0 }         # where the base stands
//!
//! [[objects]]
//! name = "milk"
//! aliases = ["carton"]
//! region = "fridge"                       # where it rests at the start
//! width = 0.06                            # graspable width, metres
//! inside = "fridge"                       # optional: a receptacle it sits in
//!
//! [[receptacles]]
//! name = "fridge"
//! region = "fridge-door"                  # where the robot stands to open or close it
//! reach-region = "fridge"                 # optional: where it reaches inside (default: region)
//! flag = "fridge-open"                    # the scene flag its state is
//! open = false                            # initially (default false)
//!
//! flags = ["lights-on"]                   # further flags; receptacle flags are added
//!
//! [plugins.navigate]                      # settings for the plugin file navigate.wasm
//! routes = "table>fridge-door, fridge-door>table"
//!
//! [edges]                                 # optional: the declared semantic edges
//! pick-milk = ["navigate-from-fridge-to-table"]
//!
//! [[tasks]]
//! id = "fetch-milk"
//! tier = "easy"                           # easy | medium | hard
//! instruction = "Bring the milk to the table."
//! goals = [
//!     { object = "milk", at = "table" },  # the object rests in the region
//!     { robot-at = "table" },             # the robot is in the region
//!     { grippers-free = true },           # every gripper is free
//!     { gripper = "left", holds = "cup" },# one gripper holds an object ...
//!     { gripper = "left", free = true },  # ... or nothing
//!     { flag = "fridge-open", value = false },
//! ]
//! ground-truth = ["navigate-from-table-to-fridge-door", "pick(object=milk)"]
//! ```
//!
//! # What the parts mean
//!
//! - **Initial state** ([`Scene::initial_state`]): the robot in
//!   `start-region`, every gripper free, objects at their `region`,
//!   receptacle flags as `open` says. Every task starts there.
//! - **Plugin settings** ([`Scene::settings_for`]): the `[plugins.<file
//!   stem>]` table, as text, followed by scene facts every plugin gets:
//!   `receptacle.<name> = "<region> <reach-region> <flag>"` for each
//!   receptacle and `inside.<object> = "<flag>"` for each object inside one.
//! - **Edges** ([`Scene::scene_edges`]): when present, `[edges]` lists every
//!   semantic node's successors (a node left out has none); the graph then
//!   uses these instead of derivation for semantic-to-semantic transitions.
//!   Transitions into and out of action skills stay derived.
//! - **Tasks** ([`Scene::tasks`], [`Scene::task`]): goals mirror
//!   [`ssg::Goal`] ([`Task::goals`]), the ground truth is an [`ssg::Plan`]
//!   ([`Task::ground_truth`]) written one step per string in the notation of
//!   [`ssg::parse_plan`] (`node` or `node(param=value, …)`).
//!
//! # Configurations
//!
//! A scene fixes one skill configuration through its plugin settings: the
//! simulation setups come as one scene per configuration, e.g.
//! `tidy-house-per-object` (one node per object and action) and
//! `tidy-house-agnostic` (object-agnostic nodes with parameters), with the
//! same geometry and tasks.
//!
//! The scenes bundled with the platform ([`BUILTIN`]) are embedded in the
//! binary and can be named instead of given as a path.
//!
//! # Errors
//!
//! Parsing names the file and the field: `scene scenes/x.toml: invalid:
//! tasks[2] (fetch-milk).goals[0]: object milk is not an object of the
//! scene`.

use std::collections::{BTreeMap, HashSet};
use std::path::Path;

use momastage_ssg::{
    self as ssg, FlagId, GripperId, ObjectId, Occupancy, ReceptacleId, RegionId, RobotState,
    SceneVocabulary, SkillId,
};
use serde::Deserialize;

mod error;

use error::{At as _, bail, rule};
pub use error::{Error, Result};

/// The scenes embedded in the binary, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    (
        "cobot-magic-kitchen",
        include_str!("../../../scenes/cobot-magic-kitchen.toml"),
    ),
    (
        "tidy-house-per-object",
        include_str!("../../../scenes/tidy-house-per-object.toml"),
    ),
    (
        "tidy-house-agnostic",
        include_str!("../../../scenes/tidy-house-agnostic.toml"),
    ),
    (
        "prepare-groceries-per-object",
        include_str!("../../../scenes/prepare-groceries-per-object.toml"),
    ),
    (
        "prepare-groceries-agnostic",
        include_str!("../../../scenes/prepare-groceries-agnostic.toml"),
    ),
    (
        "set-table-per-object",
        include_str!("../../../scenes/set-table-per-object.toml"),
    ),
    (
        "set-table-agnostic",
        include_str!("../../../scenes/set-table-agnostic.toml"),
    ),
];

/// The scene the host uses when none is named.
pub const DEFAULT_SCENE: &str = "cobot-magic-kitchen";

/// A parsed and validated scene.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub embodiment: Embodiment,
    #[serde(default)]
    pub regions: Vec<Region>,
    #[serde(default)]
    pub objects: Vec<Object>,
    #[serde(default)]
    pub receptacles: Vec<Receptacle>,
    /// Every flag of the scene; receptacle flags are added on parsing.
    #[serde(default)]
    pub flags: Vec<String>,
    /// Settings per plugin name, passed to that plugin's `describe`.
    #[serde(default)]
    pub plugins: BTreeMap<String, BTreeMap<String, toml::Value>>,
    /// Declared semantic successors per node, when the scene overrides
    /// derivation.
    #[serde(default)]
    pub edges: Option<BTreeMap<String, Vec<String>>>,
    #[serde(default)]
    pub tasks: Vec<Task>,
}

/// The robot the scene is set up for.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Embodiment {
    #[serde(default)]
    pub name: String,
    pub grippers: Vec<String>,
    #[serde(default)]
    pub arms: Vec<String>,
    /// Where the robot starts a task.
    pub start_region: Option<String>,
    /// The grippers' full opening, metres; every object must be narrower.
    #[serde(default)]
    pub gripper_stroke: Option<f64>,
}

/// An axis-aligned rectangle on the floor, metres.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Area {
    /// Whether the point lies inside (edges included).
    #[must_use]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.min[0] && x <= self.max[0] && y >= self.min[1] && y <= self.max[1]
    }
}

/// A planar pose, metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose2d {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub theta: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Region {
    pub name: String,
    #[serde(default)]
    pub aliases: Vec<String>,
    pub area: Area,
    /// Where the base stands to work in the region.
    pub goal: Pose2d,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Object {
    pub name: String,
    #[serde(default)]
    pub aliases: Vec<String>,
    /// Where it rests at the start.
    pub region: Option<String>,
    /// Graspable width, metres.
    pub width: Option<f64>,
    /// The receptacle it sits in at the start, if any; picking it needs the
    /// receptacle open.
    #[serde(default)]
    pub inside: Option<String>,
}

/// Something that opens and closes: a fridge, a drawer. Its state is a
/// scene flag.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Receptacle {
    pub name: String,
    #[serde(default)]
    pub aliases: Vec<String>,
    /// Where the robot stands to open or close it.
    pub region: String,
    /// Where the robot stands to reach inside; the same region when absent.
    #[serde(default)]
    pub reach_region: Option<String>,
    /// The flag that is set while it is open.
    pub flag: String,
    /// Whether it is open at the start.
    #[serde(default)]
    pub open: bool,
}

impl Receptacle {
    /// Where the robot reaches inside.
    #[must_use]
    pub fn reach_region(&self) -> &str {
        self.reach_region.as_deref().unwrap_or(&self.region)
    }
}

/// How hard a task is, by horizon and structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Tier {
    /// About 5 steps, one region change or none.
    Easy,
    /// About 11 steps.
    Medium,
    /// About 17 steps: cross-region navigation, object transfer, dual-arm.
    Hard,
}

impl Tier {
    /// The tier's name as written in scene files.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Tier::Easy => "easy",
            Tier::Medium => "medium",
            Tier::Hard => "hard",
        }
    }
}

/// A task set in the scene.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Task {
    pub id: String,
    pub tier: Tier,
    /// The natural-language instruction given to the planner.
    pub instruction: String,
    /// Every goal must hold at the end.
    pub goals: Vec<GoalSpec>,
    /// The human-authored reference sequence, one step per string.
    pub ground_truth: Vec<String>,
}

/// One goal condition as written in a scene file; exactly one of the forms
/// in the module docs.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct GoalSpec {
    pub object: Option<String>,
    pub at: Option<String>,
    pub robot_at: Option<String>,
    pub grippers_free: Option<bool>,
    pub gripper: Option<String>,
    pub holds: Option<String>,
    pub free: Option<bool>,
    pub flag: Option<String>,
    pub value: Option<bool>,
}

impl GoalSpec {
    /// The goal as the SSG states it.
    ///
    /// # Errors
    /// When the fields do not form exactly one goal, or a name is malformed.
    pub fn to_goal(&self) -> Result<ssg::Goal> {
        let g = self;
        let used = |fields: &[bool]| fields.iter().filter(|x| **x).count();
        let all = [
            g.object.is_some(),
            g.at.is_some(),
            g.robot_at.is_some(),
            g.grippers_free.is_some(),
            g.gripper.is_some(),
            g.holds.is_some(),
            g.free.is_some(),
            g.flag.is_some(),
            g.value.is_some(),
        ];
        let goal = match self {
            GoalSpec {
                object: Some(o),
                at: Some(r),
                ..
            } if used(&all) == 2 => ssg::Goal::ObjectAt(ssg::Placement {
                object: ObjectId::new(o.clone())?,
                region: RegionId::new(r.clone())?,
            }),
            GoalSpec {
                robot_at: Some(r), ..
            } if used(&all) == 1 => ssg::Goal::RobotAt(RegionId::new(r.clone())?),
            GoalSpec {
                grippers_free: Some(true),
                ..
            } if used(&all) == 1 => ssg::Goal::AllGrippersFree,
            GoalSpec {
                gripper: Some(gr),
                holds: Some(o),
                ..
            } if used(&all) == 2 => ssg::Goal::Gripper(ssg::GripperState {
                gripper: GripperId::new(gr.clone())?,
                occupancy: Occupancy::Holding(ObjectId::new(o.clone())?),
            }),
            GoalSpec {
                gripper: Some(gr),
                free: Some(true),
                ..
            } if used(&all) == 2 => ssg::Goal::Gripper(ssg::GripperState {
                gripper: GripperId::new(gr.clone())?,
                occupancy: Occupancy::Free,
            }),
            GoalSpec {
                flag: Some(f),
                value: Some(v),
                ..
            } if used(&all) == 2 => ssg::Goal::Flag(ssg::FlagValue {
                flag: FlagId::new(f.clone())?,
                value: *v,
            }),
            _ => bail!(
                "not a goal: write one of {{ object, at }}, {{ robot-at }}, {{ grippers-free = true }}, \
                 {{ gripper, holds }}, {{ gripper, free = true }}, {{ flag, value }}"
            ),
        };
        Ok(goal)
    }
}

impl Task {
    /// The goal conditions.
    ///
    /// # Errors
    /// Never for a task of a validated scene.
    pub fn goals(&self) -> Result<Vec<ssg::Goal>> {
        self.goals
            .iter()
            .enumerate()
            .map(|(i, g)| g.to_goal().at(|| format!("task {}: goals[{i}]", self.id)))
            .collect()
    }

    /// The ground-truth sequence as a plan.
    ///
    /// # Errors
    /// Never for a task of a validated scene.
    pub fn ground_truth(&self) -> Result<ssg::Plan> {
        let mut plan = ssg::Plan::default();
        for (i, text) in self.ground_truth.iter().enumerate() {
            let step = ssg::parse_plan(text)
                .map_err(Error::from)
                .and_then(|p| match p.0.as_slice() {
                    [one] => Ok(one.clone()),
                    _ => Err(rule!("{text:?} is not exactly one step")),
                })
                .at(|| format!("task {}: ground-truth[{i}]", self.id))?;
            plan.push(step);
        }
        Ok(plan)
    }

    /// True when every goal holds in `state`.
    ///
    /// # Errors
    /// Never for a task of a validated scene.
    pub fn reached(&self, state: &RobotState) -> Result<bool> {
        Ok(self.goals()?.iter().all(|g| g.holds(state)))
    }
}

impl Scene {
    /// Parse and validate scene text; `origin` names it in errors.
    ///
    /// # Errors
    /// A TOML error with its line, or the first validation problem, naming
    /// the field.
    pub fn parse(text: &str, origin: &str) -> Result<Scene> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| Error::Syntax {
            origin: origin.to_owned(),
            source: Box::new(e),
        })?;
        scene.validate().map_err(|e| Error::Invalid {
            origin: origin.to_owned(),
            source: Box::new(e),
        })?;
        for r in &scene.receptacles {
            if !scene.flags.contains(&r.flag) {
                scene.flags.push(r.flag.clone());
            }
        }
        Ok(scene)
    }

    /// A built-in scene by name, or a scene file by path.
    ///
    /// # Errors
    /// When the name is neither a built-in scene nor a readable file, or the
    /// scene is invalid.
    pub fn load(name_or_path: &str) -> Result<Scene> {
        if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Scene::parse(text, name_or_path);
        }
        let path = Path::new(name_or_path);
        if path.exists() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::Read {
                path: path.to_owned(),
                source: e,
            })?;
            return Scene::parse(&text, &path.display().to_string());
        }
        let known: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
        Err(Error::Unknown {
            name: name_or_path.to_owned(),
            known: known.join(", "),
        })
    }

    fn validate(&self) -> Result<()> {
        momastage_ssg::check_name("scene", &self.name)?;
        self.validate_grippers()?;
        let regions = self.validate_regions()?;
        self.validate_start_region(&regions)?;
        self.validate_flags()?;
        let receptacles = self.validate_receptacles(&regions)?;
        self.validate_objects(&regions, &receptacles)?;
        self.validate_plugins()?;
        self.validate_edges()?;
        self.validate_tasks()
    }

    /// `embodiment.grippers` and `embodiment.gripper-stroke`.
    fn validate_grippers(&self) -> Result<()> {
        if self.embodiment.grippers.is_empty() {
            bail!("embodiment.grippers: the embodiment needs at least one gripper");
        }
        let mut grippers = HashSet::new();
        for (i, g) in self.embodiment.grippers.iter().enumerate() {
            momastage_ssg::check_name("gripper", g).at(|| format!("embodiment.grippers[{i}]"))?;
            if !grippers.insert(g.as_str()) {
                bail!("embodiment.grippers[{i}]: gripper {g} is listed twice");
            }
        }
        if let Some(s) = self.embodiment.gripper_stroke
            && !(s.is_finite() && s > 0.0)
        {
            bail!("embodiment.gripper-stroke: must be a positive number of metres");
        }
        Ok(())
    }

    /// The region names, once each region and then the goals as a whole check out.
    fn validate_regions(&self) -> Result<HashSet<&str>> {
        let mut regions = HashSet::new();
        for (i, r) in self.regions.iter().enumerate() {
            momastage_ssg::check_name("region", &r.name).at(|| format!("regions[{i}].name"))?;
            if !regions.insert(r.name.as_str()) {
                bail!("regions[{i}]: region {} is defined twice", r.name);
            }
            Self::validate_region_area(i, r)?;
        }
        self.validate_goals_unambiguous()?;
        Ok(regions)
    }

    /// A region's area and goal: ordered, finite, and the goal inside the area.
    fn validate_region_area(i: usize, r: &Region) -> Result<()> {
        let a = r.area;
        if !(a.min[0] < a.max[0] && a.min[1] < a.max[1]) {
            bail!(
                "regions[{i}] ({}): area.min must be below area.max on both axes",
                r.name
            );
        }
        if ![
            a.min[0],
            a.min[1],
            a.max[0],
            a.max[1],
            r.goal.x,
            r.goal.y,
            r.goal.theta,
        ]
        .iter()
        .all(|v| v.is_finite())
        {
            bail!("regions[{i}] ({}): coordinates must be finite", r.name);
        }
        if !a.contains(r.goal.x, r.goal.y) {
            bail!(
                "regions[{i}] ({}): goal ({}, {}) lies outside the region's area",
                r.name,
                r.goal.x,
                r.goal.y
            );
        }
        Ok(())
    }

    /// A goal inside two areas would make odometry ambiguous there.
    fn validate_goals_unambiguous(&self) -> Result<()> {
        for (i, r) in self.regions.iter().enumerate() {
            if let Some(first) = self.region_at(r.goal.x, r.goal.y)
                && first.name != r.name
            {
                bail!(
                    "regions[{i}] ({}): goal ({}, {}) also lies in region {}, which comes first",
                    r.name,
                    r.goal.x,
                    r.goal.y,
                    first.name
                );
            }
        }
        Ok(())
    }

    fn validate_start_region(&self, regions: &HashSet<&str>) -> Result<()> {
        if let Some(start) = &self.embodiment.start_region
            && !regions.contains(start.as_str())
        {
            bail!("embodiment.start-region: {start} is not a region of the scene");
        }
        Ok(())
    }

    fn validate_flags(&self) -> Result<()> {
        let mut flags: HashSet<&str> = HashSet::new();
        for (i, f) in self.flags.iter().enumerate() {
            momastage_ssg::check_name("flag", f).at(|| format!("flags[{i}]"))?;
            if !flags.insert(f.as_str()) {
                bail!("flags[{i}]: flag {f} is listed twice");
            }
        }
        Ok(())
    }

    /// The receptacle names, once every receptacle checks out.
    fn validate_receptacles(&self, regions: &HashSet<&str>) -> Result<HashSet<&str>> {
        let mut receptacles = HashSet::new();
        for (i, r) in self.receptacles.iter().enumerate() {
            let at = |field: &str| format!("receptacles[{i}] ({}).{field}", r.name);
            momastage_ssg::check_name("receptacle", &r.name)
                .at(|| format!("receptacles[{i}].name"))?;
            if !receptacles.insert(r.name.as_str()) {
                bail!("receptacles[{i}]: receptacle {} is defined twice", r.name);
            }
            if !regions.contains(r.region.as_str()) {
                bail!(
                    "{}: {} is not a region of the scene",
                    at("region"),
                    r.region
                );
            }
            if !regions.contains(r.reach_region()) {
                bail!(
                    "{}: {} is not a region of the scene",
                    at("reach-region"),
                    r.reach_region()
                );
            }
            momastage_ssg::check_name("flag", &r.flag).at(|| at("flag"))?;
            if self.receptacles[..i].iter().any(|o| o.flag == r.flag) {
                bail!(
                    "{}: flag {} belongs to another receptacle",
                    at("flag"),
                    r.flag
                );
            }
        }
        Ok(receptacles)
    }

    fn validate_objects(&self, regions: &HashSet<&str>, receptacles: &HashSet<&str>) -> Result<()> {
        let mut objects = HashSet::new();
        for (i, o) in self.objects.iter().enumerate() {
            momastage_ssg::check_name("object", &o.name).at(|| format!("objects[{i}].name"))?;
            if !objects.insert(o.name.as_str()) {
                bail!("objects[{i}]: object {} is defined twice", o.name);
            }
            if regions.contains(o.name.as_str()) || receptacles.contains(o.name.as_str()) {
                bail!(
                    "objects[{i}] ({}): the name is already a region or receptacle",
                    o.name
                );
            }
            if let Some(r) = &o.region
                && !regions.contains(r.as_str())
            {
                bail!(
                    "objects[{i}] ({}): region {r} is not a region of the scene",
                    o.name
                );
            }
            self.validate_object_width(i, o)?;
            self.validate_object_inside(i, o)?;
        }
        Ok(())
    }

    fn validate_object_width(&self, i: usize, o: &Object) -> Result<()> {
        if let Some(w) = o.width
            && !(w.is_finite() && w > 0.0)
        {
            bail!(
                "objects[{i}] ({}): width must be a positive number of metres",
                o.name
            );
        }
        if let (Some(w), Some(s)) = (o.width, self.embodiment.gripper_stroke)
            && w >= s
        {
            bail!(
                "objects[{i}] ({}): width {w} m does not fit the gripper stroke of {s} m",
                o.name
            );
        }
        Ok(())
    }

    fn validate_object_inside(&self, i: usize, o: &Object) -> Result<()> {
        if let Some(inside) = &o.inside {
            let Some(rec) = self.receptacles.iter().find(|r| &r.name == inside) else {
                bail!(
                    "objects[{i}] ({}).inside: {inside} is not a receptacle of the scene",
                    o.name
                );
            };
            if o.region.as_deref() != Some(rec.reach_region()) {
                bail!(
                    "objects[{i}] ({}).region: an object inside {inside} rests in its reach region {}",
                    o.name,
                    rec.reach_region()
                );
            }
        }
        Ok(())
    }

    fn validate_plugins(&self) -> Result<()> {
        for (plugin, settings) in &self.plugins {
            for key in settings.keys() {
                if key.starts_with("receptacle.") || key.starts_with("inside.") {
                    bail!(
                        "plugins.{plugin}.{key}: keys starting receptacle. or inside. are scene facts, set from [[receptacles]] and objects"
                    );
                }
            }
        }
        Ok(())
    }

    fn validate_edges(&self) -> Result<()> {
        if let Some(edges) = &self.edges {
            for (from, to) in edges {
                momastage_ssg::check_name("skill", from).at(|| format!("edges.{from}"))?;
                for (j, t) in to.iter().enumerate() {
                    momastage_ssg::check_name("skill", t).at(|| format!("edges.{from}[{j}]"))?;
                }
            }
        }
        Ok(())
    }

    fn validate_tasks(&self) -> Result<()> {
        let mut tasks = HashSet::new();
        for (i, t) in self.tasks.iter().enumerate() {
            momastage_ssg::check_name("task", &t.id).at(|| format!("tasks[{i}].id"))?;
            if !tasks.insert(t.id.as_str()) {
                bail!("tasks[{i}]: task {} is defined twice", t.id);
            }
            self.validate_task(i, t)?;
        }
        Ok(())
    }

    /// One task's instruction, goals and ground truth.
    fn validate_task(&self, i: usize, t: &Task) -> Result<()> {
        let at = |field: &str| format!("tasks[{i}] ({}).{field}", t.id);
        if t.instruction.trim().is_empty() {
            bail!("{}: the instruction is empty", at("instruction"));
        }
        if t.goals.is_empty() {
            bail!("{}: a task needs at least one goal", at("goals"));
        }
        for (j, g) in t.goals.iter().enumerate() {
            let field = at(&format!("goals[{j}]"));
            let goal = g.to_goal().at(|| field.clone())?;
            self.check_goal(&goal).at(|| field.clone())?;
        }
        if t.ground_truth.is_empty() {
            bail!("{}: the ground truth is empty", at("ground-truth"));
        }
        t.ground_truth()
            .map_err(|e| rule!("{}", e.root()))
            .at(|| at("ground-truth"))?;
        Ok(())
    }

    fn check_goal(&self, goal: &ssg::Goal) -> Result<()> {
        let region = |r: &RegionId| {
            if self.regions.iter().any(|x| x.name == r.as_str()) {
                Ok(())
            } else {
                Err(rule!("region {r} is not a region of the scene"))
            }
        };
        let object = |o: &ObjectId| {
            if self.objects.iter().any(|x| x.name == o.as_str()) {
                Ok(())
            } else {
                Err(rule!("object {o} is not an object of the scene"))
            }
        };
        match goal {
            ssg::Goal::ObjectAt(p) => {
                object(&p.object)?;
                region(&p.region)
            }
            ssg::Goal::RobotAt(r) => region(r),
            ssg::Goal::AllGrippersFree => Ok(()),
            ssg::Goal::Gripper(g) => {
                if !self
                    .embodiment
                    .grippers
                    .iter()
                    .any(|x| x == g.gripper.as_str())
                {
                    bail!("gripper {} is not a gripper of the embodiment", g.gripper);
                }
                match &g.occupancy {
                    Occupancy::Holding(o) => object(o),
                    Occupancy::Free => Ok(()),
                }
            }
            ssg::Goal::Flag(f) => {
                let known = self.flags.iter().any(|x| x == f.flag.as_str())
                    || self.receptacles.iter().any(|r| r.flag == f.flag.as_str());
                if known {
                    Ok(())
                } else {
                    Err(rule!("flag {} is not a flag of the scene", f.flag))
                }
            }
        }
    }

    /// The names the SSG validates metadata against.
    ///
    /// # Errors
    /// Never for a validated scene; names are checked again on conversion.
    pub fn vocabulary(&self) -> Result<SceneVocabulary> {
        let mut v = SceneVocabulary::default();
        for r in &self.regions {
            let aliases: Vec<&str> = r.aliases.iter().map(String::as_str).collect();
            v = v.region(RegionId::new(r.name.clone())?, &aliases);
        }
        for o in &self.objects {
            let aliases: Vec<&str> = o.aliases.iter().map(String::as_str).collect();
            let region = o.region.clone().map(RegionId::new).transpose()?;
            v = v.object(ObjectId::new(o.name.clone())?, &aliases, region);
        }
        for g in &self.embodiment.grippers {
            v = v.gripper(GripperId::new(g.clone())?);
        }
        for f in &self.flags {
            v = v.flag(FlagId::new(f.clone())?);
        }
        for r in &self.receptacles {
            if !self.flags.contains(&r.flag) {
                v = v.flag(FlagId::new(r.flag.clone())?);
            }
            // The contents rest where the robot reaches in.
            let aliases: Vec<&str> = r.aliases.iter().map(String::as_str).collect();
            let reach = r.reach_region.as_ref().unwrap_or(&r.region).clone();
            v = v.receptacle(
                ReceptacleId::new(r.name.clone())?,
                &aliases,
                FlagId::new(r.flag.clone())?,
                Some(RegionId::new(reach)?),
            );
        }
        for o in &self.objects {
            if let Some(r) = &o.inside {
                v = v.inside(
                    &ObjectId::new(o.name.clone())?,
                    ReceptacleId::new(r.clone())?,
                );
            }
        }
        Ok(v)
    }

    /// The state every task of the scene starts from: the robot in the
    /// start region, every gripper free, objects at their regions,
    /// receptacle flags as the scene says.
    ///
    /// # Errors
    /// Never for a validated scene.
    pub fn initial_state(&self) -> Result<RobotState> {
        let region = self
            .embodiment
            .start_region
            .clone()
            .map(RegionId::new)
            .transpose()?;
        let mut s = self.vocabulary()?.initial_state(region);
        for r in &self.receptacles {
            s.flags.insert(FlagId::new(r.flag.clone())?, r.open);
        }
        Ok(s)
    }

    /// The declared semantic edges, when the scene overrides derivation.
    ///
    /// # Errors
    /// Never for a validated scene.
    pub fn scene_edges(&self) -> Result<Option<Vec<ssg::Edge>>> {
        let Some(edges) = &self.edges else {
            return Ok(None);
        };
        let mut out = Vec::new();
        for (from, to) in edges {
            for t in to {
                out.push(ssg::Edge::new(
                    SkillId::new(from.clone())?,
                    SkillId::new(t.clone())?,
                ));
            }
        }
        Ok(Some(out))
    }

    /// A graph builder over `nodes` with this scene's vocabulary and edge
    /// overrides: what the host builds the scene's SSG with.
    ///
    /// # Errors
    /// Never for a validated scene.
    pub fn graph_builder(
        &self,
        nodes: impl IntoIterator<Item = ssg::SkillNode>,
    ) -> Result<ssg::GraphBuilder> {
        let nodes: Vec<ssg::SkillNode> = nodes.into_iter().collect();
        let known: std::collections::HashSet<&str> = nodes.iter().map(|n| n.id.as_str()).collect();
        // Edges between nodes no loaded plugin serves are left out: a
        // subset of the plugins still gets the scene's edges among them.
        let edges = self.scene_edges()?.map(|edges| {
            edges
                .into_iter()
                .filter(|e| known.contains(e.from.as_str()) && known.contains(e.to.as_str()))
                .collect::<Vec<_>>()
        });
        let mut b = ssg::SkillGraph::builder()
            .nodes(nodes)
            .vocabulary(self.vocabulary()?);
        if let Some(edges) = edges {
            b = b.scene_edges(edges);
        }
        Ok(b)
    }

    /// The tasks set in this scene, in file order.
    #[must_use]
    pub fn tasks(&self) -> &[Task] {
        &self.tasks
    }

    /// The task with this id.
    #[must_use]
    pub fn task(&self, id: &str) -> Option<&Task> {
        self.tasks.iter().find(|t| t.id == id)
    }

    /// The settings this scene gives `plugin`, as text values: the
    /// plugin's own table, then the scene facts every plugin gets
    /// (`receptacle.<name>`, `inside.<object>`; see the module docs).
    #[must_use]
    pub fn settings_for(&self, plugin: &str) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = self
            .plugins
            .get(plugin)
            .map(|m| {
                m.iter()
                    .map(|(k, v)| {
                        let text = match v {
                            toml::Value::String(s) => s.clone(),
                            other => other.to_string(),
                        };
                        (k.clone(), text)
                    })
                    .collect()
            })
            .unwrap_or_default();
        for r in &self.receptacles {
            out.push((
                format!("receptacle.{}", r.name),
                format!("{} {} {}", r.region, r.reach_region(), r.flag),
            ));
        }
        for o in &self.objects {
            if let Some(rec) = o
                .inside
                .as_ref()
                .and_then(|i| self.receptacles.iter().find(|r| &r.name == i))
            {
                out.push((format!("inside.{}", o.name), rec.flag.clone()));
            }
        }
        out
    }

    /// The region whose area contains the point, if any (first match).
    #[must_use]
    pub fn region_at(&self, x: f64, y: f64) -> Option<&Region> {
        self.regions.iter().find(|r| r.area.contains(x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_scenes_parse() {
        for (name, text) in BUILTIN {
            let scene = Scene::parse(text, name).expect("built-in scene parses");
            assert_eq!(&scene.name, name);
            assert!(scene.vocabulary().is_ok());
            assert!(!scene.tasks().is_empty(), "{name} has tasks");
            for t in scene.tasks() {
                assert!(!t.goals().expect("goals convert").is_empty());
                assert_eq!(
                    t.ground_truth().expect("ground truth parses").len(),
                    t.ground_truth.len()
                );
                assert_eq!(scene.task(&t.id), Some(t));
            }
            let s0 = scene.initial_state().expect("initial state");
            assert_eq!(s0.grippers.len(), scene.embodiment.grippers.len());
        }
    }

    #[test]
    fn kitchen_geometry_places_goals_in_their_regions() {
        let scene = Scene::load(DEFAULT_SCENE).expect("kitchen");
        for r in &scene.regions {
            assert_eq!(
                scene.region_at(r.goal.x, r.goal.y).map(|r| r.name.as_str()),
                Some(r.name.as_str())
            );
        }
    }

    #[test]
    fn kitchen_declares_the_published_edges() {
        let scene = Scene::load(DEFAULT_SCENE).expect("kitchen");
        let edges = scene.scene_edges().expect("edges").expect("declared");
        assert_eq!(edges.len(), 63);
        let tiers: Vec<Tier> = scene.tasks().iter().map(|t| t.tier).collect();
        for tier in [Tier::Easy, Tier::Medium, Tier::Hard] {
            assert!(tiers.contains(&tier), "a {} task", tier.as_str());
        }
    }

    #[test]
    fn receptacles_add_flags_and_facts() {
        let scene = Scene::load("set-table-per-object").expect("set-table");
        assert!(scene.flags.iter().any(|f| f == "fridge-open"));
        let s0 = scene.initial_state().expect("initial state");
        assert!(!s0.flag(&FlagId::new("fridge-open").expect("flag")));
        assert_eq!(
            s0.region.as_ref().map(RegionId::as_str),
            Some("dining-table")
        );
        let settings = scene.settings_for("receptacles");
        assert!(settings.contains(&(
            "receptacle.fridge".to_owned(),
            "fridge-front fridge fridge-open".to_owned()
        )));
        assert!(settings.contains(&("inside.spoon".to_owned(), "kitchen-drawer-open".to_owned())));
        assert!(scene.vocabulary().expect("vocabulary").flags.len() >= 2);
    }

    const BASE: &str = r#"
name = "s"
[embodiment]
grippers = ["left"]
start-region = "a"
gripper-stroke = 0.07
[[regions]]
name = "a"
area = { min = [0.0, 0.0], max = [1.0, 1.0] }
goal = { x = 0.5, y = 0.5 }
[[regions]]
name = "b"
area = { min = [2.0, 0.0], max = [3.0, 1.0] }
goal = { x = 2.5, y = 0.5 }
[[objects]]
name = "cup"
region = "a"
width = 0.05
"#;

    fn err(extra: &str) -> String {
        format!(
            "{:#}",
            anyhow::Error::from(
                Scene::parse(&format!("{BASE}{extra}"), "t.toml").expect_err("invalid")
            )
        )
    }

    #[test]
    fn errors_name_the_field() {
        let text = r#"
name = "s"
[embodiment]
grippers = ["left"]
[[regions]]
name = "a"
area = { min = [0.0, 0.0], max = [1.0, 1.0] }
goal = { x = 0.5, y = 0.5 }
[[objects]]
name = "cup"
region = "nowhere"
"#;
        let e = format!(
            "{:#}",
            anyhow::Error::from(Scene::parse(text, "t.toml").expect_err("invalid"))
        );
        assert!(e.contains("objects[0] (cup): region nowhere"), "{e}");

        let e = format!(
            "{:#}",
            anyhow::Error::from(
                Scene::parse("name = \"s\"\n[embodiment]\ngrippers = []\n", "t.toml")
                    .expect_err("no grippers")
            )
        );
        assert!(e.contains("at least one gripper"), "{e}");

        let e = format!(
            "{:#}",
            anyhow::Error::from(Scene::load("no-such-scene").expect_err("unknown"))
        );
        assert!(e.contains("cobot-magic-kitchen"), "{e}");
    }

    #[test]
    fn task_errors_name_the_task_and_field() {
        let task = |goals: &str, gt: &str| {
            format!(
                "[[tasks]]\nid = \"t1\"\ntier = \"easy\"\ninstruction = \"go\"\ngoals = [{goals}]\nground-truth = [{gt}]\n"
            )
        };
        let e = err(&task(r#"{ object = "plate", at = "b" }"#, r#""pick-cup""#));
        assert!(e.contains("scene t.toml: invalid"), "{e}");
        assert!(e.contains("tasks[0] (t1).goals[0]"), "{e}");
        assert!(
            e.contains("object plate is not an object of the scene"),
            "{e}"
        );

        let e = err(&task(r#"{ object = "cup" }"#, r#""pick-cup""#));
        assert!(e.contains("tasks[0] (t1).goals[0]: not a goal"), "{e}");

        let e = err(&task(r#"{ robot-at = "b", at = "a" }"#, r#""pick-cup""#));
        assert!(e.contains("not a goal"), "{e}");

        let e = err(&task(
            r#"{ gripper = "right", free = true }"#,
            r#""pick-cup""#,
        ));
        assert!(e.contains("gripper right is not a gripper"), "{e}");

        let e = err(&task(r#"{ grippers-free = true }"#, r#""Pick Cup""#));
        assert!(e.contains("tasks[0] (t1).ground-truth"), "{e}");

        let e = err(&task(r#"{ grippers-free = true }"#, ""));
        assert!(e.contains("the ground truth is empty"), "{e}");

        let e = err(&task(r#"{ flag = "door-open", value = true }"#, r#""x""#));
        assert!(e.contains("flag door-open is not a flag"), "{e}");

        let e = err(
            "[[tasks]]\nid = \"t\"\ntier = \"impossible\"\ninstruction = \"x\"\ngoals = []\nground-truth = []\n",
        );
        assert!(e.contains("not a valid scene"), "{e}");
        assert!(e.contains("impossible"), "{e}");
    }

    #[test]
    fn object_and_receptacle_errors() {
        let e = err("[[objects]]\nname = \"pot\"\nregion = \"a\"\nwidth = 0.09\n");
        assert!(
            e.contains("objects[1] (pot): width 0.09 m does not fit the gripper stroke"),
            "{e}"
        );

        let e = err("[[objects]]\nname = \"milk\"\nregion = \"a\"\ninside = \"fridge\"\n");
        assert!(
            e.contains("objects[1] (milk).inside: fridge is not a receptacle"),
            "{e}"
        );

        let rec = "[[receptacles]]\nname = \"fridge\"\nregion = \"a\"\nreach-region = \"b\"\nflag = \"fridge-open\"\n";
        let e = err(&format!(
            "{rec}[[objects]]\nname = \"milk\"\nregion = \"a\"\ninside = \"fridge\"\n"
        ));
        assert!(e.contains("rests in its reach region b"), "{e}");

        let e = err("[[receptacles]]\nname = \"fridge\"\nregion = \"c\"\nflag = \"fridge-open\"\n");
        assert!(
            e.contains("receptacles[0] (fridge).region: c is not a region"),
            "{e}"
        );

        let e = err("[plugins.x]\n\"receptacle.fridge\" = \"a a f\"\n");
        assert!(e.contains("plugins.x.receptacle.fridge"), "{e}");

        let e = err("[edges]\n\"pick-cup\" = [\"Bad\"]\n");
        assert!(e.contains("edges.pick-cup[0]"), "{e}");
    }

    #[test]
    fn ground_truth_verifies_through_the_scene_graph() {
        use momastage_ssg::{Delta, Precondition, SkillKind, SkillNode, Term};
        let text = format!(
            "{BASE}[edges]\n\"pick-cup\" = [\"navigate-from-a-to-b\"]\n\"navigate-from-a-to-b\" = [\"place-cup\"]\n\
             [[tasks]]\nid = \"move-cup\"\ntier = \"easy\"\ninstruction = \"Move the cup to b.\"\n\
             goals = [{{ object = \"cup\", at = \"b\" }}, {{ grippers-free = true }}, {{ robot-at = \"b\" }}]\n\
             ground-truth = [\"pick-cup\", \"navigate-from-a-to-b\", \"place-cup\"]\n"
        );
        let scene = Scene::parse(&text, "t.toml").expect("valid");
        let left = GripperId::new("left").expect("gripper");
        let sid = |s: &str| SkillId::new(s).expect("id");
        let nodes = vec![
            SkillNode::new(sid("pick-cup"), SkillKind::Semantic, "pick the cup")
                .with_precondition(
                    Precondition::default()
                        .free(left.clone())
                        .here(Term::named("cup")),
                )
                .with_delta(Delta::default().add(left.clone(), Term::named("cup"))),
            SkillNode::new(sid("place-cup"), SkillKind::Semantic, "place the cup")
                .with_precondition(
                    Precondition::default().holding(left.clone(), Term::named("cup")),
                )
                .with_delta(Delta::default().sub(left.clone(), Term::named("cup"))),
            SkillNode::new(
                sid("navigate-from-a-to-b"),
                SkillKind::Semantic,
                "drive from a to b",
            )
            .with_precondition("at(a)".parse().expect("pre"))
            .with_delta("MOVE(a -> b)".parse().expect("delta")),
        ];
        let graph = scene
            .graph_builder(nodes)
            .expect("builder")
            .build()
            .expect("graph");
        assert_eq!(graph.stats().declared_edges, 2);
        assert!(
            !graph.has_edge("pick-cup", "place-cup"),
            "declared edges replace derivation"
        );
        let task = scene.task("move-cup").expect("task");
        let verified = graph
            .verify(
                &scene.initial_state().expect("c0"),
                &task.ground_truth().expect("plan"),
            )
            .expect("ground truth verifies");
        assert!(task.reached(&verified.final_state).expect("goals"));
        assert!(
            !task
                .reached(&scene.initial_state().expect("c0"))
                .expect("goals")
        );
    }
}
