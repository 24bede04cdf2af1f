//! What can go wrong in the runtime, and errors as an operator reads them.
//!
//! Each [`Error`] names what failed and where — the file, the plugin or
//! the adapter — then the problem, with its causes as a chain of sources
//! (the scene crate's shape). `{:#}` prints the error and every cause, as
//! anyhow prints a chain, so a caller reads the same line whether or not
//! it wraps the error in `anyhow`: "adapter local: the environment
//! variable KEY (adapters.local.api-key-env) is not set". [`error_chain`]
//! prints any error on one line without a cause its parent already said.
//!
//! wasmtime's own errors are kept whole. Where the runtime adds no words
//! of its own they are the error ([`Error::Compile`], [`Error::Linker`],
//! [`Error::Bindings`]: their causes are wasmtime's); where it does, they
//! are the source ([`Error::Engine`], [`Error::SkillLink`]). Only the
//! loader's one-line reasons ([`Error::NotAComponent`],
//! [`Error::Unlinkable`]) print wasmtime's chain in their own message, as
//! they always have.

use std::fmt;
use std::path::{Path, PathBuf};

use momastage_ssg as ssg;

use crate::capability::Refusal;
use crate::contract::AdapterError;
use crate::limits::{CallFailure, one_line};
use crate::world::{PluginKind, Unclassified};

/// A runtime that cannot start, a plugin that cannot load, an adapter
/// that cannot be configured or called.
///
/// `{}` prints the error's own message, `{:#}` the message and then every
/// cause, `: `-separated.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The wasmtime engine could not be configured.
    Engine {
        #[source]
        source: wasmtime::Error,
    },
    /// The thread that advances the epoch could not be started.
    EpochThread {
        #[source]
        source: std::io::Error,
    },
    /// Bytes wasmtime cannot compile as a component: wasmtime's error.
    #[error(transparent)]
    Compile(wasmtime::Error),
    /// The plugin folder could not be listed.
    ReadFolder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A component file could not be read (its load failure names it).
    ReadComponent {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A component file that wasmtime cannot compile.
    NotAComponent {
        path: PathBuf,
        error: wasmtime::Error,
    },
    /// A component that exports neither world's interface, or one of
    /// another contract version.
    World(#[from] Unclassified),
    /// No manifest beside the component.
    NoManifest { path: PathBuf },
    /// A manifest that could not be read.
    ReadManifest {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A manifest that does not parse, or breaks a rule.
    Manifest { origin: String, problem: String },
    /// An import the granter refuses, naming the plugin and the interface.
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// The sandbox linker could not be built (a host bug): wasmtime's
    /// error.
    #[error(transparent)]
    Linker(wasmtime::Error),
    /// A component the loader cannot link against the linker of its
    /// grants (its load failure names the file).
    Unlinkable { error: wasmtime::Error },
    /// A loaded skill plugin that no longer links (a host bug: loading
    /// linked it).
    SkillLink {
        plugin: String,
        #[source]
        source: wasmtime::Error,
    },
    /// A loaded adapter component that does not link.
    AdapterLink {
        adapter: String,
        file: PathBuf,
        #[source]
        source: wasmtime::Error,
    },
    /// A component whose exports do not match the contract's generated
    /// bindings: wasmtime's error.
    #[error(transparent)]
    Bindings(wasmtime::Error),
    /// Instantiating a plugin or calling its `describe` trapped, overran
    /// its deadline or hit a limit.
    Call(CallFailure),
    /// A skill plugin's `describe` returned its own error.
    DescribeFailed { message: String },
    /// `describe` returned more than the host holds, said in full.
    TooLarge(String),
    /// A described node that is malformed or fails validation.
    Metadata(String),
    /// A component that describes itself under another name than its
    /// manifest's.
    NameMismatch {
        stem: String,
        manifest: String,
        described: String,
    },
    /// An adapter configuration that cannot be used, said in full.
    Config(String),
    /// The variable that should hold an adapter's API key is not set.
    KeyNotSet { var: String, adapter: String },
    /// An adapter configured on a component of the skill world.
    NotAnAdapter {
        adapter: String,
        file: PathBuf,
        kind: PluginKind,
    },
    /// An adapter's instantiation or call trapped, overran its deadline or
    /// hit a limit.
    AdapterCall {
        adapter: String,
        failure: CallFailure,
    },
    /// An adapter's `configure` returned its own error.
    ConfigureFailed {
        adapter: String,
        error: AdapterError,
    },
    /// The plugin folder could not be watched.
    Watch {
        path: PathBuf,
        #[source]
        source: notify::Error,
    },
    /// What the scene refuses.
    #[error(transparent)]
    Scene(#[from] momastage_scene::Error),
    /// A name, node or graph the skill-state graph refuses.
    #[error(transparent)]
    Ssg(#[from] ssg::Error),
    /// What (the adapter, the setting, the graph) the cause is about.
    At {
        at: String,
        #[source]
        source: Box<Error>,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.message(f)?;
        if f.alternate() {
            for cause in causes(self).skip(1) {
                write!(f, ": {cause}")?;
            }
        }
        Ok(())
    }
}

impl Error {
    /// The error's own message, without its causes.
    fn message(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Error as E;
        match self {
            E::Engine { .. } => f.write_str("configuring the wasmtime engine"),
            E::EpochThread { .. } => f.write_str("starting the epoch thread"),
            E::Compile(e) | E::Linker(e) | E::Bindings(e) => write!(f, "{e}"),
            E::ReadFolder { path, .. } => {
                write!(f, "cannot read plugin folder {}", path.display())
            }
            E::ReadComponent { .. } => f.write_str("cannot read the file"),
            E::NotAComponent { error, .. } => write!(
                f,
                "not a valid WebAssembly component: {}",
                one_line(&format!("{error:#}"))
            ),
            E::World(u) => write!(f, "{u}"),
            E::NoManifest { path } => write!(
                f,
                "no manifest: {} must sit beside the component and declare the interfaces it needs",
                file_name(path)
            ),
            E::ReadManifest { path, .. } => write!(f, "cannot read manifest {}", file_name(path)),
            E::Manifest { origin, problem } => write!(f, "manifest {origin}: {problem}"),
            E::Refused(r) => write!(f, "{r}"),
            E::Unlinkable { error } => {
                write!(f, "cannot link: {}", one_line(&format!("{error:#}")))
            }
            E::SkillLink { plugin, .. } => write!(f, "linking plugin {plugin}"),
            E::AdapterLink { adapter, file, .. } => {
                write!(f, "adapter {adapter}: cannot link {}", file.display())
            }
            E::Call(failure) => write!(f, "{failure}"),
            E::DescribeFailed { message } => write!(f, "describe failed: {message}"),
            E::TooLarge(sentence) | E::Config(sentence) => f.write_str(sentence),
            E::Metadata(problem) => write!(f, "invalid metadata: {problem}"),
            E::NameMismatch {
                stem,
                manifest,
                described,
            } => write!(
                f,
                "manifest {stem}.toml names plugin {manifest} but the component describes itself as {described}"
            ),
            E::KeyNotSet { var, adapter } => write!(
                f,
                "the environment variable {var} (adapters.{adapter}.api-key-env) is not set"
            ),
            E::NotAnAdapter {
                adapter,
                file,
                kind,
            } => write!(
                f,
                "adapter {adapter}: {} is a {} component, not an adapter",
                file.display(),
                kind.world()
            ),
            E::AdapterCall { adapter, failure } => write!(f, "adapter {adapter}: {failure}"),
            E::ConfigureFailed { adapter, error } => {
                write!(f, "adapter {adapter}: configure failed: {error}")
            }
            E::Watch { path, .. } => write!(f, "cannot watch {}", path.display()),
            E::Scene(e) => write!(f, "{e}"),
            E::Ssg(e) => write!(f, "{e}"),
            E::At { at, .. } => f.write_str(at),
        }
    }
}

/// A runtime result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Says what an error is about: [`Error::At`] around it.
pub(crate) trait At<T> {
    fn at(self, at: impl FnOnce() -> String) -> Result<T>;
}

impl<T, E: Into<Error>> At<T> for std::result::Result<T, E> {
    fn at(self, at: impl FnOnce() -> String) -> Result<T> {
        self.map_err(|e| Error::At {
            at: at(),
            source: Box::new(e.into()),
        })
    }
}

/// A file as errors name it when the folder goes without saying: its
/// name.
pub(crate) fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// An error and its causes on one line, `: `-separated. A cause the line
/// already ends with, as `: <cause>`, is left out: many errors print their
/// source in their own message as well as returning it, which `{:#}` would
/// repeat ("opening can0: … No such device: No such device").
///
/// An `anyhow::Error` is passed as `e.as_ref()`.
#[must_use]
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = String::new();
    for cause in causes(e) {
        let text = cause.to_string();
        let said = line
            .strip_suffix(text.as_str())
            .is_some_and(|head| head.ends_with(": "));
        if text.is_empty() || said {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

fn causes<'a>(
    e: &'a (dyn std::error::Error + 'static),
) -> impl Iterator<Item = &'a (dyn std::error::Error + 'static)> {
    std::iter::successors(Some(e), |cause| cause.source())
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("opening {interface}: {source}")]
    struct Opening {
        interface: String,
        source: std::io::Error,
    }

    #[test]
    fn a_cause_printed_by_its_parent_is_not_repeated() {
        let io = std::io::Error::from_raw_os_error(19);
        let io_text = io.to_string();
        let e = anyhow::Error::new(Opening {
            interface: "can0".into(),
            source: io,
        })
        .context("connecting to the robot");
        assert_eq!(
            error_chain(e.as_ref()),
            format!("connecting to the robot: opening can0: {io_text}")
        );
        assert_eq!(
            format!("{e:#}").matches(&io_text).count(),
            2,
            "what it avoids"
        );
    }

    #[test]
    fn causes_not_in_the_message_are_kept() {
        let e = anyhow::anyhow!("closed")
            .context("the link closed")
            .context("reading frame 3");
        // "the link closed" ends with "closed", but not as a printed cause.
        assert_eq!(
            error_chain(e.as_ref()),
            "reading frame 3: the link closed: closed"
        );
        let e = anyhow::anyhow!("No such device").context("opening can1");
        assert_eq!(error_chain(&*e), "opening can1: No such device");
    }

    #[test]
    fn the_chain_reads_as_anyhow_printed_it() {
        let e: Result<()> = Err(Error::KeyNotSet {
            var: "KEY".into(),
            adapter: "local".into(),
        });
        let e = e.at(|| "adapter local".to_owned()).unwrap_err();
        let line =
            "adapter local: the environment variable KEY (adapters.local.api-key-env) is not set";
        assert_eq!(e.to_string(), "adapter local");
        assert_eq!(format!("{e:#}"), line);
        assert_eq!(error_chain(&e), line);
        let e = anyhow::Error::from(e);
        assert_eq!(format!("{e:#}"), line, "wrapped, no cause twice");
        assert_eq!(error_chain(e.as_ref()), line);
        let io = || std::io::Error::from_raw_os_error(2);
        let e = Error::ReadComponent {
            path: "x.wasm".into(),
            source: io(),
        };
        assert_eq!(format!("{e:#}"), format!("cannot read the file: {}", io()));
        // What the skill runner built before: wasmtime's error into anyhow,
        // with context.
        let wasm = || wasmtime::Error::msg("expected func found nothing").context("export `x`");
        let e = Error::SkillLink {
            plugin: "p".into(),
            source: wasm(),
        };
        let before = anyhow::Error::from(wasm()).context("linking plugin p");
        assert_eq!(e.to_string(), before.to_string());
        assert_eq!(format!("{e:#}"), format!("{before:#}"));
        assert_eq!(error_chain(&e), error_chain(before.as_ref()));
    }

    #[test]
    fn wasmtime_errors_print_the_same_every_way() {
        let engine = wasmtime::Engine::default();
        let Err(w) = wasmtime::component::Component::new(&engine, b"not wasm") else {
            panic!("compiled garbage");
        };
        let (top, whole) = (w.to_string(), format!("{w:#}"));
        let before = anyhow::Error::from(w);
        assert_eq!(format!("{before:#}"), whole, "what callers printed before");
        let Err(w) = wasmtime::component::Component::new(&engine, b"not wasm") else {
            panic!("compiled garbage");
        };
        let e = Error::Compile(w);
        assert_eq!(e.to_string(), top);
        assert_eq!(format!("{e:#}"), whole);
        assert_eq!(error_chain(&e), error_chain(before.as_ref()));
        assert_eq!(format!("{:#}", anyhow::Error::from(e)), whole);
        // A variant that is wasmtime's error gives its causes too.
        let e = Error::Linker(wasmtime::Error::msg("defined twice").context("`log`"));
        assert_eq!(e.to_string(), "`log`");
        assert_eq!(format!("{e:#}"), "`log`: defined twice");
    }

    #[test]
    fn errors_cross_threads() {
        fn send_sync<T: Send + Sync + 'static>() {}
        send_sync::<Error>();
    }
}
