//! Newtype names: regions, objects, grippers, flags, skill ids.
//!
//! Every name is lower-case kebab-case ASCII (`dining-table`, `blue-plate`):
//! letters and digits, single `-` between words, 1 to 64 characters. The
//! constructors refuse anything else, and so does deserialisation.

use std::borrow::Borrow;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The longest name the contract allows.
pub const MAX_NAME_LEN: usize = 64;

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

/// Why `name` is not a valid kebab-case name, or `None` when it is.
pub(crate) fn name_problem(name: &str) -> Option<&'static str> {
    if name.is_empty() {
        return Some("empty");
    }
    if name.len() > MAX_NAME_LEN {
        return Some("longer than 64 characters");
    }
    let bytes = name.as_bytes();
    if bytes[0] == b'-' || bytes[bytes.len() - 1] == b'-' {
        return Some("starts or ends with '-'");
    }
    let mut prev_dash = false;
    for &b in bytes {
        match b {
            b'a'..=b'z' | b'0'..=b'9' => prev_dash = false,
            b'-' if prev_dash => return Some("has '--'"),
            b'-' => prev_dash = true,
            b'A'..=b'Z' => return Some("has upper-case letters"),
            _ => return Some("has characters other than a-z, 0-9 and '-'"),
        }
    }
    None
}

macro_rules! name_type {
    ($(#[$doc:meta])* $name:ident, $what:literal) => {
        $(#[$doc])*
        #[derive(Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(try_from = "String", into = "String")]
        pub struct $name(String);

        impl $name {
            /// Makes the name after checking its form.
            ///
            /// # Errors
            /// [`Error::InvalidName`] when the text is not lower-case
            /// kebab-case ASCII of at most 64 characters.
            pub fn new(name: impl Into<String>) -> Result<Self> {
                let name = name.into();
                check_name($what, &name)?;
                Ok(Self(name))
            }

            /// The name as text.
            #[must_use]
            pub fn as_str(&self) -> &str {
                &self.0
            }

            /// The name as an owned string.
            #[must_use]
            pub fn into_string(self) -> String {
                self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl fmt::Debug for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{}({:?})", stringify!($name), self.0)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl Borrow<str> for $name {
            fn borrow(&self) -> &str {
                &self.0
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

        impl From<$name> for String {
            fn from(n: $name) -> String {
                n.0
            }
        }
    };
}

name_type!(
    /// A discrete region of the scene, e.g. `pantry`.
    RegionId,
    "region"
);
name_type!(
    /// A named object of the scene, e.g. `blue-plate`.
    ObjectId,
    "object"
);
name_type!(
    /// A gripper named by the embodiment, e.g. `left`.
    GripperId,
    "gripper"
);
name_type!(
    /// A named boolean scene fact, e.g. `fridge-open`.
    FlagId,
    "flag"
);
name_type!(
    /// The id of a skill node, e.g. `left-arm-pick-blue-plate`.
    SkillId,
    "skill"
);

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
