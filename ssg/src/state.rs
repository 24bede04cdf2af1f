//! The symbolic robot state `c = (L, grippers…, flags…)` and the facts it
//! is made of.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::id::{FlagId, GripperId, ObjectId, RegionId};

/// What one gripper holds: nothing, or one named object.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Occupancy {
    /// The gripper holds nothing.
    Free,
    /// The gripper holds this object.
    Holding(ObjectId),
}

impl Occupancy {
    /// The held object, if any.
    #[must_use]
    pub fn held(&self) -> Option<&ObjectId> {
        match self {
            Occupancy::Free => None,
            Occupancy::Holding(o) => Some(o),
        }
    }
}

/// The occupancy of one named gripper.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct GripperState {
    /// The gripper.
    pub gripper: GripperId,
    /// What it holds.
    pub occupancy: Occupancy,
}

/// A boolean scene fact and its value.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct FlagValue {
    /// The flag.
    pub flag: FlagId,
    /// Its value.
    pub value: bool,
}

/// Where an object that no gripper holds is resting.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Placement {
    /// The object.
    pub object: ObjectId,
    /// The region it rests in.
    pub region: RegionId,
}

/// The symbolic robot state `c`.
///
/// Mirrors `robot-state` of the WIT contract: `grippers` keeps the
/// embodiment's order; `flags` and `placements` are the contract's lists as
/// maps (a flag that is absent is clear; an object that is absent has no
/// known resting place, e.g. because a gripper holds it).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct RobotState {
    /// The region the robot is in; `None` when it is in no known region.
    #[serde(default)]
    pub region: Option<RegionId>,
    /// One entry per gripper of the embodiment, in the embodiment's order.
    #[serde(default)]
    pub grippers: Vec<GripperState>,
    /// Flags whose value is known.
    #[serde(default)]
    pub flags: BTreeMap<FlagId, bool>,
    /// Known resting places of objects not held by a gripper.
    #[serde(default)]
    pub placements: BTreeMap<ObjectId, RegionId>,
}

impl RobotState {
    /// A state in `region` with the given grippers, all free, no flags and
    /// no placements.
    #[must_use]
    pub fn new(region: Option<RegionId>, grippers: impl IntoIterator<Item = GripperId>) -> Self {
        RobotState {
            region,
            grippers: grippers
                .into_iter()
                .map(|gripper| GripperState {
                    gripper,
                    occupancy: Occupancy::Free,
                })
                .collect(),
            flags: BTreeMap::new(),
            placements: BTreeMap::new(),
        }
    }

    /// The occupancy of `gripper`, or `None` when the embodiment has no such
    /// gripper.
    #[must_use]
    pub fn occupancy(&self, gripper: &GripperId) -> Option<&Occupancy> {
        self.grippers
            .iter()
            .find(|g| &g.gripper == gripper)
            .map(|g| &g.occupancy)
    }

    /// Sets what `gripper` holds, adding the gripper when it is new. A held
    /// object stops resting anywhere.
    pub fn set_occupancy(&mut self, gripper: &GripperId, occupancy: Occupancy) {
        if let Occupancy::Holding(o) = &occupancy {
            self.placements.remove(o);
        }
        match self.grippers.iter_mut().find(|g| &g.gripper == gripper) {
            Some(g) => g.occupancy = occupancy,
            None => self.grippers.push(GripperState {
                gripper: gripper.clone(),
                occupancy,
            }),
        }
    }

    /// The value of `flag` (absent means clear).
    #[must_use]
    pub fn flag(&self, flag: &FlagId) -> bool {
        self.flags.get(flag).copied().unwrap_or(false)
    }

    /// Where `object` rests, if known.
    #[must_use]
    pub fn placement(&self, object: &ObjectId) -> Option<&RegionId> {
        self.placements.get(object)
    }

    /// The gripper holding `object`, if any.
    #[must_use]
    pub fn held_by(&self, object: &ObjectId) -> Option<&GripperId> {
        self.grippers
            .iter()
            .find(|g| g.occupancy.held() == Some(object))
            .map(|g| &g.gripper)
    }

    /// True when every gripper is free.
    #[must_use]
    pub fn all_grippers_free(&self) -> bool {
        self.grippers.iter().all(|g| g.occupancy == Occupancy::Free)
    }

    /// Checks that the state is consistent: no gripper listed twice, no
    /// object held by two grippers, no held object also resting somewhere.
    ///
    /// # Errors
    /// [`Error::InvalidState`] naming the first inconsistency.
    pub fn validate(&self) -> Result<()> {
        for (i, g) in self.grippers.iter().enumerate() {
            if self.grippers[..i].iter().any(|h| h.gripper == g.gripper) {
                return Err(Error::InvalidState(format!(
                    "gripper {} is listed twice",
                    g.gripper
                )));
            }
            if let Occupancy::Holding(o) = &g.occupancy {
                if self.grippers[..i]
                    .iter()
                    .any(|h| h.occupancy.held() == Some(o))
                {
                    return Err(Error::InvalidState(format!(
                        "object {o} is held by two grippers"
                    )));
                }
                if let Some(r) = self.placements.get(o) {
                    return Err(Error::InvalidState(format!(
                        "object {o} is held by gripper {} and rests in {r}",
                        g.gripper
                    )));
                }
            }
        }
        Ok(())
    }
}
