//! The properties the fuzz targets check, one function per input surface.
//!
//! Each `check_*` function takes the raw bytes of one input, returns quietly
//! when the product handled it correctly and panics when it did not: the
//! product itself panicked, or a property below failed. The fuzz workspace
//! (`fuzz/`, built with a nightly toolchain by `cargo xtask fuzz`) calls these
//! functions from its targets; this crate's `tests/replay.rs` runs every file
//! of the checked-in corpus (`fuzz/corpus/<target>/`) and every regression
//! case (`fuzz/regressions/<target>/`) through them on stable, in `cargo xtask
//! test` (`cargo test -p momastage-fuzz-checks`: the crate is not a default
//! member, see the workspace manifest). One copy of each property serves both.
//!
//! | target | check | property beyond "does not panic" |
//! | --- | --- | --- |
//! | `piper_frames` | [`check_piper_frame`] | a frame that decodes (command or feedback) re-encodes to a frame that decodes to the same value |
//! | `tracer_frames` | [`check_tracer_frame`] | the same for the Tracer base |
//! | `candump` | [`check_candump_line`] | a parsed log line prints back to a line that parses to the same entry |
//! | `plan_text` | [`check_plan_text`] | a parsed plan, precondition or delta prints back to text that parses to the same value |
//! | `scene` | [`check_scene`] | every accessor documented "never fails for a validated scene" succeeds on a scene that parsed |
//! | `adapter_reply` | [`check_adapter_reply`] | a plan, verdict or subgoal list read from a reply, written back as the strict JSON form, reads back the same; error replies keep a bounded prefix of the reply |
//! | `describe` | [`check_describe`] | described nodes validate with no finding exactly when the graph builds; nodes survive their JSON form |
//! | `config` | [`check_config`] | a configuration that parses prints as TOML that parses and prints the same; its sandbox limits and adapter endpoints check without panicking and within their ranges |
//!
//! ```
//! // A Piper joint-feedback frame, identifier 0x2A5, length 8.
//! momastage_fuzz_checks::check_piper_frame(&[0x02, 0xA5, 8, 0, 0, 0x30, 0x39, 0, 0, 0, 0]);
//! ```

mod adapter_reply;
mod can;
mod config;
mod describe;
mod plan;
mod scene;

pub use adapter_reply::check_adapter_reply;
pub use can::{check_candump_line, check_piper_frame, check_tracer_frame};
pub use config::check_config;
pub use describe::check_describe;
pub use plan::check_plan_text;
pub use scene::check_scene;

/// A check: one input's bytes; panics when the product mishandles them.
pub type Check = fn(&[u8]);

/// The fuzz targets, each with its check function, as the replay tests and
/// the fuzz workspace name them.
pub const TARGETS: &[(&str, Check)] = &[
    ("piper_frames", check_piper_frame),
    ("tracer_frames", check_tracer_frame),
    ("candump", check_candump_line),
    ("plan_text", check_plan_text),
    ("scene", check_scene),
    ("adapter_reply", check_adapter_reply),
    ("describe", check_describe),
    ("config", check_config),
];
