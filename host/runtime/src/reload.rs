//! Hot reload of skill plugins.
//!
//! A [`Reloader`] holds the skill plugins being served. Given the files
//! that changed, it compiles them (through the compile cache), checks the
//! world and imports, runs `describe`, validates the metadata, checks that
//! node ids stay unique and that the resulting skill-state graph builds,
//! and only then commits the new set and returns an [`Update`]. A broken
//! new version never replaces a working one: [`Reloader::apply`] returns
//! the error and the old set stays. Removing a file removes its nodes the
//! same way.
//!
//! [`watch`] runs a reloader on a folder off the execution path: it
//! watches the folder (`notify`), debounces bursts of file events (a copy
//! or a build writes a file in several steps), applies the batch and sends
//! each outcome as a [`ReloadEvent`]. The executor picks events up between
//! steps (`momastage_core::executor::Reloads`), so a skill that is running when
//! its file changes finishes on the old version and the next step uses
//! the new one; the rest of the plan is re-verified against the new graph
//! and replanned when it no longer holds.
//!
//! A changed adapter component is loaded and validated the same way and
//! carried in the event ([`Update::adapters`], or
//! [`ReloadEvent::Adapters`] when no skill changed). The executor hands it
//! to the planner between steps: the adapter the run plans with is
//! restarted on the new version (`describe` and `configure` again), so
//! the next plan or repair request goes to it; if the new version fails to
//! start the old one keeps serving. Other adapters are not in use and are
//! left alone.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use momastage_ssg as ssg;
use notify::Watcher as _;

use crate::engine::Runtime;
use crate::error::{At as _, Error, Result};
use crate::plugin::{LoadedPlugin, Loader, PluginKind};
use momastage_scene::Scene;

pub use crate::update::Update;

/// Quiet time after the last file event before a batch is applied.
pub const DEBOUNCE: Duration = Duration::from_millis(40);
/// The longest a burst of events may delay a batch.
pub const MAX_BATCH_DELAY: Duration = Duration::from_millis(300);

/// What the watcher reports.
#[derive(Debug, Clone)]
pub enum ReloadEvent {
    /// A new set passed every check; swap it in.
    Updated(Box<Update>),
    /// The files changed but the new version was refused; the old one
    /// keeps serving.
    Rejected { files: Vec<PathBuf>, reason: String },
    /// Only adapters changed: the new versions, validated, for the planner
    /// to swap in.
    Adapters { plugins: Vec<LoadedPlugin> },
}

/// What a batch changed: the skill files loaded, the files removed and
/// the adapters loaded.
type Changes = (Vec<PathBuf>, Vec<PathBuf>, Vec<LoadedPlugin>);

/// The skill plugins being served, and how to reload them.
pub struct Reloader<'r> {
    loader: Loader<'r>,
    scene: Option<Scene>,
    current: BTreeMap<PathBuf, LoadedPlugin>,
}

impl std::fmt::Debug for Reloader<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reloader")
            .field("plugins", &self.current.keys().collect::<Vec<_>>())
            .finish_non_exhaustive()
    }
}

fn is_component(p: &Path) -> bool {
    p.extension().is_some_and(|x| x == "wasm")
}

impl<'r> Reloader<'r> {
    /// A reloader serving the skill plugins of `plugins`.
    ///
    /// # Errors
    /// When the loader cannot be built (a host bug).
    pub fn new(
        runtime: &'r Runtime,
        scene: Option<&Scene>,
        plugins: &[LoadedPlugin],
    ) -> Result<Reloader<'r>> {
        Ok(Reloader {
            loader: Loader::new(runtime)?,
            scene: scene.cloned(),
            current: plugins
                .iter()
                .filter(|p| p.kind == PluginKind::Skill)
                .map(|p| (p.file.clone(), p.clone()))
                .collect(),
        })
    }

    /// Load changed files with `grants` (the host configuration's) rather
    /// than the bundled plugins' built-in grants.
    #[must_use]
    pub fn with_grants(mut self, grants: crate::grants::Grants) -> Reloader<'r> {
        self.loader = self.loader.with_grants(grants);
        self
    }

    /// The skill plugins served now, by file.
    #[must_use]
    pub fn plugins(&self) -> Vec<LoadedPlugin> {
        self.current.values().cloned().collect()
    }

    fn graph(&self, plugins: &BTreeMap<PathBuf, LoadedPlugin>) -> Result<ssg::SkillGraph> {
        let nodes: Vec<ssg::SkillNode> = plugins
            .values()
            .flat_map(|p| p.nodes.iter().cloned())
            .collect();
        match &self.scene {
            Some(s) => s.graph_builder(nodes)?.build(),
            None => ssg::SkillGraph::builder().nodes(nodes).build(),
        }
        .at(|| "the skill-state graph of the new plugin set".to_owned())
    }

    /// Reload after `paths` changed (written, created or removed). Returns
    /// the outcome to report, or `None` when no component changed.
    pub fn apply(&mut self, paths: &[PathBuf]) -> Option<ReloadEvent> {
        let paths: BTreeSet<PathBuf> = paths.iter().filter(|p| is_component(p)).cloned().collect();
        if paths.is_empty() {
            return None;
        }
        let reject = |reason: String| {
            Some(ReloadEvent::Rejected {
                files: paths.iter().cloned().collect(),
                reason,
            })
        };
        let mut next = self.current.clone();
        let (changed, removed, adapters) = match self.load_changes(&paths, &mut next) {
            Ok(loaded) => loaded,
            Err(reason) => return reject(reason),
        };
        if changed.is_empty() && removed.is_empty() {
            return (!adapters.is_empty()).then_some(ReloadEvent::Adapters { plugins: adapters });
        }
        if let Err(reason) = unique_node_ids(&next) {
            return reject(reason);
        }
        let graph = match self.graph(&next) {
            Ok(g) => g,
            Err(e) => return reject(format!("{e:#}")),
        };
        let (added_nodes, removed_nodes) = node_changes(&self.current, &next);
        let update = Update {
            plugins: next.values().cloned().collect(),
            graph: Arc::new(graph),
            changed,
            removed,
            added_nodes,
            removed_nodes,
            adapters,
            since: None,
        };
        self.current = next;
        Some(ReloadEvent::Updated(Box::new(update)))
    }

    /// Load each of `paths` into `next`, or drop it from `next` when the
    /// file is gone. The first file that fails to load stops the batch
    /// with its reason.
    fn load_changes(
        &self,
        paths: &BTreeSet<PathBuf>,
        next: &mut BTreeMap<PathBuf, LoadedPlugin>,
    ) -> Result<Changes, String> {
        let mut changed = Vec::new();
        let mut removed = Vec::new();
        let mut adapters = Vec::new();
        for path in paths {
            if !path.is_file() {
                if next.remove(path).is_some() {
                    removed.push(path.clone());
                }
                continue;
            }
            let report = self
                .loader
                .load_files(std::slice::from_ref(path), self.scene.as_ref());
            if let Some(f) = report.failures.first() {
                return Err(format!("{}: {}", f.file.display(), f.reason));
            }
            for p in report.plugins {
                match p.kind {
                    PluginKind::Skill => {
                        next.insert(path.clone(), p);
                        changed.push(path.clone());
                    }
                    PluginKind::Adapter => adapters.push(p),
                }
            }
        }
        Ok((changed, removed, adapters))
    }
}

/// Node ids stay unique across plugins.
fn unique_node_ids(plugins: &BTreeMap<PathBuf, LoadedPlugin>) -> Result<(), String> {
    let mut owner: BTreeMap<&str, &Path> = BTreeMap::new();
    for (file, p) in plugins {
        for n in &p.nodes {
            if let Some(other) = owner.insert(n.id.as_str(), file) {
                return Err(format!(
                    "node {} is served by both {} and {}",
                    n.id,
                    other.display(),
                    file.display()
                ));
            }
        }
    }
    Ok(())
}

/// The node ids `after` serves that `before` did not, and those it no
/// longer serves.
fn node_changes(
    before: &BTreeMap<PathBuf, LoadedPlugin>,
    after: &BTreeMap<PathBuf, LoadedPlugin>,
) -> (Vec<String>, Vec<String>) {
    let names = |m: &BTreeMap<PathBuf, LoadedPlugin>| -> BTreeSet<String> {
        m.values()
            .flat_map(|p| p.nodes.iter().map(|n| n.id.to_string()))
            .collect()
    };
    let (before, after) = (names(before), names(after));
    (
        after.difference(&before).cloned().collect(),
        before.difference(&after).cloned().collect(),
    )
}

/// Watch `dir` and reload into `out` until `stop` is set (checked every
/// 100 ms) or the receiver is dropped. Run it on its own thread.
///
/// # Errors
/// [`Error::Watch`] when the folder cannot be watched.
pub fn watch(
    reloader: Reloader<'_>,
    dir: &Path,
    out: &Sender<ReloadEvent>,
    stop: &AtomicBool,
) -> Result<()> {
    watch_with(reloader, dir, out, stop, || {})
}

/// As [`watch`], and calls `on_watching` once, as soon as the folder is
/// being watched: a change made after that call is seen and reloaded.
/// When the folder cannot be watched `on_watching` is dropped uncalled,
/// so a channel sender passed in it disconnects.
///
/// # Errors
/// [`Error::Watch`] when the folder cannot be watched.
pub fn watch_with(
    mut reloader: Reloader<'_>,
    dir: &Path,
    out: &Sender<ReloadEvent>,
    stop: &AtomicBool,
    on_watching: impl FnOnce(),
) -> Result<()> {
    let (tx, rx) = std::sync::mpsc::channel();
    let cannot_watch = |source| Error::Watch {
        path: dir.to_owned(),
        source,
    };
    let mut watcher = notify::recommended_watcher(tx).map_err(cannot_watch)?;
    watcher
        .watch(dir, notify::RecursiveMode::NonRecursive)
        .map_err(cannot_watch)?;
    on_watching();
    while !stop.load(Ordering::SeqCst) {
        let Some((paths, since)) = next_batch(&rx, stop) else {
            continue;
        };
        if let Some(mut event) = reloader.apply(&paths) {
            if let ReloadEvent::Updated(u) = &mut event {
                u.since = Some(since);
            }
            if out.send(event).is_err() {
                break;
            }
        }
    }
    Ok(())
}

type FileEvents = Receiver<notify::Result<notify::Event>>;

/// The paths of the next burst of file events: after the first one, wait
/// until the folder has been quiet for [`DEBOUNCE`] (at most
/// [`MAX_BATCH_DELAY`]). `None` on a 100 ms timeout with nothing.
fn next_batch(rx: &FileEvents, stop: &AtomicBool) -> Option<(Vec<PathBuf>, Instant)> {
    let first = match rx.recv_timeout(Duration::from_millis(100)) {
        Ok(e) => e,
        Err(RecvTimeoutError::Timeout) => return None,
        Err(RecvTimeoutError::Disconnected) => {
            stop.store(true, Ordering::SeqCst);
            return None;
        }
    };
    let since = Instant::now();
    let mut paths: BTreeSet<PathBuf> = BTreeSet::new();
    let mut take = |e: notify::Result<notify::Event>| {
        if let Ok(e) = e
            && !matches!(e.kind, notify::EventKind::Access(_))
        {
            paths.extend(e.paths);
        }
    };
    take(first);
    while since.elapsed() < MAX_BATCH_DELAY {
        match rx.recv_timeout(DEBOUNCE) {
            Ok(e) => take(e),
            Err(_) => break,
        }
    }
    (!paths.is_empty()).then(|| (paths.into_iter().collect(), since))
}
