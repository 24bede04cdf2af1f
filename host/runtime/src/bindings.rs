//! Host-side bindings generated from the WIT contract in `wit/`.
//!
//! The skill world generates the shared interfaces (types, errors, the
//! capabilities); the adapter world reuses them, and takes `wasi:http` from
//! wasmtime-wasi-http.
//!
//! Every import that reaches the robot backend is `trappable`: its host
//! function returns a `wasmtime::Result`, so a panic inside a backend is
//! caught at the linker's edge and becomes a trap of the calling plugin
//! (see the `caps` state), never an unwind through the guest.

/// The `skill` world.
pub mod skill {
    wasmtime::component::bindgen!({
        path: "../../wit",
        world: "momastage:platform/skill",
        imports: {
            "momastage:platform/arm": trappable,
            "momastage:platform/gripper": trappable,
            "momastage:platform/base": trappable,
            "momastage:platform/perception": trappable,
            "momastage:platform/policy": trappable,
            "momastage:platform/clock": trappable,
        },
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

/// The frozen bindings of release 0.1.0 (`wit/since_v0.1.0/`), for
/// components built against it. Their values are converted to the newest
/// types at the edge (`crate::compat`); nothing else uses them.
pub mod v0_1 {
    /// The `skill` world of 0.1.0.
    pub mod skill {
        wasmtime::component::bindgen!({
            path: "../../wit/since_v0.1.0",
            world: "momastage:platform/skill@0.1.0",
            imports: {
                "momastage:platform/arm": trappable,
                "momastage:platform/gripper": trappable,
                "momastage:platform/base": trappable,
                "momastage:platform/perception": trappable,
                "momastage:platform/policy": trappable,
                "momastage:platform/clock": trappable,
            },
        });
    }

    /// The `vlm-adapter` world of 0.1.0.
    pub mod adapter {
        wasmtime::component::bindgen!({
            path: "../../wit/since_v0.1.0",
            world: "momastage:platform/vlm-adapter@0.1.0",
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
}

pub use skill::momastage::platform::types as wit;

/// The contract version this host implements (the newest).
pub const CONTRACT_VERSION: &str = "0.2.0";
/// Every contract version whose components this host loads, newest first.
pub const SUPPORTED_VERSIONS: [&str; 2] = ["0.2.0", "0.1.0"];
/// The export a skill component must have.
pub const SKILL_EXPORT: &str = "momastage:platform/skill-plugin@0.2.0";
/// The export an adapter component must have.
pub const ADAPTER_EXPORT: &str = "momastage:platform/adapter@0.2.0";
