//! The run log: an embedded SQLite database of runs, plan attempts, steps,
//! events (the robot's telemetry and camera frames among them) and state
//! snapshots.
//!
//! Every record is committed before the host acts on what it records, with
//! `synchronous = FULL` in WAL mode, so a crash or `kill -9` loses nothing
//! already decided: each attempt (plan, repair, replan, check) as it is
//! made, each event before the step it announces, and a finished step's
//! event, step row and state snapshot in one transaction. A camera frame's
//! event row keeps its metadata (camera, encoding, size, byte count) and
//! its bytes go to the `frames` table in the same transaction. A run still
//! marked `running` whose process is gone is marked `interrupted` the next
//! time the database is opened.
//!
//! A second process writing the same file waits up to the busy timeout
//! for the first to finish its write, then fails with
//! [`Error::RunLogLocked`]; a run whose log cannot be written stops
//! (`log-failed`).

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::error::{Error, Result};
use rusqlite::{Connection, OptionalExtension, params};
use serde::Serialize;

pub use crate::events::Attempt;
use crate::events::{Event, EventSink, RunEnd, Unrecorded};
use crate::prompt::PromptProfile;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS runs (
    id          INTEGER PRIMARY KEY,
    started_at  TEXT NOT NULL,
    ended_at    TEXT,
    pid         INTEGER NOT NULL,
    scene       TEXT NOT NULL,
    task        TEXT,
    instruction TEXT NOT NULL,
    method      TEXT NOT NULL,
    status      TEXT NOT NULL,
    summary     TEXT
);
CREATE TABLE IF NOT EXISTS attempts (
    run_id            INTEGER NOT NULL REFERENCES runs(id),
    seq               INTEGER NOT NULL,
    purpose           TEXT NOT NULL,
    prompt            TEXT NOT NULL,
    reply             TEXT NOT NULL,
    prompt_tokens     INTEGER,
    completion_tokens INTEGER,
    reasoning_tokens  INTEGER,
    latency_ms        REAL NOT NULL,
    verdict           TEXT NOT NULL,
    PRIMARY KEY (run_id, seq)
);
CREATE TABLE IF NOT EXISTS events (
    run_id  INTEGER NOT NULL REFERENCES runs(id),
    seq     INTEGER NOT NULL,
    kind    TEXT NOT NULL,
    body    TEXT NOT NULL,
    PRIMARY KEY (run_id, seq)
);
CREATE TABLE IF NOT EXISTS steps (
    run_id   INTEGER NOT NULL REFERENCES runs(id),
    idx      INTEGER NOT NULL,
    node     TEXT NOT NULL,
    failure  TEXT,
    message  TEXT NOT NULL,
    duration_ms INTEGER NOT NULL,
    PRIMARY KEY (run_id, idx)
);
CREATE TABLE IF NOT EXISTS snapshots (
    run_id  INTEGER NOT NULL REFERENCES runs(id),
    seq     INTEGER NOT NULL,
    label   TEXT NOT NULL,
    state   TEXT NOT NULL,
    PRIMARY KEY (run_id, seq)
);
";

/// Changes to [`SCHEMA`], in order: migration `i` takes a database from
/// `user_version` `i + 1` to `i + 2` (a new database starts at 1).
const MIGRATIONS: &[&str] = &[
    // 2: each attempt's prompt profile, whether an oracle made it, and the
    // adapter's log lines and HTTP exchanges (JSON lists of strings).
    "ALTER TABLE attempts ADD COLUMN profile TEXT;
     ALTER TABLE attempts ADD COLUMN oracle INTEGER NOT NULL DEFAULT 0;
     ALTER TABLE attempts ADD COLUMN logs TEXT NOT NULL DEFAULT '[]';
     ALTER TABLE attempts ADD COLUMN http TEXT NOT NULL DEFAULT '[]';",
    // 3: what reproduces a run (prompt profile, adapter and model, seed,
    // noise, robot, plugins with their digests) and its totals; when each
    // event was recorded (wall clock, and the robot's clock).
    "ALTER TABLE runs ADD COLUMN profile TEXT;
     ALTER TABLE runs ADD COLUMN adapter TEXT;
     ALTER TABLE runs ADD COLUMN model TEXT;
     ALTER TABLE runs ADD COLUMN seed INTEGER;
     ALTER TABLE runs ADD COLUMN noise TEXT;
     ALTER TABLE runs ADD COLUMN robot TEXT;
     ALTER TABLE runs ADD COLUMN plugins TEXT NOT NULL DEFAULT '[]';
     ALTER TABLE runs ADD COLUMN model_calls INTEGER;
     ALTER TABLE runs ADD COLUMN prompt_tokens INTEGER;
     ALTER TABLE runs ADD COLUMN completion_tokens INTEGER;
     ALTER TABLE runs ADD COLUMN reasoning_tokens INTEGER;
     ALTER TABLE runs ADD COLUMN planning_ms REAL;
     ALTER TABLE events ADD COLUMN at TEXT;
     ALTER TABLE events ADD COLUMN robot_ms INTEGER;",
    // 4: camera frames, one blob per `frame` event (`seq` is the event's),
    // so the events table keeps only their metadata.
    "CREATE TABLE IF NOT EXISTS frames (
         run_id INTEGER NOT NULL REFERENCES runs(id),
         seq    INTEGER NOT NULL,
         data   BLOB NOT NULL,
         PRIMARY KEY (run_id, seq)
     );",
];

/// How long a write waits for another writer of the same file.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// One run with its events (kind, JSON body) and attempts, in order.
pub type RunRecord = (RunRow, Vec<(String, String)>, Vec<Attempt>);

/// The run database.
#[derive(Debug)]
pub struct RunDb {
    conn: Connection,
    path: PathBuf,
    busy_timeout: Duration,
}

/// What reproduces a run: what it ran, with what, on what.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunInfo {
    pub scene: String,
    /// The scene's task id; `None` for a free instruction.
    pub task: Option<String>,
    pub instruction: String,
    pub method: String,
    /// The prompt profile (`paper`, `enriched`).
    pub profile: String,
    /// The adapter as configured (its table's name).
    pub adapter: String,
    /// The model the adapter asks, when it names one.
    pub model: Option<String>,
    /// The simulation's seed (none on a real robot).
    pub seed: Option<u64>,
    /// The simulation's outcome noise, as given (none on a real robot).
    pub noise: Option<String>,
    /// `simulated` or `real`, with what else identifies it.
    pub robot: String,
    /// Every loaded plugin.
    pub plugins: Vec<PluginRecord>,
}

/// One loaded plugin, as a run records it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct PluginRecord {
    pub name: String,
    pub version: String,
    /// The world it implements: `skill` or `vlm-adapter`.
    pub kind: String,
    pub file: String,
    /// BLAKE3 of the component's bytes, hex.
    pub digest: String,
}

/// One recorded event.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventRow {
    pub seq: i64,
    pub kind: String,
    /// The event, JSON.
    pub body: String,
    /// When it was recorded: Unix seconds with milliseconds.
    pub at: Option<String>,
    /// The robot's clock then (the simulator's in simulation), ms.
    pub robot_ms: Option<i64>,
}

/// What a run's model calls cost, summed over its attempts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Totals {
    /// Attempts that called the model (bridges and ground truth do not).
    pub model_calls: i64,
    pub prompt_tokens: i64,
    pub completion_tokens: i64,
    pub reasoning_tokens: i64,
    /// Latency of every attempt, milliseconds.
    pub planning_ms: f64,
}

impl Totals {
    #[must_use]
    pub fn total_tokens(&self) -> i64 {
        self.prompt_tokens + self.completion_tokens + self.reasoning_tokens
    }
}

/// One row of `runs`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRow {
    pub id: i64,
    pub started_at: String,
    pub ended_at: Option<String>,
    pub scene: String,
    pub task: Option<String>,
    pub instruction: String,
    pub method: String,
    pub status: String,
    pub profile: Option<String>,
    pub adapter: Option<String>,
    pub model: Option<String>,
    pub seed: Option<i64>,
    pub noise: Option<String>,
    pub robot: Option<String>,
    pub plugins: Vec<PluginRecord>,
    /// Set when the run ended (and for runs recorded before totals were).
    pub totals: Option<Totals>,
}

/// Which runs [`RunDb::runs_where`] lists: every field that is set must
/// match exactly.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunFilter {
    pub status: Option<String>,
    pub scene: Option<String>,
    pub task: Option<String>,
    pub method: Option<String>,
    pub profile: Option<String>,
    pub adapter: Option<String>,
    pub model: Option<String>,
    pub seed: Option<i64>,
    /// At most this many, newest first.
    pub limit: Option<usize>,
}

const RUN_COLUMNS: &str = "id, started_at, ended_at, scene, task, instruction, method, status,
     profile, adapter, model, seed, noise, robot, plugins, model_calls, prompt_tokens,
     completion_tokens, reasoning_tokens, planning_ms";

fn run_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<RunRow> {
    let calls: Option<i64> = r.get(15)?;
    let totals = match calls {
        Some(model_calls) => Some(Totals {
            model_calls,
            prompt_tokens: r.get::<_, Option<i64>>(16)?.unwrap_or(0),
            completion_tokens: r.get::<_, Option<i64>>(17)?.unwrap_or(0),
            reasoning_tokens: r.get::<_, Option<i64>>(18)?.unwrap_or(0),
            planning_ms: r.get::<_, Option<f64>>(19)?.unwrap_or(0.0),
        }),
        None => None,
    };
    Ok(RunRow {
        id: r.get(0)?,
        started_at: r.get(1)?,
        ended_at: r.get(2)?,
        scene: r.get(3)?,
        task: r.get(4)?,
        instruction: r.get(5)?,
        method: r.get(6)?,
        status: r.get(7)?,
        profile: r.get(8)?,
        adapter: r.get(9)?,
        model: r.get(10)?,
        seed: r.get(11)?,
        noise: r.get(12)?,
        robot: r.get(13)?,
        plugins: serde_json::from_str(&r.get::<_, String>(14)?).unwrap_or_default(),
        totals,
    })
}

fn now() -> String {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    format!("{}.{:03}", d.as_secs(), d.subsec_millis())
}

fn alive(pid: i64) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

impl RunDb {
    /// The default location: `$MOMASTAGE_DB`, else `.momastage/runs.sqlite`.
    #[must_use]
    pub fn default_path() -> PathBuf {
        std::env::var_os("MOMASTAGE_DB")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(".momastage").join("runs.sqlite"))
    }

    /// Open (creating if needed) and mark runs whose process died as
    /// interrupted; a write waits [`BUSY_TIMEOUT`] for another writer.
    ///
    /// # Errors
    /// When the file cannot be opened or is not a run database.
    pub fn open(path: &Path) -> Result<RunDb> {
        RunDb::open_with(path, BUSY_TIMEOUT)
    }

    /// [`RunDb::open`] waiting at most `busy_timeout` for another writer.
    ///
    /// # Errors
    /// When the file cannot be opened or is not a run database.
    pub fn open_with(path: &Path, busy_timeout: Duration) -> Result<RunDb> {
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(|source| Error::CreateDir {
                path: dir.to_owned(),
                source,
            })?;
        }
        let opening = |source| Error::RunLog {
            what: format!("opening run database {}", path.display()),
            source,
        };
        let conn = Connection::open(path).map_err(opening)?;
        conn.busy_timeout(busy_timeout).map_err(opening)?;
        let db = RunDb {
            conn,
            path: path.to_owned(),
            busy_timeout,
        };
        // Switching a new file to WAL, and reading a file another process
        // is switching, can report busy at once without waiting in the
        // busy handler: retry those until the busy timeout has passed.
        let started = std::time::Instant::now();
        let prepared = loop {
            let step = db
                .conn
                .execute_batch(
                    "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;",
                )
                .map_err(|e| ("opening", e))
                .and_then(|()| migrate(&db.conn));
            match step {
                Err((_, e)) if busy(&e) && started.elapsed() < busy_timeout => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                other => break other,
            }
        };
        prepared.map_err(|(doing, source)| match (doing, busy(&source)) {
            ("opening", false) => Error::RunLog {
                what: format!("{} is not a run database", path.display()),
                source,
            },
            (doing, _) => db.failed(doing, source),
        })?;
        db.mark_interrupted()?;
        Ok(db)
    }

    /// The error for a failed access: [`Error::RunLogLocked`] when another
    /// writer held the file past the busy timeout.
    fn failed(&self, doing: &str, source: rusqlite::Error) -> Error {
        if busy(&source) {
            Error::RunLogLocked {
                path: self.path.clone(),
                waited: self.busy_timeout,
                doing: doing.to_owned(),
            }
        } else {
            Error::RunLog {
                what: format!("{doing} in run database {}", self.path.display()),
                source,
            }
        }
    }

    /// Where the database is.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mark_interrupted(&self) -> Result<()> {
        let mut stmt = self
            .conn
            .prepare("SELECT id, pid FROM runs WHERE status = 'running'")?;
        let rows: Vec<(i64, i64)> = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        for (id, pid) in rows {
            if pid != i64::from(std::process::id()) && !alive(pid) {
                self.conn.execute(
                    "UPDATE runs SET status = 'interrupted', ended_at = ?2 WHERE id = ?1",
                    params![id, now()],
                )?;
            }
        }
        Ok(())
    }

    /// Start a run; returns its id.
    ///
    /// # Errors
    /// On a database error.
    pub fn start_run(&self, info: &RunInfo) -> Result<i64> {
        self.conn
            .execute(
                "INSERT INTO runs (started_at, pid, scene, task, instruction, method, status,
                     profile, adapter, model, seed, noise, robot, plugins)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'running', ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
                params![
                    now(),
                    std::process::id(),
                    info.scene,
                    info.task,
                    info.instruction,
                    info.method,
                    info.profile,
                    info.adapter,
                    info.model,
                    info.seed.map(|s| i64::try_from(s).unwrap_or(i64::MAX)),
                    info.noise,
                    info.robot,
                    serde_json::to_string(&info.plugins)?
                ],
            )
            .map_err(|e| self.failed("starting a run", e))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// End a run with its outcome and a JSON summary, and total its
    /// attempts.
    ///
    /// # Errors
    /// On a database error.
    pub fn end_run(&self, run: i64, status: &str, summary: &impl Serialize) -> Result<()> {
        self.conn
            .execute(
                "UPDATE runs SET status = ?2, ended_at = ?3, summary = ?4,
                     model_calls = (SELECT COUNT(*) FROM attempts
                         WHERE run_id = ?1 AND prompt <> ''),
                     prompt_tokens = (SELECT COALESCE(SUM(prompt_tokens), 0) FROM attempts
                         WHERE run_id = ?1),
                     completion_tokens = (SELECT COALESCE(SUM(completion_tokens), 0) FROM attempts
                         WHERE run_id = ?1),
                     reasoning_tokens = (SELECT COALESCE(SUM(reasoning_tokens), 0) FROM attempts
                         WHERE run_id = ?1),
                     planning_ms = (SELECT COALESCE(SUM(latency_ms), 0) FROM attempts
                         WHERE run_id = ?1)
                 WHERE id = ?1",
                params![run, status, now(), serde_json::to_string(summary)?],
            )
            .map_err(|e| self.failed("ending a run", e))?;
        Ok(())
    }

    /// A write transaction that holds the write lock from its start.
    ///
    /// A deferred transaction that reads (the next sequence number) before
    /// it writes would have to upgrade its read to a write while another
    /// connection may hold the write lock (a reader opening a new log takes
    /// it briefly to create the tables); SQLite fails such an upgrade at once
    /// instead of waiting in the busy handler. Taking the lock first waits
    /// for the other writer up to the busy timeout.
    fn write(&self) -> rusqlite::Result<rusqlite::Transaction<'_>> {
        rusqlite::Transaction::new_unchecked(&self.conn, rusqlite::TransactionBehavior::Immediate)
    }

    fn next_seq(tx: &Connection, table: &str, run: i64) -> rusqlite::Result<i64> {
        let sql = format!("SELECT COALESCE(MAX(seq), 0) + 1 FROM {table} WHERE run_id = ?1");
        tx.query_row(&sql, params![run], |r| r.get(0))
    }

    /// Record a plan attempt; returns its number in the run.
    ///
    /// # Errors
    /// On a database error.
    pub fn attempt(&self, run: i64, a: &Attempt) -> Result<i64> {
        let insert = || -> rusqlite::Result<i64> {
            let tx = self.write()?;
            let seq = RunDb::next_seq(&tx, "attempts", run)?;
            tx.execute(
                "INSERT INTO attempts (run_id, seq, purpose, prompt, reply, prompt_tokens,
                     completion_tokens, reasoning_tokens, latency_ms, verdict, profile, oracle,
                     logs, http)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
                params![
                    run,
                    seq,
                    a.purpose,
                    a.prompt,
                    a.reply,
                    a.prompt_tokens,
                    a.completion_tokens,
                    a.reasoning_tokens,
                    a.latency_ms,
                    a.verdict,
                    a.profile.map(PromptProfile::as_str),
                    a.oracle,
                    serde_json::to_string(&a.logs).unwrap_or_else(|_| "[]".into()),
                    serde_json::to_string(&a.http).unwrap_or_else(|_| "[]".into())
                ],
            )?;
            tx.commit()?;
            Ok(seq)
        };
        insert().map_err(|e| self.failed("recording an attempt", e))
    }

    /// Replace the verdict of attempt `seq` of `run` (a note added before
    /// the plan it judged is used).
    ///
    /// # Errors
    /// On a database error.
    pub fn amend_verdict(&self, run: i64, seq: i64, verdict: &str) -> Result<()> {
        self.conn
            .execute(
                "UPDATE attempts SET verdict = ?3 WHERE run_id = ?1 AND seq = ?2",
                params![run, seq, verdict],
            )
            .map_err(|e| self.failed("amending an attempt", e))?;
        Ok(())
    }

    /// Record an event; a finished step's event, step row and snapshot go
    /// in one transaction.
    ///
    /// # Errors
    /// On a database error.
    pub fn record(&self, run: i64, event: &Event) -> Result<()> {
        self.record_at(run, event, None)
    }

    /// [`RunDb::record`], stamped with the robot's clock.
    ///
    /// # Errors
    /// On a database error.
    pub fn record_at(&self, run: i64, event: &Event, robot_time: Option<Duration>) -> Result<()> {
        let robot_ms = robot_time.map(|t| i64::try_from(t.as_millis()).unwrap_or(i64::MAX));
        let mut value = serde_json::to_value(event)?;
        let kind = value
            .get("event")
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        // A frame's bytes go to `frames`; its event row says how many.
        let frame = match (event, value.as_object_mut()) {
            (Event::Frame(f), Some(fields)) => {
                fields.remove("data");
                fields.insert("bytes".to_owned(), f.data.len().into());
                Some(f.data.as_slice())
            }
            _ => None,
        };
        let body = serde_json::to_string(&value)?;
        let observed = match event {
            Event::StepFinished { observed, .. } => Some(serde_json::to_string(observed)?),
            _ => None,
        };
        let write = || -> rusqlite::Result<()> {
            let tx = self.write()?;
            let seq = RunDb::next_seq(&tx, "events", run)?;
            tx.execute(
                "INSERT INTO events (run_id, seq, kind, body, at, robot_ms)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![run, seq, kind, body, now(), robot_ms],
            )?;
            if let Some(data) = frame {
                tx.execute(
                    "INSERT INTO frames (run_id, seq, data) VALUES (?1, ?2, ?3)",
                    params![run, seq, data],
                )?;
            }
            if let (
                Event::StepFinished {
                    index,
                    node,
                    outcome,
                    ..
                },
                Some(observed),
            ) = (event, &observed)
            {
                tx.execute(
                    "INSERT OR REPLACE INTO steps VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                    params![
                        run,
                        i64::try_from(*index).unwrap_or(i64::MAX),
                        node,
                        outcome.failure.map(|f| f.as_str()),
                        outcome.message,
                        i64::try_from(outcome.duration_ms).unwrap_or(i64::MAX)
                    ],
                )?;
                let seq = RunDb::next_seq(&tx, "snapshots", run)?;
                tx.execute(
                    "INSERT INTO snapshots VALUES (?1, ?2, ?3, ?4)",
                    params![run, seq, format!("after step {index}"), observed],
                )?;
            }
            tx.commit()
        };
        write().map_err(|e| self.failed("recording an event", e))
    }

    /// Record a state snapshot.
    ///
    /// # Errors
    /// On a database error.
    pub fn snapshot(&self, run: i64, label: &str, state: &impl Serialize) -> Result<()> {
        let state = serde_json::to_string(state)?;
        let write = || -> rusqlite::Result<()> {
            let tx = self.write()?;
            let seq = RunDb::next_seq(&tx, "snapshots", run)?;
            tx.execute(
                "INSERT INTO snapshots VALUES (?1, ?2, ?3, ?4)",
                params![run, seq, label, state],
            )?;
            tx.commit()
        };
        write().map_err(|e| self.failed("recording a snapshot", e))
    }

    /// A run's events with when they were recorded, in order.
    ///
    /// # Errors
    /// On a database error.
    pub fn events(&self, run: i64) -> Result<Vec<EventRow>> {
        let mut stmt = self.conn.prepare(
            "SELECT seq, kind, body, at, robot_ms FROM events WHERE run_id = ?1 ORDER BY seq",
        )?;
        let rows = stmt
            .query_map(params![run], |r| {
                Ok(EventRow {
                    seq: r.get(0)?,
                    kind: r.get(1)?,
                    body: r.get(2)?,
                    at: r.get(3)?,
                    robot_ms: r.get(4)?,
                })
            })?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
    }

    /// The bytes of the frame recorded with event `seq` of `run`.
    ///
    /// # Errors
    /// On a database error.
    pub fn frame(&self, run: i64, seq: i64) -> Result<Option<Vec<u8>>> {
        Ok(self
            .conn
            .query_row(
                "SELECT data FROM frames WHERE run_id = ?1 AND seq = ?2",
                params![run, seq],
                |r| r.get(0),
            )
            .optional()?)
    }

    /// A run's snapshots (label, JSON state), in order.
    ///
    /// # Errors
    /// On a database error.
    pub fn snapshots(&self, run: i64) -> Result<Vec<(String, String)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT label, state FROM snapshots WHERE run_id = ?1 ORDER BY seq")?;
        let rows = stmt
            .query_map(params![run], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
    }

    /// SQLite's `PRAGMA integrity_check`: the problems it finds, none when
    /// the file is sound.
    ///
    /// # Errors
    /// On a database error.
    pub fn integrity_check(&self) -> Result<Vec<String>> {
        let mut stmt = self.conn.prepare("PRAGMA integrity_check")?;
        let found: Vec<String> = stmt
            .query_map([], |r| r.get(0))?
            .collect::<rusqlite::Result<_>>()?;
        Ok(found.into_iter().filter(|l| l != "ok").collect())
    }

    /// A recorder of `run`'s attempts and events, for the planner and the
    /// executor.
    #[must_use]
    pub fn recorder(&self, run: i64) -> Recorder<'_> {
        Recorder {
            db: self,
            run,
            clock: None,
        }
    }

    /// Every run, newest first.
    ///
    /// # Errors
    /// On a database error.
    pub fn runs(&self) -> Result<Vec<RunRow>> {
        self.runs_where(&RunFilter::default())
    }

    /// The runs `filter` selects, newest first.
    ///
    /// # Errors
    /// On a database error.
    pub fn runs_where(&self, filter: &RunFilter) -> Result<Vec<RunRow>> {
        let mut clauses: Vec<String> = Vec::new();
        let mut values: Vec<rusqlite::types::Value> = Vec::new();
        let text = [
            ("status", &filter.status),
            ("scene", &filter.scene),
            ("task", &filter.task),
            ("method", &filter.method),
            ("profile", &filter.profile),
            ("adapter", &filter.adapter),
            ("model", &filter.model),
        ];
        for (column, value) in text {
            if let Some(v) = value {
                values.push(v.clone().into());
                clauses.push(format!("{column} = ?{}", values.len()));
            }
        }
        if let Some(seed) = filter.seed {
            values.push(seed.into());
            clauses.push(format!("seed = ?{}", values.len()));
        }
        let mut sql = format!("SELECT {RUN_COLUMNS} FROM runs");
        if !clauses.is_empty() {
            sql.push_str(" WHERE ");
            sql.push_str(&clauses.join(" AND "));
        }
        sql.push_str(" ORDER BY id DESC");
        if let Some(n) = filter.limit {
            sql.push_str(&format!(" LIMIT {n}"));
        }
        let mut stmt = self.conn.prepare(&sql)?;
        let rows = stmt
            .query_map(rusqlite::params_from_iter(values), run_row)?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
    }

    /// One run's row.
    ///
    /// # Errors
    /// On a database error.
    pub fn run(&self, run: i64) -> Result<Option<RunRow>> {
        Ok(self
            .conn
            .query_row(
                &format!("SELECT {RUN_COLUMNS} FROM runs WHERE id = ?1"),
                params![run],
                run_row,
            )
            .optional()?)
    }

    /// A run's summary (the report it ended with), when it has ended.
    ///
    /// # Errors
    /// On a database error, or a summary that is not JSON.
    pub fn summary(&self, run: i64) -> Result<Option<serde_json::Value>> {
        let text: Option<Option<String>> = self
            .conn
            .query_row(
                "SELECT summary FROM runs WHERE id = ?1",
                params![run],
                |r| r.get(0),
            )
            .optional()?;
        Ok(match text.flatten() {
            Some(t) => Some(serde_json::from_str(&t)?),
            None => None,
        })
    }

    /// One run and its events (kind, JSON body) and attempts, in order.
    ///
    /// # Errors
    /// On a database error.
    pub fn show(&self, run: i64) -> Result<Option<RunRecord>> {
        let Some(row) = self.run(run)? else {
            return Ok(None);
        };
        let mut stmt = self
            .conn
            .prepare("SELECT kind, body FROM events WHERE run_id = ?1 ORDER BY seq")?;
        let events = stmt
            .query_map(params![run], |r| Ok((r.get(0)?, r.get(1)?)))?
            .collect::<rusqlite::Result<_>>()?;
        let mut stmt = self.conn.prepare(
            "SELECT purpose, prompt, reply, prompt_tokens, completion_tokens, reasoning_tokens,
                    latency_ms, verdict, profile, oracle, logs, http FROM attempts
             WHERE run_id = ?1 ORDER BY seq",
        )?;
        let attempts = stmt
            .query_map(params![run], |r| {
                Ok(Attempt {
                    purpose: r.get(0)?,
                    prompt: r.get(1)?,
                    reply: r.get(2)?,
                    prompt_tokens: r.get(3)?,
                    completion_tokens: r.get(4)?,
                    reasoning_tokens: r.get(5)?,
                    latency_ms: r.get(6)?,
                    verdict: r.get(7)?,
                    profile: r
                        .get::<_, Option<String>>(8)?
                        .and_then(|p| p.parse::<PromptProfile>().ok()),
                    oracle: r.get(9)?,
                    logs: json_list(&r.get::<_, String>(10)?),
                    http: json_list(&r.get::<_, String>(11)?),
                })
            })?
            .collect::<rusqlite::Result<_>>()?;
        Ok(Some((row, events, attempts)))
    }

    /// The status of one run.
    ///
    /// # Errors
    /// On a database error.
    pub fn status(&self, run: i64) -> Result<Option<String>> {
        Ok(self
            .conn
            .query_row("SELECT status FROM runs WHERE id = ?1", params![run], |r| {
                r.get(0)
            })
            .optional()?)
    }
}

/// The status word for a run end, as the `runs` table stores it.
#[must_use]
pub fn status_of(end: &RunEnd) -> &'static str {
    end.status()
}

/// Records one run's attempts and events, each committed before the host
/// acts on it.
#[derive(Clone, Copy)]
pub struct Recorder<'a> {
    db: &'a RunDb,
    run: i64,
    clock: Option<&'a dyn momastage_runtime::caps::Robot>,
}

impl std::fmt::Debug for Recorder<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("db", &self.db.path)
            .field("run", &self.run)
            .finish_non_exhaustive()
    }
}

impl<'a> Recorder<'a> {
    /// Stamp events with `robot`'s clock.
    #[must_use]
    pub fn timed(self, robot: &'a dyn momastage_runtime::caps::Robot) -> Recorder<'a> {
        Recorder {
            clock: Some(robot),
            ..self
        }
    }

    /// The run's id.
    #[must_use]
    pub fn run(&self) -> i64 {
        self.run
    }
}

impl Recorder<'_> {
    /// Record an attempt; returns its number in the run.
    ///
    /// # Errors
    /// The write failed: the attempt's result must not be used.
    pub fn attempt(&self, a: &Attempt) -> Result<i64, Unrecorded> {
        self.db.attempt(self.run, a).map_err(unrecorded)
    }

    /// Replace the verdict of attempt `seq`.
    ///
    /// # Errors
    /// The write failed.
    pub fn amend_verdict(&self, seq: i64, verdict: &str) -> Result<(), Unrecorded> {
        self.db
            .amend_verdict(self.run, seq, verdict)
            .map_err(unrecorded)
    }
}

impl EventSink for Recorder<'_> {
    fn event(&mut self, event: &Event) -> Result<(), Unrecorded> {
        let at = self.clock.map(momastage_runtime::caps::Robot::now);
        self.db.record_at(self.run, event, at).map_err(unrecorded)
    }
}

fn unrecorded(e: Error) -> Unrecorded {
    Unrecorded(momastage_runtime::error_chain(&e))
}

/// Whether `e` says the database was locked by another connection.
fn busy(e: &rusqlite::Error) -> bool {
    matches!(
        e.sqlite_error_code(),
        Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked)
    )
}

/// A JSON list of strings as stored; a malformed one reads as empty.
fn json_list(text: &str) -> Vec<String> {
    serde_json::from_str(text).unwrap_or_default()
}

/// The `user_version` of a database at the newest schema.
fn current_version() -> i64 {
    i64::try_from(MIGRATIONS.len() + 1).unwrap_or(i64::MAX)
}

/// Creates the tables of a new database, or brings one created by an older
/// host up to [`MIGRATIONS`], in one `IMMEDIATE` transaction: the version
/// is read again under the write lock, so two processes opening a new file
/// at once (a host and a `show`, two evaluation workers) never both apply
/// the same migration. A database already at the newest version is only
/// read. The error names what was being done ("opening" when the file is
/// not a database at all, "upgrading" otherwise).
fn migrate(conn: &Connection) -> std::result::Result<(), (&'static str, rusqlite::Error)> {
    let version = |conn: &Connection| -> rusqlite::Result<i64> {
        conn.query_row("PRAGMA user_version", [], |r| r.get(0))
    };
    let opening = |e| ("opening", e);
    if version(conn).map_err(opening)? >= current_version() {
        return Ok(());
    }
    let tx = rusqlite::Transaction::new_unchecked(conn, rusqlite::TransactionBehavior::Immediate)
        .map_err(|e| ("upgrading", e))?;
    tx.execute_batch(SCHEMA).map_err(opening)?;
    let upgrading = |e| ("upgrading", e);
    let found = version(&tx).map_err(upgrading)?;
    if found >= current_version() {
        return Ok(());
    }
    let from = usize::try_from(found.max(1)).unwrap_or(1);
    for m in &MIGRATIONS[from - 1..] {
        tx.execute_batch(m).map_err(upgrading)?;
    }
    tx.execute_batch(&format!("PRAGMA user_version = {}", current_version()))
        .map_err(upgrading)?;
    tx.commit().map_err(upgrading)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn processes_opening_a_new_database_at_once_all_succeed() {
        // The host creating its log while a reader (`show`, a test's
        // poller) opens the same new file: both would apply the
        // migrations, and the second one's `ADD COLUMN` would fail.
        for _ in 0..20 {
            let dir = tempfile::tempdir().expect("tempdir");
            let path = dir.path().join("runs.sqlite");
            let openers: Vec<_> = (0..4)
                .map(|_| {
                    let path = path.clone();
                    std::thread::spawn(move || RunDb::open(&path).map(|_| ()))
                })
                .collect();
            for o in openers {
                o.join().expect("opener").expect("open");
            }
            let db = RunDb::open(&path).expect("open");
            let version: i64 = db
                .conn
                .query_row("PRAGMA user_version", [], |r| r.get(0))
                .expect("version");
            assert_eq!(version, current_version());
        }
    }

    #[test]
    fn a_file_that_is_not_a_database_is_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        std::fs::write(&path, vec![b'x'; 4096]).expect("write");
        let e = RunDb::open(&path).expect_err("not a database");
        assert!(e.to_string().contains("runs.sqlite"), "{e}");
    }

    #[test]
    fn runs_are_recorded_and_dead_runs_marked_interrupted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        let db = RunDb::open(&path).expect("open");
        let run = db
            .start_run(&RunInfo {
                scene: "s".into(),
                task: Some("t".into()),
                instruction: "do it".into(),
                method: "momastage".into(),
                ..RunInfo::default()
            })
            .expect("run");
        db.record(
            run,
            &Event::Retry {
                index: 1,
                reason: "x".into(),
            },
        )
        .expect("event");
        db.attempt(
            run,
            &Attempt {
                purpose: "plan".into(),
                verdict: "accepted".into(),
                ..Attempt::default()
            },
        )
        .expect("attempt");
        // Pretend the run belonged to a process that died.
        db.conn
            .execute(
                "UPDATE runs SET pid = 999999999 WHERE id = ?1",
                params![run],
            )
            .expect("update");
        drop(db);
        let db = RunDb::open(&path).expect("reopen");
        assert_eq!(
            db.status(run).expect("status").as_deref(),
            Some("interrupted")
        );
        let (row, events, attempts) = db.show(run).expect("show").expect("run exists");
        assert_eq!(row.instruction, "do it");
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].0, "retry");
        assert_eq!(attempts.len(), 1);
    }

    fn info(method: &str, seed: u64) -> RunInfo {
        RunInfo {
            scene: "cobot-magic-kitchen".into(),
            task: Some("medium-breakfast".into()),
            instruction: "make breakfast".into(),
            method: method.into(),
            profile: "paper".into(),
            adapter: "local".into(),
            model: Some("qwen2.5-vl".into()),
            seed: Some(seed),
            noise: Some("grasp-miss = 0.2".into()),
            robot: "simulated".into(),
            plugins: vec![PluginRecord {
                name: "pick-place".into(),
                version: "0.3.0".into(),
                kind: "skill".into(),
                file: "plugins/pick-place.wasm".into(),
                digest: "ab".repeat(32),
            }],
        }
    }

    #[test]
    fn a_run_records_what_reproduces_it_and_its_totals() {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = RunDb::open(&dir.path().join("runs.sqlite")).expect("open");
        let run = db.start_run(&info("momastage", 7)).expect("run");
        for (purpose, prompt, tokens) in [("plan", "p", 100), ("bridge", "", 0), ("check", "c", 50)]
        {
            db.attempt(
                run,
                &Attempt {
                    purpose: purpose.into(),
                    prompt: prompt.into(),
                    prompt_tokens: (tokens > 0).then_some(tokens),
                    completion_tokens: (tokens > 0).then_some(tokens / 10),
                    latency_ms: 12.5,
                    ..Attempt::default()
                },
            )
            .expect("attempt");
        }
        let row = db.run(run).expect("row").expect("the run");
        assert_eq!(row.totals, None, "totals come with the end");
        db.end_run(run, "succeeded", &"report").expect("end");
        let row = db.run(run).expect("row").expect("the run");
        assert_eq!(row.model.as_deref(), Some("qwen2.5-vl"));
        assert_eq!(row.seed, Some(7));
        assert_eq!(row.noise.as_deref(), Some("grasp-miss = 0.2"));
        assert_eq!(row.profile.as_deref(), Some("paper"));
        assert_eq!(row.plugins, info("momastage", 7).plugins);
        assert_eq!(
            row.totals,
            Some(Totals {
                model_calls: 2,
                prompt_tokens: 150,
                completion_tokens: 15,
                reasoning_tokens: 0,
                planning_ms: 37.5,
            })
        );
    }

    #[test]
    fn runs_are_filtered_by_what_they_ran_with() {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = RunDb::open(&dir.path().join("runs.sqlite")).expect("open");
        let a = db.start_run(&info("momastage", 1)).expect("run");
        let b = db.start_run(&info("vlm-direct", 1)).expect("run");
        let c = db.start_run(&info("momastage", 2)).expect("run");
        db.end_run(a, "succeeded", &()).expect("end");
        let ids = |f: RunFilter| -> Vec<i64> {
            db.runs_where(&f)
                .expect("runs")
                .iter()
                .map(|r| r.id)
                .collect()
        };
        assert_eq!(ids(RunFilter::default()), [c, b, a]);
        let momastage = || RunFilter {
            method: Some("momastage".into()),
            ..RunFilter::default()
        };
        assert_eq!(ids(momastage()), [c, a]);
        assert_eq!(
            ids(RunFilter {
                seed: Some(2),
                ..momastage()
            }),
            [c]
        );
        assert_eq!(
            ids(RunFilter {
                status: Some("running".into()),
                ..RunFilter::default()
            }),
            [c, b]
        );
        assert_eq!(
            ids(RunFilter {
                limit: Some(1),
                ..RunFilter::default()
            }),
            [c]
        );
        assert!(
            ids(RunFilter {
                model: Some("another".into()),
                ..RunFilter::default()
            })
            .is_empty()
        );
    }

    #[test]
    fn a_second_writer_is_told_who_holds_the_log() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        let db = RunDb::open_with(&path, Duration::from_millis(50)).expect("open");
        let run = db.start_run(&info("momastage", 0)).expect("run");
        let other = Connection::open(&path).expect("second connection");
        other.execute_batch("BEGIN IMMEDIATE").expect("lock");
        let err = db
            .record(
                run,
                &Event::Retry {
                    index: 1,
                    reason: "x".into(),
                },
            )
            .expect_err("the log is locked");
        assert!(matches!(err, Error::RunLogLocked { .. }), "{err:?}");
        let text = err.to_string();
        assert!(text.contains("recording an event"), "{text}");
        assert!(text.contains("locked by another writer"), "{text}");
        assert!(text.contains(&path.display().to_string()), "{text}");
        // Once the other writer is done, writes go through again.
        other.execute_batch("ROLLBACK").expect("unlock");
        db.record(
            run,
            &Event::Retry {
                index: 1,
                reason: "x".into(),
            },
        )
        .expect("event");
    }

    /// A reader that opens a log before its tables exist takes the write
    /// lock for a moment (to create them); a run writing beside it waits for
    /// the lock instead of failing (every record reads its sequence number
    /// before it writes).
    #[test]
    fn a_write_waits_out_another_connections_brief_write_lock() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        let db = RunDb::open(&path).expect("open");
        let run = db.start_run(&info("momastage", 0)).expect("run");
        // Another connection holds the write lock for 150 ms from now.
        let hold = || {
            let other = Connection::open(&path).expect("second connection");
            other.execute_batch("BEGIN IMMEDIATE").expect("lock");
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(150));
                other.execute_batch("ROLLBACK").expect("unlock");
            })
        };
        let holder = hold();
        db.snapshot(run, "start", &serde_json::json!({"at": "table"}))
            .expect("the snapshot waits for the lock");
        holder.join().expect("holder");
        let holder = hold();
        db.record(
            run,
            &Event::Retry {
                index: 1,
                reason: "x".into(),
            },
        )
        .expect("the event waits for the lock");
        holder.join().expect("holder");
        let holder = hold();
        db.attempt(run, &Attempt::default())
            .expect("the attempt waits for the lock");
        holder.join().expect("holder");
        assert_eq!(db.events(run).expect("events").len(), 1);
        assert_eq!(db.snapshots(run).expect("snapshots").len(), 1);
    }

    #[test]
    fn a_finished_step_is_one_record_of_event_step_and_state() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        let db = RunDb::open_with(&path, Duration::from_millis(50)).expect("open");
        let run = db.start_run(&info("momastage", 0)).expect("run");
        let finished = Event::StepFinished {
            index: 1,
            node: "left-arm-pick-cup".into(),
            outcome: momastage_runtime::skills::StepOutcome::failed(
                momastage_runtime::skills::FailureKind::GraspMissed,
                "closed on nothing".to_owned(),
            ),
            observed: momastage_ssg::RobotState::default(),
            expected: momastage_ssg::RobotState::default(),
            mismatches: Vec::new(),
        };
        db.record(run, &finished).expect("recorded");
        let count = |table: &str| -> i64 {
            db.conn
                .query_row(
                    &format!("SELECT COUNT(*) FROM {table} WHERE run_id = ?1"),
                    params![run],
                    |r| r.get(0),
                )
                .expect("count")
        };
        assert_eq!(
            (count("events"), count("steps"), count("snapshots")),
            (1, 1, 1)
        );
        // The step row is written after the event: when it cannot be, the
        // event is not kept either. A trigger makes the step insert fail.
        db.conn
            .execute_batch(
                "CREATE TRIGGER refuse_steps BEFORE INSERT ON steps
                 BEGIN SELECT RAISE(ABORT, 'no more steps'); END;",
            )
            .expect("trigger");
        let second = match finished {
            Event::StepFinished {
                outcome,
                observed,
                expected,
                ..
            } => Event::StepFinished {
                index: 2,
                node: "left-arm-pick-cup".into(),
                outcome,
                observed,
                expected,
                mismatches: Vec::new(),
            },
            _ => unreachable!(),
        };
        let err = db.record(run, &second).expect_err("the step is refused");
        assert!(err.to_string().contains("recording an event"), "{err}");
        assert_eq!(
            (count("events"), count("steps"), count("snapshots")),
            (1, 1, 1)
        );
    }

    #[test]
    fn a_frame_keeps_its_metadata_in_the_event_and_its_bytes_apart() {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = RunDb::open(&dir.path().join("runs.sqlite")).expect("open");
        let run = db.start_run(&info("momastage", 0)).expect("run");
        let frame = crate::telemetry::Frame {
            index: 1,
            camera: "head".into(),
            encoding: crate::telemetry::FrameEncoding::Png,
            width: 2,
            height: 2,
            data: vec![0x89, b'P', b'N', b'G', 0, 7],
        };
        db.record(run, &Event::Frame(frame)).expect("recorded");
        let rows = db.events(run).expect("events");
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].kind, "frame");
        let body: serde_json::Value = serde_json::from_str(&rows[0].body).expect("JSON");
        assert_eq!(
            body,
            serde_json::json!({"event": "frame", "index": 1, "camera": "head",
                               "encoding": "png", "width": 2, "height": 2, "bytes": 6})
        );
        assert_eq!(
            db.frame(run, rows[0].seq).expect("frame"),
            Some(vec![0x89, b'P', b'N', b'G', 0, 7])
        );
        assert_eq!(db.frame(run, rows[0].seq + 1).expect("no frame"), None);
    }

    #[test]
    fn a_database_of_an_older_host_is_upgraded() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        {
            let conn = Connection::open(&path).expect("create");
            conn.execute_batch(SCHEMA).expect("schema 1");
            conn.execute(
                "INSERT INTO runs (started_at, pid, scene, instruction, method, status)
                 VALUES ('0', 1, 's', 'do it', 'momastage', 'succeeded')",
                [],
            )
            .expect("old run");
        }
        let db = RunDb::open(&path).expect("upgraded");
        let rows = db.runs().expect("runs");
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].model, None);
        assert!(rows[0].plugins.is_empty());
        let run = db.start_run(&info("momastage", 3)).expect("a new run");
        assert_eq!(db.run(run).expect("row").expect("run").seed, Some(3));
    }
}
