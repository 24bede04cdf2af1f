//! Newtype ids for the names the platform uses.

use std::fmt;

/// A name that is not lower-case kebab-case ASCII of at most 64 characters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidName {
    /// The rejected text.
    pub name: String,
    /// Why it was rejected.
    pub reason: &'static str,
}

impl fmt::Display for InvalidName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid name {:?}: {}", self.name, self.reason)
    }
}

impl std::error::Error for InvalidName {}

/// Check that `name` is lower-case kebab-case ASCII: letters and digits in
/// words joined by single `-`, 1 to 64 characters. The host applies the same
/// rule to all metadata.
///
/// # Errors
/// Returns [`InvalidName`] saying what is wrong with the name.
pub fn validate_name(name: &str) -> Result<(), InvalidName> {
    let fail = |reason| {
        Err(InvalidName {
            name: name.to_owned(),
            reason,
        })
    };
    if name.is_empty() {
        return fail("it is empty");
    }
    if name.len() > 64 {
        return fail("it is longer than 64 characters");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
    {
        return fail("only lower-case ASCII letters, digits and '-' are allowed");
    }
    if name.starts_with('-') || name.ends_with('-') || name.contains("--") {
        return fail("'-' must join two words");
    }
    Ok(())
}

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(String);

        impl $name {
            /// Wrap a name, checking its form.
            ///
            /// # Errors
            /// Returns [`InvalidName`] when the name is not kebab-case.
            pub fn new(name: impl Into<String>) -> Result<Self, InvalidName> {
                let name = name.into();
                validate_name(&name)?;
                Ok(Self(name))
            }

            /// The name as text.
            #[must_use]
            pub fn as_str(&self) -> &str {
                &self.0
            }

            /// Wrap a name the host already validated.
            #[must_use]
            pub fn from_host(name: String) -> Self {
                Self(name)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl From<$name> for String {
            fn from(id: $name) -> String {
                id.0
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.0 == *other
            }
        }
    };
}

id_type!(
    /// The id of a skill node, e.g. `left-arm-pick-blue-plate`.
    SkillId
);
id_type!(
    /// A region of the scene, e.g. `dining-table`.
    RegionId
);
id_type!(
    /// An object of the scene, e.g. `blue-plate`.
    ObjectId
);
id_type!(
    /// A gripper of the embodiment, e.g. `left`.
    GripperId
);
id_type!(
    /// A boolean scene flag, e.g. `fridge-open`.
    FlagId
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_kebab_case() {
        assert!(validate_name("left-arm-pick-blue-plate").is_ok());
        assert!(validate_name("a1").is_ok());
    }

    #[test]
    fn rejects_other_forms() {
        for bad in [
            "",
            "Left",
            "a_b",
            "-a",
            "a-",
            "a--b",
            "a b",
            &"x".repeat(65),
        ] {
            assert!(validate_name(bad).is_err(), "{bad:?} should be rejected");
        }
        assert_eq!(
            SkillId::new("Pick").unwrap_err().reason,
            "only lower-case ASCII letters, digits and '-' are allowed"
        );
    }
}
