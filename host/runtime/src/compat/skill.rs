//! The `skill` world of either release behind one face shaped like the
//! newest generated bindings (`SkillPre::new`, `instantiate`,
//! `momastage_platform_skill_plugin().call_describe/call_execute`), taking
//! and returning the newest types.

use wasmtime::AsContextMut;
use wasmtime::component::InstancePre;

use super::Contract;
use super::conv::{Conv, record};
use crate::bindings::skill as current;
use crate::bindings::v0_1::skill as old;
use crate::bindings::wit;

pub use crate::bindings::skill::exports;

use current::exports::momastage::platform::skill_plugin as c;
use old::exports::momastage::platform::skill_plugin as o;

record!(o::PluginInfo => c::PluginInfo { name, version, description });
record!(c::RegionInfo => o::RegionInfo { name, aliases });
record!(c::ObjectInfo => o::ObjectInfo { name, aliases, region, width });
record!(c::Setting => o::Setting { key, value });
record!(c::SceneContext => o::SceneContext {
    scene, grippers, regions, objects, flags, settings
});
record!(o::Description => c::Description { plugin, nodes });

/// A skill component linked and ready to instantiate, of either release.
pub enum SkillPre<T: 'static> {
    V0_2(current::SkillPre<T>),
    V0_1(old::SkillPre<T>),
}

impl<T: 'static> Clone for SkillPre<T> {
    fn clone(&self) -> Self {
        match self {
            SkillPre::V0_2(p) => SkillPre::V0_2(p.clone()),
            SkillPre::V0_1(p) => SkillPre::V0_1(p.clone()),
        }
    }
}

impl<T: 'static> SkillPre<T> {
    /// The bindings of the release `pre`'s component exports.
    ///
    /// # Errors
    /// When the component does not export that release's `skill-plugin`.
    pub fn new(pre: InstancePre<T>) -> wasmtime::Result<Self> {
        match Contract::of_component(pre.component()) {
            Some(Contract::V0_1) => Ok(SkillPre::V0_1(old::SkillPre::new(pre)?)),
            _ => Ok(SkillPre::V0_2(current::SkillPre::new(pre)?)),
        }
    }

    /// Instantiate in `store`.
    ///
    /// # Errors
    /// A trap or a limit while instantiating.
    pub fn instantiate(&self, store: impl AsContextMut<Data = T>) -> wasmtime::Result<Skill> {
        Ok(match self {
            SkillPre::V0_2(p) => Skill::V0_2(p.instantiate(store)?),
            SkillPre::V0_1(p) => Skill::V0_1(p.instantiate(store)?),
        })
    }
}

/// A live skill instance of either release.
pub enum Skill {
    V0_2(current::Skill),
    V0_1(old::Skill),
}

impl Skill {
    /// Its `skill-plugin` export.
    #[must_use]
    pub fn momastage_platform_skill_plugin(&self) -> Guest<'_> {
        Guest(self)
    }
}

/// The `skill-plugin` export, in the newest types.
pub struct Guest<'a>(&'a Skill);

impl Guest<'_> {
    /// `describe`, the scene given in the newest types.
    ///
    /// # Errors
    /// A trap, a limit or an interruption of the call.
    pub fn call_describe<S: AsContextMut>(
        &self,
        store: S,
        scene: &c::SceneContext,
    ) -> wasmtime::Result<Result<c::Description, String>> {
        match self.0 {
            Skill::V0_2(s) => s
                .momastage_platform_skill_plugin()
                .call_describe(store, scene),
            Skill::V0_1(s) => Ok(s
                .momastage_platform_skill_plugin()
                .call_describe(store, &scene.clone().conv())?
                .conv()),
        }
    }

    /// `execute`.
    ///
    /// # Errors
    /// A trap, a limit or an interruption of the call.
    pub fn call_execute<S: AsContextMut>(
        &self,
        store: S,
        node: &str,
        args: &[wit::Argument],
    ) -> wasmtime::Result<wit::SkillOutcome> {
        match self.0 {
            Skill::V0_2(s) => {
                s.momastage_platform_skill_plugin()
                    .call_execute(store, &node.to_owned(), args)
            }
            Skill::V0_1(s) => {
                let args: Vec<old::momastage::platform::types::Argument> = args.to_vec().conv();
                Ok(s.momastage_platform_skill_plugin()
                    .call_execute(store, &node.to_owned(), &args)?
                    .conv())
            }
        }
    }
}

super::opaque_debug!(SkillPre<T>, Skill);

impl std::fmt::Debug for Guest<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Guest").finish_non_exhaustive()
    }
}
