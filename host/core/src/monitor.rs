//! Ego-state monitoring: the observed symbolic state `c_obs` built from
//! proprioception alone — each gripper's width and effort for occupancy,
//! base odometry against the scene's region geometry for the region.
//!
//! What proprioception cannot tell (which object a loaded gripper holds,
//! where a released object came to rest, scene flags) is taken from the
//! expected state when proprioception agrees with it, and otherwise left
//! for a semantic check.
//!
//! A reading that fails — the device is silent, or its last reading is
//! older than the backend accepts — confirms nothing: it is a mismatch
//! (`no feedback`), so the step deviates. Only a gripper the robot does
//! not sense at all leaves its outcome to a semantic check.
//!
//! The same rule reads the initial state `c_0` before a run
//! ([`initial_state`]): the region from odometry, a gripper that reads
//! loaded as holding an object the monitor cannot name.

use momastage_ssg as ssg;
use serde::Serialize;

use momastage_runtime::caps::Robot;
use momastage_scene::Scene;

/// The initial symbolic state: read from proprioception (region from
/// odometry, grippers from width and effort), with the scene's object
/// placements.
///
/// # Errors
/// A reading that fails (the base or a gripper the robot senses is silent,
/// or its reading is stale): a run does not start from a state nobody
/// observed.
pub fn initial_state(robot: &dyn Robot, scene: &Scene) -> Result<ssg::RobotState, String> {
    let odometry = robot
        .base_odometry()
        .map_err(|e| format!("cannot read the initial state: base: {e}"))?;
    let region = scene
        .region_at(odometry.pose.x, odometry.pose.y)
        .and_then(|r| ssg::RegionId::new(r.name.clone()).ok());
    let grippers = scene
        .embodiment
        .grippers
        .iter()
        .filter_map(|g| ssg::GripperId::new(g.clone()).ok());
    let mut state = ssg::RobotState::new(region, grippers);
    for o in &scene.objects {
        if let (Some(r), Ok(id)) = (&o.region, ssg::ObjectId::new(o.name.clone()))
            && let Ok(r) = ssg::RegionId::new(r.clone())
        {
            state.placements.insert(id, r);
        }
    }
    let sensed = robot.grippers();
    for g in &scene.embodiment.grippers {
        if !sensed.contains(g) {
            continue;
        }
        let r = robot
            .gripper_state(g)
            .map_err(|e| format!("cannot read the initial state: {g} gripper: {e}"))?;
        if let Ok(id) = ssg::GripperId::new(g.clone())
            && r.width > OCCUPIED_WIDTH
            && r.effort > OCCUPIED_EFFORT
        {
            state.set_occupancy(&id, ssg::Occupancy::Holding(unknown_object()));
        }
    }
    Ok(state)
}

/// A closed gripper wider than this holds something, metres.
pub const OCCUPIED_WIDTH: f64 = 0.004;
/// …and pushes back at least this hard (driver effort units).
pub const OCCUPIED_EFFORT: f64 = 0.3;
/// The name given to an object a gripper holds when the state cannot say
/// which one it is.
pub const UNKNOWN_OBJECT: &str = "unknown-object";

/// One gripper as proprioception sees it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GripperSense {
    pub gripper: String,
    pub width: f64,
    pub effort: f64,
    pub loaded: bool,
}

/// What the monitor read and concluded after a step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observation {
    /// `c_obs`.
    pub state: ssg::RobotState,
    pub grippers: Vec<GripperSense>,
    /// Base pose, metres and radians.
    pub base: Option<(f64, f64, f64)>,
    /// Differences between `c_obs` and the expected state, in words.
    pub mismatches: Vec<String>,
    /// Parts of the expected outcome proprioception cannot confirm.
    pub unconfirmed: Vec<String>,
    /// Devices whose reading failed or was stale (each also a mismatch):
    /// `c_obs` is then not an observation at all.
    pub no_feedback: Vec<String>,
}

impl Observation {
    /// The observed state matches the expected transition.
    #[must_use]
    pub fn matches(&self) -> bool {
        self.mismatches.is_empty()
    }
}

/// Read proprioception and build `c_obs`, given the state before the step
/// and the state the step's delta predicts.
#[must_use]
pub fn observe(
    robot: &dyn Robot,
    scene: &Scene,
    before: &ssg::RobotState,
    expected: &ssg::RobotState,
) -> Observation {
    let mut state = expected.clone();
    let mut mismatches = Vec::new();
    let mut unconfirmed = Vec::new();
    let mut no_feedback = Vec::new();
    let mut senses = Vec::new();

    let base = match robot.base_odometry() {
        Ok(o) => Some((o.pose.x, o.pose.y, o.pose.theta)),
        Err(e) => {
            // A failed or stale read confirms nothing.
            mismatches.push(format!("base: no feedback ({e})"));
            no_feedback.push("base".to_owned());
            None
        }
    };
    state.region = observed_region(scene, base, expected, &mut mismatches);

    // Occupancy from width and effort. A gripper the robot does not sense
    // at all leaves its outcome unconfirmed (for a semantic check); one it
    // senses but whose read fails or is stale is a deviation.
    let sensed = robot.grippers();
    for g in &expected.grippers {
        let name = g.gripper.as_str();
        if !sensed.iter().any(|s| s == name) {
            unconfirmed.push(format!("{name} gripper: not sensed"));
            continue;
        }
        let r = match robot.gripper_state(name) {
            Ok(r) => r,
            Err(e) => {
                mismatches.push(format!("{name} gripper: no feedback ({e})"));
                no_feedback.push(format!("{name} gripper"));
                continue;
            }
        };
        let sense = GripperSense {
            gripper: name.to_owned(),
            width: r.width,
            effort: r.effort,
            loaded: r.width > OCCUPIED_WIDTH && r.effort > OCCUPIED_EFFORT,
        };
        observe_gripper(g, &sense, before, &mut state, &mut mismatches);
        senses.push(sense);
    }
    Observation {
        state,
        grippers: senses,
        base,
        mismatches,
        unconfirmed,
        no_feedback,
    }
}

/// The region from odometry, noting a mismatch with the expected one.
fn observed_region(
    scene: &Scene,
    base: Option<(f64, f64, f64)>,
    expected: &ssg::RobotState,
    mismatches: &mut Vec<String>,
) -> Option<ssg::RegionId> {
    let Some((x, y, _)) = base else {
        // No odometry: where the robot is is not known (the mismatch is
        // already noted).
        return None;
    };
    let region = scene.region_at(x, y).map(|r| r.name.clone());
    let region_id = region.clone().and_then(|r| ssg::RegionId::new(r).ok());
    if region_id != expected.region {
        mismatches.push(format!(
            "robot is in {}, expected {}",
            region.as_deref().unwrap_or("no known region"),
            expected
                .region
                .as_ref()
                .map_or("no known region", ssg::RegionId::as_str)
        ));
    }
    region_id
}

/// One gripper's observed occupancy into `state`, and the placement of an
/// object it did not end up holding as expected.
fn observe_gripper(
    g: &ssg::GripperState,
    sense: &GripperSense,
    before: &ssg::RobotState,
    state: &mut ssg::RobotState,
    mismatches: &mut Vec<String>,
) {
    let had = before
        .occupancy(&g.gripper)
        .and_then(ssg::Occupancy::held)
        .cloned();
    let want = g.occupancy.held().cloned();
    let observed = match (sense.loaded, &want, &had) {
        (false, _, _) => ssg::Occupancy::Free,
        // Loaded as expected: the object is the one the delta names.
        (true, Some(o), _) => ssg::Occupancy::Holding(o.clone()),
        // Loaded though expected free: still the object it held before
        // (a release that failed), or something unknown.
        (true, None, Some(o)) => ssg::Occupancy::Holding(o.clone()),
        (true, None, None) => ssg::Occupancy::Holding(unknown_object()),
    };
    if observed != g.occupancy {
        let name = g.gripper.as_str();
        mismatches.push(format!(
            "{name} gripper {} (width {:.3} m, effort {:.2}), expected {}",
            describe(&observed),
            sense.width,
            sense.effort,
            describe(&g.occupancy)
        ));
    }
    // An object the gripper no longer holds: it rests where the robot
    // is, if it left the gripper by this step; otherwise the expected
    // placement stands.
    if let (Some(o), ssg::Occupancy::Free) = (&had, &observed)
        && want.is_none()
        && let Some(r) = state.region.clone()
    {
        set_placement(state, o, &r);
    }
    if let (Some(o), ssg::Occupancy::Free) = (&want, &observed) {
        // Expected to hold it but does not: it is where it was.
        if let Some(p) = before.placement(o) {
            let p = p.clone();
            set_placement(state, o, &p);
        }
    }
    state.set_occupancy(&g.gripper, observed);
}

/// The placeholder for an object proprioception cannot name.
#[must_use]
pub fn unknown_object() -> ssg::ObjectId {
    ssg::ObjectId::new(UNKNOWN_OBJECT).expect("UNKNOWN_OBJECT is a valid kebab-case name")
}

fn set_placement(state: &mut ssg::RobotState, object: &ssg::ObjectId, region: &ssg::RegionId) {
    state.placements.insert(object.clone(), region.clone());
}

fn describe(o: &ssg::Occupancy) -> String {
    match o {
        ssg::Occupancy::Free => "free".to_owned(),
        ssg::Occupancy::Holding(x) => format!("holding {x}"),
    }
}

/// A state in one line: `L = pantry; left: free; right: cup; set: fridge-open`.
#[must_use]
pub fn state_text(state: &ssg::RobotState) -> String {
    let mut parts = vec![format!(
        "L = {}",
        state.region.as_ref().map_or("?", ssg::RegionId::as_str)
    )];
    for g in &state.grippers {
        parts.push(format!("{}: {}", g.gripper, describe(&g.occupancy)));
    }
    let set: Vec<&str> = state
        .flags
        .iter()
        .filter(|(_, v)| **v)
        .map(|(f, _)| f.as_str())
        .collect();
    if !set.is_empty() {
        parts.push(format!("set: {}", set.join(", ")));
    }
    parts.join("; ")
}
