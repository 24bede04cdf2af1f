//! The results database: one SQLite file per evaluation, holding the
//! protocol it runs and every finished episode, each committed as it ends.
//!
//! A rerun with the same protocol skips the episodes already there, so an
//! interrupted evaluation resumes where it stopped; shards of one protocol
//! write their own files, and [`Results::merge`] combines them.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OptionalExtension, params};

use crate::error::{Error, Result};
use crate::protocol::{EpisodeKey, Protocol};
use crate::record::{EpisodeRecord, Timing};

/// An open results database.
#[derive(Debug)]
pub struct Results {
    conn: Connection,
    path: PathBuf,
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS episodes (
    id TEXT PRIMARY KEY,
    record TEXT NOT NULL,
    planning_s REAL NOT NULL,
    wall_s REAL NOT NULL,
    robot_s REAL NOT NULL
);
";

impl Results {
    fn err(&self, what: impl std::fmt::Display) -> Error {
        Error::Results {
            path: self.path.display().to_string(),
            what: what.to_string(),
        }
    }

    /// Open (or create) the database at `path`.
    ///
    /// # Errors
    /// It cannot be opened or is not a results database.
    pub fn open(path: &Path) -> Result<Results> {
        let fail = |what: String| Error::Results {
            path: path.display().to_string(),
            what,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| fail(format!("creating its folder: {e}")))?;
        }
        let conn = Connection::open(path).map_err(|e| fail(e.to_string()))?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(|e| fail(e.to_string()))?;
        conn.execute_batch("PRAGMA journal_mode = WAL; PRAGMA synchronous = NORMAL;")
            .map_err(|e| fail(e.to_string()))?;
        conn.execute_batch(SCHEMA)
            .map_err(|e| fail(format!("not a results database: {e}")))?;
        Ok(Results {
            conn,
            path: path.to_path_buf(),
        })
    }

    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A metadata value.
    ///
    /// # Errors
    /// On a database error.
    pub fn meta(&self, key: &str) -> Result<Option<String>> {
        self.conn
            .query_row("SELECT value FROM meta WHERE key = ?1", params![key], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Set a metadata value.
    ///
    /// # Errors
    /// On a database error.
    pub fn set_meta(&self, key: &str, value: &str) -> Result<()> {
        self.conn
            .execute(
                "INSERT INTO meta (key, value) VALUES (?1, ?2)
                 ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                params![key, value],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// Bind the database to `protocol`: a new database takes it; one that
    /// holds another protocol is refused.
    ///
    /// # Errors
    /// The database holds a different protocol (named), or a database
    /// error.
    pub fn bind(&self, protocol: &Protocol) -> Result<()> {
        let text = protocol.canonical()?;
        match self.meta("protocol")? {
            None => {
                self.set_meta("protocol", &text)?;
                self.set_meta("protocol-name", &protocol.name)
            }
            Some(t) if t == text => Ok(()),
            Some(t) => {
                let other = toml::from_str::<Protocol>(&t)
                    .map(|p| p.name)
                    .unwrap_or_else(|_| "an unreadable protocol".into());
                Err(self.err(format!(
                    "holds the results of protocol {other:?} as it was written then, not of this {:?}: \
                     use another results file, or delete this one",
                    protocol.name
                )))
            }
        }
    }

    /// The protocol the database holds.
    ///
    /// # Errors
    /// None is bound, or it does not parse.
    pub fn protocol(&self) -> Result<Protocol> {
        let text = self
            .meta("protocol")?
            .ok_or_else(|| self.err("holds no protocol (no episode was ever run into it)"))?;
        toml::from_str(&text).map_err(|e| self.err(format!("its protocol does not parse: {e}")))
    }

    /// The ids of the episodes already there.
    ///
    /// # Errors
    /// On a database error.
    pub fn done(&self) -> Result<BTreeSet<String>> {
        let mut stmt = self
            .conn
            .prepare("SELECT id FROM episodes")
            .map_err(|e| self.err(e))?;
        stmt.query_map([], |r| r.get(0))
            .and_then(Iterator::collect)
            .map_err(|e| self.err(e))
    }

    /// Commit one finished episode.
    ///
    /// # Errors
    /// On a database error.
    pub fn put(&self, record: &EpisodeRecord, timing: &Timing) -> Result<()> {
        let body = serde_json::to_string(record).map_err(|e| self.err(e))?;
        self.conn
            .execute(
                "INSERT OR REPLACE INTO episodes (id, record, planning_s, wall_s, robot_s)
                 VALUES (?1, ?2, ?3, ?4, ?5)",
                params![
                    record.key.id(),
                    body,
                    timing.planning_s,
                    timing.wall_s,
                    timing.robot_s
                ],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// Every episode, ordered by id.
    ///
    /// # Errors
    /// On a database error or a record that does not parse.
    pub fn records(&self) -> Result<Vec<(EpisodeRecord, Timing)>> {
        let mut stmt = self
            .conn
            .prepare("SELECT id, record, planning_s, wall_s, robot_s FROM episodes ORDER BY id")
            .map_err(|e| self.err(e))?;
        let rows: Vec<(String, String, f64, f64, f64)> = stmt
            .query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
            })
            .and_then(Iterator::collect)
            .map_err(|e| self.err(e))?;
        rows.into_iter()
            .map(|(id, body, planning_s, wall_s, robot_s)| {
                let record: EpisodeRecord = serde_json::from_str(&body)
                    .map_err(|e| self.err(format!("episode {id}: {e}")))?;
                Ok((
                    record,
                    Timing {
                        planning_s,
                        wall_s,
                        robot_s,
                    },
                ))
            })
            .collect()
    }

    /// Copy every episode of `others` into this database (bound to the
    /// same protocol as they are). An episode in two of them must have the
    /// same record in both.
    ///
    /// # Errors
    /// A file that holds another protocol, two different records of one
    /// episode (named), or a database error.
    pub fn merge(&self, others: &[PathBuf]) -> Result<usize> {
        let mut added = 0;
        for path in others {
            let other = Results::open(path)?;
            let protocol = other.protocol()?;
            self.bind(&protocol)?;
            for key in ["platform", "plugins", "adapters"] {
                if let (None, Some(v)) = (self.meta(key)?, other.meta(key)?) {
                    self.set_meta(key, &v)?;
                }
            }
            for (record, timing) in other.records()? {
                if let Some(mine) = self.record(&record.key)? {
                    if mine != record {
                        return Err(self.err(format!(
                            "episode {} differs between the merged files (last seen in {})",
                            record.key.id(),
                            path.display()
                        )));
                    }
                    continue;
                }
                self.put(&record, &timing)?;
                added += 1;
            }
        }
        Ok(added)
    }

    /// One episode's record.
    ///
    /// # Errors
    /// On a database error.
    pub fn record(&self, key: &EpisodeKey) -> Result<Option<EpisodeRecord>> {
        let body: Option<String> = self
            .conn
            .query_row(
                "SELECT record FROM episodes WHERE id = ?1",
                params![key.id()],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.err(e))?;
        body.map(|b| serde_json::from_str(&b).map_err(|e| self.err(e)))
            .transpose()
    }
}
