//! Plans, preconditions, deltas and node JSON from arbitrary bytes: errors,
//! never panics; what parses prints back to the same value.
//!
//! `cargo +nightly fuzz run parse` from `ssg/`.

#![no_main]

use libfuzzer_sys::fuzz_target;
use momastage_ssg::{Delta, Plan, Precondition, SkillGraph, SkillNode, parse_plan};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(plan) = parse_plan(text) {
        let again: Plan = parse_plan(&plan.to_string()).expect("printed plan parses");
        assert_eq!(again, plan);
    }
    if let Ok(p) = text.parse::<Precondition>() {
        assert_eq!(p.to_string().parse::<Precondition>().ok(), Some(p));
    }
    if let Ok(d) = text.parse::<Delta>() {
        assert_eq!(d.to_string().parse::<Delta>().ok(), Some(d));
    }
    if let Ok(nodes) = serde_json::from_str::<Vec<SkillNode>>(text) {
        let _ = SkillGraph::new(nodes);
    }
    let _ = SkillGraph::from_json(text);
});
