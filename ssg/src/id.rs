//! Newtype names: regions, objects, receptacles, grippers, flags, skill
//! ids, and the rule every name follows.
//!
//! Every name is lower-case kebab-case ASCII (`dining-table`, `blue-plate`):
//! letters and digits, single `-` between words, 1 to 64 characters. The
//! constructors refuse anything else, and so does deserialisation.
//!
//! This module holds the types and the rule; their checked constructors
//! (`new`, `TryFrom`, `FromStr`) are in `name`. The split keeps the types
//! below the error type, which they are part of (`Error::InvalidMetadata`
//! carries findings that name skills), while the constructors fail with
//! it (`Error::InvalidName`).

use std::borrow::Borrow;
use std::fmt;

use serde::{Deserialize, Serialize};

/// The longest name the contract allows.
pub const MAX_NAME_LEN: usize = 64;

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
            /// What the name names, in messages: `region`, `object`, …
            pub(crate) const WHAT: &'static str = $what;

            /// Wraps text whose form has been checked.
            pub(crate) fn checked(name: String) -> Self {
                Self(name)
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
    /// A receptacle of the scene that opens and closes, e.g. `fridge`.
    ReceptacleId,
    "receptacle"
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
