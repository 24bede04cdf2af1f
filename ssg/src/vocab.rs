//! The scene vocabulary: the regions, objects, grippers and flags a scene
//! knows, with the aliases instructions may use for them.

use serde::{Deserialize, Serialize};

use crate::id::{FlagId, GripperId, ObjectId, RegionId};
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
        });
        self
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
