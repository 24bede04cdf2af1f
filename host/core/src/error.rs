//! What can go wrong in the core: a session that cannot open, a task the
//! scene does not have, a run that cannot start, a run log that cannot be
//! written. Each error names what failed; its causes are a chain of
//! sources (`{:#}` in `anyhow`, or `momastage_runtime::error_chain`).

use std::path::PathBuf;

use momastage_ssg as ssg;

/// A boxed error from outside the core: what a robot backend's start
/// returns (the core does not know the backends' own error types).
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A session, task, run or run log that fails.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Loading plugins, starting the engine or an adapter, calling one.
    #[error(transparent)]
    Runtime(#[from] momastage_runtime::Error),
    /// A scene that cannot be loaded or used.
    #[error(transparent)]
    Scene(#[from] momastage_scene::Error),
    /// A name, goal or plan the skill-state graph refuses.
    #[error(transparent)]
    Ssg(#[from] ssg::Error),
    /// Some plugins did not load; a run does not start without them.
    #[error("some plugins did not load:\n  {}", .0.join("\n  "))]
    PluginsFailed(Vec<String>),
    /// The loaded nodes and the scene do not make a graph.
    #[error("building the skill-state graph")]
    Graph {
        #[source]
        source: ssg::Error,
    },
    /// The robot backend did not start (its own error says how).
    #[error(transparent)]
    Robot(BoxError),
    /// The scene has no task of that id.
    #[error("scene {scene} has no task {id:?}; its tasks: {tasks}")]
    NoTask {
        scene: String,
        id: String,
        tasks: String,
    },
    /// The configured adapter's plugin is not among the loaded ones.
    #[error("adapter {adapter:?}: no adapter plugin named {plugin:?} in {}", dir.display())]
    NoAdapter {
        adapter: String,
        plugin: String,
        dir: PathBuf,
    },
    /// A run was started on a session opened without a robot.
    #[error("this session has no robot: open it with `SessionBuilder::robot`")]
    NoRobot,
    /// Execution was asked for without a plan.
    #[error("no plan to execute: plan first, and only a found plan runs")]
    NoPlan,
    /// The robot's readings do not give an initial state.
    #[error("{0}")]
    InitialState(String),
    /// A proposed step whose node is not a well-formed name.
    #[error("step {step} node {node:?}: {source}")]
    BadStep {
        step: usize,
        node: String,
        #[source]
        source: ssg::Error,
    },
    /// The run log's folder could not be created.
    #[error("creating {}", path.display())]
    CreateDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The run log could not be opened, read or written.
    #[error("{what}")]
    RunLog {
        what: String,
        #[source]
        source: rusqlite::Error,
    },
    /// Another process held the run log's write lock past the busy
    /// timeout.
    #[error(
        "{doing}: the run log {} is locked by another writer (waited {} ms); \
         is another momastage-host writing it?",
        path.display(),
        waited.as_millis()
    )]
    RunLogLocked {
        path: PathBuf,
        waited: std::time::Duration,
        doing: String,
    },
    /// A record of a run could not be written; the run stopped there.
    #[error(transparent)]
    Unrecorded(#[from] crate::events::Unrecorded),
    /// A cassette of model exchanges that cannot be read or written.
    #[error("cassette {}: {what}", path.display())]
    Cassette {
        path: PathBuf,
        what: String,
        #[source]
        source: Option<std::io::Error>,
    },
    /// A replayed cassette does not answer the run's requests.
    #[error("{0}")]
    CassetteMismatch(String),
    /// A database error with nothing to add.
    #[error(transparent)]
    Db(#[from] rusqlite::Error),
    /// A record that does not serialise, or a stored one that does not
    /// parse.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A thread of the run (the plugin watcher) could not start or ended
    /// abnormally.
    #[error("{0}")]
    Thread(String),
}

/// A core result.
pub type Result<T, E = Error> = std::result::Result<T, E>;
