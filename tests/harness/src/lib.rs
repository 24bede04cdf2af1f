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
//! format is documented in `momastage_host::testkit`.

pub use momastage_host::scene::Scene;
pub use momastage_host::skills::{FailureKind, StepOutcome};
pub use momastage_host::testkit::{
    ArmSetup, BaseCommand, BaseSetup, Call, Case, CaseFile, CaseResult, DescribeExpect, ErrorKind,
    Expect, ExpectedOutcome, ExpectedValue, Fault, GripperSetup, Harness, HarnessBuilder, Mismatch,
    MockRobot, PolicySetup, Pose, RobotSetup, Run, RunOptions, Session, Step, Summary, check,
    collapse, matches, run_case, run_file,
};
pub use momastage_ssg::SkillNode;
