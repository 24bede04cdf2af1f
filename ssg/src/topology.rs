//! Task-relevant topology extraction: the skills that act on what the
//! instruction mentions, plus the navigation that connects the start region
//! to them, and the edges among those.
//!
//! # Selection, in order
//! 1. Objects and regions the instruction mentions: scene names (with `-`
//!    read as a space) and aliases, matched as whole words,
//!    case-insensitively, singular or plural.
//! 2. Semantic non-navigation skills that name a mentioned object, every
//!    object-agnostic one (an object parameter) when any object is
//!    mentioned, and those that name no object but act in a mentioned
//!    region.
//! 3. Enablers: semantic skills that set a flag to the value a selected
//!    skill requires, until nothing changes.
//! 4. Relevant regions: the mentioned ones, the start region, the regions
//!    the selected skills require and the mentioned objects' initial
//!    regions. Navigation skills between two relevant regions (or to one
//!    from anywhere) are selected, and so are those on a shortest route
//!    from the start region to each relevant region.
//! 5. The induced semantic edges.
//!
//! Nodes and edges keep the graph's order, so the result is deterministic.
//! When the instruction mentions nothing the scene knows, the whole
//! semantic topology is returned and [`Topology::fallback`] says why.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::compile::{NONE, Op, PARAM};
use crate::graph::{Edge, SkillGraph};
use crate::id::{ObjectId, RegionId, SkillId};
use crate::node::{ParameterKind, SkillKind};
use crate::vocab::SceneVocabulary;

/// A topological subgraph: node names and adjacency, no P and no Δ.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub struct Topology {
    /// The selected nodes, in graph order.
    pub nodes: Vec<SkillId>,
    /// The edges among them, in graph order.
    pub edges: Vec<Edge>,
    /// Objects the instruction mentions.
    #[serde(default)]
    pub mentioned_objects: Vec<ObjectId>,
    /// Regions the instruction mentions.
    #[serde(default)]
    pub mentioned_regions: Vec<RegionId>,
    /// Set when the whole topology was returned, saying why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback: Option<String>,
}

/// Lower-case words separated by single spaces, padded with spaces.
fn normalise(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 2);
    out.push(' ');
    let mut space = true;
    for ch in text.chars() {
        if ch.is_alphanumeric() {
            for l in ch.to_lowercase() {
                out.push(l);
            }
            space = false;
        } else if !space {
            out.push(' ');
            space = true;
        }
    }
    if !space {
        out.push(' ');
    }
    out
}

fn mentions(text: &str, phrase: &str) -> bool {
    let p = normalise(phrase);
    let p = p.trim();
    if p.is_empty() {
        return false;
    }
    [" ", "s ", "es "].iter().any(|suffix| {
        let mut needle = String::with_capacity(p.len() + 4);
        needle.push(' ');
        needle.push_str(p);
        needle.push_str(suffix);
        text.contains(&needle)
    })
}

impl SkillGraph {
    /// The whole semantic topology: every semantic node and every edge
    /// between two semantic nodes.
    #[must_use]
    pub fn topology(&self) -> Topology {
        let all: Vec<bool> = self
            .nodes()
            .iter()
            .map(|n| n.kind == SkillKind::Semantic)
            .collect();
        self.induced(&all, Vec::new(), Vec::new(), None)
    }

    fn induced(
        &self,
        keep: &[bool],
        mentioned_objects: Vec<ObjectId>,
        mentioned_regions: Vec<RegionId>,
        fallback: Option<String>,
    ) -> Topology {
        let c = &self.compiled;
        let mut t = Topology {
            mentioned_objects,
            mentioned_regions,
            fallback,
            ..Topology::default()
        };
        for (i, n) in self.nodes().iter().enumerate() {
            if !keep[i] {
                continue;
            }
            t.nodes.push(n.id.clone());
            let cn = &c.nodes[i];
            for &b in &c.succ[cn.succ_start as usize..(cn.succ_start + cn.succ_len) as usize] {
                if keep[b as usize] {
                    t.edges
                        .push(Edge::new(n.id.clone(), self.nodes()[b as usize].id.clone()));
                }
            }
        }
        t
    }

    /// Extracts the task-relevant topology for `instruction` (see the
    /// [module docs](self) for the rules). `start` is the robot's region.
    #[must_use]
    pub fn extract_topology(
        &self,
        instruction: &str,
        vocabulary: &SceneVocabulary,
        start: Option<&RegionId>,
    ) -> Topology {
        let c = &self.compiled;
        let text = normalise(instruction);
        let mut m_objects: Vec<ObjectId> = Vec::new();
        let mut m_regions: Vec<RegionId> = Vec::new();
        for o in &vocabulary.objects {
            if mentions(&text, o.id.as_str()) || o.aliases.iter().any(|a| mentions(&text, a)) {
                m_objects.push(o.id.clone());
            }
        }
        for r in &vocabulary.regions {
            if mentions(&text, r.id.as_str()) || r.aliases.iter().any(|a| mentions(&text, a)) {
                m_regions.push(r.id.clone());
            }
        }
        if m_objects.is_empty() && m_regions.is_empty() {
            let all: Vec<bool> = self
                .nodes()
                .iter()
                .map(|n| n.kind == SkillKind::Semantic)
                .collect();
            return self.induced(
                &all,
                m_objects,
                m_regions,
                Some("the instruction mentions no object or region of the scene; the whole topology is given".into()),
            );
        }
        let n = self.nodes().len();
        let obj_ix: Vec<u32> = m_objects
            .iter()
            .filter_map(|o| c.objects.get(o.as_str()))
            .collect();
        let mut reg_ix: Vec<u32> = m_regions
            .iter()
            .filter_map(|r| c.regions.get(r.as_str()))
            .collect();
        // Facts per node from the compiled ops.
        struct Facts {
            semantic: bool,
            nav: bool,
            objects: Vec<u32>,
            regions: Vec<u32>,
            from: Vec<u32>,
            from_any: bool,
            to: u32,
            object_param: bool,
            region_param: bool,
            needs: Vec<(u32, bool)>,
            sets: Vec<(u32, bool)>,
        }
        let facts: Vec<Facts> = c
            .nodes
            .iter()
            .map(|cn| {
                let mut f = Facts {
                    semantic: cn.kind == SkillKind::Semantic,
                    nav: false,
                    objects: Vec::new(),
                    regions: Vec::new(),
                    from: Vec::new(),
                    from_any: true,
                    to: NONE,
                    object_param: c.param_kinds(cn).contains(&ParameterKind::Object),
                    region_param: c.param_kinds(cn).contains(&ParameterKind::Region),
                    needs: Vec::new(),
                    sets: Vec::new(),
                };
                let lit = |t: u32| t & PARAM == 0;
                for &op in c.checks(cn) {
                    match op {
                        Op::RegionEq(t) => {
                            f.from_any = false;
                            if lit(t) {
                                f.regions.push(t);
                                f.from.push(t);
                            }
                        }
                        Op::RegionIn { start, len } => {
                            f.from_any = false;
                            for &t in &c.terms[start as usize..(start + len) as usize] {
                                if lit(t) {
                                    f.regions.push(t);
                                    f.from.push(t);
                                }
                            }
                        }
                        Op::Holding(_, t) | Op::Here(t) if lit(t) => f.objects.push(t),
                        Op::Flag(fl, v) => f.needs.push((fl, v)),
                        _ => {}
                    }
                }
                for &op in c.effects(cn) {
                    match op {
                        Op::Add(_, t) | Op::Sub(_, t) if lit(t) => f.objects.push(t),
                        Op::Move(t) => {
                            f.nav = true;
                            f.to = if lit(t) { t } else { NONE };
                        }
                        Op::SetFlag(fl, v) => f.sets.push((fl, v)),
                        _ => {}
                    }
                }
                f
            })
            .collect();
        let mut keep = vec![false; n];
        for (i, f) in facts.iter().enumerate() {
            if !f.semantic || f.nav {
                continue;
            }
            let on_object = f.objects.iter().any(|o| obj_ix.contains(o))
                || (f.object_param && !m_objects.is_empty());
            let in_region = f.objects.is_empty()
                && !f.object_param
                && f.regions.iter().any(|r| reg_ix.contains(r));
            keep[i] = on_object || in_region;
        }
        // Enablers.
        loop {
            let mut changed = false;
            let needs: Vec<(u32, bool)> = (0..n)
                .filter(|&i| keep[i])
                .flat_map(|i| facts[i].needs.iter().copied())
                .collect();
            for (i, f) in facts.iter().enumerate() {
                if !keep[i] && f.semantic && !f.nav && f.sets.iter().any(|s| needs.contains(s)) {
                    keep[i] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        // Relevant regions.
        let start_ix = start.and_then(|r| c.regions.get(r.as_str()));
        if let Some(s) = start_ix {
            reg_ix.push(s);
        }
        for i in 0..n {
            if keep[i] {
                reg_ix.extend(facts[i].regions.iter().copied());
            }
        }
        for o in &vocabulary.objects {
            if m_objects.contains(&o.id)
                && let Some(r) = o
                    .initial_region
                    .as_ref()
                    .and_then(|r| c.regions.get(r.as_str()))
            {
                reg_ix.push(r);
            }
        }
        reg_ix.sort_unstable();
        reg_ix.dedup();
        let relevant = |r: u32| reg_ix.binary_search(&r).is_ok();
        let navs: Vec<usize> = (0..n)
            .filter(|&i| facts[i].semantic && facts[i].nav)
            .collect();
        for &i in &navs {
            let f = &facts[i];
            let to_ok = f.to != NONE && relevant(f.to);
            let from_ok = f.from_any || f.from.iter().any(|&r| relevant(r));
            if (to_ok && from_ok) || f.region_param {
                keep[i] = true;
            }
        }
        // Shortest routes from the start region to every relevant region.
        if let Some(s) = start_ix {
            let regions = c.regions.len() as usize;
            let mut via: Vec<Option<(usize, u32)>> = vec![None; regions];
            let mut seen = vec![false; regions];
            let mut queue = VecDeque::new();
            if let Some(x) = seen.get_mut(s as usize) {
                *x = true;
                queue.push_back(s);
            }
            while let Some(r) = queue.pop_front() {
                for &i in &navs {
                    let f = &facts[i];
                    if f.to == NONE || !(f.from_any || f.from.contains(&r)) {
                        continue;
                    }
                    let t = f.to as usize;
                    if t < regions && !seen[t] {
                        seen[t] = true;
                        via[t] = Some((i, r));
                        queue.push_back(f.to);
                    }
                }
            }
            for &goal in &reg_ix {
                let mut r = goal as usize;
                let mut guard = 0;
                while let Some(&Some((i, prev))) = via.get(r) {
                    keep[i] = true;
                    r = prev as usize;
                    guard += 1;
                    if guard > regions {
                        break;
                    }
                }
            }
        }
        self.induced(&keep, m_objects, m_regions, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_and_plurals() {
        let t = normalise("Put the Blue-Plate, and two cups on the dining table!");
        assert_eq!(t, " put the blue plate and two cups on the dining table ");
        assert!(mentions(&t, "blue-plate"));
        assert!(mentions(&t, "cup"));
        assert!(mentions(&t, "dining-table"));
        assert!(!mentions(&t, "plate-rack"));
        assert!(!mentions(&t, "tab"));
    }
}
