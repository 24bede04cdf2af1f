//! Case files: language-neutral unit tests for a component, in TOML. The
//! format is documented on the [`testkit`](super) module.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::harness::{Harness, Run, Step, collapse, matches};
use crate::mock::{BaseCommand, MockRobot, RobotSetup};
use momastage_runtime::skills::FailureKind;
use momastage_scene::{DEFAULT_SCENE, Scene};

/// What a case expects of the outcome: `success`, or a failure kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExpectedOutcome {
    Success,
    Timeout,
    ForceLimit,
    GraspMissed,
    Blocked,
    PrecedingFailed,
    Cancelled,
    Other,
    Trap,
    Limit,
}

impl ExpectedOutcome {
    fn as_failure(self) -> Option<FailureKind> {
        Some(match self {
            ExpectedOutcome::Success => return None,
            ExpectedOutcome::Timeout => FailureKind::Timeout,
            ExpectedOutcome::ForceLimit => FailureKind::ForceLimit,
            ExpectedOutcome::GraspMissed => FailureKind::GraspMissed,
            ExpectedOutcome::Blocked => FailureKind::Blocked,
            ExpectedOutcome::PrecedingFailed => FailureKind::PrecedingFailed,
            ExpectedOutcome::Cancelled => FailureKind::Cancelled,
            ExpectedOutcome::Other => FailureKind::Other,
            ExpectedOutcome::Trap => FailureKind::Trap,
            ExpectedOutcome::Limit => FailureKind::Limit,
        })
    }
}

fn outcome_text(kind: Option<FailureKind>) -> String {
    match kind {
        None => "success".to_owned(),
        Some(k) => format!("failure {}", k.as_str()),
    }
}

/// An expected measurement: a number (compared within 1e-9), or a value
/// with a tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum ExpectedValue {
    Exact(f64),
    Within { value: f64, tolerance: f64 },
}

impl ExpectedValue {
    fn value_and_tolerance(self) -> (f64, f64) {
        match self {
            ExpectedValue::Exact(v) => (v, 1e-9),
            ExpectedValue::Within { value, tolerance } => (value, tolerance),
        }
    }
}

/// What a case checks. Only `outcome` is required.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Expect {
    pub outcome: ExpectedOutcome,
    /// A substring of the outcome's message.
    #[serde(default)]
    pub message: Option<String>,
    /// Measurements the outcome must report.
    #[serde(default)]
    pub observed: BTreeMap<String, ExpectedValue>,
    /// The traced calls, exactly and in order (`*` matches any text).
    #[serde(default)]
    pub calls: Option<Vec<String>>,
    /// Calls that must appear in this order, others between them allowed.
    #[serde(default)]
    pub calls_include: Vec<String>,
    /// Calls that must not appear.
    #[serde(default)]
    pub calls_exclude: Vec<String>,
    /// Whether the component itself left the base stopped (its last base
    /// command was `stop` or zero velocity; the host's own stop after the
    /// call does not count).
    #[serde(default)]
    pub base_stopped: Option<bool>,
    /// Log lines (`level: message`) that must appear, in this order.
    #[serde(default)]
    pub logs_include: Vec<String>,
    /// The most robot (virtual) time the call may take, ms.
    #[serde(default)]
    pub max_duration_ms: Option<u64>,
}

/// One case: a node call against a scripted robot, and what to expect.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub name: String,
    pub step: Step,
    pub robot: RobotSetup,
    pub expect: Expect,
}

/// What `describe` must return.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct DescribeExpect {
    /// The plugin name.
    #[serde(default)]
    pub plugin: Option<String>,
    /// Node ids that must be among those described.
    #[serde(default)]
    pub nodes: Vec<String>,
    /// How many nodes exactly.
    #[serde(default)]
    pub node_count: Option<usize>,
}

/// A parsed case file.
#[derive(Debug, Clone)]
pub struct CaseFile {
    pub path: PathBuf,
    /// The scene the component is described with; `None` for no scene.
    pub scene: Option<Scene>,
    pub describe: Option<DescribeExpect>,
    pub cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    scene: Option<String>,
    #[serde(default)]
    robot: Option<toml::Table>,
    #[serde(default)]
    describe: Option<DescribeExpect>,
    #[serde(default, rename = "case")]
    cases: Vec<RawCase>,
}

#[derive(Debug, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
struct RawCase {
    name: String,
    node: String,
    #[serde(default)]
    args: BTreeMap<String, String>,
    #[serde(default)]
    budget_ms: Option<u32>,
    #[serde(default)]
    robot: Option<toml::Table>,
    expect: Expect,
}

/// Merge `over` into `base`: tables key by key, anything else replaced.
fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl CaseFile {
    /// Read and parse a case file.
    ///
    /// # Errors
    /// When it cannot be read, is not valid TOML in the format, names a
    /// scene that does not load, or has no cases and no `[describe]`.
    pub fn load(path: &Path) -> Result<CaseFile> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the case file {}", path.display()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        CaseFile::parse(&text, base)
            .with_context(|| format!("case file {}", path.display()))
            .map(|mut f| {
                f.path = path.to_owned();
                f
            })
    }

    /// Parse case-file text; a scene file is looked up relative to `base`.
    ///
    /// # Errors
    /// As [`CaseFile::load`].
    pub fn parse(text: &str, base: &Path) -> Result<CaseFile> {
        let raw: RawFile = toml::from_str(text)?;
        let scene = match raw.scene.as_deref() {
            None => Some(Scene::load(DEFAULT_SCENE)?),
            Some("none") => None,
            Some(s) => {
                let local = base.join(s);
                let name = if local.is_file() {
                    local.to_string_lossy().into_owned()
                } else {
                    s.to_owned()
                };
                Some(Scene::load(&name)?)
            }
        };
        let defaults = raw.robot.unwrap_or_default();
        let mut cases = Vec::with_capacity(raw.cases.len());
        for c in raw.cases {
            let mut table = defaults.clone();
            if let Some(r) = &c.robot {
                merge(&mut table, r);
            }
            let robot: RobotSetup = toml::Value::Table(table)
                .try_into()
                .with_context(|| format!("case {:?}: robot", c.name))?;
            let mut step = Step::new(c.node);
            step.args = c.args.into_iter().collect();
            step.budget_ms = c.budget_ms;
            cases.push(Case {
                name: c.name,
                step,
                robot,
                expect: c.expect,
            });
        }
        if cases.is_empty() && raw.describe.is_none() {
            bail!("no [[case]] and no [describe]: nothing to check");
        }
        Ok(CaseFile {
            path: PathBuf::new(),
            scene,
            describe: raw.describe,
            cases,
        })
    }
}

/// One difference between what a case expected and what happened.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    /// What was checked: `outcome`, `message`, `calls`, …
    pub what: String,
    /// Lines of the diff: `- ` expected, `+ ` actual, `  ` context.
    pub lines: Vec<String>,
}

impl Mismatch {
    fn new(what: impl Into<String>, expected: String, actual: String) -> Mismatch {
        Mismatch {
            what: what.into(),
            lines: vec![
                format!("- expected: {expected}"),
                format!("+ actual:   {actual}"),
            ],
        }
    }
}

/// The first line of a message, at most 200 characters: a trap's message
/// carries a whole backtrace, shown once under "what happened".
fn short(message: &str) -> String {
    let line = message.lines().next().unwrap_or_default();
    let mut cut = line.len().min(200);
    while !line.is_char_boundary(cut) {
        cut -= 1;
    }
    if cut < message.len() {
        format!("{}…", &line[..cut])
    } else {
        line.to_owned()
    }
}

/// Check `run` (and the robot it ran on) against `expect`.
#[must_use]
pub fn check(expect: &Expect, run: &Run, robot: &MockRobot) -> Vec<Mismatch> {
    let mut out = Vec::new();
    out.extend(outcome_mismatch(expect.outcome, run));
    if let Some(m) = &expect.message {
        out.extend(message_mismatch(m, run));
    }
    for (name, want) in &expect.observed {
        out.extend(observed_mismatch(name, *want, run));
    }
    if let Some(want) = &expect.calls {
        let diff = diff_calls(want, run.calls());
        if let Some(lines) = diff {
            out.push(Mismatch {
                what: "calls (exact, in order)".into(),
                lines,
            });
        }
    }
    out.extend(include_in_order(
        "calls-include",
        &expect.calls_include,
        run.calls(),
    ));
    for pattern in &expect.calls_exclude {
        out.extend(excluded_call_mismatch(pattern, run.calls()));
    }
    if let Some(want) = expect.base_stopped {
        out.extend(base_stopped_mismatch(want, robot));
    }
    out.extend(include_in_order(
        "logs-include",
        &expect.logs_include,
        run.logs(),
    ));
    if let Some(max) = expect.max_duration_ms
        && run.duration_ms() > max
    {
        out.push(Mismatch::new(
            "max-duration-ms",
            format!("at most {max} ms"),
            format!("{} ms", run.duration_ms()),
        ));
    }
    out
}

fn outcome_mismatch(want: ExpectedOutcome, run: &Run) -> Option<Mismatch> {
    let want = want.as_failure();
    (run.failure() != want).then(|| {
        Mismatch::new(
            "outcome",
            outcome_text(want),
            format!(
                "{}: {:?}",
                outcome_text(run.failure()),
                short(run.message())
            ),
        )
    })
}

/// The outcome's message contains `want`.
fn message_mismatch(want: &str, run: &Run) -> Option<Mismatch> {
    (!run.message().contains(want)).then(|| Mismatch {
        what: "message".into(),
        lines: vec![
            format!("- expected to contain: {want:?}"),
            format!("+ actual:              {:?}", short(run.message())),
        ],
    })
}

fn observed_mismatch(name: &str, want: ExpectedValue, run: &Run) -> Option<Mismatch> {
    let (value, tol) = want.value_and_tolerance();
    let shown = if tol > 1e-9 {
        format!("{value} ± {tol}")
    } else {
        format!("{value}")
    };
    match run.observed(name) {
        Some(v) if (v - value).abs() <= tol => None,
        Some(v) => Some(Mismatch::new(
            format!("observed {name}"),
            shown,
            format!("{v}"),
        )),
        None => {
            let reported: Vec<&str> = run
                .outcome
                .observed
                .iter()
                .map(|(n, _, _)| n.as_str())
                .collect();
            Some(Mismatch::new(
                format!("observed {name}"),
                shown,
                format!(
                    "not reported (reported: {})",
                    if reported.is_empty() {
                        "nothing".to_owned()
                    } else {
                        reported.join(", ")
                    }
                ),
            ))
        }
    }
}

fn excluded_call_mismatch(pattern: &str, calls: &[String]) -> Option<Mismatch> {
    let hits: Vec<String> = calls
        .iter()
        .filter(|c| matches(pattern, c))
        .cloned()
        .collect();
    hits.first().map(|first| {
        Mismatch::new(
            "calls-exclude",
            format!("no call matching {pattern:?}"),
            format!("{first:?} (called {} times)", hits.len()),
        )
    })
}

/// Whether the component left the base stopped is `want`.
fn base_stopped_mismatch(want: bool, robot: &MockRobot) -> Option<Mismatch> {
    let got = robot.base_stopped_by_skill();
    if got == want {
        return None;
    }
    let last = match robot.last_base_command() {
        None => "the component never commanded the base".to_owned(),
        Some(BaseCommand::Stop) => "its last base command was base.stop()".to_owned(),
        Some(BaseCommand::Velocity(v, w)) => {
            format!("its last base command was base.set-velocity({v:.2} m/s, {w:.2} rad/s)")
        }
    };
    Some(Mismatch::new(
        "base-stopped",
        format!("{want}"),
        format!("{got}: {last}"),
    ))
}

/// The most lines of calls a mismatch shows.
const MAX_SHOWN: usize = 60;

fn shown_calls(calls: &[String]) -> Vec<String> {
    let collapsed = collapse(calls);
    let mut lines: Vec<String> = collapsed
        .iter()
        .take(MAX_SHOWN)
        .map(|c| format!("    {c}"))
        .collect();
    if collapsed.len() > MAX_SHOWN {
        lines.push(format!("    … and {} more", collapsed.len() - MAX_SHOWN));
    }
    if lines.is_empty() {
        lines.push("    (none)".to_owned());
    }
    lines
}

fn include_in_order(what: &str, want: &[String], actual: &[String]) -> Option<Mismatch> {
    let mut rest = actual;
    let mut last: Option<&String> = None;
    for pattern in want {
        match rest.iter().position(|c| matches(pattern, c)) {
            Some(i) => {
                last = Some(&rest[i]);
                rest = &rest[i + 1..];
            }
            None => {
                let after = match last {
                    Some(l) => format!(" after {l:?}"),
                    None => String::new(),
                };
                let mut lines = vec![
                    format!("- expected, in order: {pattern:?}{after}"),
                    format!(
                        "+ actual:   no such {}; the {} were:",
                        if what.starts_with("logs") {
                            "line"
                        } else {
                            "call"
                        },
                        if what.starts_with("logs") {
                            "log lines"
                        } else {
                            "calls"
                        },
                    ),
                ];
                lines.extend(shown_calls(actual));
                return Some(Mismatch {
                    what: what.to_owned(),
                    lines,
                });
            }
        }
    }
    None
}

/// A line diff of expected call patterns against the actual calls, or
/// `None` when they match. Unchanged runs are collapsed.
fn diff_calls(want: &[String], actual: &[String]) -> Option<Vec<String>> {
    if want.len() == actual.len() && want.iter().zip(actual).all(|(p, c)| matches(p, c)) {
        return None;
    }
    let (n, m) = (want.len(), actual.len());
    let mut raw: Vec<(char, String)> = Vec::new();
    if n.saturating_mul(m) > 4_000_000 {
        raw.extend(want.iter().map(|w| ('-', w.clone())));
        raw.extend(actual.iter().map(|a| ('+', a.clone())));
    } else {
        // Longest common subsequence, where a pattern matching a call counts
        // as equal.
        let mut lcs = vec![vec![0u32; m + 1]; n + 1];
        for i in (0..n).rev() {
            for j in (0..m).rev() {
                lcs[i][j] = if matches(&want[i], &actual[j]) {
                    lcs[i + 1][j + 1] + 1
                } else {
                    lcs[i + 1][j].max(lcs[i][j + 1])
                };
            }
        }
        let (mut i, mut j) = (0, 0);
        while i < n || j < m {
            if i < n && j < m && matches(&want[i], &actual[j]) {
                raw.push((' ', actual[j].clone()));
                i += 1;
                j += 1;
            } else if i < n && (j == m || lcs[i + 1][j] >= lcs[i][j + 1]) {
                // Expected lines first, as a diff reads.
                raw.push(('-', want[i].clone()));
                i += 1;
            } else {
                raw.push(('+', actual[j].clone()));
                j += 1;
            }
        }
    }
    let mut lines: Vec<String> = Vec::new();
    let mut k = 0;
    while k < raw.len() {
        let mut end = k + 1;
        while end < raw.len() && raw[end] == raw[k] {
            end += 1;
        }
        let (sign, text) = &raw[k];
        let count = end - k;
        let times = if count > 1 {
            format!(" ×{count}")
        } else {
            String::new()
        };
        lines.push(format!("{sign} {text}{times}"));
        k = end;
    }
    if lines.len() > MAX_SHOWN {
        let more = lines.len() - MAX_SHOWN;
        lines.truncate(MAX_SHOWN);
        lines.push(format!("  … and {more} more lines"));
    }
    lines.insert(0, "(- expected, + actual)".to_owned());
    Some(lines)
}

/// How one case went.
#[derive(Debug, Clone)]
pub struct CaseResult {
    pub name: String,
    pub node: String,
    /// `None` when the case could not run (e.g. no such node).
    pub run: Option<Run>,
    pub mismatches: Vec<Mismatch>,
}

impl CaseResult {
    /// Whether everything expected happened.
    #[must_use]
    pub fn passed(&self) -> bool {
        self.mismatches.is_empty()
    }
}

/// Run one case on a fresh instance and robot.
#[must_use]
pub fn run_case(harness: &Harness, case: &Case) -> CaseResult {
    let robot = harness.robot(&case.robot);
    match harness.execute(&robot, case.step.clone()) {
        Ok(run) => CaseResult {
            name: case.name.clone(),
            node: case.step.node.clone(),
            mismatches: check(&case.expect, &run, &robot),
            run: Some(run),
        },
        Err(e) => CaseResult {
            name: case.name.clone(),
            node: case.step.node.clone(),
            run: None,
            mismatches: vec![Mismatch {
                what: "run".into(),
                lines: vec![format!("! {e:#}")],
            }],
        },
    }
}

/// Check the `[describe]` expectations.
#[must_use]
pub fn check_describe(harness: &Harness, want: &DescribeExpect) -> Vec<Mismatch> {
    let mut out = Vec::new();
    if let Some(p) = &want.plugin
        && p != &harness.plugin().name
    {
        out.push(Mismatch::new(
            "plugin",
            format!("{p:?}"),
            format!("{:?}", harness.plugin().name),
        ));
    }
    let ids = harness.node_ids();
    let missing: Vec<&String> = want
        .nodes
        .iter()
        .filter(|n| !ids.contains(&n.as_str()))
        .collect();
    if !missing.is_empty() {
        let mut lines: Vec<String> = missing
            .iter()
            .map(|n| format!("- expected node: {n}"))
            .collect();
        lines.push(format!("+ described:     {}", ids.join(", ")));
        out.push(Mismatch {
            what: "nodes".into(),
            lines,
        });
    }
    if let Some(n) = want.node_count
        && n != ids.len()
    {
        out.push(Mismatch::new(
            "node-count",
            n.to_string(),
            ids.len().to_string(),
        ));
    }
    out
}

/// The tally of a case file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    pub passed: usize,
    pub failed: usize,
}

/// Options for [`run_file`].
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Where compiled components are cached; `None` compiles every time.
    pub cache_dir: Option<PathBuf>,
    /// Show the calls and logs of passing cases too.
    pub verbose: bool,
}

fn print_mismatches(out: &mut dyn Write, mismatches: &[Mismatch]) -> std::io::Result<()> {
    for m in mismatches {
        writeln!(out, "      {}:", m.what)?;
        for l in &m.lines {
            writeln!(out, "        {l}")?;
        }
    }
    Ok(())
}

/// Load `component` with the scene of `file`, run every case, and print
/// one line per case (with a diff under each failing one) and a closing
/// `N passed, N failed` line to `out`.
///
/// # Errors
/// When the component does not load or `out` cannot be written; failing
/// cases are counted in the [`Summary`], not errors.
pub fn run_file(
    component: &Path,
    file: &CaseFile,
    options: &RunOptions,
    out: &mut dyn Write,
) -> Result<Summary> {
    let mut builder = Harness::builder(component);
    builder = match &file.scene {
        Some(s) => builder.scene(s.clone()),
        None => builder.no_scene(),
    };
    builder = match &options.cache_dir {
        Some(d) => builder.cache_dir(d.clone()),
        None => builder.no_cache(),
    };
    let harness = builder.load()?;
    writeln!(
        out,
        "testing {} ({} {}, {} nodes) with {}, scene {}",
        component.display(),
        harness.plugin().name,
        harness.plugin().version,
        harness.nodes().len(),
        file.path.display(),
        file.scene.as_ref().map_or("none", |s| s.name.as_str()),
    )?;
    let mut summary = Summary::default();
    if let Some(d) = &file.describe {
        let mismatches = check_describe(&harness, d);
        if mismatches.is_empty() {
            summary.passed += 1;
            writeln!(out, "  ok      describe")?;
        } else {
            summary.failed += 1;
            writeln!(out, "  FAILED  describe")?;
            print_mismatches(out, &mismatches)?;
        }
    }
    for case in &file.cases {
        let r = run_case(&harness, case);
        let took = r
            .run
            .as_ref()
            .map(|run| format!(", {} ms", run.duration_ms()))
            .unwrap_or_default();
        if r.passed() {
            summary.passed += 1;
            writeln!(out, "  ok      {} ({}{took})", r.name, r.node)?;
            if options.verbose
                && let Some(run) = &r.run
            {
                for line in run.to_string().lines() {
                    writeln!(out, "          {line}")?;
                }
            }
        } else {
            summary.failed += 1;
            writeln!(out, "  FAILED  {} ({}{took})", r.name, r.node)?;
            print_mismatches(out, &r.mismatches)?;
            if let Some(run) = &r.run {
                writeln!(out, "      what happened:")?;
                for line in run.to_string().lines() {
                    writeln!(out, "        {line}")?;
                }
            }
        }
    }
    writeln!(out, "{} passed, {} failed", summary.passed, summary.failed)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_tables_merge_under_each_case() {
        let file = CaseFile::parse(
            r#"
            [robot]
            grippers.left = { object = 0.05, settle-ms = 100 }
            base = { region = "pantry" }

            [[case]]
            name = "a"
            node = "left-arm-close-gripper"
            robot.grippers.left = { settle-ms = 200 }
            expect = { outcome = "blocked", calls-include = ["gripper.command(left, *)"] }
            "#,
            Path::new("."),
        )
        .expect("parses");
        let c = &file.cases[0];
        let g = &c.robot.grippers["left"];
        assert_eq!((g.object, g.settle_ms), (Some(0.05), Some(200)));
        assert_eq!(c.robot.base.region.as_deref(), Some("pantry"));
        assert_eq!(c.expect.outcome, ExpectedOutcome::Blocked);
        assert_eq!(
            file.scene.as_ref().map(|s| s.name.as_str()),
            Some("cobot-magic-kitchen")
        );
    }

    #[test]
    fn unknown_fields_are_errors() {
        let err = CaseFile::parse(
            "[[case]]\nname = \"a\"\nnode = \"n\"\nexpect = { outcome = \"success\", mesage = \"x\" }\n",
            Path::new("."),
        )
        .expect_err("typo");
        assert!(format!("{err:#}").contains("mesage"), "{err:#}");
    }

    #[test]
    fn call_diff_shows_expected_and_actual() {
        let want = vec![
            "gripper.state(left)".to_owned(),
            "gripper.wait(left, 5000 ms)".to_owned(),
        ];
        let actual = vec![
            "gripper.state(left)".to_owned(),
            "gripper.command(left, width 0.070 m, effort 0.00)".to_owned(),
            "gripper.wait(left, 4000 ms)".to_owned(),
        ];
        let lines = diff_calls(&want, &actual).expect("differs");
        assert_eq!(
            lines,
            [
                "(- expected, + actual)",
                "  gripper.state(left)",
                "- gripper.wait(left, 5000 ms)",
                "+ gripper.command(left, width 0.070 m, effort 0.00)",
                "+ gripper.wait(left, 4000 ms)",
            ]
        );
        assert!(diff_calls(&["gripper.*".to_owned()], &actual[..1]).is_none());
    }

    #[test]
    fn include_reports_the_first_missing_call() {
        let actual: Vec<String> = ["a()", "b()", "b()"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect();
        assert!(
            include_in_order("calls-include", &["a()".into(), "b()".into()], &actual).is_none()
        );
        let m = include_in_order("calls-include", &["b()".into(), "a()".into()], &actual)
            .expect("missing");
        assert_eq!(m.lines[0], "- expected, in order: \"a()\" after \"b()\"");
        assert_eq!(m.lines[2..], ["    a()", "    b() ×2"]);
    }
}
