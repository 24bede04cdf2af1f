//! The dashboard in a real browser: headless Chromium driven through
//! chromedriver's WebDriver HTTP API. The page starts a long run from its
//! form, shows its steps live and moves the graph's highlight, and its
//! stop button stops the simulated base and ends the run `cancelled`.
//!
//! Chromium and chromedriver are found at `/usr/bin/chromium` and
//! `/usr/bin/chromedriver` (or `$MOMASTAGE_CHROMIUM`,
//! `$MOMASTAGE_CHROMEDRIVER`). `cargo xtask test` installs them when they
//! are missing; elsewhere a missing browser fails the test, saying how to
//! install it, unless `MOMASTAGE_BROWSER_TEST=skip`. A screenshot of the
//! page is saved to `<target>/artifacts/dashboard.png`.

use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine as _;
use momastage_runtime::caps::Robot as _;
use serde_json::{Value, json};

use momastage_serve::ServeConfig;

use crate::serve::{get, request, serve, serve_with};

/// How long any condition on the page is waited for.
const PATIENCE: Duration = Duration::from_secs(90);

fn tool(var: &str, default: &str) -> PathBuf {
    std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from)
}

/// The browser and its driver, or `None` when the test is told to skip
/// without them.
fn browser() -> Option<(PathBuf, PathBuf)> {
    let chromium = tool("MOMASTAGE_CHROMIUM", "/usr/bin/chromium");
    let driver = tool("MOMASTAGE_CHROMEDRIVER", "/usr/bin/chromedriver");
    if chromium.is_file() && driver.is_file() {
        return Some((chromium, driver));
    }
    let missing = format!(
        "the dashboard's browser test needs Chromium and chromedriver ({} and {}): install them \
         with `apt-get install chromium chromium-driver` (Debian), or run `cargo xtask test`, \
         which installs them; set MOMASTAGE_CHROMIUM / MOMASTAGE_CHROMEDRIVER for other paths, \
         or MOMASTAGE_BROWSER_TEST=skip to skip this test",
        chromium.display(),
        driver.display()
    );
    if std::env::var("MOMASTAGE_BROWSER_TEST").is_ok_and(|v| v == "skip") {
        eprintln!("skipped: {missing}");
        return None;
    }
    panic!("{missing}");
}

/// chromedriver on a port of its own, killed when dropped.
struct Driver {
    child: Child,
    addr: SocketAddr,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Driver {
    fn start(path: &Path) -> Driver {
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let child = Command::new(path)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("chromedriver {} does not start: {e}", path.display()));
        let driver = Driver {
            child,
            addr: SocketAddr::from(([127, 0, 0, 1], port)),
        };
        wait_for("chromedriver to be ready", || {
            std::net::TcpStream::connect(driver.addr).is_ok()
                && driver.call("GET", "/status", None)["value"]["ready"] == true
        });
        driver
    }

    /// One WebDriver command; its answer's JSON.
    fn call(&self, method: &str, path: &str, body: Option<&Value>) -> Value {
        let (status, v) = self.answer(method, path, body);
        assert!(status < 300, "WebDriver {method} {path}: {status} {v}");
        v
    }

    /// One WebDriver command; its status and JSON, whatever the status.
    fn answer(&self, method: &str, path: &str, body: Option<&Value>) -> (u16, Value) {
        let bytes = body.map(Value::to_string).unwrap_or_default();
        let a = request(self.addr, method, path, &[], bytes.as_bytes());
        let v: Value = serde_json::from_str(&a.body)
            .unwrap_or_else(|e| panic!("WebDriver {method} {path}: not JSON ({e}): {}", a.body));
        (a.status, v)
    }
}

/// A browser session.
struct Browser<'d> {
    driver: &'d Driver,
    session: String,
}

impl Drop for Browser<'_> {
    fn drop(&mut self) {
        let path = format!("/session/{}", self.session);
        let _ = request(self.driver.addr, "DELETE", &path, &[], b"");
    }
}

impl<'d> Browser<'d> {
    fn open(driver: &'d Driver, chromium: &Path) -> Browser<'d> {
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", "--window-size=1440,1400"],
            },
        }}});
        let v = driver.call("POST", "/session", Some(&caps));
        let session = v["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {v}"))
            .to_owned();
        Browser { driver, session }
    }

    fn call(&self, method: &str, path: &str, body: Option<&Value>) -> Value {
        let path = format!("/session/{}{path}", self.session);
        self.driver.call(method, &path, body)["value"].take()
    }

    fn go(&self, url: &str) {
        self.call("POST", "/url", Some(&json!({ "url": url })));
    }

    /// The value of `script` (a function body) run in the page.
    fn eval(&self, script: &str) -> Value {
        self.call(
            "POST",
            "/execute/sync",
            Some(&json!({ "script": script, "args": [] })),
        )
    }

    /// Click the element `css` names. The page re-renders parts of itself
    /// as events arrive (the history table after a run ends): an element
    /// replaced between being found and clicked is found again.
    fn click(&self, css: &str) {
        for _ in 0..20 {
            let found = self.call(
                "POST",
                "/element",
                Some(&json!({ "using": "css selector", "value": css })),
            );
            let id = found
                .as_object()
                .and_then(|o| o.values().next())
                .and_then(Value::as_str)
                .unwrap_or_else(|| panic!("no element {css}: {found}"))
                .to_owned();
            let path = format!("/session/{}/element/{id}/click", self.session);
            let (status, v) = self.driver.answer("POST", &path, Some(&json!({})));
            if status < 300 {
                return;
            }
            assert_eq!(
                v["value"]["error"], "stale element reference",
                "WebDriver click {css}: {status} {v}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("{css} was replaced every time it was clicked");
    }

    fn screenshot(&self) -> Vec<u8> {
        let b64 = self.call("GET", "/screenshot", None);
        base64::engine::general_purpose::STANDARD
            .decode(b64.as_str().expect("a base64 screenshot"))
            .expect("base64")
    }

    /// Wait until `script` returns something truthy; returns it.
    fn wait(&self, what: &str, script: &str) -> Value {
        let mut last = Value::Null;
        wait_for(what, || {
            last = self.eval(script);
            !matches!(&last, Value::Null | Value::Bool(false))
                && last != json!(0)
                && last != json!("")
        });
        last
    }
}

fn wait_for(what: &str, mut until: impl FnMut() -> bool) {
    let start = Instant::now();
    while !until() {
        assert!(start.elapsed() < PATIENCE, "waited too long for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn artifacts() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| momastage_tests::root().join("target"), PathBuf::from)
        .join("artifacts")
}

#[test]
fn the_dashboard_starts_a_run_shows_it_live_and_its_stop_button_stops_the_robot() {
    let Some((chromium, driver_path)) = browser() else {
        return;
    };
    let s = serve();
    let addr = s.handle.addr();
    let driver = Driver::start(&driver_path);
    let page = Browser::open(&driver, &chromium);
    page.go(&format!("http://{addr}/"));
    page.wait(
        "the catalogue",
        "return document.body.dataset.ready === 'true';",
    );
    let nodes = page.eval("return document.querySelectorAll('#graph g.node').length;");
    let graph_nodes = get(addr, "/nodes").json();
    assert_eq!(
        nodes,
        graph_nodes.as_array().map_or(0, Vec::len),
        "every node drawn"
    );

    // Start the long task from the form.
    page.click("#task option[value='hard-rearrange-everything']");
    page.click("#start");
    let run = page.wait(
        "the run to start",
        "return document.getElementById('run-title').dataset.run;",
    );
    let id: u64 = run.as_str().and_then(|r| r.parse().ok()).expect("a run id");

    // Steps appear as they run, and the highlight moves from node to node.
    page.wait(
        "the verified plan",
        "return document.querySelectorAll('#plan li').length > 0 && document.getElementById('plan-verdict').textContent === 'verified';",
    );
    page.wait(
        "two steps and a highlight that moved",
        "const g = document.getElementById('graph'); \
         return document.querySelectorAll('#steps li.step').length >= 2 \
             && Number(g.dataset.moves) >= 2 \
             && document.querySelectorAll('#graph g.node.current').length === 1 \
             && g.dataset.current === document.querySelector('#steps li.step:last-child').dataset.node;",
    );
    let finished =
        page.eval("return document.querySelectorAll('#steps li[data-outcome=ok]').length;");
    assert!(
        finished.as_u64().is_some_and(|n| n >= 1),
        "a finished step is shown: {finished}"
    );
    let shown_state =
        page.eval("return document.querySelector('#state [data-field=region]').textContent;");
    assert!(
        shown_state.as_str().is_some_and(|r| !r.is_empty()),
        "{shown_state}"
    );
    // The offline planner's first proposal verified: nothing was rejected.
    let rejected =
        page.eval("return document.querySelectorAll('#incidents li[data-kind=rejected]').length;");
    assert_eq!(rejected, json!(0), "an accepted proposal shown as rejected");
    let live = get(addr, &format!("/runs/{id}")).json();
    assert_eq!(live["ended"], false, "the run is still under way: {live}");

    std::fs::create_dir_all(artifacts()).expect("artifacts folder");
    let shot = artifacts().join("dashboard.png");
    std::fs::write(&shot, page.screenshot()).expect("write the screenshot");
    eprintln!("the dashboard's screenshot: {}", shot.display());

    page.click("#stop");
    page.wait(
        "the run to end cancelled on the page",
        "return document.getElementById('run-status').dataset.status === 'cancelled';",
    );
    let ended = crate::serve::wait_run(addr, id, |r| r["ended"] == true);
    assert_eq!(ended["status"], "cancelled", "{ended}");
    let notice = page.eval("return document.getElementById('notice').textContent;");
    assert!(
        notice
            .as_str()
            .is_some_and(|n| n.contains(&format!("stopped run {id}"))),
        "{notice}"
    );

    // The simulated base itself: commanded to stand, and standing once it
    // has had the robot time to ramp down (the simulation runs on its
    // virtual clock, which nothing else advances once the run has ended).
    let base = {
        let sims = s.source.sims.lock().expect("sims");
        let sim = sims[0].get().expect("the run's simulation");
        sim.robot
            .sleep(
                Duration::from_millis(500),
                &momastage_runtime::caps::CallControl::default(),
            )
            .expect("sleep");
        sim.devices.base().truth()
    };
    assert_eq!(base.target, (0.0, 0.0), "{base:?}");
    assert_eq!((base.linear, base.angular), (0.0, 0.0), "{base:?}");

    // The same run replayed from the run log renders its steps again.
    let log_id = ended["log_id"].as_i64().expect("recorded");
    page.eval("refreshHistory(); return true;");
    page.wait(
        "the run in the history",
        &format!("return document.querySelector('#history tr[data-run=\"{log_id}\"] button.replay') !== null;"),
    );
    page.click(&format!("#history tr[data-run='{log_id}'] button.replay"));
    page.wait(
        "the replay",
        "return document.getElementById('run-title').textContent.startsWith('replay of logged run') \
             && document.querySelectorAll('#steps li.step').length >= 2;",
    );
}

#[test]
fn beyond_loopback_the_dashboard_asks_for_the_token_and_sends_it_on_every_request() {
    let Some((chromium, driver_path)) = browser() else {
        return;
    };
    let s = serve_with(ServeConfig {
        bind: SocketAddr::from(([0, 0, 0, 0], 0)),
        token: Some("open-sesame".to_owned()),
        body_limit: 16 * 1024,
    });
    let addr = SocketAddr::from(([127, 0, 0, 1], s.handle.addr().port()));
    let driver = Driver::start(&driver_path);
    let page = Browser::open(&driver, &chromium);
    page.go(&format!("http://{addr}/"));
    // The page loads; the API refuses it; it asks.
    page.wait(
        "the token form",
        "return !document.getElementById('token-form').hidden \
             && document.getElementById('token-why').textContent.includes('needs an access token');",
    );
    let ready = page.eval("return document.body.dataset.ready === 'true';");
    assert_eq!(ready, json!(false), "nothing was read without the token");

    // A wrong token is refused and said to be.
    let submit = |token: &str| {
        page.eval(&format!(
            "document.getElementById('token').value = {}; \
             document.getElementById('token-form').requestSubmit(); return true;",
            json!(token)
        ));
    };
    submit("open-sesam");
    page.wait(
        "the wrong token refused",
        "return !document.getElementById('token-form').hidden \
             && document.getElementById('token-why').textContent === 'the token was refused';",
    );
    submit("open-sesame");
    page.wait(
        "the catalogue",
        "return document.body.dataset.ready === 'true';",
    );

    // A run started with it streams its events (a fetch, carrying the
    // token) to its end.
    page.click("#task option[value='easy-plate-to-cupboard']");
    page.click("#start");
    let run = page.wait(
        "the run to start",
        "return document.getElementById('run-title').dataset.run;",
    );
    let id: u64 = run.as_str().and_then(|r| r.parse().ok()).expect("a run id");
    page.wait(
        "the run to end on the page",
        "return document.getElementById('run-status').dataset.status === 'succeeded' \
             && document.querySelectorAll('#steps li[data-outcome=ok]').length >= 3;",
    );
    let auth = [("authorization", "Bearer open-sesame")];
    let ended = request(addr, "GET", &format!("/runs/{id}"), &auth, b"").json();
    assert_eq!(ended["status"], "succeeded", "{ended}");
    // The stop button works with it too.
    page.click("#stop");
    page.wait(
        "the stop's answer",
        "return document.getElementById('notice').textContent.includes('the robot is idle');",
    );
}
