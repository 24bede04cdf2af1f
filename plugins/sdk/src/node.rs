//! A builder for [`SkillNode`] metadata.
//!
//! ```ignore
//! use momastage_sdk::node;
//! let pick = node::semantic("left-arm-pick-cup", "pick the cup with the left arm")
//!     .in_region("dining-table")
//!     .gripper_free("left")
//!     .adds("left", "cup")
//!     .budget_ms(20_000)
//!     .build();
//! ```
//!
//! Object-agnostic nodes declare parameters and refer to them with
//! [`param`]:
//!
//! ```ignore
//! let pick = node::semantic("pick", "pick an object with the left arm")
//!     .object_param("object")
//!     .gripper_free("left")
//!     .object_here(node::param("object"))
//!     .adds("left", node::param("object"))
//!     .build();
//! ```

use crate::types::{
    Delta, FlagRef, FlagRequirement, FlagValue, GripperChange, GripperCondition, GripperDelta,
    GripperRequirement, Parameter, ParameterKind, Precondition, RegionCondition, RegionMove,
    SkillKind, SkillNode, Term,
};

/// The default time budget of a node, 30 s.
pub const DEFAULT_BUDGET_MS: u32 = 30_000;

/// A literal region or object name.
#[must_use]
pub fn named(name: impl Into<String>) -> Term {
    Term::Named(name.into())
}

/// A reference to the node parameter `name`.
#[must_use]
pub fn param(name: impl Into<String>) -> Term {
    Term::Param(name.into())
}

impl From<&str> for Term {
    fn from(name: &str) -> Self {
        Term::Named(name.to_owned())
    }
}

impl From<String> for Term {
    fn from(name: String) -> Self {
        Term::Named(name)
    }
}

impl From<&String> for Term {
    fn from(name: &String) -> Self {
        Term::Named(name.clone())
    }
}

/// Start a semantic node.
pub fn semantic(id: impl Into<String>, description: impl Into<String>) -> NodeBuilder {
    NodeBuilder::new(SkillKind::Semantic, id.into(), description.into())
}

/// Start an action node.
pub fn action(id: impl Into<String>, description: impl Into<String>) -> NodeBuilder {
    NodeBuilder::new(SkillKind::Action, id.into(), description.into())
}

/// Builds a [`SkillNode`]; see the module docs.
#[derive(Debug, Clone)]
#[must_use]
pub struct NodeBuilder {
    node: SkillNode,
}

impl NodeBuilder {
    fn new(kind: SkillKind, id: String, description: String) -> Self {
        Self {
            node: SkillNode {
                id,
                kind,
                description,
                parameters: Vec::new(),
                precondition: Precondition {
                    region: RegionCondition::Any,
                    grippers: Vec::new(),
                    flags: Vec::new(),
                    objects_here: Vec::new(),
                },
                delta: Delta {
                    region: None,
                    grippers: Vec::new(),
                    flags: Vec::new(),
                },
                time_budget_ms: DEFAULT_BUDGET_MS,
                successors: None,
            },
        }
    }

    /// Declare an object parameter.
    pub fn object_param(mut self, name: impl Into<String>) -> Self {
        self.node.parameters.push(Parameter {
            name: name.into(),
            kind: ParameterKind::Object,
        });
        self
    }

    /// Declare a region parameter.
    pub fn region_param(mut self, name: impl Into<String>) -> Self {
        self.node.parameters.push(Parameter {
            name: name.into(),
            kind: ParameterKind::Region,
        });
        self
    }

    /// Require the robot to be in `region`.
    pub fn in_region(mut self, region: impl Into<Term>) -> Self {
        self.node.precondition.region = RegionCondition::Equals(region.into());
        self
    }

    /// Require the robot to be in one of `regions`.
    pub fn in_one_of<T: Into<Term>>(mut self, regions: impl IntoIterator<Item = T>) -> Self {
        self.node.precondition.region =
            RegionCondition::OneOf(regions.into_iter().map(Into::into).collect());
        self
    }

    fn gripper_condition(mut self, gripper: &str, condition: GripperCondition) -> Self {
        self.node.precondition.grippers.push(GripperRequirement {
            gripper: gripper.to_owned(),
            condition,
        });
        self
    }

    /// Require `gripper` to hold nothing.
    pub fn gripper_free(self, gripper: &str) -> Self {
        self.gripper_condition(gripper, GripperCondition::Free)
    }

    /// Require `gripper` to hold `object`.
    pub fn gripper_holding(self, gripper: &str, object: impl Into<Term>) -> Self {
        self.gripper_condition(gripper, GripperCondition::Holding(object.into()))
    }

    /// Require `gripper` to hold something.
    pub fn gripper_holding_any(self, gripper: &str) -> Self {
        self.gripper_condition(gripper, GripperCondition::HoldingAny)
    }

    /// Require a flag to be set (`true`) or clear.
    pub fn flag(mut self, flag: &str, value: bool) -> Self {
        self.node.precondition.flags.push(FlagRequirement {
            flag: FlagRef::Named(flag.to_owned()),
            value,
        });
        self
    }

    /// Require the receptacle `object` rests in, if it rests in one, to be
    /// open: the host resolves the flag from the scene's receptacles when
    /// it checks the step (an object rests in a receptacle when its place
    /// is the receptacle's reach region). For object-agnostic picks.
    pub fn receptacle_open(mut self, object: impl Into<Term>) -> Self {
        self.node.precondition.flags.push(FlagRequirement {
            flag: FlagRef::ReceptacleOf(object.into()),
            value: true,
        });
        self
    }

    /// Require the receptacle whose reach region the robot is in, if any,
    /// to be open. For object-agnostic places.
    pub fn receptacle_here_open(mut self) -> Self {
        self.node.precondition.flags.push(FlagRequirement {
            flag: FlagRef::ReceptacleHere,
            value: true,
        });
        self
    }

    /// Require `object` to rest in the robot's current region.
    pub fn object_here(mut self, object: impl Into<Term>) -> Self {
        self.node.precondition.objects_here.push(object.into());
        self
    }

    /// The robot moves from `from` to `to` (`MOVE(from, to)`).
    pub fn moves(mut self, from: impl Into<Term>, to: impl Into<Term>) -> Self {
        self.node.delta.region = Some(RegionMove {
            from: Some(from.into()),
            to: to.into(),
        });
        self
    }

    /// The robot moves to `to` from wherever it is.
    pub fn moves_to(mut self, to: impl Into<Term>) -> Self {
        self.node.delta.region = Some(RegionMove {
            from: None,
            to: to.into(),
        });
        self
    }

    fn gripper_change(mut self, gripper: &str, change: GripperChange) -> Self {
        self.node.delta.grippers.push(GripperDelta {
            gripper: gripper.to_owned(),
            change,
        });
        self
    }

    /// `gripper` takes `object` (`ADD(object)`).
    pub fn adds(self, gripper: &str, object: impl Into<Term>) -> Self {
        self.gripper_change(gripper, GripperChange::Add(object.into()))
    }

    /// `gripper` puts `object` down (`SUB(object)`).
    pub fn subs(self, gripper: &str, object: impl Into<Term>) -> Self {
        self.gripper_change(gripper, GripperChange::Sub(object.into()))
    }

    /// `gripper` ends free whatever it held.
    pub fn clears(self, gripper: &str) -> Self {
        self.gripper_change(gripper, GripperChange::Clear)
    }

    /// Set (`true`) or clear a flag.
    pub fn sets_flag(mut self, flag: &str, value: bool) -> Self {
        self.node.delta.flags.push(FlagValue {
            flag: flag.to_owned(),
            value,
        });
        self
    }

    /// The controller's time budget.
    pub fn budget_ms(mut self, ms: u32) -> Self {
        self.node.time_budget_ms = ms;
        self
    }

    /// Declare the nodes that may follow this one.
    pub fn successors<S: Into<String>>(mut self, ids: impl IntoIterator<Item = S>) -> Self {
        self.node.successors = Some(ids.into_iter().map(Into::into).collect());
        self
    }

    /// The finished metadata.
    #[must_use]
    pub fn build(self) -> SkillNode {
        self.node
    }
}
