//! The capability interfaces of 0.1.0 for 0.1 components: each call goes
//! to the newest interface's implementation on the same [`PluginState`],
//! so deadlines, cancellation, panics and tracing behave exactly alike.
//! Their WIT did not change between the releases; only the names (and so
//! the generated types) differ.

use std::collections::BTreeSet;

use wasmtime::component::{HasSelf, Linker};

use super::conv::Conv;
use crate::bindings::skill::momastage::platform as c;
use crate::bindings::v0_1::skill::momastage::platform as o;
use crate::caps::PluginState;
use crate::grants::Capability;

type Trappable<T> = wasmtime::Result<T>;
type Wire<T> = Result<T, o::errors::CapabilityError>;

/// Adds the 0.1.0 interfaces among `capabilities` (and the type-only
/// ones) to `l`, beside the newest: a plugin's linker serves components of
/// either release.
pub(crate) fn add_to_linker(
    l: &mut Linker<PluginState>,
    capabilities: &BTreeSet<Capability>,
) -> wasmtime::Result<()> {
    o::types::add_to_linker::<PluginState, HasSelf<PluginState>>(l, |s| s)?;
    o::errors::add_to_linker::<PluginState, HasSelf<PluginState>>(l, |s| s)?;
    for cap in capabilities {
        match cap {
            Capability::Arm => o::arm::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            Capability::Gripper => o::gripper::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            Capability::Base => o::base::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            Capability::Perception => {
                o::perception::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?;
            }
            Capability::Policy => o::policy::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            Capability::Clock => o::clock::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            Capability::Log => o::log::add_to_linker::<PluginState, HasSelf<_>>(l, |s| s)?,
            // wasi:http is the same package in both releases.
            Capability::Http => {}
        }
    }
    Ok(())
}

impl o::types::Host for PluginState {}
impl o::errors::Host for PluginState {}

impl o::arm::Host for PluginState {
    fn arms(&mut self) -> Trappable<Vec<String>> {
        c::arm::Host::arms(self)
    }
    fn move_joints(&mut self, arm: String, positions: Vec<f64>, speed: f64) -> Trappable<Wire<()>> {
        Ok(c::arm::Host::move_joints(self, arm, positions, speed)?.conv())
    }
    fn move_pose(&mut self, arm: String, target: o::arm::Pose, speed: f64) -> Trappable<Wire<()>> {
        Ok(c::arm::Host::move_pose(self, arm, target.conv(), speed)?.conv())
    }
    fn move_home(&mut self, arm: String, speed: f64) -> Trappable<Wire<()>> {
        Ok(c::arm::Host::move_home(self, arm, speed)?.conv())
    }
    fn wait(&mut self, arm: String, timeout_ms: u32) -> Trappable<Wire<o::arm::ArmState>> {
        Ok(c::arm::Host::wait(self, arm, timeout_ms)?.conv())
    }
    fn halt(&mut self, arm: String) -> Trappable<Wire<()>> {
        Ok(c::arm::Host::halt(self, arm)?.conv())
    }
    fn state(&mut self, arm: String) -> Trappable<Wire<o::arm::ArmState>> {
        Ok(c::arm::Host::state(self, arm)?.conv())
    }
}

impl o::gripper::Host for PluginState {
    fn grippers(&mut self) -> Trappable<Vec<String>> {
        c::gripper::Host::grippers(self)
    }
    fn command(&mut self, gripper: String, width: f64, effort: f64) -> Trappable<Wire<()>> {
        Ok(c::gripper::Host::command(self, gripper, width, effort)?.conv())
    }
    fn wait(
        &mut self,
        gripper: String,
        timeout_ms: u32,
    ) -> Trappable<Wire<o::gripper::GripperReading>> {
        Ok(c::gripper::Host::wait(self, gripper, timeout_ms)?.conv())
    }
    fn state(&mut self, gripper: String) -> Trappable<Wire<o::gripper::GripperReading>> {
        Ok(c::gripper::Host::state(self, gripper)?.conv())
    }
}

impl o::base::Host for PluginState {
    fn set_velocity(&mut self, linear: f64, angular: f64) -> Trappable<Wire<()>> {
        Ok(c::base::Host::set_velocity(self, linear, angular)?.conv())
    }
    fn stop(&mut self) -> Trappable<Wire<()>> {
        Ok(c::base::Host::stop(self)?.conv())
    }
    fn odometry(&mut self) -> Trappable<Wire<o::base::OdometryReading>> {
        Ok(c::base::Host::odometry(self)?.conv())
    }
    fn region_goal(&mut self, region: String) -> Trappable<Wire<o::base::Pose2d>> {
        Ok(c::base::Host::region_goal(self, region)?.conv())
    }
}

impl o::perception::Host for PluginState {
    fn cameras(&mut self) -> Trappable<Vec<String>> {
        c::perception::Host::cameras(self)
    }
    fn capture(&mut self, camera: String) -> Trappable<Wire<o::types::Image>> {
        Ok(c::perception::Host::capture(self, camera)?.conv())
    }
}

impl o::policy::Host for PluginState {
    fn run(
        &mut self,
        name: String,
        obs: o::policy::Observation,
    ) -> Trappable<Wire<o::policy::ActionChunk>> {
        Ok(c::policy::Host::run(self, name, obs.conv())?.conv())
    }
}

impl o::clock::Host for PluginState {
    fn now_ms(&mut self) -> Trappable<u64> {
        c::clock::Host::now_ms(self)
    }
    fn remaining_ms(&mut self) -> Trappable<u32> {
        c::clock::Host::remaining_ms(self)
    }
    fn sleep(&mut self, ms: u32) -> Trappable<Wire<()>> {
        Ok(c::clock::Host::sleep(self, ms)?.conv())
    }
}

impl o::log::Host for PluginState {
    fn log(&mut self, level: o::log::Level, message: String) {
        c::log::Host::log(self, level.conv(), message);
    }
}
