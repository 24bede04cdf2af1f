//! # momastage-backend
//!
//! The robot behind the capability interfaces: [`robot::DriverRobot`]
//! over the native Piper and Tracer drivers (real CAN or the simulated
//! devices on the virtual bus), the policy servers it forwards inference
//! to, and the simulated world ([`world::SimWorld`]) with its rendered
//! cameras, which applies each skill's effect in simulation and answers
//! the core's observer. [`setup`] starts either for a scene.

pub mod policies;
pub mod render;
pub mod robot;
pub mod setup;
pub mod world;

#[cfg(test)]
mod tests;
