//! Loading plugin components: compile (through the cache), check the world
//! and the imports, instantiate, call `describe`, validate the metadata.
//!
//! Every component in a folder is loaded on its own: one that fails gives
//! one [`LoadFailure`] naming the file and the reason, and the others still
//! load.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use momastage_ssg as ssg;
use serde::Serialize;
use wasmtime::component::{Component, HasSelf, Linker};
use wasmtime::{Store, StoreLimitsBuilder};

use crate::bindings::{self, adapter, skill};
use crate::caps::{Detached, PluginState, Robot};
use crate::convert::node_from_wit;
use crate::http::HttpPolicy;
use crate::runtime::Runtime;
use crate::scene::Scene;

/// How long `describe` may take.
pub const DESCRIBE_DEADLINE: Duration = Duration::from_secs(5);
/// The linear-memory cap of one plugin store.
pub const MEMORY_LIMIT: usize = 256 << 20;

/// Which world a component implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PluginKind {
    Skill,
    Adapter,
}

impl PluginKind {
    /// The world's name.
    #[must_use]
    pub fn world(self) -> &'static str {
        match self {
            PluginKind::Skill => "skill",
            PluginKind::Adapter => "vlm-adapter",
        }
    }
}

/// What a plugin says about itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PluginInfo {
    pub name: String,
    pub version: String,
    pub description: String,
}

/// A plugin that loaded.
#[derive(Clone)]
pub struct LoadedPlugin {
    pub file: PathBuf,
    pub kind: PluginKind,
    pub info: PluginInfo,
    /// Interfaces the component imports, as the host names them.
    pub imports: Vec<String>,
    /// The nodes it serves (skills only).
    pub nodes: Vec<ssg::SkillNode>,
    /// The compiled form came from the cache.
    pub cached: bool,
    pub component: Component,
}

impl std::fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPlugin")
            .field("file", &self.file)
            .field("kind", &self.kind)
            .field("info", &self.info)
            .field("nodes", &self.nodes.len())
            .finish_non_exhaustive()
    }
}

/// A component that did not load, and why (one line).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LoadFailure {
    pub file: PathBuf,
    pub reason: String,
}

/// The result of loading a folder.
#[derive(Debug)]
pub struct LoadReport {
    pub plugins: Vec<LoadedPlugin>,
    pub failures: Vec<LoadFailure>,
}

impl LoadReport {
    /// Every node of every loaded skill plugin.
    #[must_use]
    pub fn nodes(&self) -> Vec<ssg::SkillNode> {
        self.plugins
            .iter()
            .flat_map(|p| p.nodes.iter().cloned())
            .collect()
    }
}

/// Loads components: holds the linkers for both worlds.
pub struct Loader<'r> {
    runtime: &'r Runtime,
    skill_linker: Linker<PluginState>,
    adapter_linker: Linker<PluginState>,
    robot: Arc<dyn Robot>,
}

impl std::fmt::Debug for Loader<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loader").finish_non_exhaustive()
    }
}

impl<'r> Loader<'r> {
    /// A loader on `runtime` whose plugins see no robot while describing.
    ///
    /// # Errors
    /// When the linkers cannot be built (a host bug).
    pub fn new(runtime: &'r Runtime) -> Result<Loader<'r>> {
        let engine = runtime.engine();
        let mut skill_linker = Linker::new(engine);
        wasmtime_wasi::p2::add_to_linker_sync(&mut skill_linker)?;
        skill::Skill::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut skill_linker, |s| s)?;

        let mut adapter_linker = Linker::new(engine);
        wasmtime_wasi::p2::add_to_linker_sync(&mut adapter_linker)?;
        wasmtime_wasi_http::p2::add_only_http_to_linker_sync(&mut adapter_linker)?;
        {
            use skill::momastage::platform::{clock, errors, log, types};
            types::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut adapter_linker, |s| s)?;
            errors::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut adapter_linker, |s| s)?;
            log::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut adapter_linker, |s| s)?;
            clock::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut adapter_linker, |s| s)?;
        }
        Ok(Loader {
            runtime,
            skill_linker,
            adapter_linker,
            robot: Arc::new(Detached::default()),
        })
    }

    /// Load every `*.wasm` file directly in `dir`, in name order.
    ///
    /// # Errors
    /// Only when the folder itself cannot be read; each component's own
    /// problems are [`LoadFailure`]s in the report.
    pub fn load_dir(&self, dir: &Path, scene: Option<&Scene>) -> Result<LoadReport> {
        let entries = std::fs::read_dir(dir)
            .with_context(|| format!("cannot read plugin folder {}", dir.display()))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "wasm") && p.is_file())
            .collect();
        files.sort();
        Ok(self.load_files(&files, scene))
    }

    /// Load the given component files.
    #[must_use]
    pub fn load_files(&self, files: &[PathBuf], scene: Option<&Scene>) -> LoadReport {
        let vocabulary = scene.and_then(|s| s.vocabulary().ok());
        let mut report = LoadReport {
            plugins: Vec::new(),
            failures: Vec::new(),
        };
        let mut owners: HashMap<String, String> = HashMap::new();
        for file in files {
            match self.load_one(file, scene, vocabulary.as_ref()) {
                Ok(plugin) => {
                    let clash = plugin.nodes.iter().find_map(|n| {
                        owners
                            .get(n.id.as_str())
                            .map(|owner| (n.id.to_string(), owner.clone()))
                    });
                    if let Some((node, owner)) = clash {
                        report.failures.push(LoadFailure {
                            file: file.clone(),
                            reason: format!(
                                "node {node} is already served by plugin {owner}; node ids must be unique"
                            ),
                        });
                        continue;
                    }
                    for n in &plugin.nodes {
                        owners.insert(n.id.to_string(), plugin.info.name.clone());
                    }
                    report.plugins.push(plugin);
                }
                Err(e) => report.failures.push(LoadFailure {
                    file: file.clone(),
                    reason: one_line(&e),
                }),
            }
        }
        report
    }

    fn load_one(
        &self,
        file: &Path,
        scene: Option<&Scene>,
        vocabulary: Option<&ssg::SceneVocabulary>,
    ) -> Result<LoadedPlugin> {
        let bytes = std::fs::read(file).context("cannot read the file")?;
        let (component, cached) = self
            .runtime
            .compile(&bytes)
            .map_err(|e| anyhow!("not a valid WebAssembly component: {}", root_cause(&e)))?;
        let engine = self.runtime.engine();
        let ty = component.component_type();
        let exports: Vec<String> = ty.exports(engine).map(|(n, _)| n.to_owned()).collect();
        let imports: Vec<String> = ty.imports(engine).map(|(n, _)| n.to_owned()).collect();
        let kind = classify(&exports)?;
        check_imports(kind, &imports)?;
        let stem = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();

        let mut store = self.store(&stem);
        match kind {
            PluginKind::Skill => {
                let pre = skill::SkillPre::new(
                    self.skill_linker
                        .instantiate_pre(&component)
                        .map_err(|e| anyhow!("cannot link: {}", root_cause(&e)))?,
                )?;
                let instance = pre
                    .instantiate(&mut store)
                    .map_err(|e| anyhow!("cannot instantiate: {}", root_cause(&e)))?;
                let ctx = scene_context(scene, &stem);
                store.set_epoch_deadline(Runtime::ticks(DESCRIBE_DEADLINE));
                let described = instance
                    .momastage_platform_skill_plugin()
                    .call_describe(&mut store, &ctx)
                    .map_err(|e| trap_reason("describe", &e))?
                    .map_err(|msg| anyhow!("describe failed: {}", single_line(&msg)))?;
                let info = PluginInfo {
                    name: described.plugin.name,
                    version: described.plugin.version,
                    description: described.plugin.description,
                };
                let mut nodes = Vec::with_capacity(described.nodes.len());
                for n in &described.nodes {
                    nodes.push(node_from_wit(n).map_err(|e| anyhow!("invalid metadata: {e}"))?);
                }
                let findings = ssg::validate_nodes(&nodes, vocabulary);
                if let Some(first) = findings.first() {
                    let more = if findings.len() > 1 {
                        format!(" (and {} more)", findings.len() - 1)
                    } else {
                        String::new()
                    };
                    bail!("invalid metadata: {first}{more}");
                }
                Ok(LoadedPlugin {
                    file: file.to_owned(),
                    kind,
                    info,
                    imports: imports.clone(),
                    nodes,
                    cached,
                    component,
                })
            }
            PluginKind::Adapter => {
                let pre = adapter::VlmAdapterPre::new(
                    self.adapter_linker
                        .instantiate_pre(&component)
                        .map_err(|e| anyhow!("cannot link: {}", root_cause(&e)))?,
                )?;
                let instance = pre
                    .instantiate(&mut store)
                    .map_err(|e| anyhow!("cannot instantiate: {}", root_cause(&e)))?;
                store.set_epoch_deadline(Runtime::ticks(DESCRIBE_DEADLINE));
                let info = instance
                    .momastage_platform_adapter()
                    .call_describe(&mut store)
                    .map_err(|e| trap_reason("describe", &e))?;
                Ok(LoadedPlugin {
                    file: file.to_owned(),
                    kind,
                    info: PluginInfo {
                        name: info.name,
                        version: info.version,
                        description: info.description,
                    },
                    imports: imports.clone(),
                    nodes: Vec::new(),
                    cached,
                    component,
                })
            }
        }
    }

    fn store(&self, plugin: &str) -> Store<PluginState> {
        let limits = StoreLimitsBuilder::new()
            .memory_size(MEMORY_LIMIT)
            .instances(64)
            .tables(64)
            .table_elements(1 << 20)
            .trap_on_grow_failure(true)
            .build();
        let state = PluginState::new(
            plugin.to_owned(),
            self.robot.clone(),
            limits,
            HttpPolicy::default(),
        );
        let mut store = Store::new(self.runtime.engine(), state);
        store.limiter(|s| &mut s.limits);
        // Instantiation may run guest code (a start function): give it the
        // describe deadline too, not the default of "already expired".
        store.set_epoch_deadline(Runtime::ticks(DESCRIBE_DEADLINE));
        store
    }
}

fn classify(exports: &[String]) -> Result<PluginKind> {
    if exports.iter().any(|e| e == bindings::SKILL_EXPORT) {
        return Ok(PluginKind::Skill);
    }
    if exports.iter().any(|e| e == bindings::ADAPTER_EXPORT) {
        return Ok(PluginKind::Adapter);
    }
    let other_version = exports.iter().find(|e| {
        e.starts_with("momastage:platform/skill-plugin@")
            || e.starts_with("momastage:platform/adapter@")
    });
    if let Some(e) = other_version {
        bail!(
            "built for another contract version: exports {e}, this host implements momastage:platform@{}",
            bindings::CONTRACT_VERSION
        );
    }
    let shown = if exports.is_empty() {
        "nothing".to_owned()
    } else {
        exports.join(", ")
    };
    bail!(
        "wrong world: exports {shown}; a skill exports {} and an adapter {}",
        bindings::SKILL_EXPORT,
        bindings::ADAPTER_EXPORT
    )
}

/// The interface names a component of `kind` may import.
fn import_allowed(kind: PluginKind, name: &str) -> bool {
    if name.starts_with("wasi:") {
        // WASI is linked with nothing granted: no files, environment,
        // arguments or sockets. `wasi:http` only for adapters.
        return !name.starts_with("wasi:http/") || kind == PluginKind::Adapter;
    }
    let Some(rest) = name.strip_prefix("momastage:platform/") else {
        return false;
    };
    let Some((iface, version)) = rest.split_once('@') else {
        return false;
    };
    if version != bindings::CONTRACT_VERSION {
        return false;
    }
    match kind {
        PluginKind::Skill => {
            bindings::SKILL_CAPABILITIES.contains(&iface) || iface == "types" || iface == "errors"
        }
        PluginKind::Adapter => matches!(iface, "log" | "clock" | "types" | "errors"),
    }
}

fn check_imports(kind: PluginKind, imports: &[String]) -> Result<()> {
    for name in imports {
        if !import_allowed(kind, name) {
            bail!(
                "imports {name}, which a component of the {} world may not import",
                kind.world()
            );
        }
    }
    Ok(())
}

pub(crate) fn scene_context(
    scene: Option<&Scene>,
    plugin: &str,
) -> skill::exports::momastage::platform::skill_plugin::SceneContext {
    use skill::exports::momastage::platform::skill_plugin as sp;
    match scene {
        None => sp::SceneContext {
            scene: String::new(),
            grippers: Vec::new(),
            regions: Vec::new(),
            objects: Vec::new(),
            flags: Vec::new(),
            settings: Vec::new(),
        },
        Some(s) => sp::SceneContext {
            scene: s.name.clone(),
            grippers: s.embodiment.grippers.clone(),
            regions: s
                .regions
                .iter()
                .map(|r| sp::RegionInfo {
                    name: r.name.clone(),
                    aliases: r.aliases.clone(),
                })
                .collect(),
            objects: s
                .objects
                .iter()
                .map(|o| sp::ObjectInfo {
                    name: o.name.clone(),
                    aliases: o.aliases.clone(),
                    region: o.region.clone(),
                    width: o.width,
                })
                .collect(),
            flags: s.flags.clone(),
            settings: s
                .settings_for(plugin)
                .into_iter()
                .map(|(key, value)| sp::Setting { key, value })
                .collect(),
        },
    }
}

/// What ended a call that did not return: a deadline, a limit or a trap.
fn trap_reason(call: &str, e: &wasmtime::Error) -> anyhow::Error {
    if let Some(trap) = e.downcast_ref::<wasmtime::Trap>() {
        if *trap == wasmtime::Trap::Interrupt {
            return anyhow!(
                "{call} did not return within {} s",
                DESCRIBE_DEADLINE.as_secs()
            );
        }
        return anyhow!("{call} trapped: {trap}");
    }
    anyhow!("{call} failed: {}", root_cause(e))
}

fn root_cause(e: &impl std::fmt::Display) -> String {
    single_line(&format!("{e:#}"))
}

fn single_line(s: &str) -> String {
    let line = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if line.len() > 400 {
        let mut cut = 400;
        while !line.is_char_boundary(cut) {
            cut -= 1;
        }
        format!("{}…", &line[..cut])
    } else {
        line
    }
}

fn one_line(e: &anyhow::Error) -> String {
    single_line(&format!("{e:#}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imports_are_checked_per_world() {
        assert!(import_allowed(
            PluginKind::Skill,
            "momastage:platform/arm@0.1.0"
        ));
        assert!(import_allowed(
            PluginKind::Skill,
            "wasi:cli/environment@0.2.6"
        ));
        assert!(!import_allowed(
            PluginKind::Skill,
            "wasi:http/outgoing-handler@0.2.12"
        ));
        assert!(import_allowed(
            PluginKind::Adapter,
            "wasi:http/outgoing-handler@0.2.12"
        ));
        assert!(!import_allowed(
            PluginKind::Adapter,
            "momastage:platform/arm@0.1.0"
        ));
        assert!(!import_allowed(
            PluginKind::Skill,
            "momastage:platform/arm@0.2.0"
        ));
        assert!(!import_allowed(PluginKind::Skill, "acme:robot/laser"));
    }

    #[test]
    fn wrong_world_names_the_exports() {
        let err = classify(&["wasi:cli/run@0.2.6".to_owned()]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "wrong world: exports wasi:cli/run@0.2.6; a skill exports momastage:platform/skill-plugin@0.1.0 and an adapter momastage:platform/adapter@0.1.0"
        );
        let err = classify(&["momastage:platform/skill-plugin@0.9.0".to_owned()]).unwrap_err();
        assert!(err.to_string().contains("another contract version"));
    }
}
