//! Behaviour on the kitchen and object-agnostic graphs.

use momastage_ssg::{
    ConflictKind, Delta, Edge, Error, FindingKind, Goal, GripperState, LintKind, NoPathReason,
    Occupancy, Placement, Plan, PlanStep, Precondition, RobotState, SearchOptions, SkillGraph,
    SkillKind, SkillNode, Term, VerifyOptions, parse_plan,
};

use crate::kitchen::{self, fid, gid, oid, rid, sid};

fn plan(text: &str) -> Vec<PlanStep> {
    parse_plan(text).expect("plan parses").0
}

#[test]
fn the_design_sentence() {
    let g = kitchen::graph();
    let r = g
        .verify(
            &kitchen::start("pantry"),
            &plan("left-arm-pick-cup\nnavigate-from-pantry-to-dining-table\nnavigate-from-dining-table-to-cupboard\nleft-arm-pick-blue-plate"),
        )
        .expect_err("rejected");
    let c = r.first().expect("one conflict");
    assert_eq!(
        c.message,
        "step 4 left-arm-pick-blue-plate: left gripper holds cup, requires free"
    );
    assert_eq!(
        (c.step, c.kind, c.variable.as_str()),
        (4, ConflictKind::GripperOccupied, "gripper:left")
    );
    assert_eq!((c.required.as_str(), c.held.as_str()), ("free", "cup"));
    assert_eq!(r.state_before.region, Some(rid("cupboard")));
}

#[test]
fn accepted_plan_has_a_full_trace() {
    let g = kitchen::graph();
    let steps = plan(
        "left-arm-pick-cup\nright-arm-pick-bowl\nnavigate-from-pantry-to-dining-table\nleft-arm-place-cup\nright-arm-place-bowl",
    );
    let ok = g
        .verify(&kitchen::start("pantry"), &steps)
        .expect("accepted");
    assert_eq!(ok.trace.len(), 6);
    assert_eq!(
        ok.final_state.placement(&oid("cup")),
        Some(&rid("dining-table"))
    );
    assert!(ok.final_state.all_grippers_free());
    let fast = g
        .verify_with(
            &kitchen::start("pantry"),
            &steps,
            &VerifyOptions::default().without_trace(),
        )
        .expect("accepted");
    assert!(fast.trace.is_empty());
    assert_eq!(fast.final_state, ok.final_state);
}

#[test]
fn unknown_skills_get_nearest_names() {
    let g = kitchen::graph();
    let r = g
        .verify(&kitchen::start("pantry"), &plan("left-arm-pick-plate"))
        .expect_err("rejected");
    let c = r.first().expect("conflict");
    assert_eq!(c.kind, ConflictKind::UnknownSkill);
    assert_eq!(
        c.nearest.first().map(|s| s.as_str()),
        Some("left-arm-pick-blue-plate")
    );
    assert!(c.message.starts_with(
        "step 1 left-arm-pick-plate: unknown skill; nearest: left-arm-pick-blue-plate"
    ));
}

#[test]
fn action_skills_splice_between_semantic_ones() {
    let g = kitchen::graph();
    let c0 = kitchen::start("pantry");
    // pick-cup → pick-bowl with the same arm is no edge ...
    let r = g
        .verify(&c0, &plan("left-arm-pick-cup\nleft-arm-pick-bowl"))
        .expect_err("no edge");
    assert_eq!(r.first().map(|c| c.kind), Some(ConflictKind::NotAnEdge));
    // ... and action skills between them do not make one: the edge is
    // checked across them.
    let r = g
        .verify(
            &c0,
            &plan("left-arm-pick-cup\nopen-gripper-left\nretract-arm-left\nleft-arm-pick-bowl"),
        )
        .expect_err("no edge across actions");
    assert_eq!(
        r.first().map(|c| c.message.as_str()),
        Some(
            "step 4 left-arm-pick-bowl: no edge from left-arm-pick-cup to left-arm-pick-bowl; the action steps between them do not replace an edge"
        )
    );
    // Where the edge exists, an action skill that frees the gripper may
    // sit between the two semantic steps.
    let ok = g
        .verify(
            &c0,
            &plan("left-arm-pick-cup\nopen-gripper-left\nretract-arm-left\nright-arm-pick-bowl"),
        )
        .expect("accepted");
    assert_eq!(
        ok.final_state.occupancy(&gid("right")),
        Some(&Occupancy::Holding(oid("bowl")))
    );
    assert_eq!(ok.final_state.placement(&oid("cup")), Some(&rid("pantry")));
    // An action skill that moves the robot is no navigation skill: not
    // after a semantic step, even with moving actions allowed.
    let steps = plan("left-arm-pick-cup\nreturn-to-dining-table\nleft-arm-place-cup");
    for opts in [
        VerifyOptions::default(),
        VerifyOptions::default().allow_moving_actions(),
    ] {
        let r = g
            .verify_with(&c0, &steps, &opts)
            .expect_err("moving action");
        let c = r.first().expect("a conflict");
        assert_eq!(
            (c.step, c.kind),
            (2, ConflictKind::MovingAction),
            "{}",
            c.message
        );
    }
}

#[test]
fn after_option_checks_the_first_edge() {
    let g = kitchen::graph();
    let mut c0 = kitchen::start("pantry");
    c0.set_occupancy(&gid("left"), Occupancy::Holding(oid("cup")));
    let steps = plan("left-arm-pick-bowl");
    let r = g
        .verify_with(
            &c0,
            &steps,
            &VerifyOptions::default()
                .after(sid("left-arm-pick-cup"))
                .collect_all(),
        )
        .expect_err("rejected");
    let kinds: Vec<ConflictKind> = r.conflicts.iter().map(|c| c.kind).collect();
    assert_eq!(
        kinds,
        vec![ConflictKind::NotAnEdge, ConflictKind::GripperOccupied]
    );
}

#[test]
fn bad_states_and_arguments() {
    let g = kitchen::agnostic_graph();
    let mut bad = RobotState::new(Some(rid("kitchen")), [gid("arm")]);
    bad.set_occupancy(&gid("arm"), Occupancy::Holding(oid("can")));
    bad.placements.insert(oid("can"), rid("kitchen"));
    let r = g
        .verify(&bad, &plan("navigate(region=fridge)"))
        .expect_err("bad state");
    assert_eq!(
        r.first().map(|c| (c.step, c.kind)),
        Some((0, ConflictKind::BadState))
    );

    let c0 = RobotState::new(Some(rid("kitchen")), [gid("arm")]);
    let r = g
        .verify_with(
            &c0,
            &plan("pick\npick(object=spoon)\npick(object=can, object=can)\nnavigate(region=kitchen, speed=fast)\npick(object=kitchen)"),
            &VerifyOptions::default().collect_all(),
        )
        .expect_err("bad args");
    let got: Vec<String> = r.conflicts.iter().map(|c| c.message.clone()).collect();
    assert_eq!(
        got,
        vec![
            "step 1 pick: argument object is missing, requires a object",
            "step 2 pick: argument object = spoon is not a object of the scene",
            "step 3 pick: argument object is given more than once",
            "step 4 navigate: argument speed is not a parameter of navigate",
            "step 5 pick: argument object = kitchen is not a object of the scene",
        ]
    );
}

#[test]
fn unknown_gripper() {
    let g = kitchen::graph();
    let c0 = RobotState::new(Some(rid("pantry")), [gid("left")]);
    let r = g
        .verify(&c0, &plan("right-arm-pick-cup"))
        .expect_err("no right gripper");
    assert_eq!(
        r.first().map(|c| c.message.as_str()),
        Some("step 1 right-arm-pick-cup: the robot has no right gripper")
    );
}

#[test]
fn region_and_flag_conflicts() {
    let g = kitchen::agnostic_graph();
    let c0 = RobotState::new(Some(rid("kitchen")), [gid("arm")]);
    let r = g
        .verify_with(&c0, &plan("open-fridge\nnavigate(region=fridge)\nclose-fridge\nnavigate(region=fridge)\nclose-fridge"), &VerifyOptions::default().collect_all())
        .expect_err("rejected");
    let got: Vec<&str> = r.conflicts.iter().map(|c| c.message.as_str()).collect();
    assert_eq!(
        got,
        vec![
            "step 1 open-fridge: robot is in kitchen, requires fridge",
            "step 5 close-fridge: flag fridge-open is clear, requires set",
        ]
    );
}

#[test]
fn bridge_from_a_deviation() {
    let g = kitchen::graph();
    let mut observed = kitchen::start("pantry");
    observed.set_occupancy(&gid("left"), Occupancy::Holding(oid("cup")));
    let target = PlanStep::new(sid("left-arm-pick-blue-plate"));
    let bridge = g
        .bridge(&observed, &target, &SearchOptions::default())
        .expect("bridge");
    assert_eq!(bridge.len(), 3, "{bridge}");
    let mut full = bridge.0.clone();
    full.push(target.clone());
    g.verify(&observed, &full).expect("bridge verifies");
    // Already satisfiable: the empty bridge.
    let c0 = kitchen::start("cupboard");
    assert!(
        g.bridge(&c0, &target, &SearchOptions::default())
            .expect("empty")
            .is_empty()
    );
}

#[test]
fn full_plan_to_goals() {
    let g = kitchen::graph();
    let goals = [
        Goal::ObjectAt(Placement {
            object: oid("cup"),
            region: rid("dining-table"),
        }),
        Goal::ObjectAt(Placement {
            object: oid("bowl"),
            region: rid("dining-table"),
        }),
        Goal::AllGrippersFree,
    ];
    let c0 = kitchen::start("pantry");
    let p = g
        .plan_to_goals(&c0, &goals, &SearchOptions::default().semantic_only())
        .expect("plan");
    assert_eq!(p.len(), 5, "{p}");
    let ok = g.verify(&c0, &p).expect("verifies");
    assert!(goals.iter().all(|goal| goal.holds(&ok.final_state)));
    // Lost (in no known region), only the recovery action can drive back.
    let lost = RobotState {
        region: None,
        ..kitchen::start("pantry")
    };
    let at_pantry = [Goal::RobotAt(rid("pantry"))];
    let e = g.plan_to_goals(&lost, &at_pantry, &SearchOptions::default().semantic_only());
    assert!(
        matches!(
            e,
            Err(Error::NoPath {
                reason: NoPathReason::Exhausted,
                ..
            })
        ),
        "{e:?}"
    );
    // Action skills alone cannot drive: moving actions are off by default.
    let e = g.plan_to_goals(&lost, &at_pantry, &SearchOptions::default());
    assert!(
        matches!(
            e,
            Err(Error::NoPath {
                reason: NoPathReason::Exhausted,
                ..
            })
        ),
        "{e:?}"
    );
    let p = g
        .plan_to_goals(
            &lost,
            &at_pantry,
            &SearchOptions::default().allow_moving_actions(),
        )
        .expect("with a moving recovery prefix");
    assert_eq!(
        p.to_string(),
        "return-to-dining-table\nnavigate-from-dining-table-to-pantry"
    );
    g.verify_with(&lost, &p, &VerifyOptions::default().allow_moving_actions())
        .expect("verifies as a recovery prefix");
    let r = g.verify(&lost, &p).expect_err("not without the option");
    assert_eq!(
        r.first().map(|c| c.message.as_str()),
        Some(
            "step 1 return-to-dining-table: moves the robot to dining-table, and action skills may not move the robot in this plan; use a navigation skill"
        )
    );
    let e = g.plan_to_goals(&c0, &goals, &SearchOptions::default().max_depth(2));
    assert!(
        matches!(
            e,
            Err(Error::NoPath {
                reason: NoPathReason::DepthLimit,
                ..
            })
        ),
        "{e:?}"
    );
}

#[test]
fn object_agnostic_search() {
    let g = kitchen::agnostic_graph();
    let c0 = g
        .vocabulary()
        .expect("vocab")
        .initial_state(Some(rid("living-room")));
    let goals = [
        Goal::ObjectAt(Placement {
            object: oid("apple"),
            region: rid("kitchen"),
        }),
        Goal::Flag(momastage_ssg::FlagValue {
            flag: fid("fridge-open"),
            value: false,
        }),
    ];
    let p = g
        .plan_to_goals(&c0, &goals, &SearchOptions::default())
        .expect("plan");
    let text = p.to_string();
    assert!(text.contains("pick-from-fridge(object=apple)"), "{text}");
    assert!(
        text.contains("open-fridge") && text.contains("close-fridge"),
        "{text}"
    );
    g.verify(&c0, &p).expect("verifies");
    let held = [Goal::Gripper(GripperState {
        gripper: gid("arm"),
        occupancy: Occupancy::Holding(oid("book")),
    })];
    let p = g
        .plan_to_goals(&c0, &held, &SearchOptions::default())
        .expect("plan");
    assert_eq!(p.to_string(), "pick(object=book)");
}

#[test]
fn topology_selects_task_relevant_nodes() {
    let g = kitchen::graph();
    let v = kitchen::vocabulary();
    let t = g.extract_topology("Bring the mug to the table", &v, Some(&rid("dining-table")));
    let names: Vec<&str> = t.nodes.iter().map(|n| n.as_str()).collect();
    assert_eq!(
        names,
        vec![
            "left-arm-pick-cup",
            "right-arm-pick-cup",
            "left-arm-place-cup",
            "right-arm-place-cup",
            "navigate-from-pantry-to-dining-table",
            "navigate-from-dining-table-to-pantry",
        ]
    );
    assert!(t.fallback.is_none());
    assert!(
        t.edges
            .iter()
            .all(|e| names.contains(&e.from.as_str()) && names.contains(&e.to.as_str()))
    );
    // Deterministic.
    assert_eq!(
        t,
        g.extract_topology("Bring the mug to the table", &v, Some(&rid("dining-table")))
    );
    let a = kitchen::agnostic_graph();
    let av = a.vocabulary().expect("vocab").clone();
    let t = a.extract_topology("get me a soda", &av, Some(&rid("living-room")));
    let names: Vec<&str> = t.nodes.iter().map(|n| n.as_str()).collect();
    assert_eq!(
        names,
        vec![
            "navigate",
            "pick",
            "place",
            "pick-from-fridge",
            "open-fridge",
            "close-fridge"
        ]
    );
}

#[test]
fn metadata_errors_name_node_and_field() {
    let bad = SkillNode::new(sid("pick-cup"), SkillKind::Semantic, "pick")
        .with_precondition(Precondition::default().free(gid("left")))
        .with_delta(Delta::default().sub(gid("left"), Term::named("cup")));
    let e = SkillGraph::new(vec![bad.clone(), bad]).expect_err("invalid");
    let Error::InvalidMetadata(findings) = &e else {
        panic!("{e}")
    };
    let kinds: Vec<(FindingKind, &str)> = findings
        .iter()
        .map(|f| (f.kind, f.field.as_str()))
        .collect();
    assert_eq!(
        kinds,
        vec![
            (FindingKind::DuplicateId, "id"),
            (FindingKind::Contradiction, "delta.grippers[0].change"),
            (FindingKind::Contradiction, "delta.grippers[0].change"),
        ]
    );
    let e = SkillGraph::builder()
        .nodes(kitchen::semantic_nodes())
        .scene_edges(vec![Edge::new(sid("left-arm-pick-cup"), sid("fly"))])
        .build()
        .expect_err("unknown edge end");
    assert!(e.to_string().contains("names no node fly"), "{e}");
}

#[test]
fn lints() {
    let mut nodes = kitchen::semantic_nodes();
    for n in &mut nodes {
        if n.id.as_str() == "left-arm-place-cup" {
            n.successors
                .get_or_insert_with(Vec::new)
                .push(sid("left-arm-place-cup"));
        }
    }
    nodes.push(
        SkillNode::new(sid("wipe-table"), SkillKind::Semantic, "wipe the table")
            .with_precondition(
                Precondition::default()
                    .at(Term::named("dining-table"))
                    .flag(fid("sponge-wet"), true),
            )
            .with_successors(vec![]),
    );
    nodes.push(
        SkillNode::new(sid("impossible"), SkillKind::Semantic, "never")
            .with_precondition(Precondition {
                region: momastage_ssg::RegionCondition::OneOf(vec![]),
                ..Precondition::default()
            })
            .with_successors(vec![]),
    );
    let g = SkillGraph::builder()
        .nodes(nodes)
        .vocabulary(kitchen::vocabulary())
        .build()
        .expect("builds");
    let lints = g.lint();
    let got: Vec<(LintKind, &str)> = lints.iter().map(|l| (l.kind, l.node.as_str())).collect();
    assert_eq!(
        got,
        vec![
            (LintKind::EdgeNeverTaken, "left-arm-place-cup"),
            (LintKind::UnsatisfiablePrecondition, "impossible"),
            (LintKind::Unreachable, "wipe-table"),
        ]
    );
    assert!(kitchen::graph().lint().is_empty());
}

#[test]
fn json_round_trip_and_derived_edges() {
    let g = kitchen::graph();
    let back = SkillGraph::from_json(&g.to_json().expect("json")).expect("reads");
    assert_eq!(back.nodes(), g.nodes());
    let e1: Vec<_> = g.edges().collect();
    let e2: Vec<_> = back.edges().collect();
    assert_eq!(e1, e2);
    // Without declared successors, semantic edges are derived.
    let mut nodes = kitchen::semantic_nodes();
    for n in &mut nodes {
        n.successors = None;
    }
    let d = SkillGraph::new(nodes).expect("builds");
    assert!(d.has_edge("left-arm-pick-cup", "left-arm-place-cup"));
    assert!(!d.has_edge("left-arm-pick-cup", "left-arm-pick-bowl"));
    assert!(!d.has_edge(
        "navigate-from-pantry-to-dining-table",
        "navigate-from-pantry-to-dining-table"
    ));
    assert!(d.has_edge(
        "navigate-from-pantry-to-dining-table",
        "navigate-from-dining-table-to-pantry"
    ));
    assert_eq!(d.stats().derived_edges, d.stats().edges);
}

#[test]
fn huge_and_hostile_input() {
    let g = kitchen::graph();
    let c0 = kitchen::start("pantry");
    let junk: Plan = (0..20_000)
        .map(|i| {
            PlanStep::new(sid(if i % 2 == 0 {
                "no-such-skill"
            } else {
                "left-arm-pick-cup"
            }))
        })
        .collect();
    let r = g
        .verify_with(&c0, &junk, &VerifyOptions::default().collect_all())
        .expect_err("rejected");
    assert!(r.conflicts.len() >= 10_000);
    assert_eq!(r.conflicts[0].step, 1);
    for text in [
        "",
        "(((",
        "a(b=c",
        "a -> -> b",
        "[{\"node\": 5}]",
        "\u{0}",
        "x(y=z)(",
        "a(=b)",
    ] {
        let _ = parse_plan(text);
        let _ = text.parse::<Precondition>();
        let _ = text.parse::<Delta>();
    }
    let empty = SkillGraph::new(Vec::new()).expect("empty graph");
    assert!(empty.verify(&RobotState::default(), &[]).is_ok());
    let r = empty
        .verify(&RobotState::default(), &plan("a"))
        .expect_err("unknown");
    assert!(r.first().is_some_and(|c| c.nearest.is_empty()));
    assert!(empty.lint().is_empty());
}

#[test]
fn prompt_sizes_shrink_with_topology() {
    let g = kitchen::graph();
    let t = g.extract_topology(
        "Put the cup on the dining table",
        &kitchen::vocabulary(),
        Some(&rid("pantry")),
    );
    let approx = g.approx_prompt_sizes(&t);
    assert!(approx.topology * 3 < approx.full, "{approx:?}");
    #[cfg(feature = "tokenizer")]
    for enc in [
        momastage_ssg::Encoding::O200kBase,
        momastage_ssg::Encoding::Cl100kBase,
    ] {
        let exact = g.prompt_sizes(&t, enc).expect("tokenizer loads");
        assert!(exact.topology * 3 < exact.full, "{exact:?}");
        println!("{enc:?}: {exact:?} (approx {approx:?})");
    }
}

/// Grippers and flags on both sides of the verification fast path's
/// limits (three gripper slots, the first 64 flags): the replay without a
/// trace agrees with the traced one, and both with the expected states.
#[test]
fn fast_replay_at_the_gripper_and_flag_limits() {
    let mut pre = Precondition::default();
    for g in ["ga", "gb"] {
        pre = pre.gripper(gid(g), momastage_ssg::GripperCondition::Any);
    }
    for f in 0..63 {
        pre = pre.flag(fid(&format!("fx{f}")), false);
    }
    let action = |id: &str| SkillNode::new(sid(id), SkillKind::Action, id);
    // `left` is gripper 2 (the last slot), `right` gripper 3; `fa` is flag
    // 63, `fb` flag 64.
    let g = SkillGraph::new(vec![
        action("filler").with_precondition(pre),
        action("set-a").with_delta(Delta::default().flag(fid("fa"), true)),
        action("set-b")
            .with_precondition(Precondition::default().flag(fid("fa"), true))
            .with_delta(Delta::default().flag(fid("fb"), true)),
        action("left-pick-cup")
            .with_precondition(
                Precondition::default()
                    .free(gid("left"))
                    .here(Term::named("cup")),
            )
            .with_delta(Delta::default().add(gid("left"), Term::named("cup"))),
        action("right-pick-plate")
            .with_precondition(Precondition::default().here(Term::named("plate")))
            .with_delta(Delta::default().add(gid("right"), Term::named("plate"))),
        action("need-a").with_precondition(Precondition::default().flag(fid("fa"), true)),
        action("need-b").with_precondition(Precondition::default().flag(fid("fb"), true)),
        action("check-all").with_precondition(
            Precondition::default()
                .flag(fid("fa"), true)
                .flag(fid("fb"), true)
                .holding(gid("left"), Term::named("cup"))
                .holding(gid("right"), Term::named("plate")),
        ),
        action("left-place-cup")
            .with_delta(Delta::default().sub(gid("left"), Term::named("cup")))
            .with_precondition(Precondition::default().flag(fid("fa"), true)),
        action("go-shelf").with_delta(Delta::default().moving(None, Term::named("shelf"))),
    ])
    .expect("valid");
    let mut c0 = RobotState::new(Some(rid("table")), [gid("left"), gid("right")]);
    c0.placements.insert(oid("cup"), rid("table"));
    c0.placements.insert(oid("plate"), rid("table"));
    // Every node is an action: `go-shelf` moves in a recovery prefix.
    let traced_opts = VerifyOptions::default().allow_moving_actions();
    let fast = traced_opts.clone().without_trace();

    let steps =
        plan("set-a\nset-b\nleft-pick-cup\nright-pick-plate\ncheck-all\ngo-shelf\nleft-place-cup");
    let traced = g.verify_with(&c0, &steps, &traced_opts).expect("accepted");
    let quick = g.verify_with(&c0, &steps, &fast).expect("accepted");
    assert_eq!(quick.final_state, traced.final_state);
    let end = &traced.final_state;
    assert_eq!(end.region, Some(rid("shelf")));
    assert!(end.flag(&fid("fa")) && end.flag(&fid("fb")));
    assert_eq!(end.flags.len(), 2);
    assert_eq!(end.occupancy(&gid("left")), Some(&Occupancy::Free));
    assert_eq!(
        end.occupancy(&gid("right")),
        Some(&Occupancy::Holding(oid("plate")))
    );
    assert_eq!(end.placement(&oid("cup")), Some(&rid("shelf")));
    assert_eq!(end.placement(&oid("plate")), None);

    // Each check fails on its own side of the limits, in both replays.
    for (text, step, kind, variable) in [
        ("need-a", 1, ConflictKind::Flag, "flag:fa"),
        ("set-b", 1, ConflictKind::Flag, "flag:fa"),
        ("set-a\nneed-b", 2, ConflictKind::Flag, "flag:fb"),
        (
            "set-a\nset-b\nneed-a\nneed-b\ncheck-all",
            5,
            ConflictKind::GripperEmpty,
            "gripper:left",
        ),
        (
            "set-a\nset-b\nleft-pick-cup\ncheck-all",
            4,
            ConflictKind::GripperEmpty,
            "gripper:right",
        ),
        (
            "set-a\nset-b\nright-pick-plate\ncheck-all",
            4,
            ConflictKind::GripperEmpty,
            "gripper:left",
        ),
        (
            "go-shelf\nleft-pick-cup",
            2,
            ConflictKind::ObjectNotHere,
            "object:cup",
        ),
    ] {
        let steps = plan(text);
        let traced = g.verify_with(&c0, &steps, &traced_opts).expect_err(text);
        let quick = g.verify_with(&c0, &steps, &fast).expect_err(text);
        assert_eq!(quick, traced, "{text}");
        let c = traced.first().expect("a conflict");
        assert_eq!(
            (c.step, c.kind, c.variable.as_str()),
            (step, kind, variable),
            "{text}"
        );
    }
}

/// Many grippers and objects give more gripper contents than the derivation
/// probes for one pair (it then keeps an edge without proof). When the first
/// node's precondition fixes every gripper, only the contents it allows are
/// probed, so the edge is decided: `clear` needs every hand free and
/// changes nothing, `use-cup` needs the cup in hand `g0`, so no edge.
#[test]
fn gripper_contents_the_first_node_rules_out_are_not_probed() {
    use momastage_ssg::GripperCondition;
    let hands: Vec<String> = (0..8).map(|i| format!("g{i}")).collect();
    let mut clear = Precondition::default();
    for h in &hands {
        clear = clear.gripper(gid(h), GripperCondition::Free);
    }
    for o in ["o1", "o2", "o3", "o4", "o5", "o6"] {
        clear = clear.here(Term::Named(o.into()));
    }
    let nodes = vec![
        SkillNode::new(sid("clear"), SkillKind::Semantic, "every hand free")
            .with_precondition(clear),
        SkillNode::new(sid("use-cup"), SkillKind::Semantic, "the cup in g0").with_precondition(
            Precondition::default().gripper(
                gid("g0"),
                GripperCondition::Holding(Term::Named("cup".into())),
            ),
        ),
    ];
    let g = SkillGraph::new(nodes).expect("builds");
    assert!(!g.has_edge("clear", "use-cup"));
    assert!(g.has_edge("clear", "clear"));
}
