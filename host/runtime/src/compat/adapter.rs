//! The `vlm-adapter` world of either release behind one face shaped like
//! the newest generated bindings, taking and returning the newest types.
//!
//! A 0.1 adapter has no `decompose`: the call answers `refused` without
//! reaching the component, so the planner falls back as for any adapter
//! that cannot decompose. Its plan requests carry no receptacles and only
//! the named flag requirements (see `compat::types`).

use wasmtime::AsContextMut;
use wasmtime::component::InstancePre;

use super::Contract;
use super::conv::{Conv, record, variant};
use crate::bindings::adapter as current;
use crate::bindings::v0_1::adapter as old;

use current::exports::momastage::platform::adapter as c;
use old::exports::momastage::platform::adapter as o;

record!(o::AdapterInfo => c::AdapterInfo {
    name, version, description, accepts_images, wants_full_graph
});
record!(c::Setting => o::Setting { key, value });
variant!(c::GraphForm => o::GraphForm { Topology, Full, Flat });
record!(c::VocabularyEntry => o::VocabularyEntry { id, kind, description, parameters });
record!(c::Edge => o::Edge { from, to });
variant!(c::Goal => o::Goal {
    ObjectAt(x), Gripper(x), AllGrippersFree, RobotAt(x), Flag(x)
});
record!(c::PlanStep => o::PlanStep { node, args });
record!(o::PlanStep => c::PlanStep { node, args });
record!(c::Conflict => o::Conflict { step, node, kind, variable, required, held, message });
record!(c::Rejected => o::Rejected { steps, conflicts });
record!(c::Prompt => o::Prompt { system, user });
record!(o::Usage => c::Usage { prompt_tokens, completion_tokens, reasoning_tokens, total_tokens });
record!(o::Proposal => c::Proposal { steps, usage, reply, model });
record!(c::CheckRequest => o::CheckRequest {
    node, question, prompt, expected, observation, images
});
record!(o::Verdict => c::Verdict { holds, explanation, usage });
record!(o::HttpFailure => c::HttpFailure { status, body });
record!(o::Malformed => c::Malformed { reason, reply });
variant!(o::AdapterError => c::AdapterError {
    NotConfigured(x), NeedsLanguageModel(x), Network(x), HttpStatus(x), RateLimited(x), Timeout,
    MalformedReply(x), EmptyPlan, Refused(x)
});

impl Conv<o::PlanRequest> for c::PlanRequest {
    fn conv(self) -> o::PlanRequest {
        o::PlanRequest {
            instruction: self.instruction,
            prompt: self.prompt.conv(),
            graph_form: self.graph_form.conv(),
            vocabulary: self.vocabulary.conv(),
            edges: self.edges.conv(),
            nodes: self.nodes.conv(),
            state: self.state.conv(),
            goals: self.goals.conv(),
            rejected: self.rejected.conv(),
            images: self.images.conv(),
        }
    }
}

/// An adapter component linked and ready to instantiate, of either release.
pub enum VlmAdapterPre<T: 'static> {
    V0_2(current::VlmAdapterPre<T>),
    V0_1(old::VlmAdapterPre<T>),
}

impl<T: 'static> Clone for VlmAdapterPre<T> {
    fn clone(&self) -> Self {
        match self {
            VlmAdapterPre::V0_2(p) => VlmAdapterPre::V0_2(p.clone()),
            VlmAdapterPre::V0_1(p) => VlmAdapterPre::V0_1(p.clone()),
        }
    }
}

impl<T: Send + 'static> VlmAdapterPre<T> {
    /// The bindings of the release `pre`'s component exports.
    ///
    /// # Errors
    /// When the component does not export that release's `adapter`.
    pub fn new(pre: InstancePre<T>) -> wasmtime::Result<Self> {
        match Contract::of_component(pre.component()) {
            Some(Contract::V0_1) => Ok(VlmAdapterPre::V0_1(old::VlmAdapterPre::new(pre)?)),
            _ => Ok(VlmAdapterPre::V0_2(current::VlmAdapterPre::new(pre)?)),
        }
    }

    /// The contract release of the component.
    #[must_use]
    pub fn contract(&self) -> Contract {
        match self {
            VlmAdapterPre::V0_2(_) => Contract::V0_2,
            VlmAdapterPre::V0_1(_) => Contract::V0_1,
        }
    }

    /// Instantiate in `store`.
    ///
    /// # Errors
    /// A trap or a limit while instantiating.
    pub fn instantiate(&self, store: impl AsContextMut<Data = T>) -> wasmtime::Result<VlmAdapter> {
        Ok(match self {
            VlmAdapterPre::V0_2(p) => VlmAdapter::V0_2(p.instantiate(store)?),
            VlmAdapterPre::V0_1(p) => VlmAdapter::V0_1(p.instantiate(store)?),
        })
    }
}

/// A live adapter instance of either release.
pub enum VlmAdapter {
    V0_2(current::VlmAdapter),
    V0_1(old::VlmAdapter),
}

impl VlmAdapter {
    /// Its `adapter` export.
    #[must_use]
    pub fn momastage_platform_adapter(&self) -> Guest<'_> {
        Guest(self)
    }
}

/// The `adapter` export, in the newest types.
pub struct Guest<'a>(&'a VlmAdapter);

type Answer<T> = wasmtime::Result<Result<T, c::AdapterError>>;

impl Guest<'_> {
    /// `describe`.
    ///
    /// # Errors
    /// A trap, a limit or an interruption of the call.
    pub fn call_describe<S: AsContextMut>(&self, store: S) -> wasmtime::Result<c::AdapterInfo>
    where
        S::Data: Send,
    {
        match self.0 {
            VlmAdapter::V0_2(a) => a.momastage_platform_adapter().call_describe(store),
            VlmAdapter::V0_1(a) => Ok(a.momastage_platform_adapter().call_describe(store)?.conv()),
        }
    }

    /// `configure`.
    ///
    /// # Errors
    /// As [`Guest::call_describe`].
    pub fn call_configure<S: AsContextMut>(&self, store: S, settings: &[c::Setting]) -> Answer<()>
    where
        S::Data: Send,
    {
        match self.0 {
            VlmAdapter::V0_2(a) => a
                .momastage_platform_adapter()
                .call_configure(store, settings),
            VlmAdapter::V0_1(a) => {
                let settings: Vec<o::Setting> = settings.to_vec().conv();
                Ok(a.momastage_platform_adapter()
                    .call_configure(store, &settings)?
                    .conv())
            }
        }
    }

    /// `plan`.
    ///
    /// # Errors
    /// As [`Guest::call_describe`].
    pub fn call_plan<S: AsContextMut>(
        &self,
        store: S,
        request: &c::PlanRequest,
    ) -> Answer<c::Proposal>
    where
        S::Data: Send,
    {
        match self.0 {
            VlmAdapter::V0_2(a) => a.momastage_platform_adapter().call_plan(store, request),
            VlmAdapter::V0_1(a) => Ok(a
                .momastage_platform_adapter()
                .call_plan(store, &request.clone().conv())?
                .conv()),
        }
    }

    /// `check`.
    ///
    /// # Errors
    /// As [`Guest::call_describe`].
    pub fn call_check<S: AsContextMut>(
        &self,
        store: S,
        request: &c::CheckRequest,
    ) -> Answer<c::Verdict>
    where
        S::Data: Send,
    {
        match self.0 {
            VlmAdapter::V0_2(a) => a.momastage_platform_adapter().call_check(store, request),
            VlmAdapter::V0_1(a) => Ok(a
                .momastage_platform_adapter()
                .call_check(store, &request.clone().conv())?
                .conv()),
        }
    }

    /// `decompose`; a 0.1 adapter, which has none, is `refused`.
    ///
    /// # Errors
    /// As [`Guest::call_describe`].
    pub fn call_decompose<S: AsContextMut>(
        &self,
        store: S,
        request: &c::DecomposeRequest,
    ) -> Answer<c::Decomposition>
    where
        S::Data: Send,
    {
        match self.0 {
            VlmAdapter::V0_2(a) => a
                .momastage_platform_adapter()
                .call_decompose(store, request),
            VlmAdapter::V0_1(_) => Ok(Err(c::AdapterError::Refused(
                "the adapter implements momastage:platform@0.1.0, which has no decompose \
                 (added in 0.2.0)"
                    .to_owned(),
            ))),
        }
    }
}

super::opaque_debug!(VlmAdapterPre<T>, VlmAdapter);

impl std::fmt::Debug for Guest<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Guest").finish_non_exhaustive()
    }
}
