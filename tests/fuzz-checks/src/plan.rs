//! Plan text, preconditions, deltas and node JSON, as the SSG reads them.

use momastage_ssg::{Delta, Precondition, SkillGraph, SkillNode, parse_plan};

/// Any text: a plan, a precondition or a delta that parses prints back to
/// text that parses to the same value, and a plan also survives its JSON
/// form; node JSON is read into a graph or refused, never a panic.
///
/// # Panics
/// When parsing panics or a round trip fails.
pub fn check_plan_text(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(plan) = parse_plan(text) {
        let printed = plan.to_string();
        let again =
            parse_plan(&printed).unwrap_or_else(|e| panic!("printed plan {printed:?} parses: {e}"));
        assert_eq!(again, plan, "{text:?} → {printed:?}");
        let json = serde_json::to_string(&plan).expect("a plan serialises");
        let from_json =
            parse_plan(&json).unwrap_or_else(|e| panic!("plan JSON {json:?} parses: {e}"));
        assert_eq!(from_json, plan, "{text:?} → {json:?}");
    }
    if let Ok(p) = text.parse::<Precondition>() {
        let printed = p.to_string();
        assert_eq!(
            printed.parse::<Precondition>().ok(),
            Some(p),
            "{text:?} → {printed:?}"
        );
    }
    if let Ok(d) = text.parse::<Delta>() {
        let printed = d.to_string();
        assert_eq!(
            printed.parse::<Delta>().ok(),
            Some(d),
            "{text:?} → {printed:?}"
        );
    }
    if let Ok(nodes) = serde_json::from_str::<Vec<SkillNode>>(text) {
        let _ = SkillGraph::new(nodes);
    }
    let _ = SkillGraph::from_json(text);
}
