//! What a run reports: its events, each recorded before the executor acts
//! on it, how it ended, and its summary.
//!
//! These are the run log's and the live views' vocabulary, so they sit
//! below both the executor that produces them and the run log that stores
//! them.

use momastage_runtime::skills::{FailureKind, StepOutcome};
use momastage_ssg as ssg;
use serde::Serialize;

/// Where run events go (the run database, a live view), each written
/// before the executor acts on it.
pub trait EventSink {
    /// Take `event`.
    ///
    /// # Errors
    /// The event could not be recorded: the run must not act on it, and
    /// ends [`RunEnd::LogFailed`] with the robot stopped.
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded>;
}

/// A record the run log could not write. The host does not act on what it
/// could not record: the run ends `log-failed`, the robot stopped.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, thiserror::Error)]
#[error("the run log could not be written: {0}")]
pub struct Unrecorded(pub String);

/// Something that happened during a run.
#[allow(
    clippy::large_enum_variant,
    reason = "events are built once and written at once; boxing buys nothing"
)]
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "event")]
pub enum Event {
    StepStarted {
        /// Steps executed so far, this one included (unique in a run).
        index: usize,
        /// This step's place in the current plan, 1-based.
        position: usize,
        total: usize,
        node: String,
        args: Vec<(String, String)>,
        plugin: Option<String>,
    },
    StepFinished {
        index: usize,
        node: String,
        outcome: StepOutcome,
        observed: ssg::RobotState,
        expected: ssg::RobotState,
        mismatches: Vec<String>,
    },
    SemanticCheck {
        index: usize,
        node: String,
        holds: bool,
        explanation: String,
    },
    /// A semantic check that could not be answered (the adapter failed or
    /// erred): the step stands on proprioception alone.
    Unconfirmed {
        index: usize,
        node: String,
        reason: String,
    },
    Deviation {
        index: usize,
        node: String,
        failure: Option<FailureKind>,
        mismatches: Vec<String>,
    },
    Retry {
        index: usize,
        reason: String,
    },
    Replanned {
        index: usize,
        prefix: Vec<String>,
        plan: Vec<String>,
    },
    /// A reloaded plugin set was swapped in before step `index + 1`.
    Reloaded {
        index: usize,
        files: Vec<String>,
        removed: Vec<String>,
        added_nodes: Vec<String>,
        removed_nodes: Vec<String>,
        /// From the first file event to the swap, milliseconds.
        latency_ms: Option<f64>,
    },
    /// A new version of the adapter the run plans with was swapped in
    /// before step `index + 1`: the next plan or repair request goes to it.
    AdapterReloaded {
        index: usize,
        file: String,
        plugin: String,
        version: String,
        /// From the first file event to the swap, milliseconds.
        latency_ms: Option<f64>,
    },
    /// A changed plugin was refused; the old version keeps serving.
    ReloadRejected {
        index: usize,
        files: Vec<String>,
        reason: String,
    },
    /// The robot's proprioception, sampled at the run's start, at each
    /// step's start and finish, and at the run's end.
    Telemetry(crate::telemetry::Telemetry),
    /// One camera's image, at the run's start and after each step (when
    /// the run records frames).
    Frame(crate::telemetry::Frame),
    Finished {
        end: RunEnd,
    },
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "end", content = "reason")]
pub enum RunEnd {
    /// Every goal holds.
    Succeeded,
    /// A force limit was exceeded: the episode ends, nothing is replanned.
    ForceLimit(String),
    /// Recovery could not restore an executable state.
    Unrecoverable(String),
    /// More deviations than the recovery budget allows.
    GaveUp(String),
    /// Cancelled or e-stopped.
    Cancelled,
    /// A step failed or no longer fitted the state, and the run does not
    /// recover (the open-loop baselines).
    Failed(String),
    /// The run log could not be written: the run stopped before acting on
    /// what it could not record.
    LogFailed(String),
}

impl RunEnd {
    /// The status word: `succeeded`, `force-limit`, `unrecoverable`,
    /// `gave-up`, `cancelled`, `failed` or `log-failed`.
    #[must_use]
    pub fn status(&self) -> &'static str {
        match self {
            RunEnd::Succeeded => "succeeded",
            RunEnd::ForceLimit(_) => "force-limit",
            RunEnd::Unrecoverable(_) => "unrecoverable",
            RunEnd::GaveUp(_) => "gave-up",
            RunEnd::Cancelled => "cancelled",
            RunEnd::Failed(_) => "failed",
            RunEnd::LogFailed(_) => "log-failed",
        }
    }
}

/// Why a failed run ended, in the paper's taxonomy of terminal failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum TerminalCause {
    /// Force limit exceeded: a collision or an overload, terminal at once.
    #[serde(rename = "FLE")]
    Fle,
    /// Time limit exceeded: a skill did not reach its outcome within its
    /// budget — it timed out, or ended without the outcome (a missed grasp,
    /// a blocked path, a scene that does not show the result) and the run
    /// could not recover.
    #[serde(rename = "TLE")]
    Tle,
    /// Precondition-triggered failure: a step was blocked because an
    /// earlier failure left its precondition unmet.
    #[serde(rename = "PTF")]
    Ptf,
}

impl TerminalCause {
    /// `FLE`, `TLE` or `PTF`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            TerminalCause::Fle => "FLE",
            TerminalCause::Tle => "TLE",
            TerminalCause::Ptf => "PTF",
        }
    }
}

/// The summary of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    pub end: RunEnd,
    /// Steps executed, including failed ones.
    pub executed: Vec<String>,
    /// Steps completed successfully, in order.
    pub completed: Vec<String>,
    pub deviations: usize,
    pub replans: usize,
    pub semantic_checks: usize,
    /// Semantic checks that could not be answered.
    pub unconfirmed: usize,
    /// Why the run failed; `None` when it succeeded, was cancelled, or
    /// ended for a reason outside the taxonomy (no plan, a plugin that is
    /// no longer served).
    pub terminal: Option<TerminalCause>,
    pub final_state: ssg::RobotState,
    /// What making the robot safe at the end of the run did to each device
    /// (empty until the session has made it safe).
    pub safe_stop: momastage_runtime::caps::SafeStop,
    /// The first request a replayed cassette could not answer: the run
    /// did not go as recorded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cassette_mismatch: Option<String>,
    /// The model calls of the execution (replans, scene checks), in order;
    /// the run log has them already (not repeated in the summary).
    #[serde(skip)]
    pub attempts: Vec<Attempt>,
}

/// One call to the model — a plan, repair, replan or scene check — or
/// one symbolic bridge of `momastage-bridge`, as the run log records it.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Attempt {
    /// `plan`, `decompose`, `plan fragment`, `replan`, `check`, or `bridge`
    /// (no model call).
    pub purpose: String,
    /// The prompt profile the request was built with (none for a bridge).
    pub profile: Option<crate::prompt::PromptProfile>,
    /// The adapter is an oracle (it read the full SSG): its plans say
    /// nothing about a model's planning.
    pub oracle: bool,
    pub prompt: String,
    pub reply: String,
    pub prompt_tokens: Option<u32>,
    pub completion_tokens: Option<u32>,
    pub reasoning_tokens: Option<u32>,
    pub latency_ms: f64,
    /// `accepted`, or the verification error / adapter error.
    pub verdict: String,
    /// What the adapter logged during the call, `level: message`.
    pub logs: Vec<String>,
    /// Its HTTP exchanges, one line each (method, URL, outcome).
    pub http: Vec<String>,
}

#[cfg(test)]
mod telemetry_tests {
    use super::Event;
    use crate::telemetry::*;
    use serde_json::json;

    #[test]
    fn events_carry_their_kind_and_a_frame_its_bytes_in_base64() {
        let frame = Event::Frame(Frame {
            index: 2,
            camera: "head".to_owned(),
            encoding: FrameEncoding::Png,
            width: 4,
            height: 3,
            data: vec![1, 2, 3],
        });
        assert_eq!(
            serde_json::to_value(&frame).expect("JSON"),
            json!({"event": "frame", "index": 2, "camera": "head", "encoding": "png",
                   "width": 4, "height": 3, "data": "AQID"})
        );
        let sample = Event::Telemetry(Telemetry {
            index: 0,
            point: SamplePoint::RunStarted,
            arms: vec![ArmSample {
                arm: "left".to_owned(),
                reading: Reading::Ok(Joints {
                    positions: vec![0.5],
                    velocities: Vec::new(),
                    efforts: Vec::new(),
                    age_ms: Some(4.0),
                }),
            }],
            grippers: vec![GripperSample {
                gripper: "left".to_owned(),
                reading: Reading::Failed {
                    error: "unavailable: silent".to_owned(),
                },
            }],
            base: Reading::Failed {
                error: "timeout".to_owned(),
            },
        });
        let value = serde_json::to_value(&sample).expect("JSON");
        assert_eq!(
            value,
            json!({"event": "telemetry", "index": 0, "point": "run-started",
                   "arms": [{"arm": "left", "reading":
                       {"status": "ok", "positions": [0.5], "age_ms": 4.0}}],
                   "grippers": [{"gripper": "left", "reading":
                       {"status": "failed", "error": "unavailable: silent"}}],
                   "base": {"status": "failed", "error": "timeout"}})
        );
        let Event::Telemetry(t) = sample else {
            unreachable!()
        };
        assert_eq!(
            serde_json::from_value::<Telemetry>(value).expect("reads back"),
            t
        );
    }
}
