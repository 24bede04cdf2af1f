//! Learned-policy back ends behind the `policy` capability: a policy
//! server on the robot's network, reached over plain HTTP, or a scripted
//! policy for simulation.
//!
//! Policies are named in the host configuration (see `momastage_config::policies`):
//!
//! ```toml
//! [policies.act-pick]              # a policy server (ACT, a VLA, …)
//! kind = "http"
//! endpoint = "http://192.168.1.20:8000/act"
//! timeout-ms = 2000                # default 5000
//! action-width = 14                # optional: every action must have 14 values
//!
//! [policies.reach-pre-grasp]       # simulation: joint-space interpolation
//! kind = "scripted"
//! target = [0.0, 0.9, -0.9, 0.0, 0.7, 0.0]
//! steps = 10                       # default 10
//! period-ms = 50                   # default 50
//!
//! [policies.wave]                  # simulation: a fixed chunk
//! kind = "scripted"
//! actions = [[0.1, 0.0], [0.2, 0.0], [0.1, 0.0]]
//! ```
//!
//! # The HTTP exchange
//!
//! The host POSTs the observation as JSON to `endpoint`:
//!
//! ```json
//! {"policy": "act-pick", "instruction": "pick the cup",
//!  "proprio": [0.0, 0.9],
//!  "images": [{"camera": "head", "width": 320, "height": 240,
//!              "encoding": "png", "data": "<base64>"}]}
//! ```
//!
//! and expects `200` with `{"period-ms": 20, "actions": [[…], …]}`
//! (`period_ms` is accepted too). Every action must have the same number of
//! finite values (`action-width` when configured) and there must be at
//! least one.
//!
//! # Errors
//!
//! A skill sees a `capability-error` whose message names the policy and
//! the endpoint:
//!
//! | what | error |
//! | --- | --- |
//! | no such policy | `invalid-argument`, listing the configured ones |
//! | server unreachable, connection refused, no answer within `timeout-ms` | `unavailable` |
//! | status 4xx (the server refused the observation) | `refused` |
//! | any other non-200 status, a malformed reply, wrong action width, an empty chunk | `fault` |
//! | a scripted policy given too few proprio values | `invalid-argument` |

use std::collections::BTreeMap;
use std::io::Read as _;
use std::time::Duration;

use crate::error::{Error, Result};

/// A problem with one policy table, in a sentence.
type Problem = String;

macro_rules! bail {
    ($($t:tt)*) => {
        return Err(format!($($t)*))
    };
}

use momastage_runtime::caps::{ActionChunk, CapabilityError, ImageEncoding, Observation};

pub use momastage_config::policies::{
    DEFAULT_PERIOD_MS, DEFAULT_STEPS, DEFAULT_TIMEOUT_MS, HttpPolicyConfig, PoliciesConfig,
    PolicyConfig, ScriptedPolicyConfig,
};

/// Most steps a scripted interpolation may have.
pub const MAX_STEPS: u32 = 10_000;
/// Largest reply body read from a policy server, bytes.
pub const MAX_REPLY_BYTES: u64 = 4 << 20;

#[derive(Debug, Clone)]
enum Backend {
    Http {
        endpoint: reqwest::Url,
        timeout: Duration,
        width: Option<usize>,
    },
    Fixed {
        period_ms: u32,
        actions: Vec<Vec<f64>>,
    },
    Interpolate {
        period_ms: u32,
        target: Vec<f64>,
        steps: u32,
    },
}

/// The configured policies, ready to run.
#[derive(Debug, Clone, Default)]
pub struct Policies {
    by_name: BTreeMap<String, Backend>,
}

fn check_rows(rows: &[Vec<f64>], width: Option<usize>) -> Result<usize, String> {
    let Some(first) = rows.first() else {
        return Err("the chunk has no actions".to_owned());
    };
    let w = width.unwrap_or(first.len());
    if w == 0 {
        return Err("actions have no values".to_owned());
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != w {
            return Err(format!(
                "action {i} has {} values, expected {w}{}",
                row.len(),
                if width.is_some() {
                    " (action-width)"
                } else {
                    " like action 0"
                }
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(format!("action {i} value {j} is not a finite number"));
        }
    }
    Ok(w)
}

impl Policies {
    /// Check every table and prepare the back ends.
    ///
    /// # Errors
    /// The first table that is unusable, named `policies.<name>`, with the
    /// reason.
    pub fn from_config(config: &PoliciesConfig) -> Result<Policies> {
        let mut by_name = BTreeMap::new();
        for (name, cfg) in config {
            let backend = Self::backend(cfg).map_err(|problem| Error::Policy {
                name: name.clone(),
                problem,
            })?;
            by_name.insert(name.clone(), backend);
        }
        Ok(Policies { by_name })
    }

    fn backend(cfg: &PolicyConfig) -> std::result::Result<Backend, Problem> {
        match cfg {
            PolicyConfig::Http(h) => {
                let endpoint = reqwest::Url::parse(&h.endpoint)
                    .map_err(|e| format!("endpoint {:?} is not a URL: {e}", h.endpoint))?;
                if endpoint.scheme() != "http" {
                    bail!(
                        "endpoint {}: only plain http is supported (policy servers sit on the robot's network)",
                        h.endpoint
                    );
                }
                if endpoint.host_str().is_none_or(str::is_empty) {
                    bail!("endpoint {} names no host", h.endpoint);
                }
                if h.timeout_ms == 0 {
                    bail!("timeout-ms must be more than 0");
                }
                if h.action_width == Some(0) {
                    bail!("action-width must be more than 0");
                }
                Ok(Backend::Http {
                    endpoint,
                    timeout: Duration::from_millis(h.timeout_ms),
                    width: h.action_width,
                })
            }
            PolicyConfig::Scripted(s) => {
                if s.period_ms == 0 {
                    bail!("period-ms must be more than 0");
                }
                match (&s.actions, &s.target) {
                    (Some(rows), None) => {
                        check_rows(rows, s.action_width).map_err(|e| format!("actions: {e}"))?;
                        Ok(Backend::Fixed {
                            period_ms: s.period_ms,
                            actions: rows.clone(),
                        })
                    }
                    (None, Some(target)) => {
                        check_rows(std::slice::from_ref(target), s.action_width)
                            .map_err(|e| format!("target: {e}"))?;
                        if !(1..=MAX_STEPS).contains(&s.steps) {
                            bail!("steps must be between 1 and {MAX_STEPS}, not {}", s.steps);
                        }
                        Ok(Backend::Interpolate {
                            period_ms: s.period_ms,
                            target: target.clone(),
                            steps: s.steps,
                        })
                    }
                    (Some(_), Some(_)) => bail!("give either actions or target, not both"),
                    (None, None) => {
                        bail!("give actions (a fixed chunk) or target (an interpolation)")
                    }
                }
            }
        }
    }

    /// The configured policy names.
    #[must_use]
    pub fn names(&self) -> Vec<String> {
        self.by_name.keys().cloned().collect()
    }

    /// Whether no policy is configured.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.by_name.is_empty()
    }

    /// Run policy `name` once on `obs`.
    ///
    /// # Errors
    /// As the module documentation's table says.
    pub fn run(&self, name: &str, obs: &Observation) -> Result<ActionChunk, CapabilityError> {
        let Some(backend) = self.by_name.get(name) else {
            return Err(CapabilityError::InvalidArgument(
                if self.by_name.is_empty() {
                    format!(
                        "no policy named {name:?}: no policies are configured (add [policies.{name}] to the host configuration)"
                    )
                } else {
                    format!(
                        "no policy named {name:?}; configured: {}",
                        self.names().join(", ")
                    )
                },
            ));
        };
        match backend {
            Backend::Fixed { period_ms, actions } => Ok(ActionChunk {
                period_ms: *period_ms,
                actions: actions.clone(),
            }),
            Backend::Interpolate {
                period_ms,
                target,
                steps,
            } => interpolate(name, obs, target, *steps, *period_ms),
            Backend::Http {
                endpoint,
                timeout,
                width,
            } => http_run(name, endpoint, *timeout, *width, obs),
        }
    }
}

fn interpolate(
    name: &str,
    obs: &Observation,
    target: &[f64],
    steps: u32,
    period_ms: u32,
) -> Result<ActionChunk, CapabilityError> {
    let n = target.len();
    let Some(start) = obs.proprio.get(..n) else {
        return Err(CapabilityError::InvalidArgument(format!(
            "policy {name} starts from the first {n} proprio values; the observation has {}",
            obs.proprio.len()
        )));
    };
    if let Some(i) = start.iter().position(|v| !v.is_finite()) {
        return Err(CapabilityError::InvalidArgument(format!(
            "policy {name}: proprio value {i} is not a finite number"
        )));
    }
    let actions = (1..=steps)
        .map(|k| {
            let f = f64::from(k) / f64::from(steps);
            start
                .iter()
                .zip(target)
                .map(|(a, b)| if k == steps { *b } else { a + (b - a) * f })
                .collect()
        })
        .collect();
    Ok(ActionChunk { period_ms, actions })
}

/// Standard base64 with padding.
fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= chunk.len() {
                out.push(char::from(ALPHABET[((n >> shift) & 63) as usize]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

fn encoding_name(e: ImageEncoding) -> &'static str {
    match e {
        ImageEncoding::Png => "png",
        ImageEncoding::Jpeg => "jpeg",
        ImageEncoding::Rgb8 => "rgb8",
    }
}

/// The request body for policy `name`.
fn observation_json(name: &str, obs: &Observation) -> serde_json::Value {
    let images: Vec<serde_json::Value> = obs
        .images
        .iter()
        .map(|i| {
            serde_json::json!({
                "camera": i.camera,
                "width": i.width,
                "height": i.height,
                "encoding": encoding_name(i.encoding),
                "data": base64(&i.data),
            })
        })
        .collect();
    serde_json::json!({
        "policy": name,
        "instruction": obs.instruction,
        "proprio": obs.proprio,
        "images": images,
    })
}

#[derive(Debug, serde::Deserialize)]
struct Reply {
    #[serde(alias = "period_ms", rename = "period-ms")]
    period_ms: u32,
    actions: Vec<Vec<f64>>,
}

fn http_run(
    name: &str,
    endpoint: &reqwest::Url,
    timeout: Duration,
    width: Option<usize>,
    obs: &Observation,
) -> Result<ActionChunk, CapabilityError> {
    let body = observation_json(name, obs);
    // The blocking client runs its own event loop; keeping it on a thread
    // of its own keeps it clear of any runtime the caller may be inside.
    let exchange = std::thread::scope(|s| {
        s.spawn(|| exchange(name, endpoint, timeout, &body))
            .join()
            .unwrap_or_else(|_| {
                Err(CapabilityError::Fault(format!(
                    "policy {name} at {endpoint}: the HTTP client failed"
                )))
            })
    })?;
    let reply: Reply = serde_json::from_slice(&exchange).map_err(|e| {
        CapabilityError::Fault(format!(
            "policy {name} at {endpoint}: malformed reply ({e}); expected {{\"period-ms\": …, \"actions\": [[…], …]}}"
        ))
    })?;
    if reply.period_ms == 0 {
        return Err(CapabilityError::Fault(format!(
            "policy {name} at {endpoint}: period-ms is 0"
        )));
    }
    check_rows(&reply.actions, width)
        .map_err(|e| CapabilityError::Fault(format!("policy {name} at {endpoint}: {e}")))?;
    Ok(ActionChunk {
        period_ms: reply.period_ms,
        actions: reply.actions,
    })
}

/// POST `body`, return the reply body of a 200.
fn exchange(
    name: &str,
    endpoint: &reqwest::Url,
    timeout: Duration,
    body: &serde_json::Value,
) -> Result<Vec<u8>, CapabilityError> {
    let at = || format!("policy {name} at {endpoint}");
    let client = reqwest::blocking::Client::builder()
        .timeout(timeout)
        .connect_timeout(timeout)
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .map_err(|e| CapabilityError::Fault(format!("{}: no HTTP client: {e}", at())))?;
    let transport = |e: reqwest::Error| {
        if e.is_timeout() {
            CapabilityError::Unavailable(format!(
                "{}: no answer within {} ms",
                at(),
                timeout.as_millis()
            ))
        } else if e.is_connect() {
            CapabilityError::Unavailable(format!("{}: cannot connect: {}", at(), root(&e)))
        } else {
            CapabilityError::Unavailable(format!("{}: {}", at(), root(&e)))
        }
    };
    let response = client
        .post(endpoint.clone())
        .json(body)
        .send()
        .map_err(transport)?;
    let status = response.status();
    if response
        .content_length()
        .is_some_and(|n| n > MAX_REPLY_BYTES)
    {
        return Err(CapabilityError::Fault(format!(
            "{}: the reply is larger than {MAX_REPLY_BYTES} bytes",
            at()
        )));
    }
    let mut bytes = Vec::new();
    response
        .take(MAX_REPLY_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| CapabilityError::Unavailable(format!("{}: reading the reply: {e}", at())))?;
    if bytes.len() as u64 > MAX_REPLY_BYTES {
        return Err(CapabilityError::Fault(format!(
            "{}: the reply is larger than {MAX_REPLY_BYTES} bytes",
            at()
        )));
    }
    if status != reqwest::StatusCode::OK {
        let snippet: String = String::from_utf8_lossy(&bytes)
            .chars()
            .take(200)
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        let msg = format!("{}: HTTP {status}: {}", at(), snippet.trim());
        return Err(if status.is_client_error() {
            CapabilityError::Refused(msg)
        } else {
            CapabilityError::Fault(msg)
        });
    }
    Ok(bytes)
}

/// The innermost cause of an error, in one line.
fn root(e: &(dyn std::error::Error + 'static)) -> String {
    let mut cur = e;
    while let Some(next) = cur.source() {
        cur = next;
    }
    cur.to_string()
}

#[cfg(test)]
mod tests {
    use std::io::{BufRead as _, BufReader, Write as _};
    use std::net::TcpListener;

    use super::*;
    use momastage_runtime::caps::Image;

    fn parse(text: &str) -> anyhow::Result<Policies> {
        let cfg: PoliciesConfig = toml::from_str(text)?;
        Ok(Policies::from_config(&cfg)?)
    }

    fn obs(proprio: Vec<f64>) -> Observation {
        Observation {
            instruction: "pick the cup".to_owned(),
            images: vec![Image {
                camera: "head".to_owned(),
                width: 1,
                height: 1,
                encoding: ImageEncoding::Rgb8,
                data: vec![1, 2, 3],
            }],
            proprio,
        }
    }

    /// A one-shot HTTP server: answers the first request with `status` and
    /// `body` after `delay`; hands back the request's path and JSON body.
    fn serve(
        status: &'static str,
        body: &'static str,
        delay: Duration,
    ) -> (String, std::thread::JoinHandle<(String, serde_json::Value)>) {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = listener.local_addr().expect("addr");
        let handle = std::thread::spawn(move || {
            let (stream, _) = listener.accept().expect("accept");
            let mut reader = BufReader::new(stream.try_clone().expect("clone"));
            let mut line = String::new();
            reader.read_line(&mut line).expect("request line");
            let path = line.split_whitespace().nth(1).unwrap_or("").to_owned();
            let mut length = 0usize;
            loop {
                let mut h = String::new();
                reader.read_line(&mut h).expect("header");
                if h.trim().is_empty() {
                    break;
                }
                if let Some((k, v)) = h.split_once(':')
                    && k.eq_ignore_ascii_case("content-length")
                {
                    length = v.trim().parse().expect("length");
                }
            }
            let mut buf = vec![0; length];
            reader.read_exact(&mut buf).expect("body");
            std::thread::sleep(delay);
            let mut stream = stream;
            let _ = write!(
                stream,
                "HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = stream.flush();
            (path, serde_json::from_slice(&buf).unwrap_or_default())
        });
        (format!("http://{addr}/act"), handle)
    }

    fn http_policies(endpoint: &str, extra: &str) -> Policies {
        parse(&format!(
            "[act]\nkind = \"http\"\nendpoint = \"{endpoint}\"\n{extra}"
        ))
        .expect("config")
    }

    #[test]
    fn the_http_client_posts_the_observation_and_reads_the_chunk() {
        let (url, server) = serve(
            "200 OK",
            r#"{"period-ms": 20, "actions": [[0.1, 0.2], [0.3, 0.4]], "note": "extra fields pass"}"#,
            Duration::ZERO,
        );
        let p = http_policies(&url, "action-width = 2\ntimeout-ms = 5000");
        let chunk = p.run("act", &obs(vec![0.5, 0.6])).expect("chunk");
        assert_eq!(chunk.period_ms, 20);
        assert_eq!(chunk.actions, vec![vec![0.1, 0.2], vec![0.3, 0.4]]);
        let (path, sent) = server.join().expect("server");
        assert_eq!(path, "/act");
        assert_eq!(sent["policy"], "act");
        assert_eq!(sent["instruction"], "pick the cup");
        assert_eq!(sent["proprio"], serde_json::json!([0.5, 0.6]));
        assert_eq!(sent["images"][0]["camera"], "head");
        assert_eq!(sent["images"][0]["encoding"], "rgb8");
        assert_eq!(sent["images"][0]["data"], "AQID");
    }

    /// Status line, reply body, extra configuration, the error kind wanted
    /// and a phrase its message must contain.
    type Case = (
        &'static str,
        &'static str,
        &'static str,
        fn(&CapabilityError) -> bool,
        &'static str,
    );

    #[test]
    fn http_failures_map_onto_capability_errors() {
        let cases: [Case; 5] = [
            (
                "500 Internal Server Error",
                "model crashed",
                "",
                |e| matches!(e, CapabilityError::Fault(_)),
                "HTTP 500",
            ),
            (
                "422 Unprocessable Entity",
                "bad image",
                "",
                |e| matches!(e, CapabilityError::Refused(_)),
                "bad image",
            ),
            (
                "200 OK",
                "{\"actions\": oops",
                "",
                |e| matches!(e, CapabilityError::Fault(_)),
                "malformed reply",
            ),
            (
                "200 OK",
                r#"{"period_ms": 20, "actions": [[0.1, 0.2, 0.3]]}"#,
                "action-width = 2",
                |e| matches!(e, CapabilityError::Fault(_)),
                "action 0 has 3 values, expected 2",
            ),
            (
                "200 OK",
                r#"{"period-ms": 20, "actions": []}"#,
                "",
                |e| matches!(e, CapabilityError::Fault(_)),
                "no actions",
            ),
        ];
        for (status, body, extra, kind, text) in cases {
            let (url, server) = serve(status, body, Duration::ZERO);
            let err = http_policies(&url, extra)
                .run("act", &obs(vec![]))
                .expect_err(status);
            assert!(kind(&err), "{status} {body}: {err:?}");
            let msg = format!("{err:?}");
            assert!(msg.contains(text) && msg.contains(&url), "{msg}");
            server.join().expect("server");
        }
    }

    #[test]
    fn an_absent_or_silent_server_is_unavailable() {
        // Nothing listens on a port that was just released.
        let port = TcpListener::bind("127.0.0.1:0")
            .expect("bind")
            .local_addr()
            .expect("addr")
            .port();
        let url = format!("http://127.0.0.1:{port}/act");
        let err = http_policies(&url, "")
            .run("act", &obs(vec![]))
            .expect_err("refused");
        match &err {
            CapabilityError::Unavailable(m) => {
                assert!(m.contains("cannot connect") && m.contains(&url), "{m}");
            }
            other => panic!("{other:?}"),
        }
        let (url, server) = serve("200 OK", "{}", Duration::from_millis(800));
        let err = http_policies(&url, "timeout-ms = 150")
            .run("act", &obs(vec![]))
            .expect_err("too slow");
        match &err {
            CapabilityError::Unavailable(m) => {
                assert!(m.contains("no answer within 150 ms"), "{m}");
            }
            other => panic!("{other:?}"),
        }
        let _ = server.join();
    }

    #[test]
    fn the_scripted_policy_interpolates_from_the_joints() {
        let p = parse(
            "[reach]\nkind = \"scripted\"\ntarget = [1.0, -1.0]\nsteps = 4\nperiod-ms = 30\n\
             [wave]\nkind = \"scripted\"\nactions = [[0.5], [0.25]]\n",
        )
        .expect("config");
        assert_eq!(p.names(), ["reach", "wave"]);
        let chunk = p.run("reach", &obs(vec![0.0, 1.0, 9.0])).expect("chunk");
        assert_eq!(chunk.period_ms, 30);
        assert_eq!(
            chunk.actions,
            vec![
                vec![0.25, 0.5],
                vec![0.5, 0.0],
                vec![0.75, -0.5],
                vec![1.0, -1.0]
            ]
        );
        assert_eq!(
            chunk.actions,
            p.run("reach", &obs(vec![0.0, 1.0, 9.0]))
                .expect("again")
                .actions,
            "deterministic"
        );
        let wave = p.run("wave", &obs(vec![])).expect("chunk");
        assert_eq!(
            (wave.period_ms, wave.actions),
            (DEFAULT_PERIOD_MS, vec![vec![0.5], vec![0.25]])
        );
        match p.run("reach", &obs(vec![0.0])) {
            Err(CapabilityError::InvalidArgument(m)) => {
                assert!(m.contains("reach") && m.contains("first 2"), "{m}");
            }
            other => panic!("{other:?}"),
        }
        match p.run("grasp", &obs(vec![])) {
            Err(CapabilityError::InvalidArgument(m)) => {
                assert!(m.contains("\"grasp\"") && m.contains("reach, wave"), "{m}");
            }
            other => panic!("{other:?}"),
        }
        match Policies::default().run("grasp", &obs(vec![])) {
            Err(CapabilityError::InvalidArgument(m)) => {
                assert!(m.contains("[policies.grasp]"), "{m}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_tables_are_refused_by_name() {
        for (text, wanted) in [
            (
                "[a]\nkind = \"http\"\nendpoint = \"https://x/act\"\n",
                "plain http",
            ),
            (
                "[a]\nkind = \"http\"\nendpoint = \"not a url\"\n",
                "not a URL",
            ),
            (
                "[a]\nkind = \"http\"\nendpoint = \"http://x/\"\ntimeout-ms = 0\n",
                "timeout-ms",
            ),
            ("[a]\nkind = \"scripted\"\n", "give actions"),
            (
                "[a]\nkind = \"scripted\"\nactions = [[1.0], [1.0, 2.0]]\n",
                "action 1 has 2 values",
            ),
            (
                "[a]\nkind = \"scripted\"\ntarget = [1.0]\nactions = [[1.0]]\n",
                "not both",
            ),
            (
                "[a]\nkind = \"scripted\"\ntarget = [1.0]\nsteps = 0\n",
                "steps",
            ),
            (
                "[a]\nkind = \"scripted\"\ntarget = [1.0]\naction-width = 2\n",
                "expected 2",
            ),
        ] {
            let err = format!("{:#}", parse(text).expect_err(text));
            assert!(
                err.contains("policies.a") && err.contains(wanted),
                "{text}: {err}"
            );
        }
        for text in [
            "[a]\nkind = \"magic\"\n",
            "[a]\nkind = \"http\"\nendpoint = \"http://x/\"\nretries = 3\n",
        ] {
            assert!(toml::from_str::<PoliciesConfig>(text).is_err(), "{text}");
        }
    }

    #[test]
    fn base64_matches_the_standard_alphabet() {
        for (raw, enc) in [
            (&b""[..], ""),
            (b"f", "Zg=="),
            (b"fo", "Zm8="),
            (b"foo", "Zm9v"),
            (b"foobar", "Zm9vYmFy"),
            (&[0xff, 0xfe, 0xfd], "//79"),
        ] {
            assert_eq!(base64(raw), enc);
        }
    }
}
