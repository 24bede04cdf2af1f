//! # momastage-harness
//!
//! Unit tests for MoMaStage skill components, without a robot. A test
//! loads a built component — from Rust, Python, JavaScript or any other
//! toolchain that targets the `skill` world — scripts a [`MockRobot`],
//! calls `describe` and `execute`, and asserts on the outcome and on the
//! capability calls the component made.
//!
//! The component runs through the host's own code: the loader (world and
//! import checks, `describe`, metadata validation), the linker and the
//! capability implementations (time budgets, the cancel flag, the call
//! trace, making the robot safe after every call). Only the robot behind
//! the capabilities is a mock, so what passes here behaves the same in the
//! host.
//!
//! ```
//! use momastage_harness::{FailureKind, GripperSetup, Harness, RobotSetup, Step};
//!
//! # fn main() -> anyhow::Result<()> {
//! // Any built skill component; this one is bundled (`cargo xtask build`).
//! let component = concat!(env!("CARGO_MANIFEST_DIR"), "/../../plugins/arm-actions.wasm");
//! let h = Harness::load(component)?;
//! assert_eq!(h.plugin().name, "momastage-skill-arm-actions");
//! assert!(h.node("left-arm-close-gripper").is_some());
//!
//! // Opening reports the width the jaws reached: the full stroke.
//! let robot = h.robot(&RobotSetup::default());
//! let run = h.execute(&robot, "left-arm-open-gripper")?;
//! run.assert_success();
//! assert_eq!(run.observed("left-gripper-width"), Some(0.07));
//!
//! // Closing on an object 5 cm wide is `blocked`, and says so.
//! let setup = RobotSetup::default().gripper(
//!     "left",
//!     GripperSetup { width: Some(0.07), object: Some(0.05), ..Default::default() },
//! );
//! let robot = h.robot(&setup);
//! let run = h.execute(&robot, Step::new("left-arm-close-gripper"))?;
//! run.assert_failure(FailureKind::Blocked);
//! assert!(run.message().contains("between the fingers"));
//! assert_eq!(run.observed("left-gripper-effort"), Some(10.0));
//!
//! // The trace, as the host records it, and the robot's own record.
//! assert_eq!(run.calls()[0], "gripper.command(left, width 0.000 m, effort 10.00)");
//! run.assert_called("gripper.wait(left, *)");
//! assert_eq!(run.count_calls("arm.move-*"), 0);
//! assert_eq!(robot.calls_to("robot.make-safe").len(), 1);
//! # Ok(()) }
//! ```
//!
//! ## The mock robot
//!
//! A [`MockRobot`] takes the embodiment from the scene the component is
//! described with (grippers, arms, region goal poses, the start region;
//! the built-in kitchen unless [`HarnessBuilder::scene`] says otherwise)
//! and the rest from a [`RobotSetup`]:
//!
//! | part | scripted with | behaviour |
//! | --- | --- | --- |
//! | grippers | [`GripperSetup`]: width, effort, stroke, `object`, settle time, `stuck` | reach the commanded width after `settle-ms`; closing on `object` stops at its width with the commanded effort |
//! | arms | [`ArmSetup`]: positions, home, settle time, `stuck`, `disabled`, `alarms` | reach joint or pose targets after `settle-ms`; a `collision` alarm makes `wait` a force-limit error |
//! | base | [`BaseSetup`]: start region or pose, scripted `odometry`, `motion-scale`, `stalled` | integrates commanded velocities (each holds 200 ms), or replays the odometry script |
//! | cameras, policies | [`RobotSetup::cameras`], [`PolicySetup`] | small grey frames; a fixed action chunk per policy |
//! | errors | [`Fault`]: call, target, error, `after`, `times` | the call returns the error and does nothing |
//! | time | [`RobotSetup::clock_ms`], [`RobotSetup::call_latency_ms`] | a virtual clock: it moves only when the component sleeps or waits, so a 60 s navigation runs in milliseconds and budgets are exact |
//!
//! The same setup reads from TOML, as in case files:
//!
//! ```
//! # use momastage_harness::RobotSetup;
//! let setup = RobotSetup::from_toml(r#"
//!     base = { region = "pantry", stalled = true }
//!     faults = [{ call = "gripper.wait", target = "left", error = "fault", message = "motor error" }]
//! "#).expect("valid setup");
//! assert!(setup.base.stalled);
//! ```
//!
//! ## What a test can look at
//!
//! - [`Run`]: the outcome ([`Run::ok`], [`Run::failure`], [`Run::message`],
//!   [`Run::observed`]), the traced calls ([`Run::calls`], in the host's
//!   `interface.function(args)` form, matched with `*` wildcards by
//!   [`Run::called`] and [`Run::count_calls`]), the logs, and the robot
//!   time taken. Its `Display` shows all of it, and the `assert_*` helpers
//!   print it when they fail.
//! - [`MockRobot`]: every call it received with its virtual time and any
//!   error ([`MockRobot::calls`], [`MockRobot::calls_to`]), the base's true
//!   pose, whether the component left the base stopped itself
//!   ([`MockRobot::base_stopped_by_skill`]), gripper and arm state.
//! - [`Harness::nodes`]: what `describe` returned, validated.
//!
//! A [`Session`] ([`Harness::session`]) keeps one instance for several
//! calls; [`Harness::execute`] uses a fresh one each time.
//!
//! ## Case files
//!
//! Components in other languages, or tests that should not need Rust, use
//! case files and `momastage-host test <component.wasm> <cases.toml>`,
//! which run on this same machinery ([`CaseFile`], [`run_file`]). The
//! format is below.
//!
//! ## Case file format
//!
//! A case file is TOML. Each `[[case]]` sets the robot up, calls one node
//! and checks what happened:
//!
//! ```toml
//! # The scene the component is described with: a built-in name, a scene
//! # file (relative to this file), or "none". Default: the kitchen.
//! scene = "cobot-magic-kitchen"
//!
//! # Robot setup shared by every case; each case's `robot` is merged over
//! # it, table by table (a case's list replaces the shared one).
//! [robot]
//! grippers.left = { settle-ms = 300 }
//!
//! # Optional: what `describe` must return.
//! [describe]
//! plugin = "momastage-skill-arm-actions"
//! nodes = ["left-arm-open-gripper", "right-arm-close-gripper"]
//! node-count = 6
//!
//! [[case]]
//! name = "closing on a cup is blocked"
//! node = "left-arm-close-gripper"
//! args = {}                       # node arguments, name = "value"
//! budget-ms = 5000                # optional: replaces the node's budget (the host's cap, 120 s by default, still applies)
//! robot.grippers.left = { width = 0.07, object = 0.05 }
//!
//! [case.expect]
//! outcome = "blocked"             # "success" or a failure kind
//! message = "between the fingers" # a substring of the message
//! observed = { left-gripper-width = 0.05, left-gripper-effort = { value = 10.0, tolerance = 0.5 } }
//! calls = [                       # the exact trace; `*` matches any text
//!     "gripper.command(left, width 0.000 m, effort 10.00)",
//!     "gripper.wait(left, *)",
//! ]
//! calls-include = ["gripper.wait(left, *)"]  # in this order, others between
//! calls-exclude = ["arm.*"]                  # none of these
//! base-stopped = true             # the component left the base stopped itself
//! logs-include = ["info: *"]      # log lines, in order
//! max-duration-ms = 1000          # robot time the call may take
//! ```
//!
//! Failure kinds: `timeout`, `force-limit`, `grasp-missed`, `blocked`,
//! `preceding-failed`, `cancelled`, `other`, `trap` for a component
//! that trapped and `limit` for one that hit a sandbox limit (memory,
//! fuel, an oversized outcome). Calls are written as the host traces them (what
//! `momastage-host run-skill` and a failing case print), e.g.
//! `arm.move-joints(left, [0.000, …], speed 0.3)`, `base.odometry()`,
//! `clock.sleep(50 ms)`.
//!
//! The robot setup ([`RobotSetup`]); everything is optional, the rest
//! comes from the scene (grippers, arms, region goals, the start region):
//!
//! ```toml
//! clock-ms = 0               # the virtual clock at the start
//! call-latency-ms = 0        # virtual time each device call takes
//! grippers.left = { width = 0.0, effort = 0.0, max-width = 0.07, object = 0.05, settle-ms = 400, stuck = false }
//! arms.left = { positions = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], settle-ms = 1000, stuck = false, disabled = false, alarms = [] }
//! base = { region = "pantry", x = 2.5, y = 2.3, theta = 0.0, motion-scale = 1.0, stalled = false, odometry = [{ x = 2.5, y = 2.3 }] }
//! goals.pantry = { x = 2.5, y = 2.3, theta = 0.0 }
//! cameras = ["head"]
//! policies.pick-cup = { period-ms = 50, actions = [[0.1, 0.2]] }
//! faults = [
//!     # call: interface.function; target: the arm, gripper, camera,
//!     # policy or region; error: a capability-error case; after: let
//!     # this many through first; times: fail at most this many.
//!     { call = "gripper.wait", target = "left", error = "fault", message = "motor error", after = 0, times = 1 },
//! ]
//! ```
//!
//! The runner prints a line per case, an expected-versus-actual diff
//! under each failing one, and a closing `N passed, N failed` line; its
//! exit code is non-zero when any case failed:
//!
//! ```text
//! testing plugins/arm-actions.wasm (momastage-skill-arm-actions 0.1.0, 6 nodes) with cases.toml, scene cobot-magic-kitchen
//!   ok      describe
//!   FAILED  closing on a cup is blocked (left-arm-close-gripper, 400 ms)
//!       outcome:
//!         - expected: failure blocked
//!         + actual:   success: "left gripper closed"
//!       …
//! 1 passed, 1 failed
//! ```

mod cases;
mod harness;
mod mock;

pub use cases::{
    Case, CaseFile, CaseResult, DescribeExpect, Expect, ExpectedOutcome, ExpectedValue, Mismatch,
    RunOptions, Summary, check, check_describe, run_case, run_file,
};
pub use harness::{Harness, HarnessBuilder, Run, Session, Step, collapse, matches};
pub use mock::{
    ArmSetup, BaseCommand, BaseSetup, Call, DEFAULT_JOINTS, DEFAULT_STROKE, ErrorKind, Fault,
    GripperSetup, MAX_CALLS, MockRobot, PolicySetup, Pose, RobotSetup, VELOCITY_HOLD, error_text,
};
pub use momastage_runtime::skills::{FailureKind, StepOutcome};
pub use momastage_scene::Scene;
pub use momastage_ssg::SkillNode;
