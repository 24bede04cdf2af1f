//! `momastage-host show <run>`: one recorded run — what reproduces it, its
//! attempts, and a timeline of what happened — or, with `--format json`,
//! the raw record for machines.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use momastage_core::db::{EventRow, RunDb, RunRow};
use momastage_core::monitor::state_text;
use momastage_ssg as ssg;
use serde_json::Value;

use super::task::print_attempts;

#[derive(Debug, Args)]
pub struct ShowArgs {
    /// The run id.
    pub run: i64,
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// `text`: a timeline to read; `json`: the run, its attempts, raw
    /// events, snapshots and summary.
    #[arg(long, value_enum, default_value_t = Format::Text)]
    pub format: Format,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Text,
    Json,
}

/// `show <run>`.
pub fn run(a: &ShowArgs) -> Result<ExitCode> {
    let db = RunDb::open(&a.db.clone().unwrap_or_else(RunDb::default_path))?;
    let Some((row, _, attempts)) = db.show(a.run)? else {
        bail!("no run {} in {}", a.run, db.path().display());
    };
    let events = db.events(a.run)?;
    let summary = db.summary(a.run)?;
    match a.format {
        Format::Json => {
            let events: Vec<Value> = events
                .iter()
                .map(|e| {
                    Ok(serde_json::json!({
                        "seq": e.seq,
                        "at": e.at,
                        "robot_ms": e.robot_ms,
                        "event": serde_json::from_str::<Value>(&e.body)
                            .with_context(|| format!("event {} of run {}", e.seq, a.run))?,
                    }))
                })
                .collect::<Result<_>>()?;
            let snapshots: Vec<Value> = db
                .snapshots(a.run)?
                .into_iter()
                .map(|(label, state)| {
                    let state: Value = serde_json::from_str(&state).unwrap_or(Value::Null);
                    serde_json::json!({ "label": label, "state": state })
                })
                .collect();
            let out = serde_json::json!({
                "run": row,
                "attempts": attempts,
                "events": events,
                "snapshots": snapshots,
                "summary": summary,
            });
            println!("{}", serde_json::to_string_pretty(&out)?);
        }
        Format::Text => {
            print_header(&row);
            println!("attempts:");
            print_attempts(&attempts);
            println!("timeline (robot time):");
            for line in timeline(&events) {
                println!("  {line}");
            }
            if let Some(s) = &summary {
                print_summary(s);
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// What ran, with what, on what: enough to run it again.
fn print_header(row: &RunRow) {
    println!(
        "run {}: {} — {} / {}",
        row.id,
        row.status,
        row.scene,
        row.task.as_deref().unwrap_or("(free instruction)")
    );
    println!("instruction: {}", row.instruction);
    let or_dash = |v: &Option<String>| v.clone().unwrap_or_else(|| "-".to_owned());
    println!(
        "method {}, prompt profile {}, adapter {} (model {})",
        row.method,
        or_dash(&row.profile),
        or_dash(&row.adapter),
        or_dash(&row.model)
    );
    println!(
        "robot {}, seed {}, noise {}",
        or_dash(&row.robot),
        row.seed.map_or_else(|| "-".to_owned(), |s| s.to_string()),
        or_dash(&row.noise)
    );
    if !row.plugins.is_empty() {
        println!("plugins:");
        for p in &row.plugins {
            println!(
                "  {} {} ({}, {}, blake3 {})",
                p.name,
                p.version,
                p.kind,
                p.file,
                p.digest.get(..16).unwrap_or(&p.digest)
            );
        }
    }
    println!(
        "started {}{}",
        utc(&row.started_at),
        row.ended_at
            .as_deref()
            .map(|e| format!(", ended {}", utc(e)))
            .unwrap_or_default()
    );
    if let Some(t) = &row.totals {
        println!(
            "totals: {} model calls, {} tokens ({} prompt, {} completion, {} reasoning), {:.0} ms \
             planning",
            t.model_calls,
            t.total_tokens(),
            t.prompt_tokens,
            t.completion_tokens,
            t.reasoning_tokens,
            t.planning_ms
        );
    }
}

/// The run's events as lines a person reads: steps with their outcome and
/// the state after, deviations, recoveries, replans and checks, each at
/// its robot time.
#[must_use]
pub fn timeline(events: &[EventRow]) -> Vec<String> {
    let mut lines = Vec::new();
    for e in events {
        let at = e.robot_ms.map_or_else(
            || "      ?".to_owned(),
            |ms| format!("{:7.1}", ms as f64 / 1e3),
        );
        let body: Value = serde_json::from_str(&e.body).unwrap_or(Value::Null);
        let what = event_lines(&e.kind, &body);
        for (i, l) in what.into_iter().enumerate() {
            if i == 0 {
                lines.push(format!("{at} s  {l}"));
            } else {
                lines.push(format!("           {l}"));
            }
        }
    }
    lines
}

fn text(v: &Value, key: &str) -> String {
    match v.get(key) {
        Some(Value::String(s)) => s.clone(),
        Some(Value::Null) | None => String::new(),
        Some(other) => other.to_string(),
    }
}

fn list(v: &Value, key: &str) -> Vec<String> {
    v.get(key)
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .map(|x| x.as_str().map_or_else(|| x.to_string(), str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// One event in words (its first line, then any details).
fn event_lines(kind: &str, v: &Value) -> Vec<String> {
    let index = text(v, "index");
    let node = text(v, "node");
    match kind {
        "step-started" => vec![format!(
            "step {index} {node} started ({}/{}, {})",
            text(v, "position"),
            text(v, "total"),
            v.get("plugin")
                .and_then(Value::as_str)
                .unwrap_or("no plugin")
        )],
        "step-finished" => {
            let outcome = v.get("outcome").cloned().unwrap_or(Value::Null);
            let secs = outcome
                .get("duration-ms")
                .and_then(Value::as_u64)
                .map_or(0.0, |ms| ms as f64 / 1e3);
            let how = match outcome.get("failure").and_then(Value::as_str) {
                None => format!("ok in {secs:.1} s"),
                Some(f) => format!(
                    "FAILED ({f}) after {secs:.1} s: {}",
                    text(&outcome, "message")
                ),
            };
            let mut out = vec![format!("step {index} {node} {how}")];
            if let Some(state) = v
                .get("observed")
                .and_then(|s| serde_json::from_value::<ssg::RobotState>(s.clone()).ok())
            {
                out.push(format!("state after: {}", state_text(&state)));
            }
            if let Some(devices) = outcome
                .get("unsafe-after")
                .and_then(|u| u.get("devices"))
                .and_then(Value::as_array)
            {
                let failed: Vec<String> = devices
                    .iter()
                    .filter(|d| d.get("error").is_some_and(|e| !e.is_null()))
                    .map(|d| format!("{}: {}", text(d, "device"), text(d, "error")))
                    .collect();
                out.push(format!(
                    "! the robot could not be made safe after it: {}",
                    failed.join("; ")
                ));
            }
            let mismatches = list(v, "mismatches");
            if !mismatches.is_empty() {
                out.push(format!("observed ≠ expected: {}", mismatches.join("; ")));
            }
            out
        }
        "semantic-check" => {
            let holds = v.get("holds").and_then(Value::as_bool).unwrap_or(false);
            vec![format!(
                "semantic check after step {index} {node}: {} — {}",
                if holds { "holds" } else { "does NOT hold" },
                text(v, "explanation")
            )]
        }
        "unconfirmed" => vec![format!(
            "step {index} {node} unconfirmed: {}",
            text(v, "reason")
        )],
        "deviation" => {
            let failure = text(v, "failure");
            vec![format!(
                "! deviation at step {index} {node}{}: {}",
                if failure.is_empty() {
                    String::new()
                } else {
                    format!(" ({failure})")
                },
                list(v, "mismatches").join("; ")
            )]
        }
        "retry" => vec![format!("~ retry after step {index}: {}", text(v, "reason"))],
        "replanned" => {
            let prefix = list(v, "prefix");
            let plan = list(v, "plan");
            let mut out = Vec::new();
            if !prefix.is_empty() {
                out.push(format!(
                    "~ recovery after step {index}: {}",
                    prefix.join(" ; ")
                ));
            }
            out.push(format!(
                "~ replanned after step {index} ({} steps): {}",
                plan.len(),
                plan.join(" ; ")
            ));
            out
        }
        "reloaded" => vec![format!(
            "~ reloaded before step {}: {}",
            next(&index),
            list(v, "files").join(", ")
        )],
        "adapter-reloaded" => vec![format!(
            "~ adapter {} {} reloaded before step {}",
            text(v, "plugin"),
            text(v, "version"),
            next(&index)
        )],
        "reload-rejected" => vec![format!(
            "! reload of {} refused: {}",
            list(v, "files").join(", "),
            text(v, "reason")
        )],
        "telemetry" => vec![telemetry_line(v)],
        "frame" => vec![format!(
            "frame {} {}×{} {} ({} bytes)",
            text(v, "camera"),
            text(v, "width"),
            text(v, "height"),
            text(v, "encoding"),
            text(v, "bytes")
        )],
        "finished" => {
            let end = v.get("end").cloned().unwrap_or(Value::Null);
            let reason = text(&end, "reason");
            vec![format!(
                "run ended: {}{}",
                text(&end, "end"),
                if reason.is_empty() {
                    String::new()
                } else {
                    format!(": {reason}")
                }
            )]
        }
        other => vec![format!("{other}: {v}")],
    }
}

/// A telemetry sample in one line: the base's pose, each gripper's width,
/// how many arms were read, and every read that failed.
fn telemetry_line(v: &Value) -> String {
    let failed = |r: &Value| {
        (text(r, "status") == "failed").then(|| format!("FAILED ({})", text(r, "error")))
    };
    let mut parts = Vec::new();
    let base = v.get("base").cloned().unwrap_or(Value::Null);
    parts.push(failed(&base).map_or_else(
        || {
            let n = |k: &str| base.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
            format!("base ({:.2}, {:.2}, {:.2})", n("x"), n("y"), n("theta"))
        },
        |f| format!("base {f}"),
    ));
    for g in v
        .get("grippers")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let r = g.get("reading").cloned().unwrap_or(Value::Null);
        let what = failed(&r).unwrap_or_else(|| {
            format!(
                "{:.3} m",
                r.get("width").and_then(Value::as_f64).unwrap_or(f64::NAN)
            )
        });
        parts.push(format!("{} gripper {what}", text(g, "gripper")));
    }
    let arms = v
        .get("arms")
        .and_then(Value::as_array)
        .cloned()
        .unwrap_or_default();
    let mut read = 0;
    for a in &arms {
        let r = a.get("reading").cloned().unwrap_or(Value::Null);
        match failed(&r) {
            Some(f) => parts.push(format!("arm {} {f}", text(a, "arm"))),
            None => read += 1,
        }
    }
    parts.push(format!("{read}/{} arms read", arms.len()));
    format!("telemetry ({}): {}", text(v, "point"), parts.join("; "))
}

/// The step after `index` (a reload applies before it).
fn next(index: &str) -> String {
    index
        .parse::<usize>()
        .map_or_else(|_| "?".to_owned(), |i| (i + 1).to_string())
}

/// The run's report, in a few lines.
fn print_summary(s: &Value) {
    let Some(obj) = s.as_object() else {
        return;
    };
    // A run that found no plan stores its attempts as the summary.
    if !obj.contains_key("executed") {
        return;
    }
    let count = |k: &str| obj.get(k).and_then(Value::as_array).map_or(0, Vec::len);
    let num = |k: &str| obj.get(k).and_then(Value::as_u64).unwrap_or(0);
    println!(
        "summary: {} steps executed, {} completed, {} deviations, {} replans, {} semantic checks \
         ({} unconfirmed){}",
        count("executed"),
        count("completed"),
        num("deviations"),
        num("replans"),
        num("semantic_checks"),
        num("unconfirmed"),
        obj.get("terminal")
            .and_then(Value::as_str)
            .map(|t| format!(", terminal cause {t}"))
            .unwrap_or_default()
    );
    if let Some(state) = obj
        .get("final_state")
        .and_then(|v| serde_json::from_value::<ssg::RobotState>(v.clone()).ok())
    {
        println!("final state: {}", state_text(&state));
    }
    if let Some(devices) = obj
        .get("safe_stop")
        .and_then(|v| v.get("devices"))
        .and_then(Value::as_array)
    {
        let parts: Vec<String> = devices
            .iter()
            .map(|d| match d.get("error").and_then(Value::as_str) {
                None => format!("{}: {}", text(d, "device"), text(d, "action")),
                Some(e) => format!("{}: FAILED: {e}", text(d, "device")),
            })
            .collect();
        if !parts.is_empty() {
            println!("made safe at the end: {}", parts.join("; "));
        }
    }
}

/// A stored time (Unix seconds with milliseconds) as UTC, e.g.
/// `2026-12-17 17:50:01.250 UTC`; as stored when it does not parse.
fn utc(stored: &str) -> String {
    let (secs, millis) = stored.split_once('.').unwrap_or((stored, "0"));
    let Ok(secs) = secs.parse::<i64>() else {
        return stored.to_owned();
    };
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Days since 1970-01-01 to a civil date (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}.{millis:0<3} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_times_read_as_utc() {
        assert_eq!(utc("0.000"), "1970-01-01 00:00:00.000 UTC");
        assert_eq!(utc("1797528601.250"), "2026-12-17 17:30:01.250 UTC");
        assert_eq!(utc("951782400.5"), "2000-02-29 00:00:00.500 UTC");
        assert_eq!(utc("garbage"), "garbage");
    }

    #[test]
    fn a_timeline_reads_as_steps_with_their_times_and_states() {
        let row = |seq: i64, ms: i64, kind: &str, body: Value| EventRow {
            seq,
            kind: kind.to_owned(),
            body: body.to_string(),
            at: None,
            robot_ms: Some(ms),
        };
        let events = [
            row(
                1,
                0,
                "step-started",
                serde_json::json!({"event": "step-started", "index": 1, "position": 1,
                    "total": 3, "node": "left-arm-pick-cup", "args": [], "plugin": "pick-place"}),
            ),
            row(
                2,
                4200,
                "step-finished",
                serde_json::json!({"event": "step-finished", "index": 1, "node": "left-arm-pick-cup",
                    "outcome": {"failure": "grasp-missed", "message": "closed on nothing",
                        "observed": [], "logs": [], "duration-ms": 4200},
                    "observed": {"region": "table"},
                    "expected": {"region": "table"},
                    "mismatches": ["left gripper free, expected holding cup"]}),
            ),
            row(
                3,
                4200,
                "replanned",
                serde_json::json!({"event": "replanned", "index": 1,
                    "prefix": ["left-arm-open-gripper"], "plan": ["left-arm-pick-cup"]}),
            ),
            row(
                4,
                9000,
                "finished",
                serde_json::json!({"event": "finished", "end": {"end": "succeeded"}}),
            ),
        ];
        let lines = timeline(&events);
        assert_eq!(
            lines[0],
            "    0.0 s  step 1 left-arm-pick-cup started (1/3, pick-place)"
        );
        assert_eq!(
            lines[1],
            "    4.2 s  step 1 left-arm-pick-cup FAILED (grasp-missed) after 4.2 s: closed on \
             nothing"
        );
        assert!(lines[2].contains("state after: L = table"), "{}", lines[2]);
        assert!(lines[3].contains("expected holding cup"), "{}", lines[3]);
        assert_eq!(
            lines[4],
            "    4.2 s  ~ recovery after step 1: left-arm-open-gripper"
        );
        assert_eq!(
            lines[5],
            "           ~ replanned after step 1 (1 steps): left-arm-pick-cup"
        );
        assert_eq!(lines[6], "    9.0 s  run ended: succeeded");
    }

    #[test]
    fn telemetry_and_frames_are_one_line_each_naming_failed_reads() {
        let row = |seq: i64, kind: &str, body: Value| EventRow {
            seq,
            kind: kind.to_owned(),
            body: body.to_string(),
            at: None,
            robot_ms: Some(1500),
        };
        let lines = timeline(&[
            row(
                1,
                "telemetry",
                serde_json::json!({"event": "telemetry", "index": 0, "point": "run-started",
                    "arms": [
                        {"arm": "left", "reading": {"status": "ok", "positions": [0.0]}},
                        {"arm": "right", "reading": {"status": "failed", "error": "timeout"}}],
                    "grippers": [{"gripper": "left",
                        "reading": {"status": "failed", "error": "unavailable: silent"}}],
                    "base": {"status": "ok", "x": 1.0, "y": 0.5, "theta": 0.25,
                        "linear": 0.0, "angular": 0.0}}),
            ),
            row(
                2,
                "frame",
                serde_json::json!({"event": "frame", "index": 0, "camera": "head",
                    "encoding": "png", "width": 320, "height": 240, "bytes": 900}),
            ),
        ]);
        assert_eq!(
            lines,
            [
                "    1.5 s  telemetry (run-started): base (1.00, 0.50, 0.25); left gripper \
                 FAILED (unavailable: silent); arm right FAILED (timeout); 1/2 arms read",
                "    1.5 s  frame head 320×240 png (900 bytes)",
            ]
        );
    }
}
