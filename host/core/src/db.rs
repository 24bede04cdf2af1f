//! The run log: an embedded SQLite database of runs, plan attempts, steps,
//! events and state snapshots.
//!
//! Every record is committed before the host acts on what it records, with
//! `synchronous = FULL` in WAL mode, so a crash or `kill -9` loses nothing
//! already decided. A run still marked `running` whose process is gone is
//! marked `interrupted` the next time the database is opened.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use rusqlite::{Connection, OptionalExtension, params};
use serde::Serialize;

use crate::events::{Event, EventSink, RunEnd};
pub use crate::planner::Attempt;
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
];

/// One run with its events (kind, JSON body) and attempts, in order.
pub type RunRecord = (RunRow, Vec<(String, String)>, Vec<Attempt>);

/// The run database.
#[derive(Debug)]
pub struct RunDb {
    conn: Connection,
    path: PathBuf,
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
    /// interrupted.
    ///
    /// # Errors
    /// When the file cannot be opened or is not a run database.
    pub fn open(path: &Path) -> Result<RunDb> {
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(|source| Error::CreateDir {
                path: dir.to_owned(),
                source,
            })?;
        }
        let conn = Connection::open(path).map_err(|source| Error::RunLog {
            what: format!("opening run database {}", path.display()),
            source,
        })?;
        conn.execute_batch(
            "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;",
        )?;
        conn.execute_batch(SCHEMA).map_err(|source| Error::RunLog {
            what: format!("{} is not a run database", path.display()),
            source,
        })?;
        migrate(&conn).map_err(|source| Error::RunLog {
            what: format!("upgrading run database {}", path.display()),
            source,
        })?;
        let db = RunDb {
            conn,
            path: path.to_owned(),
        };
        db.mark_interrupted()?;
        Ok(db)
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
    pub fn start_run(
        &self,
        scene: &str,
        task: Option<&str>,
        instruction: &str,
        method: &str,
    ) -> Result<i64> {
        self.conn.execute(
            "INSERT INTO runs (started_at, pid, scene, task, instruction, method, status)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'running')",
            params![now(), std::process::id(), scene, task, instruction, method],
        )?;
        Ok(self.conn.last_insert_rowid())
    }

    /// End a run with its outcome and a JSON summary.
    ///
    /// # Errors
    /// On a database error.
    pub fn end_run(&self, run: i64, status: &str, summary: &impl Serialize) -> Result<()> {
        self.conn.execute(
            "UPDATE runs SET status = ?2, ended_at = ?3, summary = ?4 WHERE id = ?1",
            params![run, status, now(), serde_json::to_string(summary)?],
        )?;
        Ok(())
    }

    fn next_seq(&self, table: &str, run: i64) -> Result<i64> {
        let sql = format!("SELECT COALESCE(MAX(seq), 0) + 1 FROM {table} WHERE run_id = ?1");
        Ok(self.conn.query_row(&sql, params![run], |r| r.get(0))?)
    }

    /// Record a plan attempt.
    ///
    /// # Errors
    /// On a database error.
    pub fn attempt(&self, run: i64, a: &Attempt) -> Result<()> {
        let seq = self.next_seq("attempts", run)?;
        self.conn.execute(
            "INSERT INTO attempts (run_id, seq, purpose, prompt, reply, prompt_tokens,
                 completion_tokens, reasoning_tokens, latency_ms, verdict, profile, oracle, logs,
                 http)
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
                serde_json::to_string(&a.logs)?,
                serde_json::to_string(&a.http)?
            ],
        )?;
        Ok(())
    }

    /// Record an event (and, for finished steps, the step and a snapshot).
    ///
    /// # Errors
    /// On a database error.
    pub fn record(&self, run: i64, event: &Event) -> Result<()> {
        let body = serde_json::to_string(event)?;
        let kind = serde_json::to_value(event)?
            .get("event")
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        let seq = self.next_seq("events", run)?;
        self.conn.execute(
            "INSERT INTO events VALUES (?1, ?2, ?3, ?4)",
            params![run, seq, kind, body],
        )?;
        if let Event::StepFinished {
            index,
            node,
            outcome,
            observed,
            ..
        } = event
        {
            self.conn.execute(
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
            self.snapshot(run, &format!("after step {index}"), observed)?;
        }
        Ok(())
    }

    /// Record a state snapshot.
    ///
    /// # Errors
    /// On a database error.
    pub fn snapshot(&self, run: i64, label: &str, state: &impl Serialize) -> Result<()> {
        let seq = self.next_seq("snapshots", run)?;
        self.conn.execute(
            "INSERT INTO snapshots VALUES (?1, ?2, ?3, ?4)",
            params![run, seq, label, serde_json::to_string(state)?],
        )?;
        Ok(())
    }

    /// Every run, newest first.
    ///
    /// # Errors
    /// On a database error.
    pub fn runs(&self) -> Result<Vec<RunRow>> {
        let mut stmt = self.conn.prepare(
            "SELECT id, started_at, ended_at, scene, task, instruction, method, status
             FROM runs ORDER BY id DESC",
        )?;
        let rows = stmt
            .query_map([], |r| {
                Ok(RunRow {
                    id: r.get(0)?,
                    started_at: r.get(1)?,
                    ended_at: r.get(2)?,
                    scene: r.get(3)?,
                    task: r.get(4)?,
                    instruction: r.get(5)?,
                    method: r.get(6)?,
                    status: r.get(7)?,
                })
            })?
            .collect::<rusqlite::Result<_>>()?;
        Ok(rows)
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
        let row = self.runs()?.into_iter().find(|r| r.id == run);
        let Some(row) = row else {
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

/// Records events of one run; a write failure stops the robot's run at
/// the next step, since acting on an unrecorded decision is not allowed.
#[derive(Debug)]
pub struct DbSink<'a> {
    pub db: &'a RunDb,
    pub run: i64,
    pub error: Option<String>,
}

impl EventSink for DbSink<'_> {
    fn event(&mut self, event: &Event) {
        if let Err(e) = self.db.record(self.run, event)
            && self.error.is_none()
        {
            self.error = Some(format!("{e:#}"));
        }
    }
}

/// A JSON list of strings as stored; a malformed one reads as empty.
fn json_list(text: &str) -> Vec<String> {
    serde_json::from_str(text).unwrap_or_default()
}

/// Brings a database created by an older host up to [`MIGRATIONS`], in
/// one transaction.
fn migrate(conn: &Connection) -> rusqlite::Result<()> {
    let version: i64 = conn.query_row("PRAGMA user_version", [], |r| r.get(0))?;
    let version = usize::try_from(version.max(1)).unwrap_or(1);
    if version > MIGRATIONS.len() {
        return Ok(());
    }
    let tx = conn.unchecked_transaction()?;
    for m in &MIGRATIONS[version - 1..] {
        tx.execute_batch(m)?;
    }
    tx.execute_batch(&format!("PRAGMA user_version = {}", MIGRATIONS.len() + 1))?;
    tx.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_recorded_and_dead_runs_marked_interrupted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("runs.sqlite");
        let db = RunDb::open(&path).expect("open");
        let run = db
            .start_run("s", Some("t"), "do it", "momastage")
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
}
