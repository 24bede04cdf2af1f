//! A run on the simulated Cobot Magic with its telemetry and camera
//! frames in the run log, exported with `momastage-host export --format
//! mcap` and read back with an MCAP reader: the channels and their
//! schemas, the joint states against the simulated arms, the frames as
//! PNG, the events against the run log, and the times.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD;
use momastage_core::db::RunDb;
use momastage_core::executor::RunEnd;
use momastage_core::session::RunOptions;
use momastage_core::telemetry::{Reading, Telemetry};
use momastage_tests::{host_binary, simulated_session};
use serde_json::Value;

fn export(db: &Path, args: &[&str]) -> Output {
    Command::new(host_binary())
        .arg("export")
        .args(args)
        .arg("--db")
        .arg(db)
        // Where a default output file would land.
        .current_dir(db.parent().unwrap_or(Path::new(".")))
        .output()
        .expect("run momastage-host")
}

/// One message as read back: topic, schema name and encoding, message
/// encoding, log time, JSON.
struct Read {
    topic: String,
    schema: (String, String),
    encoding: String,
    log_time: u64,
    json: Value,
}

fn read_back(file: &Path) -> Vec<Read> {
    let bytes = std::fs::read(file).expect("the exported file");
    mcap::MessageStream::new(&bytes)
        .expect("an MCAP file")
        .map(|m| {
            let m = m.expect("a message");
            let schema = m.channel.schema.as_ref().expect("a schema");
            Read {
                topic: m.channel.topic.clone(),
                schema: (schema.name.clone(), schema.encoding.clone()),
                encoding: m.channel.message_encoding.clone(),
                log_time: m.log_time,
                json: serde_json::from_slice(&m.data).expect("a JSON message"),
            }
        })
        .collect()
}

#[test]
fn a_run_exports_as_mcap_with_well_known_schemas() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let (builder, _sim) = simulated_session();
    let session = builder.run_log(&db).open().expect("session");
    let robot = session.robot().cloned().expect("a robot");
    let task = session.task("easy-plate-to-cupboard").expect("task");
    let mut run = session
        .start_run(&task, RunOptions::default())
        .expect("run");
    let id = run.id().expect("recorded");
    run.plan().expect("plan");
    let (tx, rx) = std::sync::mpsc::channel();
    let report = run.execute(&mut tx.clone()).expect("execute");
    drop(tx);
    assert_eq!(report.end, RunEnd::Succeeded, "{report:?}");
    let streamed = rx.iter().count();

    let file = dir.path().join("run.mcap");
    let file_arg = file.to_str().expect("a UTF-8 path");
    let out = export(&db, &[&id.to_string(), "--format", "mcap", "-o", file_arg]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let messages = read_back(&file);
    let log = RunDb::open(&db).expect("the run log");
    let rows = log.events(id).expect("events");
    assert_eq!(rows.len(), streamed, "the run log has every streamed event");

    // Every channel: JSON messages described by a JSON Schema.
    let channels: BTreeMap<String, String> = messages
        .iter()
        .map(|m| {
            assert_eq!(m.encoding, "json", "{}", m.topic);
            assert_eq!(m.schema.1, "jsonschema", "{}", m.topic);
            (m.topic.clone(), m.schema.0.clone())
        })
        .collect();
    let mut expected = BTreeMap::from([
        ("/events".to_owned(), "foxglove.Log".to_owned()),
        ("/base/pose".to_owned(), "foxglove.PoseInFrame".to_owned()),
        ("/tf".to_owned(), "foxglove.FrameTransform".to_owned()),
    ]);
    for arm in robot.arms() {
        expected.insert(
            format!("/arms/{arm}/joint_states"),
            "sensor_msgs/msg/JointState".to_owned(),
        );
    }
    for gripper in robot.grippers() {
        expected.insert(
            format!("/grippers/{gripper}"),
            "momastage.GripperState".to_owned(),
        );
    }
    let cameras = robot.cameras();
    assert!(!cameras.is_empty(), "the simulated robot has cameras");
    for camera in &cameras {
        expected.insert(
            format!("/cameras/{camera}/image"),
            "foxglove.CompressedImage".to_owned(),
        );
    }
    assert_eq!(channels, expected);

    // The events, as the run log has them, in its order.
    let events: Vec<&Read> = messages.iter().filter(|m| m.topic == "/events").collect();
    assert_eq!(events.len(), rows.len());
    for (m, row) in events.iter().zip(&rows) {
        assert_eq!(m.json["name"], row.kind.as_str());
        assert_eq!(m.json["message"], row.body.as_str());
    }
    let kinds: Vec<&str> = rows.iter().map(|r| r.kind.as_str()).collect();
    assert_eq!(kinds[..2], ["telemetry", "frame"], "{kinds:?}");
    assert_eq!(kinds[kinds.len() - 2..], ["telemetry", "finished"]);
    let steps = kinds.iter().filter(|k| **k == "step-started").count();
    let samples = kinds.iter().filter(|k| **k == "telemetry").count();
    assert_eq!(samples, 2 * steps + 2, "{kinds:?}");

    // Joint states: one per arm and sample, as many joints as the arm
    // has, the last one the arm's reading at the end of the run.
    let last_sample: Telemetry = rows
        .iter()
        .rev()
        .find(|r| r.kind == "telemetry")
        .map(|r| serde_json::from_str(&r.body).expect("a telemetry event"))
        .expect("a final sample");
    for arm in robot.arms() {
        let now = robot.arm_state(&arm).expect("the arm's reading");
        let states: Vec<&Read> = messages
            .iter()
            .filter(|m| m.topic == format!("/arms/{arm}/joint_states"))
            .collect();
        assert_eq!(states.len(), samples, "arm {arm}");
        for s in &states {
            assert_eq!(
                s.json["position"].as_array().map(Vec::len),
                Some(now.positions.len()),
                "arm {arm}: {}",
                s.json
            );
            assert_eq!(s.json["name"][0], "joint1");
        }
        let last: Vec<f64> = states[states.len() - 1].json["position"]
            .as_array()
            .expect("positions")
            .iter()
            .map(|v| v.as_f64().expect("a number"))
            .collect();
        let logged = last_sample
            .arms
            .iter()
            .find(|a| a.arm == arm)
            .and_then(|a| a.reading.ok())
            .expect("the arm was read at the end");
        assert_eq!(
            last, logged.positions,
            "arm {arm}: the file has the log's values"
        );
        for (q, q_now) in last.iter().zip(&now.positions) {
            assert!((q - q_now).abs() < 1e-3, "arm {arm}: {last:?} vs {now:?}");
        }
    }
    assert!(matches!(last_sample.base, Reading::Ok(_)));

    // Frames: PNG of the size their events state.
    let frames: Vec<&Read> = messages
        .iter()
        .filter(|m| m.topic.starts_with("/cameras/"))
        .collect();
    let frame_rows: Vec<Value> = rows
        .iter()
        .filter(|r| r.kind == "frame")
        .map(|r| serde_json::from_str(&r.body).expect("a frame event"))
        .collect();
    assert_eq!(frames.len(), frame_rows.len());
    assert_eq!(frames.len(), cameras.len() * (steps + 1));
    for (m, row) in frames.iter().zip(&frame_rows) {
        assert_eq!(m.json["format"], "png");
        assert_eq!(m.json["frame_id"], row["camera"]);
        let data = STANDARD
            .decode(m.json["data"].as_str().expect("base64 data"))
            .expect("base64");
        assert_eq!(Some(data.len() as u64), row["bytes"].as_u64());
        let png = png::Decoder::new(std::io::Cursor::new(data))
            .read_info()
            .expect("a PNG");
        let info = png.info();
        assert_eq!(
            (u64::from(info.width), u64::from(info.height)),
            (
                row["width"].as_u64().expect("width"),
                row["height"].as_u64().expect("height")
            )
        );
    }

    // Times never go back, and span the run's robot time.
    for pair in messages.windows(2) {
        assert!(
            pair[0].log_time <= pair[1].log_time,
            "{} at {} before {} at {}",
            pair[0].topic,
            pair[0].log_time,
            pair[1].topic,
            pair[1].log_time
        );
    }
    let robot_ms: Vec<i64> = rows.iter().filter_map(|r| r.robot_ms).collect();
    let span = (robot_ms[robot_ms.len() - 1] - robot_ms[0]) as u64 * 1_000_000;
    assert!(span > 0);
    assert_eq!(
        messages[messages.len() - 1].log_time - messages[0].log_time,
        span
    );
    let size = std::fs::metadata(&file).expect("size").len();
    println!(
        "exported run {id}: {} messages, {size} bytes",
        messages.len()
    );
}

#[test]
fn an_unknown_run_or_format_is_named_in_the_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    RunDb::open(&db).expect("an empty run log");
    let out = export(&db, &["4242"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no run 4242 in"), "{stderr}");
    assert!(stderr.contains(&db.display().to_string()), "{stderr}");
    assert!(!dir.path().join("run-4242.mcap").exists());

    let out = export(&db, &["1", "--format", "rosbag"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("'rosbag'"), "{stderr}");
    assert!(stderr.contains("--format"), "{stderr}");
    assert!(stderr.contains("mcap"), "{stderr}");

    let missing = dir.path().join("none.sqlite");
    let out = export(&missing, &["1"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no run database at"), "{stderr}");
    assert!(!missing.exists(), "a missing run log is not created");
}
