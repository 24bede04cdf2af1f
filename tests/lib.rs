//! Shared helpers for the integration tests in `all/`: where the built
//! components and the host binary are.
//!
//! The components are built by `cargo xtask build` (which `cargo xtask
//! test` runs first): bundled plugins into `plugins/`, test programs into
//! `target/test-programs/`.

pub mod server;

use std::path::{Path, PathBuf};

/// The repository root: the parent of `CARGO_MANIFEST_DIR` as `cargo test`
/// sets it when running, else as compiled in (a test binary may be reused
/// from a target directory another checkout shares).
#[must_use]
pub fn root() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

fn must_exist(path: PathBuf) -> PathBuf {
    assert!(
        path.exists(),
        "{} is missing: build the components with `cargo xtask build` first",
        path.display()
    );
    path
}

/// The folder of bundled plugin components.
#[must_use]
pub fn plugins_dir() -> PathBuf {
    root().join("plugins")
}

/// A bundled plugin component by short name, e.g. `navigate`.
#[must_use]
pub fn plugin(name: &str) -> PathBuf {
    must_exist(plugins_dir().join(format!("{name}.wasm")))
}

/// A test program component by short name, e.g. `wrong-world`.
#[must_use]
pub fn program(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"));
    must_exist(target.join("test-programs").join(format!("{name}.wasm")))
}

/// Copy the component `from` and its manifest (`<stem>.toml`, when it has
/// one) into `dir`, keeping the file names. Returns the copied component.
#[must_use]
pub fn copy_component(from: &Path, dir: &Path) -> PathBuf {
    let to = dir.join(from.file_name().unwrap_or_default());
    std::fs::copy(from, &to).unwrap_or_else(|e| panic!("cannot copy {}: {e}", from.display()));
    let manifest = from.with_extension("toml");
    if manifest.exists() {
        std::fs::copy(&manifest, to.with_extension("toml"))
            .unwrap_or_else(|e| panic!("cannot copy {}: {e}", manifest.display()));
    }
    to
}

/// A compile cache shared by the whole suite, so each component is
/// compiled once per machine rather than once per test (the Python and
/// JavaScript components take seconds each).
#[must_use]
pub fn shared_cache() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"));
    target.join("test-compile-cache")
}

/// The `momastage-host` binary next to the running test binary.
#[must_use]
pub fn host_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/all-<hash> -> target/<profile>/momastage-host
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    must_exist(dir.join("momastage-host"))
}

/// The newest run of a run database, as the tests read it.
#[derive(Debug)]
pub struct LoggedRun {
    pub status: String,
    /// Events as (kind, body).
    pub events: Vec<(String, serde_json::Value)>,
    /// The verdict of each plan attempt, in order.
    pub verdicts: Vec<String>,
    /// The report the run ended with (JSON), once it has ended.
    pub summary: Option<serde_json::Value>,
}

/// The newest run in `db`.
///
/// # Panics
/// When the database has no run (a test failure).
#[must_use]
pub fn newest_run(db: &Path) -> LoggedRun {
    let db = momastage_core::db::RunDb::open(db).expect("open run db");
    let newest = db.runs().expect("runs").into_iter().next().expect("a run");
    let (row, events, attempts) = db.show(newest.id).expect("show").expect("run exists");
    LoggedRun {
        status: row.status,
        events: events
            .into_iter()
            .map(|(k, b)| (k, serde_json::from_str(&b).expect("event JSON")))
            .collect(),
        verdicts: attempts.into_iter().map(|a| a.verdict).collect(),
        summary: db.summary(newest.id).expect("summary"),
    }
}

/// Events of the newest run recorded so far (0 without a database or a
/// run). Opening the database marks a run interrupted only if its process
/// is gone, so this only reads while the run's process is alive.
#[must_use]
pub fn events_so_far(db: &Path) -> usize {
    if !db.exists() {
        return 0;
    }
    momastage_core::db::RunDb::open(db)
        .ok()
        .and_then(|d| {
            let newest = d.runs().ok()?.into_iter().next()?;
            Some(d.show(newest.id).ok()??.1.len())
        })
        .unwrap_or(0)
}

/// Wait until the newest run in `db` has recorded `n` events, looking every
/// 25 ms (each look opens the database beside the host writing it).
/// Generous: on a loaded machine the host may first compile every component. A host
/// that ends first fails the test with its exit status and, when its
/// stderr is piped, what it printed there.
///
/// # Panics
/// When the host exits before, or ten minutes pass.
pub fn wait_for_events(db: &Path, child: &mut std::process::Child, n: usize) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    while events_so_far(db) < n {
        if let Ok(Some(status)) = child.try_wait() {
            let mut stderr = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
            }
            panic!("the run ended ({status}) before {n} events were logged:\n{stderr}");
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the run never got going"
        );
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
}

/// Where a session's simulated robot is once the session has opened it.
pub type SimSlot = std::sync::Arc<std::sync::OnceLock<momastage_backend::setup::SimRobot>>;

/// A session builder on the kitchen with the bundled plugins, the shared
/// compile cache and the simulated Cobot Magic (seed 0, no noise), and the
/// slot the simulation lands in when the session opens, so a test can read
/// (or upset) the simulated devices.
pub fn simulated_session() -> (momastage_core::session::SessionBuilder, SimSlot) {
    simulated_session_seeded(0)
}

/// [`simulated_session`] with the simulation's seed `seed`.
pub fn simulated_session_seeded(seed: u64) -> (momastage_core::session::SessionBuilder, SimSlot) {
    use momastage_backend::setup::{self, SimSetup};
    use momastage_core::session::{Backend, BackendInfo, Session};
    let slot = SimSlot::default();
    let keep = slot.clone();
    let builder = Session::builder()
        .scene("cobot-magic-kitchen")
        .plugins(plugins_dir())
        .runtime(momastage_runtime::engine::RuntimeOptions {
            cache_dir: Some(shared_cache()),
            ..momastage_runtime::engine::RuntimeOptions::default()
        })
        .robot(move |scene| {
            let setup = SimSetup {
                seed,
                ..SimSetup::default()
            };
            let sim = setup::simulated(scene, &setup)?;
            let backend = Backend {
                robot: sim.robot.clone(),
                world: Some(sim.world.clone()),
                info: BackendInfo::simulated(seed, "off"),
            };
            let _ = keep.set(sim);
            Ok(backend)
        });
    (builder, slot)
}
