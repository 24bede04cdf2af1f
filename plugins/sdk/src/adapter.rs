//! The [`VlmAdapter`] trait.

use crate::bindings::adapter::exports::momastage::platform::adapter::{
    AdapterError, AdapterInfo, CheckRequest, DecomposeRequest, Decomposition, PlanRequest,
    Proposal, Setting, Verdict,
};

/// A vision-language-model adapter: carries host-built prompts to a model
/// back end and turns replies into plan steps. All methods have defaults;
/// export the type with [`export_adapter!`](crate::export_adapter).
pub trait VlmAdapter: Default + 'static {
    /// Identifies the adapter. The default takes name, version and
    /// description from the crate's `Cargo.toml` (the name without a
    /// `momastage-adapter-` prefix, so package `momastage-adapter-gemini`
    /// is adapter `gemini`), with
    /// [`accepts_images`](Self::accepts_images) and
    /// [`wants_full_graph`](Self::wants_full_graph).
    fn info(&self) -> Option<AdapterInfo> {
        None
    }

    /// Whether the back end takes images. Default: no.
    fn accepts_images(&self) -> bool {
        false
    }

    /// Whether the adapter wants every node's precondition and delta rather
    /// than the topology. Default: no.
    fn wants_full_graph(&self) -> bool {
        false
    }

    /// Apply settings from the host configuration. Default: accept any.
    ///
    /// # Errors
    /// `not-configured` naming the missing or invalid setting.
    fn configure(&mut self, settings: &[Setting]) -> Result<(), AdapterError> {
        let _ = settings;
        Ok(())
    }

    /// Propose a plan. Default: refuse.
    ///
    /// # Errors
    /// Any [`AdapterError`]; the planner records it and may retry.
    fn plan(&mut self, request: &PlanRequest) -> Result<Proposal, AdapterError> {
        let _ = request;
        Err(AdapterError::Refused(
            "this adapter does not plan".to_owned(),
        ))
    }

    /// Answer a semantic scene check. Default: refuse.
    ///
    /// # Errors
    /// Any [`AdapterError`].
    fn check(&mut self, request: &CheckRequest) -> Result<Verdict, AdapterError> {
        let _ = request;
        Err(AdapterError::Refused(
            "this adapter does not answer scene checks".to_owned(),
        ))
    }

    /// Split the instruction into subgoal instructions, in order (the
    /// `deco` baseline). Default: refuse; the host then splits by the
    /// task's structured goals.
    ///
    /// # Errors
    /// Any [`AdapterError`].
    fn decompose(&mut self, request: &DecomposeRequest) -> Result<Decomposition, AdapterError> {
        let _ = request;
        Err(AdapterError::Refused(
            "this adapter does not decompose instructions".to_owned(),
        ))
    }
}

#[doc(hidden)]
pub fn run_describe<A: VlmAdapter>(adapter: &A, package: (&str, &str, &str)) -> AdapterInfo {
    adapter.info().unwrap_or_else(|| AdapterInfo {
        name: package
            .0
            .strip_prefix("momastage-adapter-")
            .unwrap_or(package.0)
            .to_owned(),
        version: package.1.to_owned(),
        description: package.2.to_owned(),
        accepts_images: adapter.accepts_images(),
        wants_full_graph: adapter.wants_full_graph(),
    })
}

/// Export a [`VlmAdapter`] type as the component's `adapter` interface.
#[macro_export]
macro_rules! export_adapter {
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

            impl $crate::__private::AdapterGuest for Export {
                fn describe() -> $crate::types::AdapterInfo {
                    with_instance(|a| {
                        $crate::__private::run_adapter_describe(
                            a,
                            (
                                env!("CARGO_PKG_NAME"),
                                env!("CARGO_PKG_VERSION"),
                                env!("CARGO_PKG_DESCRIPTION"),
                            ),
                        )
                    })
                }

                fn configure(
                    settings: ::std::vec::Vec<$crate::types::Setting>,
                ) -> ::core::result::Result<(), $crate::types::AdapterError> {
                    with_instance(|a| $crate::VlmAdapter::configure(a, &settings))
                }

                fn plan(
                    request: $crate::types::PlanRequest,
                ) -> ::core::result::Result<$crate::types::Proposal, $crate::types::AdapterError>
                {
                    with_instance(|a| $crate::VlmAdapter::plan(a, &request))
                }

                fn check(
                    request: $crate::types::CheckRequest,
                ) -> ::core::result::Result<$crate::types::Verdict, $crate::types::AdapterError>
                {
                    with_instance(|a| $crate::VlmAdapter::check(a, &request))
                }

                fn decompose(
                    request: $crate::types::DecomposeRequest,
                ) -> ::core::result::Result<
                    $crate::types::Decomposition,
                    $crate::types::AdapterError,
                > {
                    with_instance(|a| $crate::VlmAdapter::decompose(a, &request))
                }
            }

            $crate::__private::export_adapter_world!(Export);
        };
    };
}
