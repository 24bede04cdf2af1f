//! Skill nodes: precondition `pre(s)`, delta `Δ(s)` and metadata.

use serde::{Deserialize, Serialize};

use crate::id::{FlagId, GripperId, SkillId};

/// A reference to an object or region inside a precondition or delta.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Term {
    /// A literal region or object name.
    Named(String),
    /// The value of the named parameter of the node, e.g. `object`.
    Param(String),
}

impl Term {
    /// A literal name.
    #[must_use]
    pub fn named(name: impl Into<String>) -> Self {
        Term::Named(name.into())
    }

    /// A parameter reference.
    #[must_use]
    pub fn param(name: impl Into<String>) -> Self {
        Term::Param(name.into())
    }
}

/// The region part of a precondition.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegionCondition {
    /// Any region, including none.
    #[default]
    Any,
    /// The robot must be in exactly this region.
    Equals(Term),
    /// The robot must be in one of these regions.
    OneOf(Vec<Term>),
}

/// What a precondition demands of one gripper.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GripperCondition {
    /// No demand.
    Any,
    /// The gripper must hold nothing.
    Free,
    /// The gripper must hold exactly this object.
    Holding(Term),
    /// The gripper must hold something, whatever it is.
    HoldingAny,
}

/// A demand on one named gripper.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct GripperRequirement {
    /// The gripper.
    pub gripper: GripperId,
    /// What it must hold.
    pub condition: GripperCondition,
}

/// Which flag a [`FlagRequirement`] is about: a named flag, or one resolved
/// through the scene's receptacles when the step runs.
///
/// An object-agnostic `pick` serves objects inside receptacles and outside
/// them alike, so it cannot name `fridge-open`; it asks for "the flag of
/// the receptacle the object is in" instead. An object *is in* a
/// receptacle when, in the state the step starts from, it rests in the
/// receptacle's reach region ([`ReceptacleEntry::region`]): the dynamic
/// placement, not the scene's static `inside` fact, so an object taken out
/// of the fridge and put on the table no longer needs the fridge open, and
/// one put into it does. (A scene's `inside` facts agree with its initial
/// placements; the scene checks that.) Where the object or the robot is in
/// no receptacle, or the graph was built without a vocabulary, the
/// requirement demands nothing.
///
/// In the text notation and in JSON a reference is one string: the flag's
/// name, `receptacle-of(<term>)` or `receptacle-here()`.
///
/// [`ReceptacleEntry::region`]: crate::ReceptacleEntry::region
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FlagRef {
    /// A literal flag, e.g. `fridge-open`.
    Named(FlagId),
    /// The flag of the receptacle whose reach region the object (a literal
    /// or an object parameter) rests in.
    ReceptacleOf(Term),
    /// The flag of the receptacle whose reach region the robot is in (a
    /// place into a receptacle).
    ReceptacleHere,
}

impl FlagRef {
    /// The named flag, when the reference is literal.
    #[must_use]
    pub fn named(&self) -> Option<&FlagId> {
        match self {
            FlagRef::Named(f) => Some(f),
            _ => None,
        }
    }
}

impl From<FlagId> for FlagRef {
    fn from(f: FlagId) -> Self {
        FlagRef::Named(f)
    }
}

impl Serialize for FlagRef {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for FlagRef {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// A demand that a flag be set (`value = true`) or clear.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct FlagRequirement {
    /// The flag, named or resolved through the receptacles.
    pub flag: FlagRef,
    /// The value it must have.
    pub value: bool,
}

/// `pre(s)`: every part must hold. Grippers and flags not mentioned are
/// free of any demand.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Precondition {
    /// Where the robot must be.
    #[serde(default)]
    pub region: RegionCondition,
    /// What the grippers must hold.
    #[serde(default)]
    pub grippers: Vec<GripperRequirement>,
    /// Flag values required.
    #[serde(default)]
    pub flags: Vec<FlagRequirement>,
    /// Objects that must rest in the robot's current region.
    #[serde(default)]
    pub objects_here: Vec<Term>,
}

impl Precondition {
    /// The robot must be in `region`.
    #[must_use]
    pub fn at(mut self, region: Term) -> Self {
        self.region = RegionCondition::Equals(region);
        self
    }

    /// `gripper` must hold nothing.
    #[must_use]
    pub fn free(self, gripper: GripperId) -> Self {
        self.gripper(gripper, GripperCondition::Free)
    }

    /// `gripper` must hold `object`.
    #[must_use]
    pub fn holding(self, gripper: GripperId, object: Term) -> Self {
        self.gripper(gripper, GripperCondition::Holding(object))
    }

    /// Adds a gripper requirement.
    #[must_use]
    pub fn gripper(mut self, gripper: GripperId, condition: GripperCondition) -> Self {
        self.grippers
            .push(GripperRequirement { gripper, condition });
        self
    }

    /// `flag` must have `value`.
    #[must_use]
    pub fn flag(self, flag: FlagId, value: bool) -> Self {
        self.flag_ref(FlagRef::Named(flag), value)
    }

    /// The flag `flag` refers to must have `value`.
    #[must_use]
    pub fn flag_ref(mut self, flag: FlagRef, value: bool) -> Self {
        self.flags.push(FlagRequirement { flag, value });
        self
    }

    /// The receptacle `object` is in, if any, must be open (its flag set).
    #[must_use]
    pub fn receptacle_open(self, object: Term) -> Self {
        self.flag_ref(FlagRef::ReceptacleOf(object), true)
    }

    /// The receptacle whose reach region the robot is in, if any, must be
    /// open.
    #[must_use]
    pub fn receptacle_here_open(self) -> Self {
        self.flag_ref(FlagRef::ReceptacleHere, true)
    }

    /// `object` must rest in the robot's region.
    #[must_use]
    pub fn here(mut self, object: Term) -> Self {
        self.objects_here.push(object);
        self
    }

    /// True when the precondition demands nothing.
    #[must_use]
    pub fn is_trivial(&self) -> bool {
        self.region == RegionCondition::Any
            && self
                .grippers
                .iter()
                .all(|g| g.condition == GripperCondition::Any)
            && self.flags.is_empty()
            && self.objects_here.is_empty()
    }
}

/// How a gripper's occupancy changes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GripperChange {
    /// `ADD(o)`: the free gripper now holds the object, which stops resting
    /// anywhere.
    Add(Term),
    /// `SUB(o)`: the gripper, which held the object, is free; the object now
    /// rests in the robot's current region.
    Sub(Term),
    /// The gripper is free afterwards whatever it held; a held object rests
    /// in the current region.
    Clear,
}

/// A change to one named gripper.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct GripperDelta {
    /// The gripper.
    pub gripper: GripperId,
    /// The change.
    pub change: GripperChange,
}

/// `MOVE(from, to)`; `from = None` means from wherever the robot is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct RegionMove {
    /// Where the robot must start; `None` for anywhere.
    #[serde(default)]
    pub from: Option<Term>,
    /// Where it ends.
    pub to: Term,
}

/// `Δ(s)`: the state variation a node causes when it succeeds.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Delta {
    /// The region move, if any.
    #[serde(default)]
    pub region: Option<RegionMove>,
    /// Gripper changes.
    #[serde(default)]
    pub grippers: Vec<GripperDelta>,
    /// Flags set (`true`) or cleared (`false`) afterwards.
    #[serde(default)]
    pub flags: Vec<crate::state::FlagValue>,
}

impl Delta {
    /// `MOVE(from, to)`.
    #[must_use]
    pub fn moving(mut self, from: Option<Term>, to: Term) -> Self {
        self.region = Some(RegionMove { from, to });
        self
    }

    /// `ADD(object)` on `gripper`.
    #[must_use]
    pub fn add(self, gripper: GripperId, object: Term) -> Self {
        self.change(gripper, GripperChange::Add(object))
    }

    /// `SUB(object)` on `gripper`.
    #[must_use]
    pub fn sub(self, gripper: GripperId, object: Term) -> Self {
        self.change(gripper, GripperChange::Sub(object))
    }

    /// Release whatever `gripper` holds.
    #[must_use]
    pub fn clear(self, gripper: GripperId) -> Self {
        self.change(gripper, GripperChange::Clear)
    }

    /// Adds a gripper change.
    #[must_use]
    pub fn change(mut self, gripper: GripperId, change: GripperChange) -> Self {
        self.grippers.push(GripperDelta { gripper, change });
        self
    }

    /// Sets `flag` to `value`.
    #[must_use]
    pub fn flag(mut self, flag: FlagId, value: bool) -> Self {
        self.flags.push(crate::state::FlagValue { flag, value });
        self
    }

    /// True when the delta changes nothing.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.region.is_none() && self.grippers.is_empty() && self.flags.is_empty()
    }
}

/// Semantic skills form the planning vocabulary; action skills are atomic
/// primitives for bridging and recovery.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SkillKind {
    /// Carries task meaning.
    Semantic,
    /// An atomic primitive outside the semantic planning vocabulary.
    Action,
}

impl SkillKind {
    /// `semantic` or `action`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            SkillKind::Semantic => "semantic",
            SkillKind::Action => "action",
        }
    }
}

/// The type of a node parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ParameterKind {
    /// The parameter names an object.
    Object,
    /// The parameter names a region.
    Region,
}

impl ParameterKind {
    /// `object` or `region`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            ParameterKind::Object => "object",
            ParameterKind::Region => "region",
        }
    }
}

/// A parameter of an object-agnostic node, referred to by [`Term::Param`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Parameter {
    /// Its name, kebab-case, unique within the node.
    pub name: String,
    /// What it names.
    pub kind: ParameterKind,
}

/// The metadata of one skill node.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct SkillNode {
    /// Unique across every plugin.
    pub id: SkillId,
    /// Semantic or action.
    pub kind: SkillKind,
    /// One line for the model; no newlines, at most 200 characters.
    #[serde(default)]
    pub description: String,
    /// Parameters of object-agnostic nodes.
    #[serde(default)]
    pub parameters: Vec<Parameter>,
    /// `pre(s)`.
    #[serde(default)]
    pub precondition: Precondition,
    /// `Δ(s)`.
    #[serde(default)]
    pub delta: Delta,
    /// The controller's time budget in milliseconds.
    #[serde(default)]
    pub time_budget_ms: u32,
    /// Declared successors; `None` lets the graph derive the edges.
    #[serde(default)]
    pub successors: Option<Vec<SkillId>>,
}

impl SkillNode {
    /// A node with a trivial precondition, an empty delta, no parameters, a
    /// 30 s budget and derived successors.
    #[must_use]
    pub fn new(id: SkillId, kind: SkillKind, description: impl Into<String>) -> Self {
        SkillNode {
            id,
            kind,
            description: description.into(),
            parameters: Vec::new(),
            precondition: Precondition::default(),
            delta: Delta::default(),
            time_budget_ms: 30_000,
            successors: None,
        }
    }

    /// Sets the precondition.
    #[must_use]
    pub fn with_precondition(mut self, precondition: Precondition) -> Self {
        self.precondition = precondition;
        self
    }

    /// Sets the delta.
    #[must_use]
    pub fn with_delta(mut self, delta: Delta) -> Self {
        self.delta = delta;
        self
    }

    /// Declares a parameter.
    #[must_use]
    pub fn with_parameter(mut self, name: impl Into<String>, kind: ParameterKind) -> Self {
        self.parameters.push(Parameter {
            name: name.into(),
            kind,
        });
        self
    }

    /// Declares the successors.
    #[must_use]
    pub fn with_successors(mut self, successors: Vec<SkillId>) -> Self {
        self.successors = Some(successors);
        self
    }

    /// Sets the time budget.
    #[must_use]
    pub fn with_time_budget_ms(mut self, ms: u32) -> Self {
        self.time_budget_ms = ms;
        self
    }
}
