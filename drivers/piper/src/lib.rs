//! placeholder
pub mod protocol;
mod client;
mod error;
pub use client::*;
pub use error::{ArmError, LimitViolation, Result};
