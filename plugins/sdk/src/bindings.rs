//! Generated bindings, private to the SDK. Authors use the re-exports and
//! wrappers in the public modules instead.

#[cfg(feature = "skill")]
pub mod skill {
    wit_bindgen::generate!({
        path: "../../wit",
        world: "momastage:platform/skill@0.2.0",
        pub_export_macro: true,
        export_macro_name: "__momastage_export_skill_world",
        default_bindings_module: "momastage_sdk::__private::skill_world",
        additional_derives: [PartialEq],
    });
}

#[cfg(feature = "adapter")]
pub mod adapter {
    wit_bindgen::generate!({
        path: "../../wit",
        world: "momastage:platform/vlm-adapter@0.2.0",
        pub_export_macro: true,
        export_macro_name: "__momastage_export_adapter_world",
        default_bindings_module: "momastage_sdk::__private::adapter_world",
        additional_derives: [PartialEq],
        // It holds a `wasi:io` error resource, which cannot be compared.
        additional_derives_ignore: ["stream-error"],
        generate_all,
    });
}
