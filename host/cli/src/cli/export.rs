//! `momastage-host export <run> --format mcap`: one recorded run as an
//! MCAP file that robotics viewers open (Foxglove among them).
//!
//! Every channel is JSON-encoded with a JSON Schema (see `schemas`):
//!
//! | topic | schema | from |
//! | --- | --- | --- |
//! | `/events` | `foxglove.Log` | every run event, in order: `name` is its kind, `message` its JSON |
//! | `/arms/<arm>/joint_states` | `sensor_msgs/msg/JointState` | each telemetry sample's arm reading |
//! | `/grippers/<gripper>` | `momastage.GripperState` | each telemetry sample's gripper reading |
//! | `/base/pose` | `foxglove.PoseInFrame` | the base's odometry, in frame `map` |
//! | `/tf` | `foxglove.FrameTransform` | the same, as `map` → `base_link` |
//! | `/cameras/<camera>/image` | `foxglove.CompressedImage` (png, jpeg) or `foxglove.RawImage` (rgb8) | each frame |
//!
//! A reading that failed has no message on its device's topic; the failure
//! is in its telemetry event on `/events`. Times are the run's robot time:
//! each message's log and publish time is the run's start (wall clock, ns
//! since the Unix epoch) plus the robot time since the run's first event,
//! so intervals are the robot's and the file never goes back in time.
//! Chunks are LZ4-compressed; a metadata record `run` says what the run
//! was.

mod schemas;

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use base64::Engine as _;
use base64::engine::general_purpose::STANDARD;
use clap::{Args, ValueEnum};
use momastage_core::db::{EventRow, RunDb, RunRow};
use momastage_core::telemetry::{Frame, FrameEncoding, Reading, Telemetry};
use serde_json::{Value, json};

use schemas::Schema;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The run id.
    pub run: i64,
    /// The run database.
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// The file format.
    #[arg(long, value_enum, default_value_t = Format::Mcap)]
    pub format: Format,
    /// Where to write (default `run-<id>.mcap`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// MCAP with JSON-encoded, JSON-Schema-described channels.
    Mcap,
}

/// `export <run>`.
pub fn run(a: &ExportArgs) -> Result<ExitCode> {
    let path = a.db.clone().unwrap_or_else(RunDb::default_path);
    if !path.exists() {
        bail!("no run database at {}", path.display());
    }
    let db = RunDb::open(&path)?;
    let Some(row) = db.run(a.run)? else {
        bail!("no run {} in {}", a.run, db.path().display());
    };
    let out = a
        .output
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("run-{}.mcap", a.run)));
    let written = write_file(&db, &row, &out)?;
    let size = std::fs::metadata(&out).map_or(0, |m| m.len());
    println!(
        "run {}: {} messages on {} channels ({} events) to {} ({size} bytes)",
        a.run,
        written.messages,
        written.channels,
        written.events,
        out.display()
    );
    for w in &written.warnings {
        eprintln!("warning: {w}");
    }
    Ok(ExitCode::SUCCESS)
}

/// What an export wrote.
#[derive(Debug, Default)]
struct Written {
    messages: usize,
    channels: usize,
    events: usize,
    warnings: Vec<String>,
}

/// Write `row`'s run to `out`, through a temporary file beside it so a
/// failed export leaves no partial file.
fn write_file(db: &RunDb, row: &RunRow, out: &Path) -> Result<Written> {
    let mut part = out.as_os_str().to_owned();
    part.push(".part");
    let part = PathBuf::from(part);
    let file =
        std::fs::File::create(&part).with_context(|| format!("creating {}", part.display()))?;
    let written = write_mcap(db, row, BufWriter::new(file))
        .with_context(|| format!("exporting run {} to {}", row.id, out.display()));
    match written {
        Ok(w) => {
            std::fs::rename(&part, out)
                .with_context(|| format!("moving {} to {}", part.display(), out.display()))?;
            Ok(w)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&part);
            Err(e)
        }
    }
}

/// The run as MCAP on `w`.
fn write_mcap<W: Write + Seek>(db: &RunDb, row: &RunRow, w: W) -> Result<Written> {
    let events = db.events(row.id)?;
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .library(format!("momastage-host {}", env!("CARGO_PKG_VERSION")));
    let mut file = McapOut {
        writer: options.create(w)?,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        messages: 0,
    };
    file.writer.write_metadata(&mcap::records::Metadata {
        name: "run".to_owned(),
        metadata: run_metadata(row),
    })?;
    let clock = Clock::of(row, &events);
    let mut warnings = Vec::new();
    for e in &events {
        let ns = clock.at(e);
        let body: Value = serde_json::from_str(&e.body)
            .with_context(|| format!("event {} of run {} is not JSON", e.seq, row.id))?;
        file.message("/events", schemas::LOG, ns, &log_message(e, &body, ns))?;
        match e.kind.as_str() {
            "telemetry" => {
                let t: Telemetry = serde_json::from_value(body)
                    .with_context(|| format!("telemetry event {} of run {}", e.seq, row.id))?;
                file.telemetry(&t, ns)?;
            }
            "frame" => {
                let mut f: Frame = serde_json::from_value(body)
                    .with_context(|| format!("frame event {} of run {}", e.seq, row.id))?;
                match db.frame(row.id, e.seq)? {
                    Some(data) => {
                        f.data = data;
                        file.image(&f, ns)?;
                    }
                    None => warnings.push(format!(
                        "frame event {} ({}) has no image in the run log",
                        e.seq, f.camera
                    )),
                }
            }
            _ => {}
        }
    }
    let written = Written {
        messages: file.messages,
        channels: file.channels.len(),
        events: events.len(),
        warnings,
    };
    file.writer.finish()?;
    file.writer.into_inner().flush()?;
    Ok(written)
}

fn run_metadata(row: &RunRow) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("id".to_owned(), row.id.to_string());
    m.insert("scene".to_owned(), row.scene.clone());
    m.insert("instruction".to_owned(), row.instruction.clone());
    m.insert("method".to_owned(), row.method.clone());
    m.insert("status".to_owned(), row.status.clone());
    m.insert("started_at".to_owned(), row.started_at.clone());
    for (k, v) in [
        ("task", &row.task),
        ("robot", &row.robot),
        ("adapter", &row.adapter),
        ("model", &row.model),
    ] {
        if let Some(v) = v {
            m.insert(k.to_owned(), v.clone());
        }
    }
    m
}

/// Maps each event to its time in the file: the run's start plus the
/// robot time since the run's first timed event, never earlier than the
/// event before it (an event without robot time takes its predecessor's).
struct Clock {
    start_ns: u64,
    origin_ms: i64,
    last: std::cell::Cell<u64>,
}

impl Clock {
    fn of(row: &RunRow, events: &[EventRow]) -> Clock {
        let start_ns = unix_ns(&row.started_at).unwrap_or(0);
        Clock {
            start_ns,
            origin_ms: events.iter().find_map(|e| e.robot_ms).unwrap_or(0),
            last: std::cell::Cell::new(start_ns),
        }
    }

    fn at(&self, e: &EventRow) -> u64 {
        let t = e.robot_ms.map_or(self.last.get(), |ms| {
            let since = u64::try_from(ms.saturating_sub(self.origin_ms)).unwrap_or(0);
            self.start_ns
                .saturating_add(since.saturating_mul(1_000_000))
        });
        let t = t.max(self.last.get());
        self.last.set(t);
        t
    }
}

/// `secs.millis` (as the run log writes times) as ns since the epoch.
fn unix_ns(text: &str) -> Option<u64> {
    let (secs, frac) = text.split_once('.').unwrap_or((text, "0"));
    let secs: u64 = secs.parse().ok()?;
    let digits: String = frac.chars().take(9).collect();
    let nanos: u64 = format!("{digits:0<9}").parse().ok()?;
    secs.checked_mul(1_000_000_000)?.checked_add(nanos)
}

fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A yaw as a quaternion about +Z.
fn yaw(theta: f64) -> Value {
    let h = theta / 2.0;
    json!({ "x": 0.0, "y": 0.0, "z": h.sin(), "w": h.cos() })
}

/// The `foxglove.Log` message of an event: warnings for what went wrong.
fn log_message(e: &EventRow, body: &Value, ns: u64) -> Value {
    let failed_reading = |v: &Value| v.get("status").and_then(Value::as_str) == Some("failed");
    let level = match e.kind.as_str() {
        "deviation" | "reload-rejected" | "unconfirmed" => 3,
        "finished" if body["end"]["end"] != "succeeded" => 4,
        "telemetry"
            if failed_reading(&body["base"])
                || ["arms", "grippers"].iter().any(|k| {
                    body[*k]
                        .as_array()
                        .is_some_and(|a| a.iter().any(|d| failed_reading(&d["reading"])))
                }) =>
        {
            3
        }
        _ => 2,
    };
    json!({
        "timestamp": stamp(ns),
        "level": level,
        "message": e.body,
        "name": e.kind,
        "file": "",
        "line": 0,
    })
}

/// The file being written, with its schemas and channels by name.
struct McapOut<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schemas: BTreeMap<&'static str, u16>,
    /// Channel id and its next sequence number, by topic and schema.
    channels: BTreeMap<(String, &'static str), (u16, u32)>,
    messages: usize,
}

impl<W: Write + Seek> McapOut<W> {
    /// Write `message` on `topic` (its channel made on first use).
    fn message(&mut self, topic: &str, schema: Schema, ns: u64, message: &Value) -> Result<()> {
        let key = (topic.to_owned(), schema.name);
        let (channel_id, sequence) = match self.channels.get(&key) {
            Some(&c) => c,
            None => {
                let schema_id = match self.schemas.get(schema.name) {
                    Some(&id) => id,
                    None => {
                        let id = self.writer.add_schema(
                            schema.name,
                            "jsonschema",
                            &schema.document(),
                        )?;
                        self.schemas.insert(schema.name, id);
                        id
                    }
                };
                let id = self
                    .writer
                    .add_channel(schema_id, topic, "json", &BTreeMap::new())?;
                (id, 0)
            }
        };
        self.channels.insert(key, (channel_id, sequence + 1));
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: ns,
                publish_time: ns,
            },
            &serde_json::to_vec(message)?,
        )?;
        self.messages += 1;
        Ok(())
    }

    /// One telemetry sample's readings, each on its device's topic.
    fn telemetry(&mut self, t: &Telemetry, ns: u64) -> Result<()> {
        for a in &t.arms {
            let Reading::Ok(j) = &a.reading else { continue };
            let names: Vec<String> = (1..=j.positions.len())
                .map(|i| format!("joint{i}"))
                .collect();
            let msg = json!({
                "header": { "stamp": stamp(ns), "frame_id": a.arm },
                "name": names,
                "position": j.positions,
                "velocity": j.velocities,
                "effort": j.efforts,
            });
            let topic = format!("/arms/{}/joint_states", a.arm);
            self.message(&topic, schemas::JOINT_STATE, ns, &msg)?;
        }
        for g in &t.grippers {
            let Reading::Ok(r) = &g.reading else { continue };
            let msg = json!({
                "timestamp": stamp(ns),
                "gripper": g.gripper,
                "width": r.width,
                "effort": r.effort,
                "age_ms": r.age_ms,
            });
            let topic = format!("/grippers/{}", g.gripper);
            self.message(&topic, schemas::GRIPPER, ns, &msg)?;
        }
        if let Reading::Ok(o) = &t.base {
            let position = json!({ "x": o.x, "y": o.y, "z": 0.0 });
            let pose = json!({
                "timestamp": stamp(ns),
                "frame_id": "map",
                "pose": { "position": position, "orientation": yaw(o.theta) },
            });
            self.message("/base/pose", schemas::POSE_IN_FRAME, ns, &pose)?;
            let tf = json!({
                "timestamp": stamp(ns),
                "parent_frame_id": "map",
                "child_frame_id": "base_link",
                "translation": position,
                "rotation": yaw(o.theta),
            });
            self.message("/tf", schemas::FRAME_TRANSFORM, ns, &tf)?;
        }
        Ok(())
    }

    /// One camera frame: compressed (png, jpeg) or raw (rgb8).
    fn image(&mut self, f: &Frame, ns: u64) -> Result<()> {
        let topic = format!("/cameras/{}/image", f.camera);
        let data = STANDARD.encode(&f.data);
        match f.encoding {
            FrameEncoding::Png | FrameEncoding::Jpeg => {
                let msg = json!({
                    "timestamp": stamp(ns),
                    "frame_id": f.camera,
                    "data": data,
                    "format": f.encoding.as_str(),
                });
                self.message(&topic, schemas::COMPRESSED_IMAGE, ns, &msg)
            }
            FrameEncoding::Rgb8 => {
                let msg = json!({
                    "timestamp": stamp(ns),
                    "frame_id": f.camera,
                    "width": f.width,
                    "height": f.height,
                    "encoding": "rgb8",
                    "step": u64::from(f.width) * 3,
                    "data": data,
                });
                self.message(&topic, schemas::RAW_IMAGE, ns, &msg)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_log_times_read_as_nanoseconds() {
        assert_eq!(unix_ns("1700000000.250"), Some(1_700_000_000_250_000_000));
        assert_eq!(unix_ns("12"), Some(12_000_000_000));
        assert_eq!(unix_ns("soon"), None);
    }

    #[test]
    fn a_yaw_of_a_half_turn_is_z_up() {
        let q = yaw(std::f64::consts::PI);
        assert!((q["z"].as_f64().unwrap_or(0.0) - 1.0).abs() < 1e-12);
        assert!(q["w"].as_f64().unwrap_or(1.0).abs() < 1e-12);
    }
}
