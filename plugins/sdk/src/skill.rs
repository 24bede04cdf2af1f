//! The [`Skill`] trait and its outcome types.

use crate::SkillId;
use crate::bindings::skill::exports::momastage::platform::skill_plugin::{
    Description, PluginInfo, SceneContext,
};
use crate::bindings::skill::momastage::platform::errors::CapabilityError;
use crate::bindings::skill::momastage::platform::types::{
    Argument, FailureKind, Measurement, SkillNode,
};

pub use crate::bindings::skill::momastage::platform::types::{Failure, SuccessReport as Success};

/// The result of executing one node: `Ok` with a report, or a failure with
/// its kind in the platform's taxonomy.
pub type Outcome = Result<Success, Failure>;

/// The arguments of a plan step: values for the node's declared parameters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Args(Vec<Argument>);

impl Args {
    /// Wrap the arguments the host passed.
    #[must_use]
    pub fn new(args: Vec<Argument>) -> Self {
        Self(args)
    }

    /// The value of parameter `name`, if given.
    #[must_use]
    pub fn get(&self, name: &str) -> Option<&str> {
        self.0
            .iter()
            .find(|a| a.name == name)
            .map(|a| a.value.as_str())
    }

    /// The value of parameter `name`, or a failure saying it is missing.
    ///
    /// # Errors
    /// A [`Failure`] of kind `other` naming the missing parameter.
    pub fn require(&self, name: &str) -> Result<&str, Failure> {
        self.get(name)
            .ok_or_else(|| Failure::new(FailureKind::Other, format!("missing argument {name:?}")))
    }

    /// Every argument, in the order given.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.0.iter().map(|a| (a.name.as_str(), a.value.as_str()))
    }
}

/// Constructors for [`Success`].
pub trait SuccessExt: Sized {
    /// A success with a message.
    fn new(message: impl Into<String>) -> Self;
    /// Add a measurement to the report.
    #[must_use]
    fn observed(self, name: impl Into<String>, value: f64, unit: impl Into<String>) -> Self;
}

impl SuccessExt for Success {
    fn new(message: impl Into<String>) -> Self {
        Success {
            message: message.into(),
            observed: Vec::new(),
        }
    }

    fn observed(mut self, name: impl Into<String>, value: f64, unit: impl Into<String>) -> Self {
        self.observed.push(Measurement {
            name: name.into(),
            value,
            unit: unit.into(),
        });
        self
    }
}

/// Constructors for [`Failure`].
pub trait FailureExt: Sized {
    /// A failure of `kind` with a message.
    fn new(kind: FailureKind, message: impl Into<String>) -> Self;
    /// Add a measurement to the failure.
    #[must_use]
    fn observed(self, name: impl Into<String>, value: f64, unit: impl Into<String>) -> Self;
}

impl FailureExt for Failure {
    fn new(kind: FailureKind, message: impl Into<String>) -> Self {
        Failure {
            kind,
            message: message.into(),
            observed: Vec::new(),
        }
    }

    fn observed(mut self, name: impl Into<String>, value: f64, unit: impl Into<String>) -> Self {
        self.observed.push(Measurement {
            name: name.into(),
            value,
            unit: unit.into(),
        });
        self
    }
}

/// A capability error becomes the failure of the matching kind, so `?`
/// works on capability calls inside [`Skill::execute`].
impl From<CapabilityError> for Failure {
    fn from(err: CapabilityError) -> Self {
        let (kind, message) = match err {
            CapabilityError::Timeout => (FailureKind::Timeout, "time budget ran out".to_owned()),
            CapabilityError::Cancelled => (FailureKind::Cancelled, "run cancelled".to_owned()),
            CapabilityError::ForceLimit(m) => (FailureKind::ForceLimit, m),
            CapabilityError::Refused(m) => (FailureKind::Blocked, format!("refused: {m}")),
            CapabilityError::Unavailable(m) => (FailureKind::Other, format!("unavailable: {m}")),
            CapabilityError::InvalidArgument(m) => {
                (FailureKind::Other, format!("invalid argument: {m}"))
            }
            CapabilityError::Fault(m) => (FailureKind::Other, format!("device fault: {m}")),
        };
        Failure::new(kind, message)
    }
}

/// A skill component: the nodes it serves and how it executes them.
///
/// Both methods have defaults, so a component implements only what it
/// needs. Export the type with [`export_skill!`](crate::export_skill).
pub trait Skill: Default + 'static {
    /// Identifies the plugin. The default takes the name, version and
    /// description from the component crate's `Cargo.toml`.
    fn info(&self) -> Option<PluginInfo> {
        None
    }

    /// The nodes this component serves for `scene`. The default serves none.
    ///
    /// # Errors
    /// A message the host shows to the operator with the plugin's name.
    fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
        let _ = scene;
        Ok(Vec::new())
    }

    /// Execute `node` with `args`. The default fails: a component that
    /// declares nodes must implement this.
    fn execute(&mut self, node: &SkillId, args: &Args) -> Outcome {
        let _ = args;
        Err(Failure::new(
            FailureKind::Other,
            format!("{node} is not executable by this component"),
        ))
    }
}

#[doc(hidden)]
pub fn run_describe<S: Skill>(
    skill: &mut S,
    scene: &SceneContext,
    package: (&str, &str, &str),
) -> Result<Description, String> {
    let nodes = skill.describe(scene)?;
    let plugin = skill.info().unwrap_or_else(|| PluginInfo {
        name: package.0.to_owned(),
        version: package.1.to_owned(),
        description: package.2.to_owned(),
    });
    Ok(Description { plugin, nodes })
}

#[doc(hidden)]
pub fn run_execute<S: Skill>(skill: &mut S, node: String, args: Vec<Argument>) -> Outcome {
    skill.execute(&SkillId::from_host(node), &Args::new(args))
}

/// Export a [`Skill`] type as the component's `skill-plugin` interface.
///
/// ```ignore
/// #[derive(Default)]
/// struct MySkill;
/// impl momastage_sdk::Skill for MySkill {}
/// momastage_sdk::export_skill!(MySkill);
/// ```
#[macro_export]
macro_rules! export_skill {
    ($ty:ty) => {
        const _: () = {
            ::std::thread_local! {
                static INSTANCE: ::core::cell::RefCell<::core::option::Option<$ty>> =
                    const { ::core::cell::RefCell::new(::core::option::Option::None) };
            }

            fn with_instance<R>(f: impl FnOnce(&mut $ty) -> R) -> R {
                INSTANCE.with(|cell| {
                    let mut slot = cell.borrow_mut();
                    f(slot.get_or_insert_with(<$ty as ::core::default::Default>::default))
                })
            }

            struct Export;

            impl $crate::__private::SkillGuest for Export {
                fn describe(
                    scene: $crate::types::SceneContext,
                ) -> ::core::result::Result<$crate::types::Description, ::std::string::String>
                {
                    with_instance(|s| {
                        $crate::__private::run_describe(
                            s,
                            &scene,
                            (
                                env!("CARGO_PKG_NAME"),
                                env!("CARGO_PKG_VERSION"),
                                env!("CARGO_PKG_DESCRIPTION"),
                            ),
                        )
                    })
                }

                fn execute(
                    node: ::std::string::String,
                    args: ::std::vec::Vec<$crate::types::Argument>,
                ) -> $crate::Outcome {
                    with_instance(|s| $crate::__private::run_execute(s, node, args))
                }
            }

            $crate::__private::export_skill_world!(Export);
        };
    };
}
