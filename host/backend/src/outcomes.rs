//! Outcome models: how often each type of semantic skill fails in the
//! simulated world, and how.
//!
//! The [`Noise`](crate::world::Noise) table injects trouble by kind
//! (a missed grasp, a blocked base); an [`OutcomeModel`] instead describes a
//! skill *profile* — RL or behaviour-cloned pick and place, PPO navigation —
//! by skill type: the probability that a step of that type succeeds, and of
//! its failures the share that trips the arm's force limit (FLE, terminal)
//! rather than ending short of the outcome (TLE, recoverable). The
//! evaluation calibrates these against the paper's open-loop ground-truth
//! survival and its FLE/TLE split; a model can also give one task its own
//! probabilities (objects differ, so a task's skills do too), and stages of
//! progress at which that task's steps fail more (or less) often: from the
//! stage's step on, a step of a type that succeeds with `p` succeeds with
//! `p^hazard` (its log-loss is scaled by `hazard`).
//!
//! Each failure is injected into the simulated devices, never reported
//! around them, so the drivers, the skill components and the monitor see
//! it as they would on the robot:
//!
//! | type | force-limit failure | other failure |
//! | --- | --- | --- |
//! | navigate | — (refused when configured) | the base's e-stop latches: the drive stalls |
//! | pick | collision protection trips on the arm | the jaws close on nothing |
//! | place, open, close | collision protection trips on the arm | a joint reports it is past its limit: the arm refuses to move |
//!
//! ```
//! use momastage_backend::outcomes::{OutcomeModel, SkillType, Trouble};
//! let model: OutcomeModel = toml::from_str(
//!     "name = \"demo\"\n[skills]\npick = { success = 0.8, force-share = 0.5 }",
//! ).unwrap();
//! model.validate().unwrap();
//! // Two uniform draws decide a step: whether it fails, then how.
//! // (The 0 is how many steps of the episode have succeeded before this one.)
//! assert_eq!(model.roll(None, SkillType::Pick, 0, 0.9, 0.1), Trouble::ForceLimit);
//! assert_eq!(model.roll(None, SkillType::Pick, 0, 0.9, 0.7), Trouble::Miss);
//! assert_eq!(model.roll(None, SkillType::Pick, 0, 0.1, 0.1), Trouble::None);
//! // Types the model does not name always succeed.
//! assert_eq!(model.roll(None, SkillType::Navigate, 0, 0.99, 0.0), Trouble::None);
//! ```

use std::collections::BTreeMap;

use momastage_ssg as ssg;
use serde::{Deserialize, Serialize};

/// The semantic skill types an outcome model distinguishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SkillType {
    Navigate,
    Pick,
    Place,
    Open,
    Close,
}

impl SkillType {
    pub const ALL: [SkillType; 5] = [
        SkillType::Navigate,
        SkillType::Pick,
        SkillType::Place,
        SkillType::Open,
        SkillType::Close,
    ];

    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            SkillType::Navigate => "navigate",
            SkillType::Pick => "pick",
            SkillType::Place => "place",
            SkillType::Open => "open",
            SkillType::Close => "close",
        }
    }

    /// The type of a node, from its delta: a gripper `ADD` is a pick, a
    /// `SUB` a place, a `MOVE` a navigation, a flag set an open and a flag
    /// cleared a close. Action skills and anything else have none.
    #[must_use]
    pub fn of(node: &ssg::SkillNode) -> Option<SkillType> {
        if node.kind != ssg::SkillKind::Semantic {
            return None;
        }
        let grippers = &node.delta.grippers;
        if grippers
            .iter()
            .any(|g| matches!(g.change, ssg::GripperChange::Add(_)))
        {
            return Some(SkillType::Pick);
        }
        if grippers
            .iter()
            .any(|g| matches!(g.change, ssg::GripperChange::Sub(_)))
        {
            return Some(SkillType::Place);
        }
        if node.delta.region.is_some() {
            return Some(SkillType::Navigate);
        }
        match node.delta.flags.first() {
            Some(f) if f.value => Some(SkillType::Open),
            Some(_) => Some(SkillType::Close),
            None => None,
        }
    }
}

/// How one skill type fares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct SkillOutcome {
    /// Probability that a step succeeds.
    pub success: f64,
    /// Of the failures, the share that trips the force limit (FLE); the
    /// rest end short of the outcome (TLE).
    #[serde(default)]
    pub force_share: f64,
}

impl SkillOutcome {
    /// Never fails.
    pub const RELIABLE: SkillOutcome = SkillOutcome {
        success: 1.0,
        force_share: 0.0,
    };
}

/// What an outcome model injects into one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trouble {
    None,
    /// The jaws close on nothing.
    Miss,
    /// The arm's collision protection trips (FLE).
    ForceLimit,
    /// The base's e-stop latches.
    Blocked,
    /// A joint reports it is past its limit: the arm refuses to move.
    Stuck,
}

/// Success probabilities and failure splits per skill type, with optional
/// per-task overrides.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct OutcomeModel {
    /// The model's name, as reports print it.
    pub name: String,
    /// What the model is fitted to, in words.
    #[serde(default)]
    pub description: String,
    /// Per skill type; a type not named always succeeds.
    #[serde(default)]
    pub skills: BTreeMap<SkillType, SkillOutcome>,
    /// Per task id: types named here replace [`OutcomeModel::skills`].
    #[serde(default)]
    pub tasks: BTreeMap<String, BTreeMap<SkillType, SkillOutcome>>,
    /// Per task id: stages of progress, in order of [`Stage::after`]. A
    /// task without stages keeps every step's probability as it is.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub stages: BTreeMap<String, Vec<Stage>>,
}

/// A stage of a task's progress: once `after` of the episode's steps have
/// succeeded, each step's log-loss `-ln p` is multiplied by `hazard`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Stage {
    /// Steps of the episode that have succeeded before the stage begins.
    pub after: usize,
    /// The factor on each step's log-loss (1 leaves it unchanged).
    pub hazard: f64,
}

impl OutcomeModel {
    /// The outcome of `kind` for `task` (the task's own entry first).
    #[must_use]
    pub fn outcome(&self, task: Option<&str>, kind: SkillType) -> SkillOutcome {
        task.and_then(|t| self.tasks.get(t))
            .and_then(|m| m.get(&kind))
            .or_else(|| self.skills.get(&kind))
            .copied()
            .unwrap_or(SkillOutcome::RELIABLE)
    }

    /// The hazard of `task` once `done` steps have succeeded: that of the
    /// last stage begun, 1 before the first or without stages.
    #[must_use]
    pub fn hazard(&self, task: Option<&str>, done: usize) -> f64 {
        task.and_then(|t| self.stages.get(t))
            .and_then(|stages| stages.iter().rev().find(|s| s.after <= done))
            .map_or(1.0, |s| s.hazard)
    }

    /// The probability that a step of `kind` succeeds for `task` once
    /// `done` steps of the episode have succeeded.
    #[must_use]
    pub fn success(&self, task: Option<&str>, kind: SkillType, done: usize) -> f64 {
        self.outcome(task, kind)
            .success
            .powf(self.hazard(task, done))
    }

    /// Decide one step of `kind`, after `done` of the episode's steps have
    /// succeeded, from two uniform draws in `[0, 1)`: the step fails when
    /// `fail_draw >=` its [success](OutcomeModel::success); a failure is a
    /// force limit when `kind_draw < force_share`.
    #[must_use]
    pub fn roll(
        &self,
        task: Option<&str>,
        kind: SkillType,
        done: usize,
        fail_draw: f64,
        kind_draw: f64,
    ) -> Trouble {
        let o = self.outcome(task, kind);
        if fail_draw < self.success(task, kind, done) {
            return Trouble::None;
        }
        match kind {
            SkillType::Navigate => Trouble::Blocked,
            _ if kind_draw < o.force_share => Trouble::ForceLimit,
            SkillType::Pick => Trouble::Miss,
            SkillType::Place | SkillType::Open | SkillType::Close => Trouble::Stuck,
        }
    }

    /// Check every probability.
    ///
    /// # Errors
    /// A probability outside `[0, 1]`, or a force share on navigation (the
    /// base has no force limit), naming the entry.
    pub fn validate(&self) -> Result<(), String> {
        let check = |place: &str, kind: SkillType, o: &SkillOutcome| -> Result<(), String> {
            let name = kind.as_str();
            for (field, v) in [("success", o.success), ("force-share", o.force_share)] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(format!(
                        "outcome model {:?}: {place}{name}.{field} = {v} is not a probability in [0, 1]",
                        self.name
                    ));
                }
            }
            if kind == SkillType::Navigate && o.force_share > 0.0 {
                return Err(format!(
                    "outcome model {:?}: {place}navigate.force-share = {}: navigation has no force limit to trip",
                    self.name, o.force_share
                ));
            }
            Ok(())
        };
        for (k, o) in &self.skills {
            check("skills.", *k, o)?;
        }
        for (t, m) in &self.tasks {
            for (k, o) in m {
                check(&format!("tasks.{t}."), *k, o)?;
            }
        }
        for (t, stages) in &self.stages {
            for (i, st) in stages.iter().enumerate() {
                if !st.hazard.is_finite() || st.hazard < 0.0 {
                    return Err(format!(
                        "outcome model {:?}: stages.{t}[{i}].hazard = {} is not a factor >= 0",
                        self.name, st.hazard
                    ));
                }
                if i > 0 && st.after <= stages[i - 1].after {
                    return Err(format!(
                        "outcome model {:?}: stages.{t}[{i}].after = {} does not come after the stage before it ({})",
                        self.name,
                        st.after,
                        stages[i - 1].after
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> OutcomeModel {
        toml::from_str(
            r#"
name = "t"
[skills]
navigate = { success = 0.9 }
place = { success = 0.5, force-share = 0.25 }
[tasks.tidy.place]
success = 1.0
"#,
        )
        .expect("parses")
    }

    #[test]
    fn a_task_entry_replaces_the_type_default() {
        let m = model();
        assert_eq!(m.outcome(Some("tidy"), SkillType::Place).success, 1.0);
        assert_eq!(m.outcome(Some("other"), SkillType::Place).success, 0.5);
        assert_eq!(m.outcome(None, SkillType::Navigate).success, 0.9);
        assert_eq!(m.outcome(Some("tidy"), SkillType::Navigate).success, 0.9);
        assert_eq!(m.outcome(None, SkillType::Open), SkillOutcome::RELIABLE);
    }

    #[test]
    fn failures_split_by_the_force_share() {
        let m = model();
        assert_eq!(m.roll(None, SkillType::Place, 0, 0.49, 0.0), Trouble::None);
        assert_eq!(
            m.roll(None, SkillType::Place, 0, 0.5, 0.24),
            Trouble::ForceLimit
        );
        assert_eq!(m.roll(None, SkillType::Place, 0, 0.5, 0.25), Trouble::Stuck);
        assert_eq!(
            m.roll(None, SkillType::Navigate, 0, 0.95, 0.0),
            Trouble::Blocked
        );
        assert_eq!(
            m.roll(Some("tidy"), SkillType::Place, 0, 0.99, 0.0),
            Trouble::None
        );
    }

    #[test]
    fn stages_scale_a_steps_log_loss_from_their_step_on() {
        let mut m = model();
        m.stages.insert(
            "tidy".into(),
            vec![
                Stage {
                    after: 2,
                    hazard: 2.0,
                },
                Stage {
                    after: 4,
                    hazard: 0.0,
                },
            ],
        );
        m.validate().expect("valid");
        // navigate succeeds with 0.9; from the third step on with 0.81;
        // from the fifth on always.
        let at = |done| m.success(Some("tidy"), SkillType::Navigate, done);
        assert!((at(0) - 0.9).abs() < 1e-12 && (at(1) - 0.9).abs() < 1e-12);
        assert!((at(2) - 0.81).abs() < 1e-12 && (at(3) - 0.81).abs() < 1e-12);
        assert!((at(4) - 1.0).abs() < 1e-12 && (at(9) - 1.0).abs() < 1e-12);
        assert_eq!(
            m.roll(Some("tidy"), SkillType::Navigate, 0, 0.85, 0.0),
            Trouble::None
        );
        assert_eq!(
            m.roll(Some("tidy"), SkillType::Navigate, 2, 0.85, 0.0),
            Trouble::Blocked
        );
        // Other tasks have no stages.
        assert!((m.success(Some("other"), SkillType::Navigate, 3) - 0.9).abs() < 1e-12);
        // A stage out of order, or a negative hazard, is named.
        let mut bad = m.clone();
        bad.stages.get_mut("tidy").expect("tidy")[1].after = 2;
        let e = bad.validate().expect_err("order");
        assert!(
            e.contains("stages.tidy[1].after = 2 does not come after"),
            "{e}"
        );
        let mut bad = m.clone();
        bad.stages.get_mut("tidy").expect("tidy")[0].hazard = -1.0;
        let e = bad.validate().expect_err("negative");
        assert!(e.contains("stages.tidy[0].hazard = -1"), "{e}");
        // In a model file.
        let from_file: OutcomeModel =
            toml::from_str("name = \"f\"\n[[stages.tidy]]\nafter = 3\nhazard = 1.5\n")
                .expect("parses");
        assert_eq!(from_file.hazard(Some("tidy"), 3), 1.5);
    }

    #[test]
    fn bad_probabilities_are_named() {
        let mut m = model();
        m.skills.insert(
            SkillType::Pick,
            SkillOutcome {
                success: 1.2,
                force_share: 0.0,
            },
        );
        let e = m.validate().expect_err("out of range");
        assert_eq!(
            e,
            "outcome model \"t\": skills.pick.success = 1.2 is not a probability in [0, 1]"
        );
        let mut m = model();
        m.skills.insert(
            SkillType::Navigate,
            SkillOutcome {
                success: 0.9,
                force_share: 0.1,
            },
        );
        assert!(
            m.validate()
                .expect_err("nav")
                .contains("navigation has no force limit")
        );
        let bad: Result<OutcomeModel, _> =
            toml::from_str("name = \"x\"\n[skills]\nwipe = { success = 1.0 }");
        assert!(bad.is_err());
    }
}
