//! Unit tests for skill components, in any language, without a robot.
//!
//! A [`MockRobot`] implements the host's [`Robot`](crate::caps::Robot)
//! trait: scripted grippers, arms, base odometry, cameras, policies and
//! errors to return from given calls, on a virtual clock, recording every
//! call. A [`Harness`] loads one built component through the host's own
//! loader (world and import checks, `describe`, metadata validation) and
//! executes its nodes through the host's own linker and capability
//! implementations (time budgets, the call trace, making the robot safe
//! afterwards) over that robot. What a component does in a test is what
//! it would do in the host.
//!
//! Rust tests use the `momastage-harness` crate, a façade over this
//! module. Any language can use case files and the runner:
//! `momastage-host test <component.wasm> <cases.toml>`.
//!
//! # From Rust
//!
//! ```no_run
//! use momastage_host::testkit::{GripperSetup, Harness, RobotSetup, Step};
//! use momastage_host::skills::FailureKind;
//!
//! # fn main() -> anyhow::Result<()> {
//! let h = Harness::load("plugins/arm-actions.wasm")?;
//! let mut setup = RobotSetup::default();
//! setup.grippers.insert("left".into(), GripperSetup { object: Some(0.05), ..Default::default() });
//! let robot = h.robot(&setup);
//! let run = h.execute(&robot, Step::new("left-arm-close-gripper"))?;
//! run.assert_failure(FailureKind::Blocked);
//! assert_eq!(run.observed("left-gripper-width"), Some(0.05));
//! assert_eq!(robot.calls_to("gripper.command").len(), 1);
//! # Ok(()) }
//! ```
//!
//! # Case files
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
//! budget-ms = 5000                # optional: replaces the node's budget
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
