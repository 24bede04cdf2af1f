//! The closed loop against fakes: every branch of a run, asserted on the
//! exact event sequence and the report. No components, no simulator.

pub(crate) mod fakes;

use momastage_runtime::caps::SafeStop;
use momastage_runtime::skills::FailureKind::{
    Blocked, Cancelled, ForceLimit, GraspMissed, PrecedingFailed, Timeout,
};
use momastage_ssg as ssg;

use super::{Event, ExecOptions, Executor, Reloads, RunEnd, RunReport};
use crate::events::TerminalCause;
use fakes::{
    Events, FailingLog, FakeReloads, FakeReplanner, FakeRobot, FakeSkills, OPEN, PICK, PLACE,
    Scripted, TO_COUNTER, TO_TABLE, failed, goals, graph, graph_of, node, nodes, ok, reads, steps,
    update,
};

/// What one run did.
struct Ran {
    report: RunReport,
    events: Events,
    applied: usize,
}

/// The run's starting state: the scene's (robot at the table, the cup on
/// it, the gripper free), as the fake robot first reads it.
fn c0() -> ssg::RobotState {
    fakes::scene().initial_state().unwrap()
}

/// Run `plan` toward the cup-on-the-counter goals with the skills playing
/// `script`; every scripted step must run.
fn run(
    plan: &[&str],
    script: Vec<Scripted>,
    planner: &mut FakeReplanner,
    options: ExecOptions,
    reloads: Option<&mut FakeReloads>,
    refuse_reloads: Option<&str>,
) -> Ran {
    let scene = fakes::scene();
    let robot = FakeRobot::new(reads("table", false));
    let mut skills = FakeSkills::new(&robot, script);
    skills.refuse_reloads = refuse_reloads.map(str::to_owned);
    let mut events = Events::default();
    let report = Executor {
        runner: &mut skills,
        graph: graph(&scene),
        scene: &scene,
        robot: &robot,
        world: None,
        options,
        reloads: reloads.map(|r| -> &mut dyn Reloads { r }),
    }
    .run(&c0(), steps(plan), &goals(), planner, &mut events);
    assert!(
        skills.left_over().is_empty(),
        "scripted steps never ran: {:?}; events: {:#?}",
        skills.left_over(),
        events.digest()
    );
    Ran {
        report,
        events,
        applied: skills.applied.len(),
    }
}

fn closed() -> ExecOptions {
    ExecOptions::default()
}

fn holds(why: &str) -> Result<(bool, String), String> {
    Ok((true, why.to_owned()))
}

/// The plan that does the task: pick at the table, drive, place.
const TASK: [&str; 3] = [PICK, TO_COUNTER, PLACE];

/// The three steps of [`TASK`], each succeeding.
fn task_script() -> Vec<Scripted> {
    vec![
        ok(PICK, reads("table", true)),
        ok(TO_COUNTER, reads("counter", true)),
        ok(PLACE, reads("counter", false)),
    ]
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

/// The state the verifier predicts after `plan` from the start.
fn after(plan: &[&str]) -> ssg::RobotState {
    graph(&fakes::scene())
        .verify(&c0(), &steps(plan))
        .unwrap()
        .final_state
}

const HELD: &str = "left gripper holding cup (width 0.050 m, effort 1.00), expected free";
const MISSED: &str = "left gripper free (width 0.000 m, effort 0.00), expected holding cup";
const STILL_AT_TABLE: &str = "robot is in table, expected counter";

#[test]
fn a_plan_that_goes_as_expected_succeeds() {
    let mut planner = FakeReplanner::with_checks(vec![holds("the cup is on the counter")]);
    let ran = run(&TASK, task_script(), &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "start 2 navigate-from-table-to-counter 2/3",
            "finish 2 navigate-from-table-to-counter ok []",
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            // Placing changes the scene: the only step checked.
            "check 3 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::Succeeded,
            executed: names(&TASK),
            completed: names(&TASK),
            deviations: 0,
            replans: 0,
            semantic_checks: 1,
            unconfirmed: 0,
            terminal: None,
            final_state: after(&TASK),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
    assert_eq!(planner.checked, [PLACE]);
    assert!(planner.asked.is_empty());
    let Event::StepStarted { plugin, args, .. } = &ran.events.0[0] else {
        panic!("{:?}", ran.events.0[0]);
    };
    assert_eq!((plugin.as_deref(), args.len()), (Some("fake-skills"), 0));
    let Event::StepFinished {
        observed, expected, ..
    } = &ran.events.0[1]
    else {
        panic!("{:?}", ran.events.0[1]);
    };
    assert_eq!((observed, expected), (&after(&[PICK]), &after(&[PICK])));
}

/// TLE and PTF are recoverable: when the rest of the plan still verifies
/// from what was observed, the step is retried.
#[test]
fn a_timed_out_step_is_retried() {
    let mut planner = FakeReplanner::with_checks(vec![holds("on the counter")]);
    let script = vec![
        ok(PICK, reads("table", true)),
        failed(TO_COUNTER, Timeout, "over budget", reads("table", true)),
        ok(TO_COUNTER, reads("counter", true)),
        ok(PLACE, reads("counter", false)),
    ];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "start 2 navigate-from-table-to-counter 2/3",
            &format!("finish 2 navigate-from-table-to-counter timeout [{STILL_AT_TABLE:?}]"),
            "deviation 2 navigate-from-table-to-counter timeout",
            "retry 2",
            "start 3 navigate-from-table-to-counter 2/3",
            "finish 3 navigate-from-table-to-counter ok []",
            "start 4 left-arm-place-cup 3/3",
            "finish 4 left-arm-place-cup ok []",
            "check 4 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!(ran.report.end, RunEnd::Succeeded);
    assert_eq!(
        ran.report.executed,
        names(&[PICK, TO_COUNTER, TO_COUNTER, PLACE])
    );
    assert_eq!(ran.report.completed, names(&TASK));
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 0));
    assert!(planner.asked.is_empty(), "a retry asks no one");
}

#[test]
fn a_step_blocked_by_a_failed_one_is_retried() {
    let mut planner = FakeReplanner::with_checks(vec![holds("on the counter")]);
    let mut script = task_script();
    script.insert(
        2,
        failed(
            PLACE,
            PrecedingFailed,
            "the shelf was not cleared",
            reads("counter", true),
        ),
    );
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    let digest = ran.events.digest();
    assert_eq!(
        digest[4..],
        [
            "start 3 left-arm-place-cup 3/3",
            &format!("finish 3 left-arm-place-cup preceding-failed [{HELD:?}]"),
            "deviation 3 left-arm-place-cup preceding-failed",
            "retry 3",
            "start 4 left-arm-place-cup 3/3",
            "finish 4 left-arm-place-cup ok []",
            "check 4 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 0));
}

#[test]
fn a_missed_grasp_is_answered_by_a_recovery_prefix_and_a_replan() {
    let mut planner =
        FakeReplanner::with_checks(vec![holds("on the counter")]).then_plan(Ok(steps(&TASK)));
    let script = vec![
        failed(
            PICK,
            GraspMissed,
            "closed on nothing",
            reads("table", false),
        ),
        ok(OPEN, reads("table", false)),
        ok(PICK, reads("table", true)),
        ok(TO_COUNTER, reads("counter", true)),
        ok(PLACE, reads("counter", false)),
    ];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            &format!("finish 1 left-arm-pick-cup grasp-missed [{MISSED:?}]"),
            "deviation 1 left-arm-pick-cup grasp-missed",
            "replanned 1 [left-arm-open-gripper] \
             [left-arm-pick-cup, navigate-from-table-to-counter, left-arm-place-cup]",
            "start 2 left-arm-open-gripper 1/4",
            "finish 2 left-arm-open-gripper ok []",
            "start 3 left-arm-pick-cup 2/4",
            "finish 3 left-arm-pick-cup ok []",
            "start 4 navigate-from-table-to-counter 3/4",
            "finish 4 navigate-from-table-to-counter ok []",
            "start 5 left-arm-place-cup 4/4",
            "finish 5 left-arm-place-cup ok []",
            "check 5 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!(
        ran.events.replanned(),
        [(1, names(&[OPEN]), names(&TASK))],
        "the prefix is announced apart from the plan after it"
    );
    // Planned from the observed state after the prefix; its first
    // semantic step is edge-checked after the last completed one (none
    // here): the action prefix does not stand in for an edge.
    assert_eq!(planner.asked, [(c0(), None)]);
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::Succeeded,
            executed: names(&[PICK, OPEN, PICK, TO_COUNTER, PLACE]),
            completed: names(&[OPEN, PICK, TO_COUNTER, PLACE]),
            deviations: 1,
            replans: 1,
            semantic_checks: 1,
            unconfirmed: 0,
            terminal: None,
            final_state: after(&TASK),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
}

#[test]
fn more_deviations_than_the_budget_give_up() {
    let mut planner = FakeReplanner::default();
    let script = vec![
        ok(PICK, reads("table", true)),
        failed(TO_COUNTER, Timeout, "over budget", reads("table", true)),
        failed(
            TO_COUNTER,
            Timeout,
            "over budget again",
            reads("table", true),
        ),
    ];
    let options = ExecOptions {
        max_recoveries: 1,
        ..closed()
    };
    let ran = run(&TASK, script, &mut planner, options, None, None);
    assert_eq!(
        ran.events.digest()[2..],
        [
            "start 2 navigate-from-table-to-counter 2/3",
            &format!("finish 2 navigate-from-table-to-counter timeout [{STILL_AT_TABLE:?}]"),
            "deviation 2 navigate-from-table-to-counter timeout",
            "retry 2",
            "start 3 navigate-from-table-to-counter 2/3",
            &format!("finish 3 navigate-from-table-to-counter timeout [{STILL_AT_TABLE:?}]"),
            "deviation 3 navigate-from-table-to-counter timeout",
            "finished gave-up",
        ]
    );
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::GaveUp("2 deviations, more than the 1 allowed".to_owned()),
            executed: names(&[PICK, TO_COUNTER, TO_COUNTER]),
            completed: names(&[PICK]),
            deviations: 2,
            replans: 0,
            semantic_checks: 0,
            unconfirmed: 0,
            terminal: Some(TerminalCause::Tle),
            final_state: after(&[PICK]),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
}

#[test]
fn a_force_limit_ends_the_run_without_replanning() {
    let mut planner = FakeReplanner::default();
    let script = vec![failed(
        PICK,
        ForceLimit,
        "gripper current over limit",
        reads("table", false),
    )];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            &format!("finish 1 left-arm-pick-cup force-limit [{MISSED:?}]"),
            "finished force-limit",
        ]
    );
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::ForceLimit("step 1 left-arm-pick-cup: gripper current over limit".into()),
            executed: names(&[PICK]),
            completed: Vec::new(),
            deviations: 0,
            replans: 0,
            semantic_checks: 0,
            unconfirmed: 0,
            terminal: Some(TerminalCause::Fle),
            final_state: c0(),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
    assert!(planner.asked.is_empty());
}

#[test]
fn no_plan_from_the_observed_state_is_unrecoverable() {
    let mut planner = FakeReplanner::default().then_plan(Err("no route from here".into()));
    let script = vec![
        ok(PICK, reads("table", true)),
        failed(TO_COUNTER, Blocked, "path blocked", reads("nowhere", true)),
    ];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest()[2..],
        [
            "start 2 navigate-from-table-to-counter 2/3",
            "finish 2 navigate-from-table-to-counter blocked \
             [\"robot is in no known region, expected counter\"]",
            "deviation 2 navigate-from-table-to-counter blocked",
            "finished unrecoverable",
        ]
    );
    assert_eq!(
        ran.report.end,
        RunEnd::Unrecoverable(
            "step 2 navigate-from-table-to-counter: no plan from the observed state: \
             no route from here"
                .into()
        )
    );
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 0));
    let mut lost = after(&[PICK]);
    lost.region = None;
    assert_eq!(planner.asked, [(lost, Some(PICK.to_owned()))]);
}

#[test]
fn a_corrective_plan_that_does_not_verify_is_not_run() {
    // Lost between the regions, the planner answers with a drive from the
    // counter: it does not verify from the observed state.
    let mut planner = FakeReplanner::default().then_plan(Ok(steps(&[TO_TABLE])));
    let script = vec![
        ok(PICK, reads("table", true)),
        failed(TO_COUNTER, Blocked, "path blocked", reads("nowhere", true)),
    ];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest()[3..],
        [
            "finish 2 navigate-from-table-to-counter blocked \
             [\"robot is in no known region, expected counter\"]",
            "deviation 2 navigate-from-table-to-counter blocked",
            "finished unrecoverable",
        ]
    );
    let RunEnd::Unrecoverable(why) = &ran.report.end else {
        panic!("{:?}", ran.report.end);
    };
    assert!(
        why.starts_with(
            "step 2 navigate-from-table-to-counter: the corrective plan does not verify: "
        ),
        "{why}"
    );
    // Not adopted: neither announced nor counted.
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 0));
    assert!(ran.events.replanned().is_empty());
}

/// The step after a drive needs the cup where the robot now is; it is not
/// there. The step is refused before it runs, counted as a deviation, and
/// the rest is replanned from the observed state — announced like every
/// other replan.
#[test]
fn a_refused_precondition_is_replanned_and_announced() {
    let fetch = [TO_TABLE, PICK, TO_COUNTER, PLACE];
    let mut planner =
        FakeReplanner::with_checks(vec![holds("on the counter")]).then_plan(Ok(steps(&fetch)));
    let mut script = vec![ok(TO_COUNTER, reads("counter", false))];
    script.extend([
        ok(TO_TABLE, reads("table", false)),
        ok(PICK, reads("table", true)),
        ok(TO_COUNTER, reads("counter", true)),
        ok(PLACE, reads("counter", false)),
    ]);
    let ran = run(
        &[TO_COUNTER, PICK],
        script,
        &mut planner,
        closed(),
        None,
        None,
    );
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 navigate-from-table-to-counter 1/2",
            "finish 1 navigate-from-table-to-counter ok []",
            "deviation 1 left-arm-pick-cup ok",
            "replanned 1 [] [navigate-from-counter-to-table, left-arm-pick-cup, \
             navigate-from-table-to-counter, left-arm-place-cup]",
            "start 2 navigate-from-counter-to-table 2/5",
            "finish 2 navigate-from-counter-to-table ok []",
            "start 3 left-arm-pick-cup 3/5",
            "finish 3 left-arm-pick-cup ok []",
            "start 4 navigate-from-table-to-counter 4/5",
            "finish 4 navigate-from-table-to-counter ok []",
            "start 5 left-arm-place-cup 5/5",
            "finish 5 left-arm-place-cup ok []",
            "check 5 holds=true",
            "finished succeeded",
        ]
    );
    let Event::Deviation { mismatches, .. } = &ran.events.0[2] else {
        panic!("{:?}", ran.events.0[2]);
    };
    assert!(
        mismatches[0].contains("left-arm-pick-cup"),
        "{mismatches:?}"
    );
    assert_eq!(
        planner.asked,
        [(after(&[TO_COUNTER]), Some(TO_COUNTER.to_owned()))]
    );
    assert_eq!(ran.report.end, RunEnd::Succeeded);
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 1));
    assert_eq!(
        ran.report.completed,
        names(&[TO_COUNTER, TO_TABLE, PICK, TO_COUNTER, PLACE])
    );
}

#[test]
fn a_refused_precondition_counts_against_the_budget() {
    let mut planner = FakeReplanner::default();
    let options = ExecOptions {
        max_recoveries: 0,
        ..closed()
    };
    let script = vec![ok(TO_COUNTER, reads("counter", false))];
    let ran = run(
        &[TO_COUNTER, PICK],
        script,
        &mut planner,
        options,
        None,
        None,
    );
    assert_eq!(
        ran.events.digest()[2..],
        ["deviation 1 left-arm-pick-cup ok", "finished gave-up"]
    );
    assert_eq!(
        ran.report.end,
        RunEnd::GaveUp("1 deviations, more than the 0 allowed".into())
    );
    assert!(planner.asked.is_empty());
}

#[test]
fn open_loop_a_refused_precondition_fails_the_run() {
    let mut planner = FakeReplanner::default();
    let script = vec![ok(TO_COUNTER, reads("counter", false))];
    let options = closed().open_loop();
    let ran = run(
        &[TO_COUNTER, PICK],
        script,
        &mut planner,
        options,
        None,
        None,
    );
    assert_eq!(
        ran.events.digest()[2..],
        ["deviation 1 left-arm-pick-cup ok", "finished failed"]
    );
    let RunEnd::Failed(why) = &ran.report.end else {
        panic!("{:?}", ran.report.end);
    };
    let lead = "step 2 left-arm-pick-cup refused, its precondition does not hold: ";
    assert!(why.starts_with(lead), "{why}");
    assert!(!why[lead.len()..].starts_with("step 1"), "{why}");
    assert_eq!((ran.report.deviations, ran.report.replans), (1, 0));
    assert!(planner.asked.is_empty(), "the open loop never replans");
}

#[test]
fn open_loop_a_deviation_fails_the_run() {
    let mut planner = FakeReplanner::default();
    let script = vec![
        ok(PICK, reads("table", true)),
        failed(TO_COUNTER, Timeout, "over budget", reads("table", true)),
    ];
    let ran = run(
        &TASK,
        script,
        &mut planner,
        closed().open_loop(),
        None,
        None,
    );
    assert_eq!(
        ran.events.digest()[4..],
        [
            "deviation 2 navigate-from-table-to-counter timeout",
            "finished failed",
        ]
    );
    assert_eq!(
        ran.report.end,
        RunEnd::Failed(
            "step 2 navigate-from-table-to-counter deviated and the method does not recover".into()
        )
    );
    assert!(planner.asked.is_empty(), "the open loop never replans");
}

#[test]
fn a_plan_that_runs_out_with_goals_unmet_is_replanned() {
    let mut planner =
        FakeReplanner::with_checks(vec![holds("on the counter")]).then_plan(Ok(steps(&[PLACE])));
    let ran = run(
        &[PICK, TO_COUNTER],
        task_script(),
        &mut planner,
        closed(),
        None,
        None,
    );
    assert_eq!(
        ran.events.digest()[4..],
        [
            "replanned 2 [] [left-arm-place-cup]",
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            "check 3 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!(
        planner.asked,
        [(after(&[PICK, TO_COUNTER]), Some(TO_COUNTER.to_owned()))]
    );
    assert_eq!((ran.report.deviations, ran.report.replans), (0, 1));
}

/// An empty plan while the goals are unmet reaches nothing: it is no plan.
#[test]
fn an_empty_replan_with_goals_unmet_is_unrecoverable() {
    let mut planner = FakeReplanner::default().then_plan(Ok(Vec::new()));
    let script = task_script()[..2].to_vec();
    let ran = run(
        &[PICK, TO_COUNTER],
        script,
        &mut planner,
        closed(),
        None,
        None,
    );
    assert_eq!(ran.events.digest()[4..], ["finished unrecoverable"]);
    assert_eq!(
        ran.report.end,
        RunEnd::Unrecoverable(
            "the plan ended with goals unmet: no plan from the observed state: the planner \
             proposed no steps and the goals do not hold"
                .into()
        )
    );
    assert_eq!(ran.report.replans, 0);
}

#[test]
fn open_loop_a_plan_that_runs_out_with_goals_unmet_fails() {
    let mut planner = FakeReplanner::default();
    let script = task_script()[..2].to_vec();
    let options = closed().open_loop();
    let ran = run(
        &[PICK, TO_COUNTER],
        script,
        &mut planner,
        options,
        None,
        None,
    );
    assert_eq!(ran.events.digest()[4..], ["finished failed"]);
    assert_eq!(
        ran.report.end,
        RunEnd::Failed("the plan ended with goals unmet".into())
    );
    assert!(planner.asked.is_empty());
}

/// Proprioception confirmed the place, the scene does not show it: a
/// deviation like any other, replanned from `c_obs` — where the cup now
/// has no known place, so no plan is found.
#[test]
fn a_failed_semantic_check_is_a_deviation_replanned_from_what_was_observed() {
    let mut planner =
        FakeReplanner::with_checks(vec![Ok((false, "the cup is on the floor".to_owned()))])
            .then_plan(Err("the cup is nowhere the graph knows".into()));
    let ran = run(&TASK, task_script(), &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest()[4..],
        [
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            "check 3 holds=false",
            "deviation 3 left-arm-place-cup ok",
            "finished unrecoverable",
        ]
    );
    // c_obs: the gripper is free, as proprioception says, but the cup is
    // not where the place should have put it.
    let (from, after_node) = &planner.asked[0];
    assert_eq!(after_node.as_deref(), Some(TO_COUNTER));
    let cup = ssg::ObjectId::new("cup").unwrap();
    assert!(!from.placements.contains_key(&cup), "{from:?}");
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::Unrecoverable(
                "step 3 left-arm-place-cup: no plan from the observed state: \
                 the cup is nowhere the graph knows"
                    .into()
            ),
            executed: names(&TASK),
            completed: names(&[PICK, TO_COUNTER]),
            deviations: 1,
            replans: 0,
            semantic_checks: 1,
            unconfirmed: 0,
            terminal: Some(TerminalCause::Tle),
            final_state: after(&[PICK, TO_COUNTER]),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
}

/// A scene change the check does not see (the lights stayed off) is
/// retried from `c_obs`, where the flag kept its old value.
#[test]
fn a_failed_semantic_check_is_recovered() {
    let scene = fakes::scene_with_lights();
    let graph = fakes::graph_of(&scene, fakes::nodes_with_lights());
    let mut planner = FakeReplanner::with_checks(vec![
        Ok((false, "the room is dark".to_owned())),
        holds("the lights are on"),
        holds("the cup is on the counter"),
    ]);
    let robot = FakeRobot::new(reads("table", false));
    let mut script = vec![
        ok(fakes::LIGHTS, reads("table", false)),
        ok(fakes::LIGHTS, reads("table", false)),
    ];
    script.extend(task_script());
    let mut skills = FakeSkills::new(&robot, script);
    let mut events = Events::default();
    let mut plan = vec![fakes::LIGHTS];
    plan.extend(TASK);
    let report = Executor {
        runner: &mut skills,
        graph,
        scene: &scene,
        robot: &robot,
        world: None,
        options: closed(),
        reloads: None,
    }
    .run(
        &scene.initial_state().unwrap(),
        steps(&plan),
        &goals(),
        &mut planner,
        &mut events,
    );
    assert!(skills.left_over().is_empty(), "{:?}", events.digest());
    assert_eq!(
        events.digest()[..6],
        [
            "start 1 turn-on-lights 1/4",
            "finish 1 turn-on-lights ok []",
            "check 1 holds=false",
            "deviation 1 turn-on-lights ok",
            "retry 1",
            "start 2 turn-on-lights 1/4",
        ]
    );
    assert_eq!(report.end, RunEnd::Succeeded);
    assert_eq!((report.deviations, report.semantic_checks), (1, 3));
    assert_eq!(report.terminal, None);
}

/// A scene check that could not be made (the adapter failed) is an
/// `unconfirmed` event, counted; the step stands on proprioception.
#[test]
fn a_semantic_check_that_cannot_be_answered_is_unconfirmed() {
    let mut planner = FakeReplanner::with_checks(vec![Err("the adapter timed out".into())]);
    let ran = run(&TASK, task_script(), &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest()[4..],
        [
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            "unconfirmed 3 left-arm-place-cup",
            "finished succeeded",
        ]
    );
    assert_eq!(ran.report.end, RunEnd::Succeeded);
    assert_eq!(ran.report.completed, names(&TASK));
    assert_eq!(
        (
            ran.report.semantic_checks,
            ran.report.unconfirmed,
            ran.report.deviations
        ),
        (1, 1, 0)
    );
}

/// A gripper whose reading fails confirms nothing: the pick deviates
/// (`no feedback`) and, with nothing observed, the run ends rather than
/// replanning from a guess.
#[test]
fn a_gripper_without_feedback_is_a_deviation_not_a_confirmation() {
    let mut planner = FakeReplanner::default();
    let mut blind = reads("table", true);
    blind.grippers.clear();
    let ran = run(
        &[PICK],
        vec![ok(PICK, blind)],
        &mut planner,
        ExecOptions::default(),
        None,
        None,
    );
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/1",
            "finish 1 left-arm-pick-cup ok [\"left gripper: no feedback (unavailable: a fake robot)\"]",
            "deviation 1 left-arm-pick-cup ok",
            "finished unrecoverable",
        ]
    );
    assert!(
        planner.checked.is_empty(),
        "no scene check stands in for feedback"
    );
    assert!(
        planner.asked.is_empty(),
        "no replan from an unobserved state"
    );
    assert_eq!(ran.report.deviations, 1);
    assert_eq!(ran.report.terminal, None);
    assert!(ran.report.completed.is_empty());
    assert_eq!(
        ran.report.end,
        RunEnd::Unrecoverable(
            "step 1 left-arm-pick-cup: no feedback from the left gripper: the outcome cannot \
             be observed"
                .into()
        )
    );
}

#[test]
fn scene_checks_off_asks_no_check() {
    let mut planner = FakeReplanner::default();
    let options = ExecOptions {
        semantic_checks: false,
        ..closed()
    };
    let ran = run(&TASK, task_script(), &mut planner, options, None, None);
    assert_eq!(ran.report.end, RunEnd::Succeeded);
    assert_eq!(ran.report.semantic_checks, 0);
    assert!(planner.checked.is_empty());
}

#[test]
fn a_reload_is_applied_before_the_next_step() {
    let scene = fakes::scene();
    let mut reloads = FakeReloads([None, Some(update("skills.wasm", graph(&scene))), None].into());
    let mut planner = FakeReplanner::with_checks(vec![holds("on the counter")]);
    let ran = run(
        &TASK,
        task_script(),
        &mut planner,
        closed(),
        Some(&mut reloads),
        None,
    );
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "reloaded 1 [\"skills.wasm\"]",
            "start 2 navigate-from-table-to-counter 2/3",
            "finish 2 navigate-from-table-to-counter ok []",
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            "check 3 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!((ran.applied, planner.graphs), (1, 1));
    assert_eq!((ran.report.deviations, ran.report.replans), (0, 0));
}

#[test]
fn a_refused_reload_leaves_the_old_set_serving() {
    let scene = fakes::scene();
    let mut reloads = FakeReloads(
        [
            Some(update("skills.wasm", graph(&scene))),
            Some(momastage_runtime::reload::ReloadEvent::Rejected {
                files: vec!["other.wasm".into()],
                reason: "other.wasm: not a component".into(),
            }),
        ]
        .into(),
    );
    let mut planner = FakeReplanner::with_checks(vec![holds("on the counter")]);
    let ran = run(
        &TASK,
        task_script(),
        &mut planner,
        closed(),
        Some(&mut reloads),
        Some("skills.wasm: does not link"),
    );
    assert_eq!(
        ran.events.digest()[..3],
        [
            "reload-rejected 0 skills.wasm: does not link",
            "reload-rejected 0 other.wasm: not a component",
            "start 1 left-arm-pick-cup 1/3",
        ]
    );
    assert_eq!(ran.report.end, RunEnd::Succeeded);
    assert_eq!((ran.applied, planner.graphs), (0, 0));
}

/// The drive the plan goes on with is gone from the reloaded set: the rest
/// no longer verifies and is replanned over the new graph.
fn without_the_drive() -> std::sync::Arc<ssg::SkillGraph> {
    let mut nodes = nodes();
    nodes.retain(|n| n.id.as_str() != TO_COUNTER);
    nodes.push(node(
        "navigate-to-counter",
        ssg::SkillKind::Semantic,
        "true",
        "MOVE(* -> counter)",
    ));
    graph_of(&fakes::scene(), nodes)
}

#[test]
fn a_reload_that_invalidates_the_plan_is_replanned() {
    let mut reloads = FakeReloads([None, Some(update("nav.wasm", without_the_drive()))].into());
    let mut planner = FakeReplanner::with_checks(vec![holds("on the counter")])
        .then_plan(Ok(steps(&["navigate-to-counter", PLACE])));
    let script = vec![
        ok(PICK, reads("table", true)),
        ok("navigate-to-counter", reads("counter", true)),
        ok(PLACE, reads("counter", false)),
    ];
    let ran = run(
        &TASK,
        script,
        &mut planner,
        closed(),
        Some(&mut reloads),
        None,
    );
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "reloaded 1 [\"nav.wasm\"]",
            "replanned 1 [] [navigate-to-counter, left-arm-place-cup]",
            "start 2 navigate-to-counter 2/3",
            "finish 2 navigate-to-counter ok []",
            "start 3 left-arm-place-cup 3/3",
            "finish 3 left-arm-place-cup ok []",
            "check 3 holds=true",
            "finished succeeded",
        ]
    );
    assert_eq!(planner.asked, [(after(&[PICK]), Some(PICK.to_owned()))]);
    assert_eq!((ran.report.deviations, ran.report.replans), (0, 1));
}

#[test]
fn open_loop_a_reload_that_invalidates_the_plan_fails_the_run() {
    let mut reloads = FakeReloads([None, Some(update("nav.wasm", without_the_drive()))].into());
    let mut planner = FakeReplanner::default();
    let script = vec![ok(PICK, reads("table", true))];
    let options = closed().open_loop();
    let ran = run(
        &TASK,
        script,
        &mut planner,
        options,
        Some(&mut reloads),
        None,
    );
    assert_eq!(
        ran.events.digest()[2..],
        ["reloaded 1 [\"nav.wasm\"]", "finished failed"]
    );
    let RunEnd::Failed(why) = &ran.report.end else {
        panic!("{:?}", ran.report.end);
    };
    assert!(
        why.starts_with("after a reload the plan no longer verifies: "),
        "{why}"
    );
    assert!(planner.asked.is_empty());
}

#[test]
fn a_run_cancelled_during_a_step_ends_before_the_next() {
    let mut planner = FakeReplanner::default();
    let mut script = task_script()[..1].to_vec();
    script[0].cancel = true;
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "finished cancelled",
        ]
    );
    assert_eq!(
        ran.report,
        RunReport {
            end: RunEnd::Cancelled,
            executed: names(&[PICK]),
            completed: names(&[PICK]),
            deviations: 0,
            replans: 0,
            semantic_checks: 0,
            unconfirmed: 0,
            terminal: None,
            final_state: after(&[PICK]),
            safe_stop: SafeStop::default(),
            cassette_mismatch: None,
            attempts: Vec::new(),
        }
    );
}

#[test]
fn a_step_that_reports_cancelled_ends_the_run() {
    let mut planner = FakeReplanner::default();
    let script = vec![failed(PICK, Cancelled, "cancelled", reads("table", false))];
    let ran = run(&TASK, script, &mut planner, closed(), None, None);
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            &format!("finish 1 left-arm-pick-cup cancelled [{MISSED:?}]"),
            "finished cancelled",
        ]
    );
    assert_eq!(ran.report.end, RunEnd::Cancelled);
    assert_eq!(
        (ran.report.executed.len(), ran.report.completed.len()),
        (1, 0)
    );
    assert!(planner.asked.is_empty());
}

/// Recovery names the opener the graph has, whatever it is called: on a
/// one-armed robot it is `open-gripper`.
#[test]
fn the_recovery_prefix_uses_the_graphs_own_opener() {
    use ssg::SkillKind::{Action, Semantic};
    let scene = fakes::scene();
    let mut nodes: Vec<ssg::SkillNode> = fakes::nodes()
        .into_iter()
        .filter(|n| n.id.as_str() != OPEN)
        .collect();
    // Decoys first: an action that also moves, and one that clears with a
    // parameter, are not openers.
    nodes.push(fakes::node(
        "stow-and-open",
        Action,
        "true",
        "CLEAR(left), MOVE(* -> table)",
    ));
    nodes.push(fakes::node("open-gripper", Action, "true", "CLEAR(left)"));
    nodes.push(fakes::node("wave", Semantic, "true", ""));
    let graph = fakes::graph_of(&scene, nodes);
    assert_eq!(
        super::recovery::opener(&graph, "left").map(|id| id.to_string()),
        Some("open-gripper".to_owned())
    );
    assert_eq!(super::recovery::opener(&graph, "right"), None);
    // The default graph's opener.
    assert_eq!(
        super::recovery::opener(&fakes::graph(&scene), "left").map(|id| id.to_string()),
        Some(OPEN.to_owned())
    );
}

/// An unverified plan that names a skill the graph does not have: the
/// step is a recorded deviation and the open-loop run fails there.
#[test]
fn open_loop_an_unknown_skill_fails_the_run_at_its_step() {
    let mut planner = FakeReplanner::default();
    let ran = run(
        &[PICK, "left-arm-juggle-cup"],
        vec![ok(PICK, reads("table", true))],
        &mut planner,
        closed().open_loop(),
        None,
        None,
    );
    assert_eq!(
        ran.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/2",
            "finish 1 left-arm-pick-cup ok []",
            "deviation 1 left-arm-juggle-cup ok",
            "finished failed",
        ]
    );
    assert_eq!(
        ran.report.end,
        RunEnd::Failed(
            "step 2 left-arm-juggle-cup: the graph has no such skill (the plan names an unknown \
             skill, or a reload removed it)"
                .into()
        )
    );
    assert_eq!(ran.report.deviations, 1);
    assert_eq!(ran.report.executed, names(&[PICK]));
}

/// Run [`TASK`] with the skills playing `script` into a run log that
/// takes `takes` events; every scripted step must run.
fn run_into_failing_log(
    script: Vec<Scripted>,
    planner: &mut FakeReplanner,
    takes: usize,
) -> (RunReport, FailingLog) {
    let scene = fakes::scene();
    let robot = FakeRobot::new(reads("table", false));
    let mut skills = FakeSkills::new(&robot, script);
    let mut log = FailingLog {
        takes,
        ..FailingLog::default()
    };
    let report = Executor {
        runner: &mut skills,
        graph: graph(&scene),
        scene: &scene,
        robot: &robot,
        world: None,
        options: closed(),
        reloads: None,
    }
    .run(&c0(), steps(&TASK), &goals(), planner, &mut log);
    assert!(skills.left_over().is_empty(), "{:?}", skills.left_over());
    (report, log)
}

#[test]
fn a_run_whose_log_fails_stops_before_the_step_it_could_not_record() {
    // Only the first step may run: an unscripted one would panic. The log
    // takes step 1's start and finish, and refuses step 2's start.
    let mut planner = FakeReplanner::default();
    let (report, log) = run_into_failing_log(vec![ok(PICK, reads("table", true))], &mut planner, 2);
    assert_eq!(report.end, RunEnd::LogFailed("disk full".into()));
    assert_eq!(report.executed, names(&[PICK]));
    assert_eq!(
        log.events.digest(),
        [
            "start 1 left-arm-pick-cup 1/3",
            "finish 1 left-arm-pick-cup ok []",
            "start 2 navigate-from-table-to-counter 2/3",
            "finished log-failed",
        ]
    );
    assert_eq!(report.terminal, None);
}

#[test]
fn a_run_whose_end_cannot_be_recorded_ends_log_failed() {
    let mut planner = FakeReplanner::with_checks(vec![holds("the cup is on the counter")]);
    // Everything but the end: 6 step events and the check.
    let (report, log) = run_into_failing_log(task_script(), &mut planner, 7);
    assert!(
        matches!(&report.end, RunEnd::LogFailed(why) if why.contains("succeeded")),
        "{:?}",
        report.end
    );
    let digest = log.events.digest();
    assert_eq!(
        &digest[digest.len() - 2..],
        ["finished succeeded", "finished log-failed"]
    );
}

#[test]
fn a_robot_that_could_not_be_made_safe_after_a_step_does_not_move_again() {
    let mut pick = ok(PICK, reads("table", true));
    pick.outcome.unsafe_after = Some(SafeStop {
        devices: vec![momastage_runtime::caps::DeviceSafeStop {
            device: "base".into(),
            action: "not made safe".into(),
            error: Some("bus-off".into()),
        }],
    });
    let mut planner = FakeReplanner::default();
    // Only the pick is scripted: a second step would panic.
    let ran = run(&TASK, vec![pick], &mut planner, closed(), None, None);
    assert!(
        matches!(&ran.report.end, RunEnd::Unrecoverable(why)
            if why.contains("could not be made safe") && why.contains("bus-off")),
        "{:?}",
        ran.report.end
    );
    assert_eq!(ran.report.executed, names(&[PICK]));
    assert!(planner.asked.is_empty(), "nothing is replanned");
}

#[test]
fn telemetry_is_sampled_around_every_step_and_keeps_failed_reads() {
    use crate::telemetry::{Jaws, Reading};
    let scene = fakes::scene();
    // The gripper has not reported when the run starts.
    let robot = FakeRobot::new(fakes::Readings {
        pose: (0.5, 0.5),
        grippers: Vec::new(),
    });
    let mut skills = FakeSkills::new(&robot, task_script());
    let mut planner = FakeReplanner::with_checks(vec![holds("the cup is on the counter")]);
    let mut events = Events::default();
    let report = Executor {
        runner: &mut skills,
        graph: graph(&scene),
        scene: &scene,
        robot: &robot,
        world: None,
        options: ExecOptions {
            telemetry: true,
            frames: true,
            ..closed()
        },
        reloads: None,
    }
    .run(&c0(), steps(&TASK), &goals(), &mut planner, &mut events);
    assert_eq!(report.end, RunEnd::Succeeded);
    let digest = events.digest();
    // The fake robot's arm never answers; its cameras are none.
    assert_eq!(
        digest[..5],
        [
            "telemetry 0 RunStarted failed [arm left, gripper left]",
            "start 1 left-arm-pick-cup 1/3",
            "telemetry 1 StepStarted failed [arm left, gripper left]",
            "finish 1 left-arm-pick-cup ok []",
            "telemetry 1 StepFinished failed [arm left]",
        ]
    );
    assert_eq!(
        digest[digest.len() - 2..],
        [
            "telemetry 3 RunFinished failed [arm left]",
            "finished succeeded",
        ]
    );
    assert_eq!(
        digest.iter().filter(|d| d.starts_with("telemetry")).count(),
        8
    );
    let Event::Telemetry(first) = &events.0[0] else {
        panic!("{:?}", events.0[0]);
    };
    assert_eq!(
        first.grippers[0].reading,
        Reading::Failed {
            error: "unavailable: a fake robot".to_owned()
        },
        "a gripper that did not answer is not read as closed"
    );
    let Event::Telemetry(after_pick) = &events.0[4] else {
        panic!("{:?}", events.0[4]);
    };
    assert_eq!(
        after_pick.grippers[0].reading,
        Reading::Ok(Jaws {
            width: 0.05,
            effort: 1.0,
            age_ms: None,
        })
    );
}
