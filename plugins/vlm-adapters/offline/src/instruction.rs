//! Simple instruction patterns as goals, with names resolved against what
//! the graph and the state mention.
//!
//! Understood, one per clause (clauses split at `,` `;` `.` and `and` /
//! `then`):
//!
//! | pattern | goal |
//! | --- | --- |
//! | `bring` / `take` / `carry` / `move` the X to the Y | X rests in region Y |
//! | `put` / `place` / `set` the X in / on / into / onto / at the Y | X rests in region Y |
//! | `go` / `navigate` / `drive` / `move` / `return` to the Y | the robot is in Y |
//! | `open` / `close` the R | receptacle R's flag is set / clear |
//!
//! X and Y are matched to kebab-case names as whole words (`blue plate` is
//! `blue-plate`), singular or plural, or by their last words when that is
//! unambiguous (`plate` is `blue-plate` when no other name ends in
//! `plate`).

use std::collections::BTreeSet;

use momastage_ssg as ssg;

/// The object and region names a request mentions.
#[derive(Debug, Default)]
pub struct Names {
    pub objects: BTreeSet<String>,
    pub regions: BTreeSet<String>,
    /// Receptacles (from the request) and their flags.
    pub receptacles: std::collections::BTreeMap<String, String>,
}

impl Names {
    /// Every object and region named by `nodes` and `state`.
    pub fn collect(nodes: &[ssg::SkillNode], state: &ssg::RobotState) -> Names {
        let mut n = Names::default();
        let object = |t: &ssg::Term, set: &mut BTreeSet<String>| {
            if let ssg::Term::Named(s) = t {
                set.insert(s.clone());
            }
        };
        for node in nodes {
            let p = &node.precondition;
            match &p.region {
                ssg::RegionCondition::Any => {}
                ssg::RegionCondition::Equals(t) => object(t, &mut n.regions),
                ssg::RegionCondition::OneOf(ts) => {
                    ts.iter().for_each(|t| object(t, &mut n.regions))
                }
            }
            for g in &p.grippers {
                if let ssg::GripperCondition::Holding(t) = &g.condition {
                    object(t, &mut n.objects);
                }
            }
            p.objects_here
                .iter()
                .for_each(|t| object(t, &mut n.objects));
            if let Some(m) = &node.delta.region {
                if let Some(f) = &m.from {
                    object(f, &mut n.regions);
                }
                object(&m.to, &mut n.regions);
            }
            for g in &node.delta.grippers {
                match &g.change {
                    ssg::GripperChange::Add(t) | ssg::GripperChange::Sub(t) => {
                        object(t, &mut n.objects);
                    }
                    ssg::GripperChange::Clear => {}
                }
            }
        }
        if let Some(r) = &state.region {
            n.regions.insert(r.to_string());
        }
        for (o, r) in &state.placements {
            n.objects.insert(o.to_string());
            n.regions.insert(r.to_string());
        }
        for g in &state.grippers {
            if let ssg::Occupancy::Holding(o) = &g.occupancy {
                n.objects.insert(o.to_string());
            }
        }
        n
    }
}

/// Why an instruction could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotUnderstood(pub String);

fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric() && c != '-')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

const ARTICLES: &[&str] = &["the", "a", "an", "my", "this", "that"];

/// Resolve a phrase (words) to one of `names`.
fn resolve(
    phrase: &[String],
    names: &BTreeSet<String>,
    what: &str,
) -> Result<String, NotUnderstood> {
    let phrase: Vec<&str> = phrase
        .iter()
        .map(String::as_str)
        .skip_while(|w| ARTICLES.contains(w))
        .collect();
    if phrase.is_empty() {
        return Err(NotUnderstood(format!("no {what} named")));
    }
    let joined = phrase.join("-");
    let mut forms = vec![joined.clone()];
    for suffix in ["es", "s"] {
        if let Some(stem) = joined.strip_suffix(suffix) {
            forms.push(stem.to_owned());
        }
    }
    if let Some(hit) = forms.iter().find(|f| names.contains(f.as_str())) {
        return Ok(hit.clone());
    }
    let candidates: Vec<&String> = names
        .iter()
        .filter(|n| forms.iter().any(|f| n.ends_with(&format!("-{f}"))))
        .collect();
    match candidates.as_slice() {
        [one] => Ok((*one).clone()),
        [] => Err(NotUnderstood(format!(
            "no {what} called {:?} is known (known: {})",
            phrase.join(" "),
            names.iter().cloned().collect::<Vec<_>>().join(", ")
        ))),
        many => Err(NotUnderstood(format!(
            "{:?} could be any of {}",
            phrase.join(" "),
            many.iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))),
    }
}

fn split_at<'a>(ws: &'a [String], seps: &[&str]) -> Option<(&'a [String], &'a [String])> {
    let i = ws.iter().position(|w| seps.contains(&w.as_str()))?;
    Some((&ws[..i], &ws[i + 1..]))
}

fn clause(ws: &[String], names: &Names) -> Result<ssg::Goal, NotUnderstood> {
    let bad = || NotUnderstood(format!("cannot read {:?}", ws.join(" ")));
    let (verb, rest) = ws.split_first().ok_or_else(bad)?;
    let place = |object: &[String], region: &[String]| -> Result<ssg::Goal, NotUnderstood> {
        let o = resolve(object, &names.objects, "object")?;
        let r = resolve(region, &names.regions, "region")?;
        Ok(ssg::Goal::ObjectAt(ssg::Placement {
            object: ssg::ObjectId::new(o).map_err(|e| NotUnderstood(e.to_string()))?,
            region: ssg::RegionId::new(r).map_err(|e| NotUnderstood(e.to_string()))?,
        }))
    };
    let go = |region: &[String]| -> Result<ssg::Goal, NotUnderstood> {
        let r = resolve(region, &names.regions, "region")?;
        Ok(ssg::Goal::RobotAt(
            ssg::RegionId::new(r).map_err(|e| NotUnderstood(e.to_string()))?,
        ))
    };
    let flag = |receptacle: &[String], value: bool| -> Result<ssg::Goal, NotUnderstood> {
        let known: BTreeSet<String> = names.receptacles.keys().cloned().collect();
        let r = resolve(receptacle, &known, "receptacle")?;
        let flag = names.receptacles.get(&r).cloned().unwrap_or_default();
        Ok(ssg::Goal::Flag(ssg::FlagValue {
            flag: ssg::FlagId::new(flag).map_err(|e| NotUnderstood(e.to_string()))?,
            value,
        }))
    };
    match verb.as_str() {
        "open" => flag(rest, true),
        "close" | "shut" => flag(rest, false),
        "go" | "navigate" | "drive" | "return" | "head" => {
            let (_, region) = split_at(rest, &["to", "into"]).ok_or_else(bad)?;
            go(region)
        }
        "bring" | "take" | "carry" | "move" => {
            if rest.first().map(String::as_str) == Some("to") {
                return go(&rest[1..]);
            }
            let (object, region) = split_at(rest, &["to", "into"]).ok_or_else(bad)?;
            place(object, region)
        }
        "put" | "place" | "set" => {
            let (object, region) =
                split_at(rest, &["in", "on", "into", "onto", "at", "inside"]).ok_or_else(bad)?;
            place(object, region)
        }
        _ => Err(bad()),
    }
}

/// The goals of `instruction`.
///
/// # Errors
/// The first clause that matches no pattern, or a name that resolves to
/// nothing or to more than one name.
pub fn goals(instruction: &str, names: &Names) -> Result<Vec<ssg::Goal>, NotUnderstood> {
    let ws = words(&instruction.replace([',', ';', '.', '!'], " and "));
    let mut out = Vec::new();
    for part in ws.split(|w| w == "and" || w == "then") {
        let part: Vec<String> = part
            .iter()
            .skip_while(|w| *w == "please" || *w == "first" || *w == "finally")
            .cloned()
            .collect();
        if part.is_empty() {
            continue;
        }
        out.push(clause(&part, names)?);
    }
    if out.is_empty() {
        return Err(NotUnderstood("the instruction is empty".into()));
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn names() -> Names {
        Names {
            objects: ["blue-plate", "red-cup", "green-cup"]
                .map(String::from)
                .into(),
            regions: ["dining-table", "pantry", "cupboard"]
                .map(String::from)
                .into(),
            receptacles: std::collections::BTreeMap::new(),
        }
    }

    fn at(o: &str, r: &str) -> ssg::Goal {
        ssg::Goal::ObjectAt(ssg::Placement {
            object: ssg::ObjectId::new(o).unwrap(),
            region: ssg::RegionId::new(r).unwrap(),
        })
    }

    #[test]
    fn patterns() {
        let n = names();
        assert_eq!(
            goals("Bring the blue plate to the pantry.", &n).unwrap(),
            vec![at("blue-plate", "pantry")]
        );
        assert_eq!(
            goals("put the plate on the table, then go to the cupboard", &n).unwrap(),
            vec![
                at("blue-plate", "dining-table"),
                ssg::Goal::RobotAt(ssg::RegionId::new("cupboard").unwrap())
            ]
        );
        assert!(
            goals("put the cup in the pantry", &n)
                .unwrap_err()
                .0
                .contains("could be any of")
        );
        assert!(goals("make me a sandwich", &n).is_err());
    }
}
