//! Plans (steps of node id and arguments) and goal conditions.

use std::ops::{Deref, DerefMut};

use serde::{Deserialize, Serialize};

use crate::id::{RegionId, SkillId};
use crate::state::{FlagValue, GripperState, Placement, RobotState};

/// A value bound to a node parameter in a plan step.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Argument {
    /// The parameter's name.
    pub name: String,
    /// The object or region it is bound to.
    pub value: String,
}

impl Argument {
    /// `name = value`.
    #[must_use]
    pub fn new(name: impl Into<String>, value: impl Into<String>) -> Self {
        Argument {
            name: name.into(),
            value: value.into(),
        }
    }
}

/// One step of a plan: a node and the values of its parameters.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct PlanStep {
    /// The node to run.
    pub node: SkillId,
    /// Parameter values (empty for per-object nodes).
    #[serde(default)]
    pub args: Vec<Argument>,
}

impl PlanStep {
    /// A step without arguments.
    #[must_use]
    pub fn new(node: SkillId) -> Self {
        PlanStep {
            node,
            args: Vec::new(),
        }
    }

    /// Adds an argument.
    #[must_use]
    pub fn with_arg(mut self, name: impl Into<String>, value: impl Into<String>) -> Self {
        self.args.push(Argument::new(name, value));
        self
    }
}

impl From<SkillId> for PlanStep {
    fn from(node: SkillId) -> Self {
        PlanStep::new(node)
    }
}

/// A skill sequence. Serialises as a plain list of steps.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Plan(pub Vec<PlanStep>);

impl Plan {
    /// The steps.
    #[must_use]
    pub fn steps(&self) -> &[PlanStep] {
        &self.0
    }
}

impl Deref for Plan {
    type Target = Vec<PlanStep>;
    fn deref(&self) -> &Vec<PlanStep> {
        &self.0
    }
}

impl DerefMut for Plan {
    fn deref_mut(&mut self) -> &mut Vec<PlanStep> {
        &mut self.0
    }
}

impl From<Vec<PlanStep>> for Plan {
    fn from(steps: Vec<PlanStep>) -> Self {
        Plan(steps)
    }
}

impl FromIterator<PlanStep> for Plan {
    fn from_iter<I: IntoIterator<Item = PlanStep>>(iter: I) -> Self {
        Plan(iter.into_iter().collect())
    }
}

impl IntoIterator for Plan {
    type Item = PlanStep;
    type IntoIter = std::vec::IntoIter<PlanStep>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

/// A structured goal condition of a task.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Goal {
    /// The object rests in the region.
    ObjectAt(Placement),
    /// The gripper has the given occupancy.
    Gripper(GripperState),
    /// Every gripper is free.
    AllGrippersFree,
    /// The robot is in the region.
    RobotAt(RegionId),
    /// The flag has the value.
    Flag(FlagValue),
}

impl Goal {
    /// True when `state` satisfies the goal.
    #[must_use]
    pub fn holds(&self, state: &RobotState) -> bool {
        match self {
            Goal::ObjectAt(p) => state.placement(&p.object) == Some(&p.region),
            Goal::Gripper(g) => state.occupancy(&g.gripper) == Some(&g.occupancy),
            Goal::AllGrippersFree => state.all_grippers_free(),
            Goal::RobotAt(r) => state.region.as_ref() == Some(r),
            Goal::Flag(f) => state.flag(&f.flag) == f.value,
        }
    }
}
