//! Tests over the whole backend: the driver-backed robot with a simulated
//! world started by [`crate::setup`].

mod robot;
mod world;
