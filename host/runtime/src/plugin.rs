//! Loading plugin components: compile (through the cache), check the
//! world ([`crate::world`]), read the manifest beside the component and
//! decide with the operator's grants what its linker provides
//! ([`crate::grants`]), instantiate it in the sandbox
//! ([`crate::sandbox`]), call `describe` under the describe deadline,
//! bound and validate the metadata, and check that the component
//! describes itself under its manifest's name.
//!
//! Every component in a folder is loaded on its own: one that fails gives
//! one [`LoadFailure`] naming the file and the reason, and the others still
//! load.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, anyhow, bail};
use momastage_ssg as ssg;
use serde::Serialize;
use wasmtime::Store;
use wasmtime::component::Component;

use crate::bindings::{adapter, skill, wit};
use crate::caps::{Detached, PluginState, Robot};
use crate::convert::node_from_wit;
use crate::engine::Runtime;
use crate::grants::{CapabilitySet, Grants, Manifest};
use crate::http::HttpPolicy;
use crate::limits::CallSpec;
use crate::sandbox;
use crate::world::classify;
use momastage_scene::Scene;

pub use crate::limits::{DESCRIBE_DEADLINE, MEMORY_LIMIT};
pub use crate::world::PluginKind;

/// The most nodes one plugin may describe.
pub const MAX_NODES: usize = 10_000;
/// The longest text (a name, a description) a plugin may return, bytes.
pub const MAX_TEXT: usize = 4096;
/// The longest list inside one node (parameters, conditions), entries.
pub const MAX_LIST: usize = 1024;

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
    /// The capabilities its linker provides: what it imports, each
    /// declared in its manifest and granted by the operator.
    pub capabilities: CapabilitySet,
    /// The nodes it serves (skills only).
    pub nodes: Vec<ssg::SkillNode>,
    /// The compiled form came from the cache.
    pub cached: bool,
    pub component: Component,
}

impl LoadedPlugin {
    /// The component's file name without `.wasm`: the key of its scene
    /// settings.
    #[must_use]
    pub fn stem(&self) -> String {
        stem(&self.file)
    }
}

fn stem(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

impl std::fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPlugin")
            .field("file", &self.file)
            .field("kind", &self.kind)
            .field("info", &self.info)
            .field("capabilities", &self.capabilities)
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

/// Loads components: compiles them, checks their world, their manifest
/// and grants, then instantiates each in the sandbox and calls `describe`.
pub struct Loader<'r> {
    runtime: &'r Runtime,
    grants: Grants,
    robot: Arc<dyn Robot>,
}

impl std::fmt::Debug for Loader<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Loader")
            .field("grants", &self.grants)
            .finish_non_exhaustive()
    }
}

impl<'r> Loader<'r> {
    /// A loader on `runtime` with the built-in grants of the bundled
    /// plugins ([`Grants::bundled`]); its plugins see no robot while
    /// describing.
    ///
    /// # Errors
    /// None today; kept fallible for the host's setup to grow.
    pub fn new(runtime: &'r Runtime) -> Result<Loader<'r>> {
        Ok(Loader {
            runtime,
            grants: Grants::bundled(),
            robot: Arc::new(Detached::default()),
        })
    }

    /// The same loader granting `grants` instead.
    #[must_use]
    pub fn with_grants(mut self, grants: Grants) -> Loader<'r> {
        self.grants = grants;
        self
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
        let manifest = Manifest::for_component(file)?;
        let granted = self.grants.granted(&manifest.name, &manifest.capabilities);
        let capabilities = crate::grants::grant(
            &manifest.name,
            kind,
            &manifest.capabilities,
            &granted,
            &imports,
        )?;
        let stem = stem(file);
        let linker = sandbox::linker(engine, &capabilities)?;
        let pre = linker
            .instantiate_pre(&component)
            .map_err(|e| anyhow!("cannot link: {}", root_cause(&e)))?;
        let mut store = sandbox::store(
            self.runtime,
            &manifest.name,
            self.robot.clone(),
            HttpPolicy::default(),
        );
        let limits = self.runtime.limits();
        let (info, nodes) = match kind {
            PluginKind::Skill => {
                let instance = skill::SkillPre::new(pre)?
                    .instantiate(&mut store)
                    .map_err(|e| call_error(&store, &e))?;
                let ctx = scene_context(scene, &stem);
                sandbox::begin_call(&mut store, &CallSpec::describe(limits));
                let described = instance
                    .momastage_platform_skill_plugin()
                    .call_describe(&mut store, &ctx);
                let described = finish(&store, described)?
                    .map_err(|msg| anyhow!("describe failed: {}", single_line(&msg)))?;
                check_description(&described)?;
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
                let p = described.plugin;
                (
                    PluginInfo {
                        name: p.name,
                        version: p.version,
                        description: p.description,
                    },
                    nodes,
                )
            }
            PluginKind::Adapter => {
                let instance = adapter::VlmAdapterPre::new(pre)?
                    .instantiate(&mut store)
                    .map_err(|e| call_error(&store, &e))?;
                sandbox::begin_call(&mut store, &CallSpec::describe(limits));
                let described = instance
                    .momastage_platform_adapter()
                    .call_describe(&mut store);
                let info = finish(&store, described)?;
                (
                    PluginInfo {
                        name: info.name,
                        version: info.version,
                        description: info.description,
                    },
                    Vec::new(),
                )
            }
        };
        for (field, text) in [
            ("name", &info.name),
            ("version", &info.version),
            ("description", &info.description),
        ] {
            if text.len() > MAX_TEXT {
                bail!(
                    "describe returned a {}-byte plugin {field} (at most {MAX_TEXT} bytes)",
                    text.len()
                );
            }
        }
        if info.name != manifest.name {
            bail!(
                "manifest {}.toml names plugin {} but the component describes itself as {}",
                stem,
                manifest.name,
                single_line(&info.name)
            );
        }
        Ok(LoadedPlugin {
            file: file.to_owned(),
            kind,
            info,
            imports,
            capabilities,
            nodes,
            cached,
            component,
        })
    }
}

/// The result of a guest call armed by [`sandbox::begin_call`]: a trap,
/// an overrun or a limit hit as an error naming what happened.
fn finish<T>(store: &Store<PluginState>, r: wasmtime::Result<T>) -> Result<T> {
    match r {
        Ok(v) => match sandbox::overrun(store) {
            Some(f) => Err(anyhow!(f.message)),
            None => Ok(v),
        },
        Err(e) => Err(call_error(store, &e)),
    }
}

fn call_error(store: &Store<PluginState>, e: &wasmtime::Error) -> anyhow::Error {
    anyhow!(sandbox::failure(store, e).message)
}

/// `describe` must not return more than the host will hold: at most
/// [`MAX_NODES`] nodes, texts of at most [`MAX_TEXT`] bytes and lists of
/// at most [`MAX_LIST`] entries in each node.
fn check_description(
    d: &skill::exports::momastage::platform::skill_plugin::Description,
) -> Result<()> {
    if d.nodes.len() > MAX_NODES {
        bail!(
            "describe returned {} nodes; a plugin may serve at most {MAX_NODES}",
            d.nodes.len()
        );
    }
    for n in &d.nodes {
        check_node(n)?;
    }
    Ok(())
}

fn check_node(n: &wit::SkillNode) -> Result<()> {
    let shown = if n.id.len() > 60 {
        let mut cut = 60;
        while !n.id.is_char_boundary(cut) {
            cut -= 1;
        }
        format!("{}…", &n.id[..cut])
    } else {
        n.id.clone()
    };
    let text = |field: &str, t: &str| -> Result<()> {
        if t.len() > MAX_TEXT {
            bail!(
                "describe returned a {}-byte {field} for node {shown} (at most {MAX_TEXT} bytes)",
                t.len()
            );
        }
        Ok(())
    };
    let list = |field: &str, len: usize, max: usize| -> Result<()> {
        if len > max {
            bail!("describe returned {len} {field} for node {shown} (at most {max})");
        }
        Ok(())
    };
    let term = |field: &str, t: &wit::Term| match t {
        wit::Term::Named(s) | wit::Term::Param(s) => text(field, s),
    };
    text("id", &n.id)?;
    text("description", &n.description)?;
    list("parameters", n.parameters.len(), MAX_LIST)?;
    for p in &n.parameters {
        text("parameter name", &p.name)?;
    }
    let pre = &n.precondition;
    match &pre.region {
        wit::RegionCondition::Any => {}
        wit::RegionCondition::Equals(t) => term("region", t)?,
        wit::RegionCondition::OneOf(ts) => {
            list("regions", ts.len(), MAX_LIST)?;
            for t in ts {
                term("region", t)?;
            }
        }
    }
    list("gripper requirements", pre.grippers.len(), MAX_LIST)?;
    for g in &pre.grippers {
        text("gripper name", &g.gripper)?;
        if let wit::GripperCondition::Holding(t) = &g.condition {
            term("object", t)?;
        }
    }
    list("flag requirements", pre.flags.len(), MAX_LIST)?;
    for f in &pre.flags {
        text("flag name", &f.flag)?;
    }
    list("objects-here terms", pre.objects_here.len(), MAX_LIST)?;
    for t in &pre.objects_here {
        term("object", t)?;
    }
    let d = &n.delta;
    if let Some(m) = &d.region {
        if let Some(f) = &m.from {
            term("region", f)?;
        }
        term("region", &m.to)?;
    }
    list("gripper changes", d.grippers.len(), MAX_LIST)?;
    for g in &d.grippers {
        text("gripper name", &g.gripper)?;
        match &g.change {
            wit::GripperChange::Add(t) | wit::GripperChange::Sub(t) => term("object", t)?,
            wit::GripperChange::Clear => {}
        }
    }
    list("flag changes", d.flags.len(), MAX_LIST)?;
    for f in &d.flags {
        text("flag name", &f.flag)?;
    }
    if let Some(succ) = &n.successors {
        list("successors", succ.len(), MAX_NODES)?;
        for s in succ {
            text("successor", s)?;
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

fn root_cause(e: &impl std::fmt::Display) -> String {
    single_line(&format!("{e:#}"))
}

fn single_line(s: &str) -> String {
    sandbox::one_line(s)
}

fn one_line(e: &anyhow::Error) -> String {
    single_line(&format!("{e:#}"))
}
