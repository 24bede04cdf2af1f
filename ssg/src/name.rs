//! Making names from text: [`check_name`] and the checked constructors of
//! the name types of `id` — `new`, `TryFrom<String>`, `TryFrom<&str>` and
//! `FromStr`, which deserialisation goes through as well.
//!
//! They refuse text that breaks the name rule with [`Error::InvalidName`].
//! They live above `error` while the types live below it, since the error
//! type itself holds names (findings name their skill).

use crate::error::{Error, Result};
use crate::id::{FlagId, GripperId, ObjectId, ReceptacleId, RegionId, SkillId, name_problem};

/// Checks that `name` is a valid kebab-case name.
///
/// # Errors
/// [`Error::InvalidName`] saying what is wrong; `what` names the kind of
/// name in the message.
pub fn check_name(what: &'static str, name: &str) -> Result<()> {
    let reason = name_problem(name);
    match reason {
        None => Ok(()),
        Some(reason) => Err(Error::InvalidName {
            what,
            name: name.chars().take(80).collect(),
            reason,
        }),
    }
}

macro_rules! checked_constructors {
    ($($name:ident),* $(,)?) => {$(
        impl $name {
            /// Makes the name after checking its form.
            ///
            /// # Errors
            /// [`Error::InvalidName`] when the text is not lower-case
            /// kebab-case ASCII of at most 64 characters.
            pub fn new(name: impl Into<String>) -> Result<Self> {
                let name = name.into();
                check_name(Self::WHAT, &name)?;
                Ok(Self::checked(name))
            }
        }

        impl TryFrom<String> for $name {
            type Error = Error;
            fn try_from(s: String) -> Result<Self> {
                Self::new(s)
            }
        }

        impl TryFrom<&str> for $name {
            type Error = Error;
            fn try_from(s: &str) -> Result<Self> {
                Self::new(s)
            }
        }

        impl std::str::FromStr for $name {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                Self::new(s)
            }
        }
    )*};
}

checked_constructors!(RegionId, ObjectId, ReceptacleId, GripperId, FlagId, SkillId);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_kebab_case() {
        for ok in [
            "a",
            "dining-table",
            "left-arm-pick-blue-plate",
            "r2d2",
            "x-1-y",
        ] {
            assert!(RegionId::new(ok).is_ok(), "{ok}");
        }
        assert!(SkillId::new("a".repeat(64)).is_ok());
    }

    #[test]
    fn refuses_malformed() {
        for bad in [
            "",
            "-a",
            "a-",
            "a--b",
            "Dining",
            "a_b",
            "a b",
            "é",
            &"a".repeat(65),
        ] {
            assert!(ObjectId::new(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn error_names_the_problem() {
        let e = GripperId::new("Left").err().map(|e| e.to_string());
        assert_eq!(
            e.as_deref(),
            Some("invalid gripper name \"Left\": has upper-case letters")
        );
    }

    #[test]
    fn serde_validates() {
        let ok: std::result::Result<FlagId, _> = serde_json::from_str("\"fridge-open\"");
        assert!(ok.is_ok());
        let bad: std::result::Result<FlagId, _> = serde_json::from_str("\"Fridge\"");
        assert!(bad.is_err());
    }
}
