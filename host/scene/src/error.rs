//! What can be wrong with a scene. Each error names where: the scene (its
//! file or built-in name), then the field, then the problem, as a chain of
//! causes — `{:#}` of the error wrapped in `anyhow`, or any error reporter,
//! prints "scene t.toml: invalid: regions[1]: region a is defined twice".

use std::path::PathBuf;

/// A scene that cannot be read, parsed or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The scene file could not be read.
    #[error("reading scene {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not the shape of a scene.
    #[error("scene {origin}: not a valid scene")]
    Syntax {
        origin: String,
        #[source]
        source: Box<toml::de::Error>,
    },
    /// The scene parses but breaks a rule.
    #[error("scene {origin}: invalid")]
    Invalid {
        origin: String,
        #[source]
        source: Box<Error>,
    },
    /// Neither a built-in scene nor a file.
    #[error("no scene named {name:?}: not a built-in scene ({known}) and no such file")]
    Unknown { name: String, known: String },
    /// The field (or task, goal, step) the cause is about.
    #[error("{at}")]
    At {
        at: String,
        #[source]
        source: Box<Error>,
    },
    /// A rule the scene breaks, said in full.
    #[error("{0}")]
    Rule(String),
    /// A name, goal or plan the skill-state graph refuses.
    #[error(transparent)]
    Ssg(#[from] momastage_ssg::Error),
}

/// A scene result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The innermost cause: the rule broken, without where.
    #[must_use]
    pub fn root(&self) -> &Error {
        match self {
            Error::Invalid { source, .. } | Error::At { source, .. } => source.root(),
            e => e,
        }
    }
}

/// Says where an error happened: [`Error::At`] around it.
pub(crate) trait At<T> {
    fn at(self, at: impl FnOnce() -> String) -> Result<T>;
}

impl<T, E: Into<Error>> At<T> for std::result::Result<T, E> {
    fn at(self, at: impl FnOnce() -> String) -> Result<T> {
        self.map_err(|e| Error::At {
            at: at(),
            source: Box::new(e.into()),
        })
    }
}

/// A broken rule, formatted.
macro_rules! rule {
    ($($t:tt)*) => {
        $crate::error::Error::Rule(format!($($t)*))
    };
}

/// Return a broken rule.
macro_rules! bail {
    ($($t:tt)*) => {
        return Err($crate::error::rule!($($t)*))
    };
}

pub(crate) use {bail, rule};
