//! Host-side bindings generated from the WIT contract in `wit/`.
//!
//! The skill world generates the shared interfaces (types, errors, the
//! capabilities); the adapter world reuses them, and takes `wasi:http` from
//! wasmtime-wasi-http.

/// The `skill` world.
pub mod skill {
    wasmtime::component::bindgen!({
        path: "../../wit",
        world: "momastage:platform/skill",
    });
}

/// The `vlm-adapter` world.
pub mod adapter {
    wasmtime::component::bindgen!({
        path: "../../wit",
        world: "momastage:platform/vlm-adapter",
        require_store_data_send: true,
        with: {
            "momastage:platform/types": super::skill::momastage::platform::types,
            "momastage:platform/errors": super::skill::momastage::platform::errors,
            "momastage:platform/log": super::skill::momastage::platform::log,
            "momastage:platform/clock": super::skill::momastage::platform::clock,
            "wasi": wasmtime_wasi_http::p2::bindings,
        },
    });
}

pub use skill::momastage::platform::types as wit;

/// The contract version this host implements.
pub const CONTRACT_VERSION: &str = "0.1.0";
/// The export a skill component must have.
pub const SKILL_EXPORT: &str = "momastage:platform/skill-plugin@0.1.0";
/// The export an adapter component must have.
pub const ADAPTER_EXPORT: &str = "momastage:platform/adapter@0.1.0";
