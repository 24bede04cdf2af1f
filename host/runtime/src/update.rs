//! A change of the served plugin set, validated and ready to swap in: what
//! hot reload produces ([`crate::reload`]) and what its consumers take in
//! between steps — the skill runner its new skill plugins
//! ([`crate::skills::SkillRunner::apply`]), the planner its new adapters.
//!
//! It is its own module so that the consumers depend on the change alone,
//! not on the reloader and the file watcher that produce it.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use momastage_ssg as ssg;

use crate::plugin::LoadedPlugin;

/// A validated new plugin set, ready to swap in.
#[derive(Debug, Clone)]
pub struct Update {
    /// Every skill plugin now served.
    pub plugins: Vec<LoadedPlugin>,
    /// The graph over their nodes.
    pub graph: Arc<ssg::SkillGraph>,
    /// Files loaded anew (changed or added).
    pub changed: Vec<PathBuf>,
    /// Files whose plugin is gone.
    pub removed: Vec<PathBuf>,
    /// Nodes that are new, and nodes no longer served.
    pub added_nodes: Vec<String>,
    pub removed_nodes: Vec<String>,
    /// Adapter components loaded anew in the same batch.
    pub adapters: Vec<LoadedPlugin>,
    /// When the first file event of the batch arrived (for latency).
    pub since: Option<Instant>,
}
