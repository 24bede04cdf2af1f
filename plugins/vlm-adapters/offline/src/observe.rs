//! Scene checks from the structured observation.
//!
//! # The observation (JSON)
//!
//! ```json
//! {
//!   "robot": { "region": "dining-table" },
//!   "grippers": { "left": "blue-plate", "right": null },
//!   "objects": { "red-cup": "pantry" },
//!   "flags": { "fridge-open": true }
//! }
//! ```
//!
//! - `robot.region`: the region the robot is in, `null` for none.
//! - `grippers`: each gripper's held object, `null` when free.
//! - `objects`: where each object that no gripper holds rests.
//! - `flags`: scene flags; an absent flag is clear.
//!
//! Every part is optional. The check holds when every fact of the expected
//! state agrees with the observation: the region, each gripper, each
//! placement and each flag. A fact the observation does not report (other
//! than a flag) counts as not confirmed, so the check does not hold.

use momastage_sdk::types::{Occupancy, RobotState};
use serde_json::{Map, Value};

/// Whether `observation` (JSON text) shows `expected`, and why.
///
/// # Errors
/// When the observation is not JSON of the documented shape.
pub fn check(expected: &RobotState, observation: &str) -> Result<(bool, String), String> {
    let v: Value = serde_json::from_str(observation)
        .map_err(|e| format!("the observation is not JSON: {e}"))?;
    let obj = v
        .as_object()
        .ok_or("the observation is not a JSON object")?;
    let empty = Map::new();
    let section = |key: &str| -> Result<&Map<String, Value>, String> {
        match obj.get(key) {
            None | Some(Value::Null) => Ok(&empty),
            Some(Value::Object(m)) => Ok(m),
            Some(_) => Err(format!("observation.{key} is not an object")),
        }
    };
    let robot = section("robot")?;
    let grippers = section("grippers")?;
    let objects = section("objects")?;
    let flags = section("flags")?;

    let mut problems = Vec::new();
    let mut confirmed = Vec::new();
    if let Some(want) = &expected.region {
        match robot.get("region") {
            Some(Value::String(r)) if r == want => confirmed.push(format!("robot in {want}")),
            Some(Value::String(r)) => problems.push(format!("robot is in {r}, expected {want}")),
            Some(Value::Null) => problems.push(format!("robot is in no region, expected {want}")),
            _ => problems.push(format!(
                "the observation does not report the robot's region (expected {want})"
            )),
        }
    }
    for g in &expected.grippers {
        let want = match &g.occupancy {
            Occupancy::Free => None,
            Occupancy::Holding(o) => Some(o.as_str()),
        };
        let shown = |o: Option<&str>| o.map_or("nothing".to_owned(), str::to_owned);
        match grippers.get(&g.gripper) {
            None => problems.push(format!(
                "the observation does not report the {} gripper",
                g.gripper
            )),
            Some(got) => {
                let got = match got {
                    Value::Null => None,
                    Value::String(s) => Some(s.as_str()),
                    _ => {
                        return Err(format!(
                            "observation.grippers.{} is not a string or null",
                            g.gripper
                        ));
                    }
                };
                if got == want {
                    confirmed.push(format!("{} gripper holds {}", g.gripper, shown(want)));
                } else {
                    problems.push(format!(
                        "{} gripper holds {}, expected {}",
                        g.gripper,
                        shown(got),
                        shown(want)
                    ));
                }
            }
        }
    }
    for p in &expected.placements {
        match objects.get(&p.object) {
            Some(Value::String(r)) if *r == p.region => {
                confirmed.push(format!("{} in {}", p.object, p.region));
            }
            Some(Value::String(r)) => {
                problems.push(format!("{} is in {r}, expected {}", p.object, p.region));
            }
            _ => problems.push(format!(
                "the observation does not place {} (expected in {})",
                p.object, p.region
            )),
        }
    }
    for f in &expected.flags {
        let got = match flags.get(&f.flag) {
            None | Some(Value::Null) => false,
            Some(Value::Bool(b)) => *b,
            Some(_) => return Err(format!("observation.flags.{} is not a boolean", f.flag)),
        };
        if got == f.value {
            confirmed.push(format!(
                "{} is {}",
                f.flag,
                if got { "set" } else { "clear" }
            ));
        } else {
            problems.push(format!(
                "{} is {}, expected {}",
                f.flag,
                if got { "set" } else { "clear" },
                if f.value { "set" } else { "clear" }
            ));
        }
    }
    if problems.is_empty() {
        let what = if confirmed.is_empty() {
            "nothing was expected".to_owned()
        } else {
            confirmed.join(", ")
        };
        Ok((true, format!("the observation agrees: {what}")))
    } else {
        Ok((false, problems.join("; ")))
    }
}
