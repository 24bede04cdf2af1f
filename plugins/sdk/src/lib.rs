//! # The MoMaStage guest SDK
//!
//! Write MoMaStage skills and vision-language-model adapters in Rust. The
//! SDK wraps the bindings generated from the platform's WIT contract
//! (`wit/` at the repository root, package `momastage:platform@0.2.0`) in an
//! idiomatic layer: a [`Skill`] trait whose methods all have defaults, a
//! builder for skill-node metadata, typed capability wrappers, and the
//! [`export_skill!`] macro that does the export glue.
//!
//! Enable exactly one feature per component crate: `skill` for a component
//! of the `skill` world, `adapter` for one of the `vlm-adapter` world.
//!
//! ## A complete skill
//!
//! ```toml
//! # Cargo.toml
//! [lib]
//! crate-type = ["cdylib"]
//!
//! [dependencies]
//! momastage-sdk = { path = "../../sdk", features = ["skill"] }
//! ```
//!
//! ```ignore
//! use momastage_sdk::prelude::*;
//!
//! /// Opens any gripper of the embodiment.
//! #[derive(Default)]
//! struct OpenGripper;
//!
//! impl Skill for OpenGripper {
//!     fn describe(&mut self, scene: &SceneContext) -> Result<Vec<SkillNode>, String> {
//!         Ok(scene
//!             .grippers
//!             .iter()
//!             .map(|g| {
//!                 node::action(format!("open-gripper-{g}"), format!("open the {g} gripper"))
//!                     .clears(g.as_str())
//!                     .budget_ms(3_000)
//!                     .build()
//!             })
//!             .collect())
//!     }
//!
//!     fn execute(&mut self, node: &SkillId, _args: &Args) -> Outcome {
//!         let g = node.as_str().trim_start_matches("open-gripper-");
//!         gripper::command(g, gripper::state(g)?.max_width, 10.0)?;
//!         let reading = gripper::wait(g, 3_000)?;
//!         Ok(Success::new("gripper open").observed(format!("{g}-gripper-width"), reading.width, "m"))
//!     }
//! }
//!
//! momastage_sdk::export_skill!(OpenGripper);
//! ```
//!
//! Build it with `cargo build --release --target wasm32-wasip2`; the result
//! in `target/wasm32-wasip2/release/<name>.wasm` is a component. Drop it in
//! the host's plugin folder and run `momastage-host load plugins/`.
//!
//! ## How calls arrive
//!
//! The host makes one instance per plugin and never calls it concurrently.
//! The export macro keeps one value of your type (made with `Default`) for
//! the life of the instance, so `describe` can remember scene facts that
//! `execute` needs. After a trap or a time-budget overrun the host discards
//! the instance and makes a fresh one, calling `describe` again first.

#[cfg(all(feature = "skill", feature = "adapter"))]
compile_error!(
    "momastage-sdk: enable exactly one of the features `skill` and `adapter` per component \
     (build skill and adapter crates in separate cargo invocations)"
);

mod bindings;
mod ids;
pub use ids::{FlagId, GripperId, InvalidName, ObjectId, RegionId, SkillId, validate_name};

#[cfg(feature = "skill")]
mod skill;
#[cfg(feature = "skill")]
pub use skill::{Args, Failure, FailureExt, Outcome, Skill, Success, SuccessExt};

#[cfg(feature = "skill")]
pub mod node;

#[cfg(feature = "skill")]
pub mod caps;

#[cfg(feature = "skill")]
pub mod drive;

#[cfg(feature = "adapter")]
mod adapter;
#[cfg(feature = "adapter")]
pub use adapter::VlmAdapter;

#[cfg(feature = "adapter")]
pub mod chat;
#[cfg(feature = "adapter")]
pub mod http;
#[cfg(feature = "adapter")]
pub mod media;
#[cfg(feature = "adapter")]
pub mod reply;
#[cfg(feature = "adapter")]
pub mod settings;

/// Logging and the clock, for adapters.
#[cfg(feature = "adapter")]
pub mod caps {
    /// Log lines the host keeps with the call.
    pub mod log {
        pub use crate::bindings::adapter::momastage::platform::log::{Level, log};
    }
    /// The host's clock.
    pub mod clock {
        pub use crate::bindings::adapter::momastage::platform::clock::{now_ms, remaining_ms};
    }
}

/// The WIT types of `momastage:platform/types`, as plain Rust data.
#[cfg(feature = "skill")]
pub mod types {
    pub use crate::bindings::skill::exports::momastage::platform::skill_plugin::{
        Description, ObjectInfo, PluginInfo, RegionInfo, SceneContext, Setting,
    };
    pub use crate::bindings::skill::momastage::platform::errors::CapabilityError;
    pub use crate::bindings::skill::momastage::platform::types::*;
}

/// The WIT types of `momastage:platform/types` and the adapter interface.
#[cfg(feature = "adapter")]
pub mod types {
    pub use crate::bindings::adapter::exports::momastage::platform::adapter::{
        AdapterError, AdapterInfo, CheckRequest, Conflict, DecomposeRequest, Decomposition, Edge,
        Goal, GraphForm, HttpFailure, Malformed, PlanRequest, PlanStep, Prompt, Proposal,
        Receptacle, Rejected, Setting, Usage, Verdict, VocabularyEntry,
    };
    pub use crate::bindings::adapter::momastage::platform::types::*;
}

/// Everything a skill or adapter usually needs, in one import.
pub mod prelude {
    #[cfg(feature = "adapter")]
    pub use crate::VlmAdapter;
    #[cfg(feature = "adapter")]
    pub use crate::caps::log;
    #[cfg(feature = "skill")]
    pub use crate::caps::{arm, base, clock, gripper, log, perception, policy};
    #[cfg(feature = "skill")]
    pub use crate::node;
    #[cfg(feature = "adapter")]
    pub use crate::types::{
        AdapterError, AdapterInfo, CheckRequest, PlanRequest, PlanStep, Proposal, Setting, Usage,
        Verdict,
    };
    #[cfg(feature = "skill")]
    pub use crate::types::{
        CapabilityError, FailureKind, SceneContext, SkillKind, SkillNode, Term,
    };
    #[cfg(feature = "skill")]
    pub use crate::{Args, Failure, FailureExt, Outcome, Skill, Success, SuccessExt};
    pub use crate::{GripperId, ObjectId, RegionId, SkillId};
}

/// Support for the export macros; not part of the public API.
#[doc(hidden)]
pub mod __private {
    #[cfg(feature = "adapter")]
    pub use crate::adapter::run_describe as run_adapter_describe;
    #[cfg(feature = "adapter")]
    pub use crate::bindings::adapter as adapter_world;
    #[cfg(feature = "adapter")]
    pub use crate::bindings::adapter::__momastage_export_adapter_world as export_adapter_world;
    #[cfg(feature = "adapter")]
    pub use crate::bindings::adapter::exports::momastage::platform::adapter::Guest as AdapterGuest;
    #[cfg(feature = "skill")]
    pub use crate::bindings::skill as skill_world;
    #[cfg(feature = "skill")]
    pub use crate::bindings::skill::__momastage_export_skill_world as export_skill_world;
    #[cfg(feature = "skill")]
    pub use crate::bindings::skill::exports::momastage::platform::skill_plugin::Guest as SkillGuest;
    #[cfg(feature = "skill")]
    pub use crate::skill::{run_describe, run_execute};
}
