//! The scene vocabulary: the regions, objects, receptacles, grippers and
//! flags a scene knows, with the aliases instructions may use for them.
//!
//! Receptacles (a fridge, a drawer) are described here because the skills
//! cannot say it: an object-agnostic `pick` serves objects inside and
//! outside them alike, so no precondition ties the objects in a fridge to
//! its `fridge-open` flag. Topology extraction reads the tie from
//! [`ObjectEntry::inside`] and [`ReceptacleEntry::flag`] to keep the open
//! and close skills a task needs.

use serde::{Deserialize, Serialize};

use crate::id::{FlagId, GripperId, ObjectId, ReceptacleId, RegionId};
use crate::state::RobotState;

/// A region and the words instructions may use for it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct RegionEntry {
    /// The region.
    pub id: RegionId,
    /// Other names, e.g. `table` for `dining-table`. Matched as whole words,
    /// case-insensitively.
    #[serde(default)]
    pub aliases: Vec<String>,
}

/// An object, its aliases and where it rests at the start of an episode.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct ObjectEntry {
    /// The object.
    pub id: ObjectId,
    /// Other names, e.g. `mug` for `cup`.
    #[serde(default)]
    pub aliases: Vec<String>,
    /// Where it rests initially, when the scene says.
    #[serde(default)]
    pub initial_region: Option<RegionId>,
    /// The receptacle it sits in initially, if any: reaching it needs the
    /// receptacle open.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inside: Option<ReceptacleId>,
}

/// A receptacle that opens and closes (a fridge door, a drawer): its names,
/// the flag that holds while it is open, and the region its contents rest
/// in.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct ReceptacleEntry {
    /// The receptacle.
    pub id: ReceptacleId,
    /// Other names, e.g. `refrigerator`. Matched as whole words,
    /// case-insensitively.
    #[serde(default)]
    pub aliases: Vec<String>,
    /// The scene flag that is set while it is open, e.g. `fridge-open`; one
    /// of [`SceneVocabulary::flags`] when the scene lists flags.
    pub flag: FlagId,
    /// The region its contents rest in (where the robot reaches inside),
    /// when the scene says: an object put down there goes inside.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionId>,
}

/// Everything a scene names. Used to validate node metadata, to extract
/// the task-relevant topology and to ground object-agnostic nodes in search.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct SceneVocabulary {
    /// The regions.
    #[serde(default)]
    pub regions: Vec<RegionEntry>,
    /// The objects.
    #[serde(default)]
    pub objects: Vec<ObjectEntry>,
    /// The receptacles.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub receptacles: Vec<ReceptacleEntry>,
    /// The embodiment's grippers, in order.
    #[serde(default)]
    pub grippers: Vec<GripperId>,
    /// The scene's flags.
    #[serde(default)]
    pub flags: Vec<FlagId>,
}

impl SceneVocabulary {
    /// Adds a region.
    #[must_use]
    pub fn region(mut self, id: RegionId, aliases: &[&str]) -> Self {
        self.regions.push(RegionEntry {
            id,
            aliases: aliases.iter().map(|a| (*a).to_owned()).collect(),
        });
        self
    }

    /// Adds an object.
    #[must_use]
    pub fn object(mut self, id: ObjectId, aliases: &[&str], initial: Option<RegionId>) -> Self {
        self.objects.push(ObjectEntry {
            id,
            aliases: aliases.iter().map(|a| (*a).to_owned()).collect(),
            initial_region: initial,
            inside: None,
        });
        self
    }

    /// Adds a receptacle whose open state is `flag` and whose contents rest
    /// in `region`. The flag is not added to [`flags`](Self::flags).
    #[must_use]
    pub fn receptacle(
        mut self,
        id: ReceptacleId,
        aliases: &[&str],
        flag: FlagId,
        region: Option<RegionId>,
    ) -> Self {
        self.receptacles.push(ReceptacleEntry {
            id,
            aliases: aliases.iter().map(|a| (*a).to_owned()).collect(),
            flag,
            region,
        });
        self
    }

    /// Puts an object already added inside a receptacle
    /// ([`ObjectEntry::inside`]); an object not added is left alone.
    #[must_use]
    pub fn inside(mut self, object: &ObjectId, receptacle: ReceptacleId) -> Self {
        if let Some(o) = self.objects.iter_mut().find(|o| &o.id == object) {
            o.inside = Some(receptacle);
        }
        self
    }

    /// The receptacle with this id.
    #[must_use]
    pub fn receptacle_entry(&self, id: &ReceptacleId) -> Option<&ReceptacleEntry> {
        self.receptacles.iter().find(|r| &r.id == id)
    }

    /// Adds a gripper.
    #[must_use]
    pub fn gripper(mut self, id: GripperId) -> Self {
        self.grippers.push(id);
        self
    }

    /// Adds a flag.
    #[must_use]
    pub fn flag(mut self, id: FlagId) -> Self {
        self.flags.push(id);
        self
    }

    /// True when the scene has the region.
    #[must_use]
    pub fn has_region(&self, name: &str) -> bool {
        self.regions.iter().any(|r| r.id.as_str() == name)
    }

    /// True when the scene has the object.
    #[must_use]
    pub fn has_object(&self, name: &str) -> bool {
        self.objects.iter().any(|o| o.id.as_str() == name)
    }

    /// The initial state of an episode starting in `region`: every gripper
    /// free, objects at their initial regions, no flags set.
    #[must_use]
    pub fn initial_state(&self, region: Option<RegionId>) -> RobotState {
        let mut s = RobotState::new(region, self.grippers.iter().cloned());
        for o in &self.objects {
            if let Some(r) = &o.initial_region {
                s.placements.insert(o.id.clone(), r.clone());
            }
        }
        s
    }
}
