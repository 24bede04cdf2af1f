//! `momastage-serve` over real sockets on 127.0.0.1: every route, bad
//! requests refused with the field named, the token beyond loopback, a
//! stop that is not queued behind a slow request and leaves the simulated
//! base stopped, and two clients streaming the same run.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use momastage_core::BoxError;
use momastage_core::db::RunDb;
use momastage_core::session::Session;
use momastage_runtime::caps::{CallControl, Robot as _};
use momastage_runtime::engine::RuntimeOptions;
use momastage_serve::{
    Error as ServeError, RobotRequest, ServeConfig, Server, ServerHandle, SessionRequest,
    SessionSource,
};
use momastage_tests::{SimSlot, plugins_dir, shared_cache, simulated_session_seeded};
use serde_json::{Value, json};

/// Sessions on the kitchen: the simulated Cobot Magic for runs (each
/// run's simulation kept for the test to read), none for planning. A
/// planning session can be held back, as a slow request.
pub(crate) struct Simulated {
    db: PathBuf,
    pub(crate) sims: Mutex<Vec<SimSlot>>,
    /// While set, opening a planning session waits for this to be sent to.
    hold: Mutex<Option<mpsc::Receiver<()>>>,
    /// Told when a planning session is being held.
    holding: Mutex<Option<mpsc::Sender<()>>>,
}

impl Simulated {
    fn new(db: PathBuf) -> Simulated {
        Simulated {
            db,
            sims: Mutex::default(),
            hold: Mutex::default(),
            holding: Mutex::default(),
        }
    }
}

impl SessionSource for Simulated {
    fn open(&self, request: &SessionRequest) -> Result<Session, BoxError> {
        match &request.robot {
            None => {
                let gate = self.hold.lock().expect("hold").take();
                if let Some(gate) = gate {
                    if let Some(tell) = self.holding.lock().expect("holding").take() {
                        let _ = tell.send(());
                    }
                    let _ = gate.recv();
                }
                Ok(Session::builder()
                    .scene("cobot-magic-kitchen")
                    .plugins(plugins_dir())
                    .runtime(RuntimeOptions {
                        cache_dir: Some(shared_cache()),
                        ..RuntimeOptions::default()
                    })
                    .open()?)
            }
            Some(robot) => {
                let (builder, slot) = simulated_session_seeded(robot.seed);
                self.sims.lock().expect("sims").push(slot);
                Ok(builder.run_log(&self.db).open()?)
            }
        }
    }

    fn check_robot(&self, robot: &RobotRequest) -> Result<(), (&'static str, String)> {
        match robot.noise.as_str() {
            "off" => Ok(()),
            other => Err((
                "noise",
                format!("{other:?}: this test's robot has no noise"),
            )),
        }
    }
}

pub(crate) struct Served {
    pub(crate) handle: ServerHandle,
    pub(crate) source: Arc<Simulated>,
    _dir: tempfile::TempDir,
}

/// A source shared with the server (the server takes it by value).
struct Shared(Arc<Simulated>);

impl SessionSource for Shared {
    fn open(&self, request: &SessionRequest) -> Result<Session, BoxError> {
        self.0.open(request)
    }
    fn check_robot(&self, robot: &RobotRequest) -> Result<(), (&'static str, String)> {
        self.0.check_robot(robot)
    }
    fn run_log(&self) -> Option<PathBuf> {
        Some(self.0.db.clone())
    }
}

pub(crate) fn serve_with(config: ServeConfig) -> Served {
    serve_built(config, |s| s)
}

fn serve_built(config: ServeConfig, with: impl FnOnce(Server) -> Server) -> Served {
    let dir = tempfile::tempdir().expect("tempdir");
    let source = Arc::new(Simulated::new(dir.path().join("runs.sqlite")));
    let server = with(Server::bind(config, Shared(source.clone())).expect("server binds"));
    Served {
        handle: server.spawn().expect("server starts"),
        source,
        _dir: dir,
    }
}

pub(crate) fn serve() -> Served {
    serve_with(loopback())
}

fn loopback() -> ServeConfig {
    ServeConfig {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        token: None,
        body_limit: 16 * 1024,
    }
}

/// One answer: status, content type, body.
#[derive(Debug)]
pub(crate) struct Answer {
    pub(crate) status: u16,
    pub(crate) content_type: String,
    pub(crate) body: String,
}

impl Answer {
    pub(crate) fn json(&self) -> Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.body))
    }
}

fn send(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> TcpStream {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(60)))
        .expect("timeout");
    let mut head = format!(
        "{method} {path} HTTP/1.1\r\nhost: {addr}\r\nconnection: close\r\ncontent-length: {}\r\n",
        body.len()
    );
    if !body.is_empty() {
        head.push_str("content-type: application/json\r\n");
    }
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes()).expect("write head");
    // A body the server refuses early may not all be taken.
    let _ = s.write_all(body);
    s
}

pub(crate) fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> Answer {
    let s = send(addr, method, path, headers, body);
    let text = String::from_utf8_lossy(&read_answer(s)).into_owned();
    let (head, rest) = text
        .split_once("\r\n\r\n")
        .unwrap_or_else(|| panic!("no HTTP answer to {method} {path}: {text:?}"));
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no status: {head}"));
    let header = |name: &str| {
        head.lines()
            .find_map(|l| {
                let (k, v) = l.split_once(':')?;
                k.eq_ignore_ascii_case(name).then(|| v.trim().to_owned())
            })
            .unwrap_or_default()
    };
    let body = if header("transfer-encoding").eq_ignore_ascii_case("chunked") {
        dechunk(rest)
    } else {
        rest.to_owned()
    };
    Answer {
        status,
        content_type: header("content-type"),
        body,
    }
}

/// One HTTP answer's bytes: the head, then as much body as its
/// `content-length` says, or its chunks up to the last one, or (with
/// neither) everything up to end of file. Some servers (chromedriver) keep
/// the connection open after answering `connection: close`.
fn read_answer(s: TcpStream) -> Vec<u8> {
    let mut r = BufReader::new(s);
    let mut raw = Vec::new();
    let mut length = None;
    let mut chunked = false;
    loop {
        let mut line = String::new();
        match r.read_line(&mut line) {
            Ok(0) | Err(_) => return raw,
            Ok(_) => {}
        }
        raw.extend_from_slice(line.as_bytes());
        if let Some((k, v)) = line.split_once(':') {
            let (k, v) = (k.trim(), v.trim());
            if k.eq_ignore_ascii_case("content-length") {
                length = v.parse::<usize>().ok();
            } else if k.eq_ignore_ascii_case("transfer-encoding") {
                chunked = v.eq_ignore_ascii_case("chunked");
            }
        }
        if line == "\r\n" {
            break;
        }
    }
    if chunked {
        loop {
            let mut size = String::new();
            if r.read_line(&mut size).unwrap_or(0) == 0 {
                return raw;
            }
            raw.extend_from_slice(size.as_bytes());
            let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
            let mut chunk = vec![0; n + 2];
            if r.read_exact(&mut chunk).is_err() {
                return raw;
            }
            raw.extend_from_slice(&chunk);
            if n == 0 {
                return raw;
            }
        }
    }
    match length {
        Some(n) => {
            let mut body = vec![0; n];
            let mut filled = 0;
            while filled < n {
                match r.read(&mut body[filled..]) {
                    Ok(0) | Err(_) => break,
                    Ok(k) => filled += k,
                }
            }
            raw.extend_from_slice(&body[..filled]);
        }
        None => {
            let _ = r.read_to_end(&mut raw);
        }
    }
    raw
}

fn dechunk(mut text: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = text.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 || rest.len() < n {
            break;
        }
        out.push_str(&rest[..n]);
        text = rest[n..].trim_start_matches("\r\n");
    }
    out
}

pub(crate) fn get(addr: SocketAddr, path: &str) -> Answer {
    request(addr, "GET", path, &[], b"")
}

fn post(addr: SocketAddr, path: &str, body: &Value) -> Answer {
    request(addr, "POST", path, &[], body.to_string().as_bytes())
}

/// Whether `a`'s JSON error message contains `text`.
fn says(a: &Answer, text: &str) -> bool {
    a.json()["error"].as_str().is_some_and(|e| e.contains(text))
}

/// Asserts `a` is a 4xx naming `field`.
fn refused(a: &Answer, status: u16, field: &str) {
    assert_eq!(a.status, status, "{}", a.body);
    let body = a.json();
    assert_eq!(body["field"], field, "{body}");
    assert!(
        body["error"].as_str().is_some_and(|e| !e.is_empty()),
        "{body}"
    );
}

/// One Server-Sent Event: its id, name and data.
#[derive(Debug, Clone, PartialEq)]
struct Sse {
    id: Option<String>,
    event: String,
    data: Value,
}

/// A client reading a run's event stream on its own thread.
fn stream(addr: SocketAddr, run: u64) -> std::thread::JoinHandle<Vec<Sse>> {
    let s = send(addr, "GET", &format!("/runs/{run}/events"), &[], b"");
    std::thread::spawn(move || read_events(s, usize::MAX))
}

/// Read events from `s` until `end` or `limit` events.
fn read_events(s: TcpStream, limit: usize) -> Vec<Sse> {
    let mut lines = BufReader::new(s).lines();
    // The head, up to the blank line.
    for line in lines.by_ref() {
        let line = line.expect("head");
        if line.is_empty() {
            break;
        }
        assert!(!line.starts_with("HTTP/1.1 4"), "{line}");
    }
    let mut out = Vec::new();
    let mut current = Sse {
        id: None,
        event: String::new(),
        data: Value::Null,
    };
    for line in lines {
        let Ok(line) = line else { break };
        // Chunk sizes of the chunked body come as lines of their own.
        if let Some(v) = line
            .strip_prefix("event: ")
            .or_else(|| line.strip_prefix("event:"))
        {
            current.event = v.to_owned();
        } else if let Some(v) = line
            .strip_prefix("id: ")
            .or_else(|| line.strip_prefix("id:"))
        {
            current.id = Some(v.to_owned());
        } else if let Some(v) = line
            .strip_prefix("data: ")
            .or_else(|| line.strip_prefix("data:"))
        {
            current.data = serde_json::from_str(v).unwrap_or(Value::String(v.to_owned()));
        } else if line.is_empty() && !current.event.is_empty() {
            let done = current.event == "end" || current.event == "lagged";
            out.push(std::mem::replace(
                &mut current,
                Sse {
                    id: None,
                    event: String::new(),
                    data: Value::Null,
                },
            ));
            if done || out.len() >= limit {
                break;
            }
        }
    }
    out
}

/// Poll run `id` until `until` holds of it.
pub(crate) fn wait_run(addr: SocketAddr, id: u64, until: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let run = get(addr, &format!("/runs/{id}")).json();
        if until(&run) {
            return run;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "run {id} never got there: {run}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn the_catalogue_routes_describe_plugins_graph_scene_and_tasks() {
    let s = serve();
    let addr = s.handle.addr();

    let plugins = get(addr, "/plugins").json();
    let navigate = plugins
        .as_array()
        .expect("a list")
        .iter()
        .find(|p| p["name"] == "momastage-skill-navigate")
        .unwrap_or_else(|| panic!("navigate is served: {plugins}"));
    assert_eq!(navigate["kind"], "skill");
    assert!(
        navigate["nodes"]
            .as_array()
            .expect("nodes")
            .iter()
            .any(|n| n == "navigate-from-dining-table-to-pantry"),
        "{navigate}"
    );

    let graph = get(addr, "/graph").json();
    let nodes = get(addr, "/nodes").json();
    assert_eq!(graph["nodes"], nodes);
    let ids: BTreeSet<&str> = nodes
        .as_array()
        .expect("nodes")
        .iter()
        .filter_map(|n| n["id"].as_str())
        .collect();
    assert!(
        ids.contains("navigate-from-dining-table-to-pantry"),
        "{ids:?}"
    );
    assert!(!graph["edges"].as_array().expect("edges").is_empty());

    let dot = get(addr, "/graph/dot");
    assert_eq!(dot.status, 200);
    assert_eq!(dot.content_type, "text/vnd.graphviz");
    assert!(dot.body.starts_with("digraph ssg {"), "{}", dot.body);
    assert!(
        dot.body
            .contains("\"navigate-from-dining-table-to-pantry\"")
    );

    let scenes = get(addr, "/scenes").json();
    assert_eq!(scenes["current"], "cobot-magic-kitchen");
    assert!(scenes["builtin"].as_array().expect("builtin").len() > 1);
    let scene = get(addr, "/scene").json();
    assert_eq!(
        scene["regions"],
        json!(["cupboard", "dining-table", "pantry"])
    );
    let tasks = get(addr, "/tasks").json();
    assert_eq!(tasks, scene["tasks"]);
    let task = get(addr, "/tasks/medium-breakfast").json();
    assert_eq!(task["tier"], "medium");
    assert!(!task["ground_truth"].as_array().expect("gt").is_empty());
    refused(&get(addr, "/tasks/no-such-task"), 404, "id");
    assert_eq!(get(addr, "/no/such/route").status, 404);
}

#[test]
fn plan_and_verify_answer_with_the_trace_or_the_structured_error() {
    let s = serve();
    let addr = s.handle.addr();

    let planned = post(addr, "/plan", &json!({ "task": "easy-plate-to-cupboard" }));
    assert_eq!(planned.status, 200, "{}", planned.body);
    let planned = planned.json();
    assert_eq!(planned["verified"], true, "{planned}");
    let plan = planned["plan"].as_array().expect("a plan").clone();
    assert_eq!(
        planned["trace"].as_array().expect("trace").len(),
        plan.len() + 1
    );
    assert_eq!(planned["goals_met"], planned["goals"]);
    assert!(
        planned["attempts"][0]["verdict"]
            .as_str()
            .is_some_and(|v| v.starts_with("accepted")),
        "{planned}"
    );

    // The plan just found verifies, from the same state, with its trace.
    let v = post(addr, "/verify", &json!({ "plan": plan }));
    assert_eq!(v.status, 200, "{}", v.body);
    let v = v.json();
    assert_eq!(v["ok"], true, "{v}");
    assert_eq!(v["trace"], planned["trace"]);

    // Its first step twice does not (a second navigation from where the
    // first left, or a second pick into a full gripper): the structured
    // error names the step, the node and the variable.
    let first = plan[0].as_str().expect("a step").to_owned();
    let text = format!("{first}\n{first}");
    let v = post(addr, "/verify", &json!({ "plan": text })).json();
    assert_eq!(v["ok"], false, "{v}");
    let conflict = &v["rejection"]["conflicts"][0];
    assert_eq!(conflict["step"], 2, "{v}");
    assert_eq!(conflict["node"], first.as_str(), "{v}");
    assert!(
        conflict["variable"].as_str().is_some_and(|x| !x.is_empty()),
        "{v}"
    );
    let prefix = format!("step 2 {first}: ");
    assert!(
        v["message"]
            .as_str()
            .is_some_and(|m| m.starts_with(&prefix)),
        "{v}"
    );

    refused(&post(addr, "/verify", &json!({ "plan": 3 })), 422, "plan");
    refused(
        &post(
            addr,
            "/verify",
            &json!({ "plan": "x", "initial": { "region": 7 } }),
        ),
        422,
        "initial",
    );
    refused(
        &post(addr, "/plan", &json!({ "task": "no-such-task" })),
        422,
        "task",
    );
    refused(&post(addr, "/plan", &json!({ "task": 12 })), 422, "task");
    refused(
        &post(
            addr,
            "/plan",
            &json!({ "task": "easy-plate-to-cupboard", "method": "guess" }),
        ),
        422,
        "method",
    );
    refused(
        &post(
            addr,
            "/plan",
            &json!({ "task": "easy-plate-to-cupboard", "adapter": "nobody" }),
        ),
        422,
        "adapter",
    );
    refused(
        &post(
            addr,
            "/plan",
            &json!({ "task": "easy-plate-to-cupboard", "max_attempts": 0 }),
        ),
        422,
        "max_attempts",
    );
    refused(
        &post(addr, "/plan", &json!({ "tsk": "easy-plate-to-cupboard" })),
        422,
        "tsk",
    );
    refused(&post(addr, "/plan", &json!({})), 422, "task");
    let malformed = request(addr, "POST", "/plan", &[], b"{\"task\": ");
    assert_eq!(malformed.status, 400, "{}", malformed.body);
}

#[test]
fn bad_run_requests_are_refused_naming_the_field_and_oversized_bodies_with_413() {
    let s = serve();
    let addr = s.handle.addr();
    refused(
        &post(
            addr,
            "/runs",
            &json!({ "task": "easy-plate-to-cupboard", "seed": "three" }),
        ),
        422,
        "seed",
    );
    refused(
        &post(
            addr,
            "/runs",
            &json!({ "task": "easy-plate-to-cupboard", "seed": -1 }),
        ),
        422,
        "seed",
    );
    refused(
        &post(
            addr,
            "/runs",
            &json!({ "task": "easy-plate-to-cupboard", "noise": "on" }),
        ),
        422,
        "noise",
    );
    refused(
        &post(addr, "/runs", &json!({ "task": "nope" })),
        422,
        "task",
    );
    refused(
        &post(
            addr,
            "/runs",
            &json!({ "task": "easy-plate-to-cupboard", "instruction": "also" }),
        ),
        422,
        "instruction",
    );
    refused(&get(addr, "/runs/abc"), 422, "id");
    refused(&get(addr, "/runs/999"), 404, "id");
    assert_eq!(get(addr, "/runs").json(), json!([]), "nothing was started");

    let big = json!({ "task": "easy-plate-to-cupboard", "instruction": "x".repeat(32 * 1024) });
    let a = post(addr, "/runs", &big);
    assert_eq!(a.status, 413, "{}", a.body);
    assert!(says(&a, "larger"));
}

#[test]
fn beyond_loopback_a_token_is_required_and_checked_on_every_request() {
    let dir = tempfile::tempdir().expect("tempdir");
    let beyond = SocketAddr::from(([0, 0, 0, 0], 0));
    let err = Server::bind(
        ServeConfig {
            bind: beyond,
            token: None,
            body_limit: 1024,
        },
        Simulated::new(dir.path().join("runs.sqlite")),
    )
    .expect_err("no token");
    assert!(matches!(err, ServeError::TokenRequired { .. }), "{err}");
    assert!(err.to_string().contains("MOMASTAGE_SERVE_TOKEN"), "{err}");

    let s = serve_with(ServeConfig {
        bind: beyond,
        token: Some("open-sesame".to_owned()),
        body_limit: 1024,
    });
    let addr = SocketAddr::from(([127, 0, 0, 1], s.handle.addr().port()));
    for (headers, status) in [
        (vec![], 401),
        (vec![("authorization", "Bearer open-sesam")], 401),
        (vec![("authorization", "Bearer open-sesame-")], 401),
        (vec![("authorization", "Basic open-sesame")], 401),
        (vec![("authorization", "Bearer open-sesame")], 200),
    ] {
        let a = request(addr, "GET", "/plugins", &headers, b"");
        assert_eq!(a.status, status, "{headers:?}: {}", a.body);
        if status == 401 {
            refused(&a, 401, "authorization");
        }
    }
    // The dashboard's page and assets (the same bytes for everyone, no
    // data, no control) load without it, so a browser can ask for it.
    for path in DASHBOARD {
        assert_eq!(request(addr, "GET", path, &[], b"").status, 200, "{path}");
    }
    // The stop and a run start are refused as well without it.
    assert_eq!(request(addr, "POST", "/stop", &[], b"").status, 401);
    let start = json!({ "task": "easy-plate-to-cupboard" }).to_string();
    assert_eq!(
        request(addr, "POST", "/runs", &[], start.as_bytes()).status,
        401
    );
    assert_eq!(
        get_with(addr, "/runs", "open-sesame").json(),
        json!([]),
        "the refused start did not run"
    );
}

fn get_with(addr: SocketAddr, path: &str, token: &str) -> Answer {
    let auth = format!("Bearer {token}");
    request(addr, "GET", path, &[("authorization", auth.as_str())], b"")
}

#[test]
fn two_clients_stream_the_same_run_which_is_recorded_and_a_leaving_client_holds_nothing_up() {
    let s = serve();
    let addr = s.handle.addr();
    let started = post(
        addr,
        "/runs",
        &json!({ "task": "easy-plate-to-cupboard", "seed": 4 }),
    );
    assert_eq!(started.status, 202, "{}", started.body);
    let run = started.json();
    let id = run["id"].as_u64().expect("an id");
    assert_eq!(run["seed"], 4);

    let first = stream(addr, id);
    let second = stream(addr, id);
    // A third client reads two events and hangs up.
    let leaving = send(addr, "GET", &format!("/runs/{id}/events"), &[], b"");
    let early = read_events(leaving, 2);
    assert_eq!(early.len(), 2);

    let a = first.join().expect("first client");
    let b = second.join().expect("second client");
    assert_eq!(a, b, "both clients saw the same events");
    assert_eq!(early[..], a[..2]);
    let kinds: Vec<&str> = a.iter().map(|e| e.event.as_str()).collect();
    for kind in [
        "initial-state",
        "plan",
        "step-started",
        "step-finished",
        "state",
        "finished",
        "end",
    ] {
        assert!(kinds.contains(&kind), "{kind} in {kinds:?}");
    }
    assert_eq!(kinds.first(), Some(&"initial-state"));
    assert_eq!(kinds.last(), Some(&"end"));
    let ids: Vec<String> = a.iter().filter_map(|e| e.id.clone()).collect();
    let expected: Vec<String> = (0..a.len()).map(|i| i.to_string()).collect();
    assert_eq!(ids, expected, "every event once, in order");
    let end = &a.last().expect("end").data;
    assert_eq!(end["status"], "succeeded", "{end}");

    // A client that comes after the end still gets the whole run.
    let late = stream(addr, id).join().expect("late client");
    assert_eq!(late, a);

    let run = get(addr, &format!("/runs/{id}")).json();
    assert_eq!(run["status"], "succeeded");
    assert_eq!(run["ended"], true);
    let plan = run["plan"].as_array().expect("plan");
    let starts = kinds.iter().filter(|k| **k == "step-started").count();
    assert_eq!(starts, plan.len());
    assert_eq!(get(addr, "/runs").json()[0]["id"], id);

    // The run log has it, with the executor's events.
    let log_id = run["log_id"].as_i64().expect("recorded");
    let db = RunDb::open(&s.source.db).expect("run log");
    let (row, events, _) = db.show(log_id).expect("show").expect("the run");
    assert_eq!(row.status, "succeeded");
    let ours = ["initial-state", "plan", "state", "end"];
    let executor_events = kinds.iter().filter(|k| !ours.contains(k)).count();
    assert_eq!(events.len(), executor_events);

    let again = post(addr, &format!("/runs/{id}/cancel"), &json!({}));
    assert_eq!(again.status, 409, "{}", again.body);
}

#[test]
fn stop_stops_a_running_simulated_robot_while_a_slow_request_waits() {
    let s = serve();
    let addr = s.handle.addr();

    // A planning request held back in its session, as a slow one.
    let (release, gate) = mpsc::channel();
    let (told, holding) = mpsc::channel();
    *s.source.hold.lock().expect("hold") = Some(gate);
    *s.source.holding.lock().expect("holding") = Some(told);
    let slow = std::thread::spawn(move || {
        post(addr, "/plan", &json!({ "task": "easy-plate-to-cupboard" }))
    });
    holding
        .recv_timeout(Duration::from_secs(60))
        .expect("the slow request is under way");

    let run = post(
        addr,
        "/runs",
        &json!({ "task": "hard-rearrange-everything" }),
    )
    .json();
    let id = run["id"].as_u64().expect("an id");
    // Wait for a navigation step to be under way.
    wait_run(addr, id, |r| {
        r["node"]
            .as_str()
            .is_some_and(|n| n.starts_with("navigate-"))
            || r["ended"] == true
    });
    let stop = post(addr, "/stop", &json!({}));
    assert_eq!(stop.status, 200, "{}", stop.body);
    let stop = stop.json();
    assert!(
        !slow.is_finished(),
        "the stop did not wait for the slow request"
    );
    assert_eq!(stop["ok"], true, "{stop}");
    assert_eq!(stop["stopped"][0]["run"], id, "{stop}");
    let devices: Vec<&str> = stop["stopped"][0]["devices"]
        .as_array()
        .expect("devices")
        .iter()
        .filter_map(|d| d["device"].as_str())
        .collect();
    assert!(devices.contains(&"base"), "{devices:?}");

    let ended = wait_run(addr, id, |r| r["ended"] == true);
    assert_eq!(ended["status"], "cancelled", "{ended}");
    let plan_len = ended["plan"].as_array().expect("plan").len();
    let completed = ended["report"]["completed"]
        .as_array()
        .expect("completed")
        .len();
    assert!(
        completed < plan_len,
        "stopped before the end: {completed} of {plan_len}"
    );

    // The simulated base itself: commanded to stand, and standing.
    let sims = s.source.sims.lock().expect("sims");
    let sim = sims[0].get().expect("the run's simulation");
    // Robot time: the simulation runs on its virtual clock.
    sim.robot
        .sleep(Duration::from_millis(500), &CallControl::default())
        .expect("sleep");
    let base = sim.devices.base().truth();
    assert_eq!(base.target, (0.0, 0.0), "{base:?}");
    assert_eq!((base.linear, base.angular), (0.0, 0.0), "{base:?}");
    drop(sims);

    release.send(()).expect("release the slow request");
    let slow = slow.join().expect("slow request");
    assert_eq!(slow.status, 200, "{}", slow.body);
}

#[test]
fn a_run_cancelled_through_the_api_ends_cancelled() {
    let s = serve();
    let addr = s.handle.addr();
    let run = post(addr, "/runs", &json!({ "task": "hard-swap-stores" })).json();
    let id = run["id"].as_u64().expect("an id");
    wait_run(addr, id, |r| {
        r["position"].as_u64().is_some() || r["ended"] == true
    });
    let c = post(addr, &format!("/runs/{id}/cancel"), &json!({}));
    assert_eq!(c.status, 200, "{}", c.body);
    let ended = wait_run(addr, id, |r| r["ended"] == true);
    assert_eq!(ended["status"], "cancelled", "{ended}");
    let log_id = ended["log_id"].as_i64().expect("recorded");
    let db = RunDb::open(&s.source.db).expect("run log");
    assert_eq!(
        db.show(log_id).expect("show").expect("run").0.status,
        "cancelled"
    );
}

#[test]
fn the_openapi_document_lists_exactly_the_routes_served() {
    let s = serve();
    let addr = s.handle.addr();
    let served = get(addr, "/openapi.json");
    let doc = served.json();
    every_reference_resolves(&doc);
    assert_eq!(
        doc,
        serde_json::to_value(momastage_serve::openapi()).expect("doc")
    );
    // `serve --openapi` prints the same document; `tests/openapi` parses
    // that output into an independent OpenAPI model.
    let printed = std::process::Command::new(momastage_tests::host_binary())
        .args(["serve", "--openapi"])
        .output()
        .expect("the host runs");
    assert!(printed.status.success(), "{printed:?}");
    let printed: Value = serde_json::from_slice(&printed.stdout).expect("JSON");
    assert_eq!(printed, doc, "serve --openapi prints the served document");
    let run = post(addr, "/runs", &json!({ "task": "easy-plate-to-cupboard" })).json();
    let id = run["id"].as_u64().expect("id");
    wait_run(addr, id, |r| r["ended"] == true);

    let paths = doc["paths"].as_object().expect("paths");
    let mut seen = BTreeSet::new();
    for (path, ops) in paths {
        for method in ops.as_object().expect("operations").keys() {
            let concrete = path
                .replace(
                    "{id}",
                    if path.starts_with("/tasks") {
                        "easy-plate-to-cupboard"
                    } else {
                        "1"
                    },
                )
                .replace("{name}", "validity.svg");
            let a = request(addr, &method.to_uppercase(), &concrete, &[], b"");
            // A 404 of the route's own (no such run, no evaluation given)
            // is served; the router's own says "no route".
            assert!(
                a.status != 405 && !(a.status == 404 && a.body.contains("no route")),
                "{method} {path} is documented but not served: {} {}",
                a.status,
                a.body
            );
            seen.insert(format!("{} {path}", method.to_uppercase()));
        }
    }
    // And what is served is documented: the routes the tests above use.
    for route in [
        "GET /plugins",
        "GET /nodes",
        "GET /graph",
        "GET /graph/dot",
        "GET /scenes",
        "GET /scene",
        "GET /tasks",
        "GET /tasks/{id}",
        "POST /plan",
        "POST /verify",
        "POST /runs",
        "GET /runs",
        "GET /runs/{id}",
        "POST /runs/{id}/cancel",
        "GET /runs/{id}/events",
        "POST /stop",
        "GET /openapi.json",
        "GET /history",
        "GET /history/{id}",
        "GET /eval",
        "GET /eval/report.html",
        "GET /eval/plots/{name}",
    ] {
        assert!(seen.contains(route), "{route} is not documented: {seen:?}");
    }
    assert_eq!(seen.len(), 22, "{seen:?}");
    // The dashboard's page and assets are served but are not API routes:
    // the rule is that they, and only they, stay out of the document.
    for page in DASHBOARD {
        assert_eq!(get(addr, page).status, 200, "{page}");
        assert!(!paths.contains_key(*page), "{page} is in the API document");
    }
}

/// Every `$ref` of the document points at something in it. (Its parse into
/// an independent OpenAPI 3.1 model, with unique operation ids and declared
/// path parameters, is `tests/openapi`, which is built on its own so that
/// the model's dependencies never change the features the host's are
/// built with.)
fn every_reference_resolves(doc: &Value) {
    fn refs<'a>(v: &'a Value, out: &mut Vec<&'a str>) {
        match v {
            Value::Object(m) => {
                if let Some(Value::String(r)) = m.get("$ref") {
                    out.push(r);
                }
                m.values().for_each(|x| refs(x, out));
            }
            Value::Array(a) => a.iter().for_each(|x| refs(x, out)),
            _ => {}
        }
    }
    let mut all = Vec::new();
    refs(doc, &mut all);
    assert!(!all.is_empty(), "the document has no references at all");
    for r in all {
        let pointer = r
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("{r}: not a reference inside the document"));
        assert!(doc.pointer(pointer).is_some(), "{r} points at nothing");
    }
}

/// The dashboard's page and assets.
const DASHBOARD: &[&str] = &["/", "/assets/dashboard.js", "/assets/dashboard.css"];

#[test]
fn the_dashboard_is_served_from_the_binary_with_its_assets() {
    let s = serve();
    let addr = s.handle.addr();
    let page = get(addr, "/");
    assert_eq!(page.status, 200, "{}", page.body);
    assert!(
        page.content_type.starts_with("text/html"),
        "{}",
        page.content_type
    );
    for id in [
        "start-form",
        "stop",
        "graph",
        "steps",
        "plan",
        "trace",
        "state",
        "history",
        "eval",
    ] {
        assert!(
            page.body.contains(&format!("id=\"{id}\"")),
            "no #{id} in the page"
        );
    }
    // Everything the page loads is local.
    assert!(
        !page.body.contains("http://") && !page.body.contains("https://"),
        "{}",
        page.body
    );
    let script = get(addr, "/assets/dashboard.js");
    assert!(
        script.content_type.starts_with("text/javascript"),
        "{}",
        script.content_type
    );
    for route in ["/graph", "/tasks", "/runs", "/stop", "/history", "/eval"] {
        assert!(
            script.body.contains(&format!("\"{route}")),
            "the script never calls {route}"
        );
    }
    assert!(
        get(addr, "/assets/dashboard.css")
            .content_type
            .starts_with("text/css")
    );
    let missing = get(addr, "/assets/nothing.js");
    assert_eq!(missing.status, 404);
    assert!(says(&missing, "no route"));
}

#[test]
fn history_lists_the_run_log_and_gives_a_run_with_its_stored_events() {
    let s = serve();
    let addr = s.handle.addr();
    // Before any run, the log does not exist: a clear 404.
    let none = get(addr, "/history");
    assert_eq!(none.status, 404, "{}", none.body);
    assert!(says(&none, "no run has been recorded"));

    let run = post(
        addr,
        "/runs",
        &json!({ "task": "easy-plate-to-cupboard", "seed": 4 }),
    )
    .json();
    let id = run["id"].as_u64().expect("id");
    let ended = wait_run(addr, id, |r| r["ended"] == true);
    let log_id = ended["log_id"].as_i64().expect("recorded");

    let list = get(addr, "/history");
    assert_eq!(list.status, 200, "{}", list.body);
    let rows = list.json();
    let rows = rows.as_array().expect("rows");
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0]["id"], log_id);
    assert_eq!(rows[0]["task"], "easy-plate-to-cupboard");
    assert_eq!(rows[0]["status"], "succeeded");
    assert_eq!(rows[0]["seed"], 4);
    let filtered = get(addr, "/history?status=cancelled").json();
    assert_eq!(filtered.as_array().map(Vec::len), Some(0), "{filtered}");

    let one = get(addr, &format!("/history/{log_id}"));
    assert_eq!(one.status, 200, "{}", one.body);
    let one = one.json();
    assert_eq!(one["run"]["id"], log_id);
    assert_eq!(
        one["summary"]["end"]["end"], "succeeded",
        "{}",
        one["summary"]
    );
    // The stored events are those the live stream carried, in order.
    let db = RunDb::open(&s.source.db).expect("run log");
    let stored = db.events(log_id).expect("events");
    let events = one["events"].as_array().expect("events");
    assert_eq!(events.len(), stored.len());
    for (e, row) in events.iter().zip(&stored) {
        assert_eq!(e["seq"], row.seq);
        assert_eq!(e["kind"], row.kind.as_str());
        assert_eq!(e["data"]["event"], row.kind.as_str(), "{e}");
    }
    let steps: Vec<&str> = events
        .iter()
        .filter(|e| e["kind"] == "step-finished")
        .filter_map(|e| e["data"]["node"].as_str())
        .collect();
    let completed: Vec<&str> = ended["report"]["completed"]
        .as_array()
        .expect("completed")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(steps, completed);
    assert!(
        one["snapshots"].as_array().is_some_and(|s| !s.is_empty()),
        "{}",
        one["snapshots"]
    );

    refused(&get(addr, "/history/seven"), 422, "id");
    refused(&get(addr, "/history/999"), 404, "id");
    refused(&get(addr, "/history?limit=many"), 422, "limit");
    refused(&get(addr, "/history?colour=red"), 422, "colour");
}

/// A fixed evaluation report, as the CLI's results database gives one.
struct FixedEval;

impl momastage_serve::EvalSource for FixedEval {
    fn report(&self) -> Result<momastage_serve::EvalReport, String> {
        Ok(momastage_serve::EvalReport {
            report: json!({ "provenance": { "protocol": "smoke" }, "tables": [] }),
            page: "<!doctype html><h1>Evaluation: smoke</h1>".to_owned(),
            plots: vec![("validity.svg".to_owned(), "<svg id=\"v\"></svg>".to_owned())],
        })
    }
}

#[test]
fn eval_routes_serve_the_report_and_plots_or_say_how_to_give_one() {
    let s = serve();
    let addr = s.handle.addr();
    for path in ["/eval", "/eval/report.html", "/eval/plots/validity.svg"] {
        let a = get(addr, path);
        assert_eq!(a.status, 404, "{path}: {}", a.body);
        assert!(says(&a, "--eval"), "{}", a.body);
    }

    let s = serve_built(loopback(), |server| server.eval(FixedEval));
    let addr = s.handle.addr();
    let tables = get(addr, "/eval");
    assert_eq!(tables.status, 200, "{}", tables.body);
    let tables = tables.json();
    assert_eq!(tables["report"]["provenance"]["protocol"], "smoke");
    assert_eq!(tables["plots"], json!(["validity.svg"]));
    let page = get(addr, "/eval/report.html");
    assert!(
        page.content_type.starts_with("text/html"),
        "{}",
        page.content_type
    );
    assert!(page.body.contains("Evaluation: smoke"));
    let plot = get(addr, "/eval/plots/validity.svg");
    assert_eq!(plot.content_type, "image/svg+xml");
    assert_eq!(plot.body, "<svg id=\"v\"></svg>");
    let missing = get(addr, "/eval/plots/nothing.svg");
    refused(&missing, 404, "name");
    assert!(missing.body.contains("validity.svg"), "{}", missing.body);
}

fn host(args: &[&str]) -> std::process::Output {
    std::process::Command::new(momastage_tests::host_binary())
        .args(args)
        .env_remove("MOMASTAGE_SERVE_TOKEN")
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .output()
        .expect("momastage-host runs")
}

#[test]
fn the_cli_prints_the_graph_and_verifies_a_plan_file() {
    let plugins = plugins_dir();
    let plugins = plugins.to_str().expect("a UTF-8 path");
    let dot = host(&["graph", "--plugins", plugins]);
    assert!(
        dot.status.success(),
        "{}",
        String::from_utf8_lossy(&dot.stderr)
    );
    let dot = String::from_utf8_lossy(&dot.stdout);
    assert!(dot.starts_with("digraph ssg {"), "{dot}");
    let doc = host(&["graph", "--format", "json", "--plugins", plugins]);
    let doc: Value = serde_json::from_slice(&doc.stdout).expect("graph JSON");
    let ids: Vec<&str> = doc["nodes"]
        .as_array()
        .expect("nodes")
        .iter()
        .filter_map(|n| n["id"].as_str())
        .collect();
    assert!(
        ids.contains(&"navigate-from-dining-table-to-pantry"),
        "{ids:?}"
    );
    for id in &ids {
        assert!(dot.contains(&format!("\"{id}\"")), "{id} in the DOT");
    }

    let dir = tempfile::tempdir().expect("tempdir");
    let scene = momastage_scene::Scene::load("cobot-magic-kitchen").expect("scene");
    let gt = scene
        .task("easy-plate-to-cupboard")
        .expect("task")
        .ground_truth
        .join("\n");
    let good = dir.path().join("good.txt");
    std::fs::write(&good, &gt).expect("write");
    let ok = host(&[
        "verify",
        "--plan",
        good.to_str().expect("path"),
        "--plugins",
        plugins,
    ]);
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(text.starts_with("verified ("), "{text}");

    let bad = dir.path().join("bad.txt");
    let first = scene
        .task("easy-plate-to-cupboard")
        .expect("task")
        .ground_truth[0]
        .clone();
    std::fs::write(&bad, format!("{first}\n{first}\n")).expect("write");
    let refused = host(&[
        "verify",
        "--plan",
        bad.to_str().expect("path"),
        "--plugins",
        plugins,
        "--format",
        "json",
    ]);
    assert_eq!(refused.status.code(), Some(1));
    let v: Value = serde_json::from_slice(&refused.stdout).expect("verdict JSON");
    assert_eq!(v["ok"], false);
    assert_eq!(v["rejection"]["conflicts"][0]["step"], 2, "{v}");

    let missing = host(&["verify", "--plan", "/no/such/plan", "--plugins", plugins]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/no/such/plan"));
}

#[test]
fn the_cli_serves_and_refuses_to_bind_beyond_loopback_without_a_token() {
    let plugins = plugins_dir();
    let plugins = plugins.to_str().expect("a UTF-8 path");
    let refused = host(&["serve", "--bind", "0.0.0.0:0", "--plugins", plugins]);
    assert_eq!(refused.status.code(), Some(1));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("MOMASTAGE_SERVE_TOKEN"), "{err}");
    let no_eval = host(&[
        "serve",
        "--bind",
        "127.0.0.1:0",
        "--plugins",
        plugins,
        "--eval",
        "/no/such.sqlite",
    ]);
    assert_eq!(no_eval.status.code(), Some(1));
    let err = String::from_utf8_lossy(&no_eval.stderr);
    assert!(
        err.contains("--eval /no/such.sqlite: no such results database"),
        "{err}"
    );

    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("runs.sqlite");
    let mut child = std::process::Command::new(momastage_tests::host_binary())
        .args(["serve", "--bind", "127.0.0.1:0", "--plugins", plugins])
        .arg("--db")
        .arg(&db)
        .env_remove("MOMASTAGE_SERVE_TOKEN")
        .env("MOMASTAGE_CACHE_DIR", shared_cache())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("serve starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("the serving line");
    let addr: SocketAddr = line
        .strip_prefix("serving on http://")
        .and_then(|r| r.split_whitespace().next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("{line:?}"));
    let scene = get(addr, "/scene");
    let run = post(
        addr,
        "/runs",
        &json!({ "task": "easy-plate-to-cupboard", "noise": "sometimes" }),
    );
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(scene.json()["name"], "cobot-magic-kitchen");
    refused_noise(&run);
}

fn refused_noise(a: &Answer) {
    refused(a, 422, "noise");
    assert!(says(a, "sometimes"), "{}", a.body);
}
