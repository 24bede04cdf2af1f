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
//! load. A node whose declared time budget is above the host's cap
//! ([`Limits::max_skill_budget`]) loads with a [`LoadWarning`]: its calls
//! run under the cap.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use momastage_ssg as ssg;
use serde::Serialize;
use wasmtime::component::{Component, InstancePre};
use wasmtime::{Engine, Store};

use crate::bindings::wit;
use crate::caps::{Detached, PluginState, Robot};
use crate::compat::{adapter, skill};
use crate::convert::node_from_wit;
use crate::engine::Runtime;
use crate::error::{Error, Result};
use crate::grants::{CapabilitySet, Grants, Manifest};
use crate::http::HttpPolicy;
use crate::limits::{CallSpec, Limits};
use crate::sandbox;
use crate::world::classify;
use momastage_scene::Scene;

pub use crate::limits::{DESCRIBE_DEADLINE, MAX_SKILL_BUDGET, MEMORY_LIMIT};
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
    /// BLAKE3 of the component's bytes, hex: which build of the plugin
    /// this is, for the run log.
    pub digest: String,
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

/// Something about a component that loaded which the operator should
/// know (one line): a node whose declared time budget the host caps.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct LoadWarning {
    pub file: PathBuf,
    pub message: String,
}

/// The result of loading a folder.
#[derive(Debug)]
pub struct LoadReport {
    pub plugins: Vec<LoadedPlugin>,
    pub failures: Vec<LoadFailure>,
    /// Also logged (`tracing::warn!`) as they are found.
    pub warnings: Vec<LoadWarning>,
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
    /// Only [`Error::ReadFolder`], when the folder itself cannot be read;
    /// each component's own problems are [`LoadFailure`]s in the report.
    pub fn load_dir(&self, dir: &Path, scene: Option<&Scene>) -> Result<LoadReport> {
        let entries = std::fs::read_dir(dir).map_err(|source| Error::ReadFolder {
            path: dir.to_owned(),
            source,
        })?;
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
            warnings: Vec::new(),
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
                    report
                        .warnings
                        .extend(budget_warnings(&plugin, self.runtime.limits()));
                    report.plugins.push(plugin);
                }
                Err(e) => report.failures.push(LoadFailure {
                    file: file.clone(),
                    reason: single_line(&format!("{e:#}")),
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
        let (component, cached, digest) = self.compile(file)?;
        let (kind, imports) = world(self.runtime.engine(), &component)?;
        let manifest = Manifest::for_component(file)?;
        let capabilities = self.capabilities(&manifest, kind, &imports)?;
        let stem = stem(file);
        let pre = self.link(&component, &capabilities)?;
        let mut store = sandbox::store(
            self.runtime,
            &manifest.name,
            self.robot.clone(),
            HttpPolicy::default(),
        );
        let limits = self.runtime.limits();
        let (info, nodes) = match kind {
            PluginKind::Skill => describe_skill(pre, &mut store, limits, scene, &stem, vocabulary)?,
            PluginKind::Adapter => (describe_adapter(pre, &mut store, limits)?, Vec::new()),
        };
        check_info(&info, &manifest.name, &stem)?;
        Ok(LoadedPlugin {
            file: file.to_owned(),
            kind,
            info,
            imports,
            capabilities,
            nodes,
            cached,
            digest,
            component,
        })
    }

    /// The component in `file`, compiled through the cache, whether it
    /// came from the cache, and the digest of its bytes.
    fn compile(&self, file: &Path) -> Result<(Component, bool, String)> {
        let bytes = std::fs::read(file).map_err(|source| Error::ReadComponent {
            path: file.to_owned(),
            source,
        })?;
        let digest = blake3::hash(&bytes).to_hex().to_string();
        let (component, cached) =
            self.runtime
                .compile_component(&bytes)
                .map_err(|error| Error::NotAComponent {
                    path: file.to_owned(),
                    error,
                })?;
        Ok((component, cached, digest))
    }

    /// What the linker provides: the capabilities the component imports,
    /// each declared in its manifest and granted by the operator.
    fn capabilities(
        &self,
        manifest: &Manifest,
        kind: PluginKind,
        imports: &[String],
    ) -> Result<CapabilitySet> {
        let granted = self.grants.granted(&manifest.name, &manifest.capabilities);
        crate::grants::grant(
            &manifest.name,
            kind,
            &manifest.capabilities,
            &granted,
            imports,
        )
        .map_err(Error::Refused)
    }

    /// The component linked against a sandbox linker providing
    /// `capabilities`.
    fn link(
        &self,
        component: &Component,
        capabilities: &CapabilitySet,
    ) -> Result<InstancePre<PluginState>> {
        let linker = sandbox::linker(self.runtime.engine(), capabilities)?;
        linker
            .instantiate_pre(component)
            .map_err(|error| Error::Unlinkable { error })
    }
}

/// A warning for each node of `plugin` whose declared time budget is above
/// the host's cap: it loads, and its calls run under the cap.
fn budget_warnings(plugin: &LoadedPlugin, limits: &Limits) -> Vec<LoadWarning> {
    let cap = limits.max_skill_budget;
    plugin
        .nodes
        .iter()
        .filter(|n| Duration::from_millis(u64::from(n.time_budget_ms)) > cap)
        .map(|n| {
            let declared = Duration::from_millis(u64::from(n.time_budget_ms));
            let message = format!(
                "node {} declares a time budget of {}, above the host's cap of {} \
                 (sandbox.max-skill-budget-s); its calls run under {}",
                n.id,
                sandbox::human(declared),
                sandbox::human(cap),
                sandbox::human(cap)
            );
            tracing::warn!(plugin = %plugin.info.name, file = %plugin.file.display(), "{message}");
            LoadWarning {
                file: plugin.file.clone(),
                message,
            }
        })
        .collect()
}

/// The component's kind, from its exports, and the interfaces it imports.
fn world(engine: &Engine, component: &Component) -> Result<(PluginKind, Vec<String>)> {
    let ty = component.component_type();
    let exports: Vec<String> = ty.exports(engine).map(|(n, _)| n.to_owned()).collect();
    let imports: Vec<String> = ty.imports(engine).map(|(n, _)| n.to_owned()).collect();
    let kind = classify(&exports)?;
    Ok((kind, imports))
}

/// Instantiate a skill plugin and call `describe` under the describe
/// deadline: its info, and its nodes bounded and validated.
fn describe_skill(
    pre: InstancePre<PluginState>,
    store: &mut Store<PluginState>,
    limits: &Limits,
    scene: Option<&Scene>,
    stem: &str,
    vocabulary: Option<&ssg::SceneVocabulary>,
) -> Result<(PluginInfo, Vec<ssg::SkillNode>)> {
    let instance = skill::SkillPre::new(pre)
        .map_err(Error::Bindings)?
        .instantiate(&mut *store)
        .map_err(|e| call_error(store, &e))?;
    let ctx = scene_context(scene, stem);
    sandbox::begin_call(store, &CallSpec::describe(limits));
    let described = instance
        .momastage_platform_skill_plugin()
        .call_describe(&mut *store, &ctx);
    let described = finish(store, described)?.map_err(|msg| Error::DescribeFailed {
        message: single_line(&msg),
    })?;
    check_description(&described)?;
    let nodes = validated_nodes(&described.nodes, vocabulary)?;
    let p = described.plugin;
    Ok((
        PluginInfo {
            name: p.name,
            version: p.version,
            description: p.description,
        },
        nodes,
    ))
}

/// The described nodes as SSG nodes, checked against the scene's
/// vocabulary.
fn validated_nodes(
    described: &[wit::SkillNode],
    vocabulary: Option<&ssg::SceneVocabulary>,
) -> Result<Vec<ssg::SkillNode>> {
    let mut nodes = Vec::with_capacity(described.len());
    for n in described {
        nodes.push(node_from_wit(n).map_err(|e| Error::Metadata(e.to_string()))?);
    }
    let findings = ssg::validate_nodes(&nodes, vocabulary);
    if let Some(first) = findings.first() {
        let more = if findings.len() > 1 {
            format!(" (and {} more)", findings.len() - 1)
        } else {
            String::new()
        };
        return Err(Error::Metadata(format!("{first}{more}")));
    }
    Ok(nodes)
}

/// Instantiate an adapter and call `describe` under the describe deadline.
fn describe_adapter(
    pre: InstancePre<PluginState>,
    store: &mut Store<PluginState>,
    limits: &Limits,
) -> Result<PluginInfo> {
    let instance = adapter::VlmAdapterPre::new(pre)
        .map_err(Error::Bindings)?
        .instantiate(&mut *store)
        .map_err(|e| call_error(store, &e))?;
    sandbox::begin_call(store, &CallSpec::describe(limits));
    let described = instance
        .momastage_platform_adapter()
        .call_describe(&mut *store);
    let info = finish(store, described)?;
    Ok(PluginInfo {
        name: info.name,
        version: info.version,
        description: info.description,
    })
}

/// The plugin's texts are at most [`MAX_TEXT`] bytes, and it describes
/// itself under its manifest's name.
fn check_info(info: &PluginInfo, manifest_name: &str, stem: &str) -> Result<()> {
    for (field, text) in [
        ("name", &info.name),
        ("version", &info.version),
        ("description", &info.description),
    ] {
        if text.len() > MAX_TEXT {
            return Err(Error::TooLarge(format!(
                "describe returned a {}-byte plugin {field} (at most {MAX_TEXT} bytes)",
                text.len()
            )));
        }
    }
    if info.name != manifest_name {
        return Err(Error::NameMismatch {
            stem: stem.to_owned(),
            manifest: manifest_name.to_owned(),
            described: single_line(&info.name),
        });
    }
    Ok(())
}

/// The result of a guest call armed by [`sandbox::begin_call`]: a trap,
/// an overrun or a limit hit as an error naming what happened.
fn finish<T>(store: &Store<PluginState>, r: wasmtime::Result<T>) -> Result<T> {
    match r {
        Ok(v) => match sandbox::overrun(store) {
            Some(f) => Err(Error::Call(f)),
            None => Ok(v),
        },
        Err(e) => Err(call_error(store, &e)),
    }
}

fn call_error(store: &Store<PluginState>, e: &wasmtime::Error) -> Error {
    Error::Call(sandbox::failure(store, e))
}

/// `describe` must not return more than the host will hold: at most
/// [`MAX_NODES`] nodes, texts of at most [`MAX_TEXT`] bytes and lists of
/// at most [`MAX_LIST`] entries in each node.
fn check_description(
    d: &skill::exports::momastage::platform::skill_plugin::Description,
) -> Result<()> {
    if d.nodes.len() > MAX_NODES {
        return Err(Error::TooLarge(format!(
            "describe returned {} nodes; a plugin may serve at most {MAX_NODES}",
            d.nodes.len()
        )));
    }
    for n in &d.nodes {
        check_node(n)?;
    }
    Ok(())
}

fn check_node(n: &wit::SkillNode) -> Result<()> {
    let shown = shown_id(&n.id);
    check_text(&shown, "id", &n.id)?;
    check_text(&shown, "description", &n.description)?;
    check_list(&shown, "parameters", n.parameters.len(), MAX_LIST)?;
    for p in &n.parameters {
        check_text(&shown, "parameter name", &p.name)?;
    }
    check_precondition(&shown, &n.precondition)?;
    check_delta(&shown, &n.delta)?;
    if let Some(succ) = &n.successors {
        check_list(&shown, "successors", succ.len(), MAX_NODES)?;
        for s in succ {
            check_text(&shown, "successor", s)?;
        }
    }
    Ok(())
}

/// A node id as errors show it: at most 60 bytes, cut at a character.
fn shown_id(id: &str) -> String {
    if id.len() > 60 {
        let mut cut = 60;
        while !id.is_char_boundary(cut) {
            cut -= 1;
        }
        format!("{}…", &id[..cut])
    } else {
        id.to_owned()
    }
}

fn check_precondition(node: &str, pre: &wit::Precondition) -> Result<()> {
    match &pre.region {
        wit::RegionCondition::Any => {}
        wit::RegionCondition::Equals(t) => check_term(node, "region", t)?,
        wit::RegionCondition::OneOf(ts) => {
            check_list(node, "regions", ts.len(), MAX_LIST)?;
            for t in ts {
                check_term(node, "region", t)?;
            }
        }
    }
    check_list(node, "gripper requirements", pre.grippers.len(), MAX_LIST)?;
    for g in &pre.grippers {
        check_text(node, "gripper name", &g.gripper)?;
        if let wit::GripperCondition::Holding(t) = &g.condition {
            check_term(node, "object", t)?;
        }
    }
    check_list(node, "flag requirements", pre.flags.len(), MAX_LIST)?;
    for f in &pre.flags {
        match &f.flag {
            wit::FlagRef::Named(n) => check_text(node, "flag name", n)?,
            wit::FlagRef::ReceptacleOf(t) => check_term(node, "object", t)?,
            wit::FlagRef::ReceptacleHere => {}
        }
    }
    check_list(node, "objects-here terms", pre.objects_here.len(), MAX_LIST)?;
    for t in &pre.objects_here {
        check_term(node, "object", t)?;
    }
    Ok(())
}

fn check_delta(node: &str, d: &wit::Delta) -> Result<()> {
    if let Some(m) = &d.region {
        if let Some(f) = &m.from {
            check_term(node, "region", f)?;
        }
        check_term(node, "region", &m.to)?;
    }
    check_list(node, "gripper changes", d.grippers.len(), MAX_LIST)?;
    for g in &d.grippers {
        check_text(node, "gripper name", &g.gripper)?;
        match &g.change {
            wit::GripperChange::Add(t) | wit::GripperChange::Sub(t) => {
                check_term(node, "object", t)?;
            }
            wit::GripperChange::Clear => {}
        }
    }
    check_list(node, "flag changes", d.flags.len(), MAX_LIST)?;
    for f in &d.flags {
        check_text(node, "flag name", &f.flag)?;
    }
    Ok(())
}

/// A text of node `node` is at most [`MAX_TEXT`] bytes.
fn check_text(node: &str, field: &str, t: &str) -> Result<()> {
    if t.len() > MAX_TEXT {
        return Err(Error::TooLarge(format!(
            "describe returned a {}-byte {field} for node {node} (at most {MAX_TEXT} bytes)",
            t.len()
        )));
    }
    Ok(())
}

/// A list of node `node` has at most `max` entries.
fn check_list(node: &str, field: &str, len: usize, max: usize) -> Result<()> {
    if len > max {
        return Err(Error::TooLarge(format!(
            "describe returned {len} {field} for node {node} (at most {max})"
        )));
    }
    Ok(())
}

fn check_term(node: &str, field: &str, t: &wit::Term) -> Result<()> {
    match t {
        wit::Term::Named(s) | wit::Term::Param(s) => check_text(node, field, s),
    }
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

fn single_line(s: &str) -> String {
    sandbox::one_line(s)
}
