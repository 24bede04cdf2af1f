//! # momastage-backend
//!
//! The robot behind the capability interfaces: [`robot::DriverRobot`]
//! over the native Piper and Tracer drivers (real CAN or the simulated
//! devices on the virtual bus), the policy servers it forwards inference
//! to, and the simulated world ([`world::SimWorld`]) with its rendered
//! cameras, which applies each skill's effect in simulation and answers
//! the core's observer. [`setup`] starts either for a scene.
//!
//! Failures are [`Error`]s: a robot that does not start (with the
//! driver's error as the cause), a policy table that cannot be used
//! (`policies.<name>: …`), a frame that cannot be drawn.

mod error;
pub mod outcomes;
pub mod policies;
pub mod render;
pub mod robot;
pub mod setup;
pub mod world;

#[cfg(test)]
mod tests;

pub use error::{Error, Result};
