//! The three speed targets of the crate:
//! - verification of a 1-million-step plan over a 10,000-node graph
//!   (target ≥ 50 M steps/s);
//! - topology extraction plus serialisation of the 16-node, 63-edge
//!   kitchen graph (target ≤ 50 µs);
//! - a bridge search on that graph (target ≤ 1 ms).

#![allow(clippy::unwrap_used, reason = "benchmark set-up")]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use momastage_ssg::{
    Delta, Occupancy, PlanStep, Precondition, RobotState, SceneVocabulary, SearchOptions,
    SkillGraph, SkillKind, SkillNode, Term, VerifyOptions,
};

#[path = "../tests/all/kitchen.rs"]
mod kitchen;

use kitchen::{gid, oid, rid, sid};

const REGIONS: usize = 2_000;

fn pick(arm: &str, i: usize) -> String {
    format!("{arm}-pick-o{i}")
}
fn place(arm: &str, i: usize) -> String {
    format!("{arm}-place-o{i}")
}
fn nav(i: usize) -> String {
    format!("navigate-r{i}-to-r{}", (i + 1) % REGIONS)
}

/// 2,000 regions in a ring, one object per region, two arms: 2,000
/// navigations and 8,000 picks and places, 10,000 nodes with declared
/// successors.
fn big_graph() -> SkillGraph {
    let mut nodes = Vec::with_capacity(5 * REGIONS);
    for i in 0..REGIONS {
        let o = format!("o{i}");
        let r = format!("r{i}");
        let next = (i + 1) % REGIONS;
        for arm in ["left", "right"] {
            let other = if arm == "left" { "right" } else { "left" };
            nodes.push(
                SkillNode::new(sid(&pick(arm, i)), SkillKind::Semantic, "pick")
                    .with_precondition(Precondition::default().free(gid(arm)).here(Term::named(&o)))
                    .with_delta(Delta::default().add(gid(arm), Term::named(&o)))
                    .with_successors(vec![
                        sid(&place(arm, i)),
                        sid(&pick(other, i)),
                        sid(&place(other, i)),
                    ]),
            );
            nodes.push(
                SkillNode::new(sid(&place(arm, i)), SkillKind::Semantic, "place")
                    .with_precondition(Precondition::default().holding(gid(arm), Term::named(&o)))
                    .with_delta(Delta::default().sub(gid(arm), Term::named(&o)))
                    .with_successors(vec![sid(&pick(other, i)), sid(&nav(i)), sid(&pick(arm, i))]),
            );
        }
        nodes.push(
            SkillNode::new(sid(&nav(i)), SkillKind::Semantic, "navigate")
                .with_precondition(Precondition::default().at(Term::named(&r)))
                .with_delta(
                    Delta::default().moving(Some(Term::named(&r)), Term::named(format!("r{next}"))),
                )
                .with_successors(vec![
                    sid(&pick("left", next)),
                    sid(&pick("right", next)),
                    sid(&nav(next)),
                ]),
        );
    }
    SkillGraph::new(nodes).unwrap()
}

fn big_start() -> RobotState {
    let mut s = RobotState::new(Some(rid("r0")), [gid("left"), gid("right")]);
    for i in 0..REGIONS {
        s.placements
            .insert(oid(&format!("o{i}")), rid(&format!("r{i}")));
    }
    s
}

/// A valid 1,000,000-step walk: at each region pick and place with both
/// arms, then drive on.
fn big_plan() -> Vec<PlanStep> {
    let mut plan = Vec::with_capacity(1_000_000);
    let mut i = 0usize;
    while plan.len() < 1_000_000 {
        let r = i % REGIONS;
        for id in [
            pick("left", r),
            place("left", r),
            pick("right", r),
            place("right", r),
            nav(r),
        ] {
            plan.push(PlanStep::new(sid(&id)));
        }
        i += 1;
    }
    plan.truncate(1_000_000);
    plan
}

/// Nanoseconds this thread has run on a CPU (Linux schedstat).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn verification(c: &mut Criterion) {
    let g = big_graph();
    let c0 = big_start();
    let plan = big_plan();
    let opts = VerifyOptions::default().without_trace();
    // The whole plan is replayed: 200,000 rounds of five steps, a hundred
    // times round the ring, end where they began, every object back home.
    let v = g.verify_with(&c0, &plan, &opts).unwrap();
    assert_eq!(v.steps, plan.len());
    assert_eq!(v.final_state.region, Some(rid("r0")));
    assert_eq!(v.final_state, c0);
    let resolved = g.resolve(&plan);
    assert_eq!(
        g.verify_resolved(&c0, &resolved, &opts)
            .unwrap()
            .final_state,
        c0
    );
    // Wall time suffers on a shared machine; on Linux also report the
    // throughput per second of this thread's CPU time.
    if let Some(t0) = thread_cpu_ns() {
        let rounds = 20;
        for _ in 0..rounds {
            black_box(
                g.verify_resolved(black_box(&c0), black_box(&resolved), black_box(&opts))
                    .unwrap(),
            );
        }
        if let Some(t1) = thread_cpu_ns() {
            let per = (t1 - t0) as f64 / rounds as f64;
            println!(
                "verify/replay-resolved: {:.1} ms CPU per 1M steps = {:.1} M steps per CPU second",
                per / 1e6,
                1e3 * plan.len() as f64 / per
            );
        }
    }
    let mut group = c.benchmark_group("verify");
    group.sample_size(10);
    group.throughput(Throughput::Elements(plan.len() as u64));
    group.bench_function("1m-steps-10k-nodes/replay-resolved", |b| {
        b.iter(|| {
            g.verify_resolved(black_box(&c0), black_box(&resolved), black_box(&opts))
                .unwrap()
        });
    });
    group.bench_function("1m-steps-10k-nodes/resolve-and-replay", |b| {
        b.iter(|| {
            g.verify_with(black_box(&c0), black_box(&plan), black_box(&opts))
                .unwrap()
        });
    });
    group.finish();
}

fn topology(c: &mut Criterion) {
    let g = kitchen::semantic_graph();
    assert_eq!((g.stats().nodes, g.stats().edges), (16, 63));
    let v: SceneVocabulary = kitchen::vocabulary();
    let start = rid("dining-table");
    c.bench_function("topology/extract-and-render-16-nodes-63-edges", |b| {
        b.iter(|| {
            let t = g.extract_topology(
                black_box("Bring the cup and the blue plate to the dining table"),
                &v,
                Some(&start),
            );
            g.render_topology(&t)
        });
    });
}

fn search(c: &mut Criterion) {
    let target = PlanStep::new(sid("left-arm-pick-blue-plate"));
    let mut observed = kitchen::start("pantry");
    observed.set_occupancy(&gid("left"), Occupancy::Holding(oid("cup")));
    let semantic = kitchen::semantic_graph();
    let opts = SearchOptions::default();
    assert!(
        !semantic
            .bridge(&observed, &target, &opts)
            .unwrap()
            .is_empty()
    );
    c.bench_function("search/bridge-16-nodes-63-edges", |b| {
        b.iter(|| {
            semantic
                .bridge(black_box(&observed), &target, &opts)
                .unwrap()
        });
    });
    let full = kitchen::graph();
    assert_eq!(full.bridge(&observed, &target, &opts).unwrap().len(), 3);
    c.bench_function("search/bridge-16-semantic-6-action-nodes", |b| {
        b.iter(|| full.bridge(black_box(&observed), &target, &opts).unwrap());
    });
}

criterion_group!(benches, verification, topology, search);
criterion_main!(benches);
