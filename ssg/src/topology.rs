//! Task-relevant topology extraction: the skills that act on what the
//! instruction mentions, the skills that enable them, the navigation that
//! connects the start region to them, and the edges among those.
//!
//! The selection rules are documented on [`SkillGraph::extract_topology`],
//! the public face of this module.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::compile::{CNode, Compiled, NONE, Op, PARAM};
use crate::graph::{Edge, SkillGraph};
use crate::id::{ObjectId, ReceptacleId, RegionId, SkillId};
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
    /// Receptacles the task involves (selection step 3), in vocabulary
    /// order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub receptacles: Vec<ReceptacleId>,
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

/// What the instruction names, as scene names and graph indices.
struct Mentioned {
    objects: Vec<ObjectId>,
    regions: Vec<RegionId>,
    receptacles: Vec<ReceptacleId>,
    object_ix: Vec<u32>,
    region_ix: Vec<u32>,
}

impl Mentioned {
    fn find(text: &str, v: &SceneVocabulary, c: &Compiled) -> Mentioned {
        let named = |id: &str, aliases: &[String]| {
            mentions(text, id) || aliases.iter().any(|a| mentions(text, a))
        };
        let objects: Vec<ObjectId> = v
            .objects
            .iter()
            .filter(|o| named(o.id.as_str(), &o.aliases))
            .map(|o| o.id.clone())
            .collect();
        let regions: Vec<RegionId> = v
            .regions
            .iter()
            .filter(|r| named(r.id.as_str(), &r.aliases))
            .map(|r| r.id.clone())
            .collect();
        let receptacles = v
            .receptacles
            .iter()
            .filter(|r| named(r.id.as_str(), &r.aliases))
            .map(|r| r.id.clone())
            .collect();
        Mentioned {
            object_ix: objects
                .iter()
                .filter_map(|o| c.objects.get(o.as_str()))
                .collect(),
            region_ix: regions
                .iter()
                .filter_map(|r| c.regions.get(r.as_str()))
                .collect(),
            objects,
            regions,
            receptacles,
        }
    }

    fn is_empty(&self) -> bool {
        self.objects.is_empty() && self.regions.is_empty() && self.receptacles.is_empty()
    }
}

/// What selection needs to know of one node, from its compiled ops.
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

impl Facts {
    fn of(c: &Compiled, cn: &CNode) -> Facts {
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
    }

    /// A semantic skill that is not a navigation.
    fn acts(&self) -> bool {
        self.semantic && !self.nav
    }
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
        self.induced(&all, Topology::default())
    }

    /// `t` with the nodes in `keep` and the edges among them.
    fn induced(&self, keep: &[bool], mut t: Topology) -> Topology {
        let c = &self.compiled;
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

    /// Extracts the task-relevant topology for `instruction`: the skills
    /// that act on what it mentions, the skills that enable them, the
    /// navigation that connects the start region to them, and the edges
    /// among those. `start` is the robot's region.
    ///
    /// # Selection, in order
    /// 1. Objects, regions and receptacles the instruction mentions: scene
    ///    names (with `-` read as a space) and aliases, matched as whole words,
    ///    case-insensitively, singular or plural.
    /// 2. Semantic non-navigation skills that name a mentioned object, every
    ///    object-agnostic one (an object parameter) when any object is
    ///    mentioned, and those that name no object but act in a mentioned
    ///    region.
    /// 3. Receptacles the task involves: the mentioned ones, the one each
    ///    mentioned object is inside ([`ObjectEntry::inside`]) and those whose
    ///    contents rest in a mentioned region ([`ReceptacleEntry::region`]).
    ///    Every semantic non-navigation skill that sets an involved
    ///    receptacle's flag, to either value, is selected: opening it to reach
    ///    in and closing it again. Skills cannot say this themselves — an
    ///    object-agnostic `pick` serves objects inside and outside alike, so
    ///    its precondition cannot require `fridge-open` — so it comes from the
    ///    vocabulary.
    /// 4. Enablers: semantic skills that set a flag to the value a selected
    ///    skill requires (`fridge-open` for a `pick-from-fridge`), until
    ///    nothing changes.
    /// 5. Relevant regions: the mentioned ones, the start region, the regions
    ///    the selected skills require — so also where the enablers of steps 3
    ///    and 4 run —, the mentioned objects' initial regions and the involved
    ///    receptacles' regions. Navigation skills between two relevant regions
    ///    (or to one from anywhere) are selected, and so are those on a
    ///    shortest route from the start region to each relevant region.
    /// 6. The induced semantic edges.
    ///
    /// Only the instruction and the vocabulary are read — no goals and no
    /// state beyond the start region — as the method gives the model nothing
    /// else. Nodes and edges keep the graph's order, so the result is
    /// deterministic. When the instruction mentions nothing the scene knows,
    /// the whole semantic topology is returned and [`Topology::fallback`] says
    /// why.
    ///
    /// [`ObjectEntry::inside`]: crate::ObjectEntry::inside
    /// [`ReceptacleEntry::region`]: crate::ReceptacleEntry::region
    #[must_use]
    pub fn extract_topology(
        &self,
        instruction: &str,
        vocabulary: &SceneVocabulary,
        start: Option<&RegionId>,
    ) -> Topology {
        let c = &self.compiled;
        let m = Mentioned::find(&normalise(instruction), vocabulary, c);
        if m.is_empty() {
            let all: Vec<bool> = self
                .nodes()
                .iter()
                .map(|n| n.kind == SkillKind::Semantic)
                .collect();
            return self.induced(
                &all,
                Topology {
                    fallback: Some("the instruction mentions no object, region or receptacle of the scene; the whole topology is given".into()),
                    ..Topology::default()
                },
            );
        }
        let facts: Vec<Facts> = c.nodes.iter().map(|cn| Facts::of(c, cn)).collect();
        let mut keep = acting(&facts, &m);
        let receptacles = involved_receptacles(vocabulary, &m);
        let mut regions = m.region_ix.clone();
        for r in &receptacles {
            let Some(entry) = vocabulary.receptacle_entry(r) else {
                continue;
            };
            if let Some(flag) = c.flags.get(entry.flag.as_str()) {
                for (i, f) in facts.iter().enumerate() {
                    if f.acts() && f.sets.iter().any(|&(fl, _)| fl == flag) {
                        keep[i] = true;
                    }
                }
            }
            regions.extend(
                entry
                    .region
                    .as_ref()
                    .and_then(|r| c.regions.get(r.as_str())),
            );
        }
        enablers(&facts, &mut keep);
        // Relevant regions.
        let start_ix = start.and_then(|r| c.regions.get(r.as_str()));
        regions.extend(start_ix);
        for (f, _) in facts.iter().zip(&keep).filter(|(_, k)| **k) {
            regions.extend(f.regions.iter().copied());
        }
        for o in &vocabulary.objects {
            if m.objects.contains(&o.id) {
                regions.extend(
                    o.initial_region
                        .as_ref()
                        .and_then(|r| c.regions.get(r.as_str())),
                );
            }
        }
        regions.sort_unstable();
        regions.dedup();
        self.navigation(&facts, &mut keep, &regions, start_ix);
        self.induced(
            &keep,
            Topology {
                mentioned_objects: m.objects,
                mentioned_regions: m.regions,
                receptacles,
                ..Topology::default()
            },
        )
    }

    /// Step 5's navigation: between relevant regions (sorted), and the
    /// shortest routes from the start region to each of them.
    fn navigation(&self, facts: &[Facts], keep: &mut [bool], relevant: &[u32], start: Option<u32>) {
        let is_relevant = |r: u32| relevant.binary_search(&r).is_ok();
        let navs: Vec<usize> = (0..facts.len())
            .filter(|&i| facts[i].semantic && facts[i].nav)
            .collect();
        for &i in &navs {
            let f = &facts[i];
            let to_ok = f.to != NONE && is_relevant(f.to);
            let from_ok = f.from_any || f.from.iter().any(|&r| is_relevant(r));
            if (to_ok && from_ok) || f.region_param {
                keep[i] = true;
            }
        }
        let Some(s) = start else { return };
        let regions = self.compiled.regions.len() as usize;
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
        for &goal in relevant {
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
}

/// Step 2: the semantic non-navigation skills that act on a mentioned
/// object or in a mentioned region.
fn acting(facts: &[Facts], m: &Mentioned) -> Vec<bool> {
    facts
        .iter()
        .map(|f| {
            if !f.acts() {
                return false;
            }
            let on_object = f.objects.iter().any(|o| m.object_ix.contains(o))
                || (f.object_param && !m.objects.is_empty());
            let in_region = f.objects.is_empty()
                && !f.object_param
                && f.regions.iter().any(|r| m.region_ix.contains(r));
            on_object || in_region
        })
        .collect()
}

/// Step 3: the receptacles the task involves, in vocabulary order.
fn involved_receptacles(v: &SceneVocabulary, m: &Mentioned) -> Vec<ReceptacleId> {
    let holds_mentioned = |r: &ReceptacleId| {
        v.objects
            .iter()
            .any(|o| o.inside.as_ref() == Some(r) && m.objects.contains(&o.id))
    };
    v.receptacles
        .iter()
        .filter(|r| {
            m.receptacles.contains(&r.id)
                || holds_mentioned(&r.id)
                || r.region.as_ref().is_some_and(|g| m.regions.contains(g))
        })
        .map(|r| r.id.clone())
        .collect()
}

/// Step 4: semantic non-navigation skills that set a flag to the value a
/// selected skill requires, until nothing changes.
fn enablers(facts: &[Facts], keep: &mut [bool]) {
    loop {
        let needs: Vec<(u32, bool)> = facts
            .iter()
            .zip(keep.iter())
            .filter(|(_, k)| **k)
            .flat_map(|(f, _)| f.needs.iter().copied())
            .collect();
        let mut changed = false;
        for (f, k) in facts.iter().zip(keep.iter_mut()) {
            if !*k && f.acts() && f.sets.iter().any(|s| needs.contains(s)) {
                *k = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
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

    use crate::id::{FlagId, GripperId};
    use crate::node::{Delta, Precondition, SkillNode};
    use crate::text::parse_plan;

    fn rid(s: &str) -> RegionId {
        RegionId::new(s).expect("valid")
    }
    fn oid(s: &str) -> ObjectId {
        ObjectId::new(s).expect("valid")
    }
    fn fid(s: &str) -> FlagId {
        FlagId::new(s).expect("valid")
    }
    fn cid(s: &str) -> ReceptacleId {
        ReceptacleId::new(s).expect("valid")
    }

    /// A kitchen: the cup inside the fridge (opened from the fridge front,
    /// reached into from the fridge), the plate inside the cupboard in the
    /// pantry, the apple on the dining table. With `receptacles` false the
    /// vocabulary does not say what is inside what.
    fn kitchen_vocabulary(receptacles: bool) -> SceneVocabulary {
        let v = SceneVocabulary::default()
            .region(rid("dining-table"), &["table"])
            .region(rid("fridge-front"), &["fridge door"])
            .region(rid("fridge"), &[])
            .region(rid("pantry"), &[])
            .object(oid("cup"), &["mug"], Some(rid("fridge")))
            .object(oid("plate"), &[], Some(rid("pantry")))
            .object(oid("apple"), &[], Some(rid("dining-table")))
            .gripper(GripperId::new("arm").expect("valid"))
            .flag(fid("fridge-open"))
            .flag(fid("cupboard-open"));
        if !receptacles {
            return v;
        }
        v.receptacle(
            cid("fridge"),
            &["refrigerator"],
            fid("fridge-open"),
            Some(rid("fridge")),
        )
        .receptacle(
            cid("cupboard"),
            &[],
            fid("cupboard-open"),
            Some(rid("pantry")),
        )
        .inside(&oid("cup"), cid("fridge"))
        .inside(&oid("plate"), cid("cupboard"))
    }

    /// Object-agnostic pick and place (no flag in their preconditions: one
    /// node serves every object), per-receptacle open and close, route
    /// navigation; edges derived.
    fn kitchen_nodes() -> Vec<SkillNode> {
        let node = |id: &str, pre: &str, delta: &str| {
            SkillNode::new(SkillId::new(id).expect("valid"), SkillKind::Semantic, id)
                .with_precondition(pre.parse::<Precondition>().expect("pre"))
                .with_delta(delta.parse::<Delta>().expect("delta"))
        };
        let mut nodes = vec![
            node("pick", "free(arm), here($object)", "ADD(arm, $object)")
                .with_parameter("object", ParameterKind::Object),
            node("place", "holding(arm, $object)", "SUB(arm, $object)")
                .with_parameter("object", ParameterKind::Object),
            node(
                "open-fridge",
                "at(fridge-front), free(arm), unset(fridge-open)",
                "set(fridge-open)",
            ),
            node(
                "close-fridge",
                "at(fridge-front), free(arm), set(fridge-open)",
                "unset(fridge-open)",
            ),
            node(
                "open-cupboard",
                "at(pantry), free(arm), unset(cupboard-open)",
                "set(cupboard-open)",
            ),
            node(
                "close-cupboard",
                "at(pantry), free(arm), set(cupboard-open)",
                "unset(cupboard-open)",
            ),
        ];
        for (a, b) in [
            ("dining-table", "fridge-front"),
            ("fridge-front", "dining-table"),
            ("fridge-front", "fridge"),
            ("fridge", "fridge-front"),
            ("fridge", "dining-table"),
            ("dining-table", "pantry"),
            ("pantry", "dining-table"),
        ] {
            nodes.push(node(
                &format!("navigate-from-{a}-to-{b}"),
                &format!("at({a})"),
                &format!("MOVE({a} -> {b})"),
            ));
        }
        nodes.push(
            SkillNode::new(
                SkillId::new("release").expect("valid"),
                SkillKind::Action,
                "release",
            )
            .with_delta("CLEAR(arm)".parse::<Delta>().expect("delta")),
        );
        nodes
    }

    fn kitchen(receptacles: bool) -> SkillGraph {
        SkillGraph::builder()
            .nodes(kitchen_nodes())
            .vocabulary(kitchen_vocabulary(receptacles))
            .build()
            .expect("valid graph")
    }

    /// The graph cut down to `t`: its nodes, and its edges as the only
    /// semantic edges.
    fn within(t: &Topology, v: &SceneVocabulary) -> SkillGraph {
        SkillGraph::builder()
            .nodes(
                kitchen_nodes()
                    .into_iter()
                    .filter(|n| t.nodes.contains(&n.id)),
            )
            .vocabulary(v.clone())
            .scene_edges(t.edges.clone())
            .build()
            .expect("valid subgraph")
    }

    const GROUND_TRUTH: &str = "navigate-from-dining-table-to-fridge-front ; open-fridge ; \
        navigate-from-fridge-front-to-fridge ; pick(object=cup) ; \
        navigate-from-fridge-to-dining-table ; place(object=cup)";

    fn names(t: &Topology) -> Vec<&str> {
        t.nodes.iter().map(SkillId::as_str).collect()
    }

    #[test]
    fn the_receptacle_of_a_mentioned_object_is_kept() {
        let v = kitchen_vocabulary(true);
        let g = kitchen(true);
        let start = rid("dining-table");
        let t = g.extract_topology("Put the cup on the table", &v, Some(&start));
        assert_eq!(
            names(&t),
            vec![
                "pick",
                "place",
                "open-fridge",
                "close-fridge",
                "navigate-from-dining-table-to-fridge-front",
                "navigate-from-fridge-front-to-dining-table",
                "navigate-from-fridge-front-to-fridge",
                "navigate-from-fridge-to-fridge-front",
                "navigate-from-fridge-to-dining-table",
            ]
        );
        assert_eq!(t.receptacles, vec![cid("fridge")]);
        assert!(t.fallback.is_none());
        // The ground truth, and with the fridge closed again, verify on
        // the extracted nodes and edges alone.
        let sub = within(&t, &v);
        let c0 = v.initial_state(Some(start));
        for plan in [
            GROUND_TRUTH.to_owned(),
            format!("{GROUND_TRUTH} ; navigate-from-dining-table-to-fridge-front ; close-fridge"),
        ] {
            let plan = parse_plan(&plan).expect("plan").0;
            let ok = sub
                .verify(&c0, &plan)
                .expect("verifies within the topology");
            assert_eq!(
                ok.final_state.placement(&oid("cup")),
                Some(&rid("dining-table"))
            );
            g.verify(&c0, &plan).expect("verifies on the whole graph");
        }
    }

    /// What the vocabulary did not say before: the shared `pick` requires
    /// no flag, so without `inside` nothing ties the cup to the fridge.
    #[test]
    fn without_inside_the_ground_truth_is_cut_off() {
        let v = kitchen_vocabulary(false);
        let g = kitchen(false);
        let start = rid("dining-table");
        let t = g.extract_topology("Put the cup on the table", &v, Some(&start));
        assert!(!names(&t).contains(&"open-fridge"), "{:?}", names(&t));
        let r = within(&t, &v)
            .verify(
                &v.initial_state(Some(start)),
                &parse_plan(GROUND_TRUTH).expect("plan").0,
            )
            .expect_err("open-fridge is not in the topology");
        assert_eq!(
            r.first().map(|c| c.kind),
            Some(crate::ConflictKind::UnknownSkill)
        );
    }

    #[test]
    fn mentioned_receptacles_and_their_regions_are_kept() {
        let v = kitchen_vocabulary(true);
        let g = kitchen(true);
        let start = rid("dining-table");
        // By name or alias alone: no object, no region mentioned. Its
        // contents' region counts (something may be put inside).
        let t = g.extract_topology("Close the refrigerator", &v, Some(&start));
        assert_eq!(
            names(&t),
            vec![
                "open-fridge",
                "close-fridge",
                "navigate-from-dining-table-to-fridge-front",
                "navigate-from-fridge-front-to-dining-table",
                "navigate-from-fridge-front-to-fridge",
                "navigate-from-fridge-to-fridge-front",
                "navigate-from-fridge-to-dining-table",
            ]
        );
        assert_eq!(t.receptacles, vec![cid("fridge")]);
        // By the region its contents rest in.
        let t = g.extract_topology("Put the apple into the pantry", &v, Some(&start));
        assert_eq!(t.receptacles, vec![cid("cupboard")]);
        assert!(names(&t).contains(&"open-cupboard") && names(&t).contains(&"close-cupboard"));
        assert!(!names(&t).contains(&"open-fridge"));
        // A task that involves no receptacle keeps none.
        let t = g.extract_topology("Take the apple", &v, Some(&start));
        assert!(t.receptacles.is_empty());
        assert_eq!(names(&t), vec!["pick", "place"]);
    }
}
