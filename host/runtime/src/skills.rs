//! Running skill nodes: one store and instance per plugin, calls under the
//! node's time budget (capped by the host's [`Limits::max_skill_budget`]),
//! the robot made safe after every call however it ends, and a fresh
//! instance after any trap.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use momastage_ssg as ssg;
use serde::Serialize;
use wasmtime::Store;

use crate::bindings::wit;
use crate::caps::{LogLine, PluginState, Robot};
use crate::compat::skill;
use crate::engine::Runtime;
use crate::error::{Error, Result};
use crate::grants::CapabilitySet;
use crate::http::HttpPolicy;
use crate::limits::{CallFailure, CallSpec, Limits};
use crate::plugin::{LoadedPlugin, PluginKind};
use crate::sandbox;
use crate::update::Update;
use momastage_scene::Scene;

pub use crate::limits::FailureKind;

/// The longest message an outcome may carry, bytes.
pub const MAX_MESSAGE: usize = 64 << 10;
/// The most measurements an outcome may carry.
pub const MAX_OBSERVED: usize = 1024;

/// How a step ended, in the platform's taxonomy.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub struct StepOutcome {
    /// `None` for success.
    pub failure: Option<FailureKind>,
    pub message: String,
    pub observed: Vec<(String, f64, String)>,
    /// What the skill logged.
    pub logs: Vec<String>,
    /// The capability calls it made, when the runner traces.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub calls: Vec<String>,
    /// Robot time the step took.
    pub duration_ms: u64,
    /// What making the robot safe after the step did, when some device
    /// could not be made safe (the run must not go on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unsafe_after: Option<crate::caps::SafeStop>,
}

impl StepOutcome {
    /// A failure of `kind` with `message` and nothing else.
    #[must_use]
    pub fn failed(kind: FailureKind, message: String) -> StepOutcome {
        StepOutcome {
            failure: Some(kind),
            message,
            observed: Vec::new(),
            logs: Vec::new(),
            calls: Vec::new(),
            duration_ms: 0,
            unsafe_after: None,
        }
    }

    /// Whether the step succeeded.
    #[must_use]
    pub fn ok(&self) -> bool {
        self.failure.is_none()
    }
}

/// The instance-ready form of a loaded skill plugin: its component
/// linked with exactly the capabilities it was granted.
///
/// # Errors
/// [`Error::SkillLink`] when the component does not link (a host bug:
/// loading linked it), [`Error::Linker`] when the linker cannot be built.
pub fn skill_pre(runtime: &Runtime, plugin: &LoadedPlugin) -> Result<SkillPre> {
    let linker = sandbox::linker(runtime.engine(), &plugin.capabilities)?;
    link(&linker, plugin)
}

/// `plugin`'s component linked by `linker`, as a skill.
fn link(
    linker: &wasmtime::component::Linker<PluginState>,
    plugin: &LoadedPlugin,
) -> Result<SkillPre> {
    linker
        .instantiate_pre(&plugin.component)
        .and_then(skill::SkillPre::new)
        .map(SkillPre)
        .map_err(|source| Error::SkillLink {
            plugin: plugin.info.name.clone(),
            source,
        })
}

/// A skill component linked with its granted capabilities, ready to be
/// instantiated many times ([`SkillInstance::new`]).
#[derive(Clone)]
pub struct SkillPre(skill::SkillPre<PluginState>);

impl std::fmt::Debug for SkillPre {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillPre").finish_non_exhaustive()
    }
}

/// One live instance of a skill component in its sandboxed store.
pub struct SkillInstance {
    store: Store<PluginState>,
    bindings: skill::Skill,
    dead: bool,
}

impl std::fmt::Debug for SkillInstance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillInstance")
            .field("plugin", &self.store.data().plugin)
            .finish_non_exhaustive()
    }
}

impl SkillInstance {
    /// Instantiate `pre` for `plugin` over `robot` in a fresh store with
    /// the runtime's limits.
    ///
    /// # Errors
    /// A failure (trap, limit, overrun) of the instantiation.
    pub fn new(
        runtime: &Runtime,
        pre: &SkillPre,
        plugin: &str,
        robot: Arc<dyn Robot>,
    ) -> Result<SkillInstance, CallFailure> {
        let mut store = sandbox::store(runtime, plugin, robot, HttpPolicy::default());
        match pre.0.instantiate(&mut store) {
            Ok(bindings) => Ok(SkillInstance {
                store,
                bindings,
                dead: false,
            }),
            Err(e) => Err(sandbox::failure(&store, &e)),
        }
    }

    /// Call `describe` with `scene` under the describe deadline; the nodes
    /// are not validated here (the loader does that).
    ///
    /// # Errors
    /// A failure of the call, or the component's own refusal (kind
    /// `other`).
    pub(crate) fn describe(
        &mut self,
        scene: &skill::exports::momastage::platform::skill_plugin::SceneContext,
        limits: &Limits,
    ) -> Result<skill::exports::momastage::platform::skill_plugin::Description, CallFailure> {
        sandbox::begin_call(&mut self.store, &CallSpec::describe(limits));
        let r = self
            .bindings
            .momastage_platform_skill_plugin()
            .call_describe(&mut self.store, scene);
        let r = match r {
            Err(e) => Err(sandbox::failure(&self.store, &e)),
            Ok(v) => match sandbox::overrun(&self.store) {
                Some(f) => Err(f),
                None => v.map_err(|m| CallFailure {
                    kind: FailureKind::Other,
                    message: format!("describe failed: {}", crate::limits::one_line(&m)),
                }),
            },
        };
        sandbox::end_call(&mut self.store);
        r
    }

    /// Call `execute` for `node` with `args` under `spec` (its budget,
    /// wall guard, cancel flag and fuel). Does not make the robot safe:
    /// the caller does, whatever the outcome. After an outcome whose
    /// [`StepOutcome::failure`] came from the sandbox (a trap, a limit, an
    /// interruption) the instance is dead: [`SkillInstance::is_dead`].
    pub fn execute(
        &mut self,
        node: &str,
        args: &[ssg::Argument],
        spec: &CallSpec,
        trace: bool,
    ) -> StepOutcome {
        let args: Vec<wit::Argument> = args
            .iter()
            .map(|a| wit::Argument {
                name: a.name.clone(),
                value: a.value.clone(),
            })
            .collect();
        sandbox::begin_call(&mut self.store, spec);
        {
            let s = self.store.data_mut();
            s.logs.clear();
            s.calls.clear();
            s.trace = trace;
        }
        let id = node.to_owned();
        let result = self
            .bindings
            .momastage_platform_skill_plugin()
            .call_execute(&mut self.store, &id, &args);
        let overrun = sandbox::overrun(&self.store);
        let failure = result
            .as_ref()
            .err()
            .map(|e| sandbox::failure(&self.store, e));
        let s = self.store.data_mut();
        let logs: Vec<String> = s
            .logs
            .drain(..)
            .map(|LogLine { level, message }| format!("{level}: {message}"))
            .collect();
        let calls = std::mem::take(&mut s.calls);
        sandbox::end_call(&mut self.store);
        let mut out = match (result, failure) {
            (Err(_), Some(f)) => {
                self.dead = true;
                StepOutcome::failed(f.kind, f.message)
            }
            (Err(e), None) => {
                self.dead = true;
                StepOutcome::failed(FailureKind::Trap, format!("{node} failed: {e}"))
            }
            (Ok(r), _) => match overrun {
                Some(f) => StepOutcome::failed(f.kind, f.message),
                None => outcome_from_wit(node, r),
            },
        };
        out.logs = logs;
        out.calls = calls;
        out
    }

    /// Whether a call ended in a way that leaves the instance unusable.
    #[must_use]
    pub fn is_dead(&self) -> bool {
        self.dead
    }
}

fn outcome_from_wit(node: &str, r: wit::SkillOutcome) -> StepOutcome {
    let (failure, message, observed) = match r {
        Ok(report) => (None, report.message, report.observed),
        Err(f) => (Some(FailureKind::from_wit(f.kind)), f.message, f.observed),
    };
    if message.len() > MAX_MESSAGE {
        return StepOutcome::failed(
            FailureKind::Limit,
            format!(
                "{node} returned a {}-byte message (at most {MAX_MESSAGE} bytes)",
                message.len()
            ),
        );
    }
    if observed.len() > MAX_OBSERVED {
        return StepOutcome::failed(
            FailureKind::Limit,
            format!(
                "{node} returned {} measurements (at most {MAX_OBSERVED})",
                observed.len()
            ),
        );
    }
    if let Some(m) = observed
        .iter()
        .find(|m| m.name.len() + m.unit.len() > crate::plugin::MAX_TEXT)
    {
        return StepOutcome::failed(
            FailureKind::Limit,
            format!(
                "{node} returned a measurement with a {}-byte name and unit (at most {} bytes)",
                m.name.len() + m.unit.len(),
                crate::plugin::MAX_TEXT
            ),
        );
    }
    StepOutcome {
        failure,
        message,
        observed: observed
            .into_iter()
            .map(|m| (m.name, m.value, m.unit))
            .collect(),
        logs: Vec::new(),
        calls: Vec::new(),
        duration_ms: 0,
        unsafe_after: None,
    }
}

struct PluginSlot {
    name: String,
    /// The component file (hot reload swaps slots by file).
    file: PathBuf,
    /// The component's file name without `.wasm`: the key of its scene
    /// settings, as when it was loaded.
    stem: String,
    pre: SkillPre,
    instance: Option<SkillInstance>,
}

/// Linkers by capability set: plugins granted the same set share one.
type Linkers = BTreeMap<CapabilitySet, wasmtime::component::Linker<PluginState>>;

/// A slot for `p`, linked with exactly its granted capabilities.
fn slot_for(runtime: &Runtime, linkers: &mut Linkers, p: &LoadedPlugin) -> Result<PluginSlot> {
    let linker = match linkers.entry(p.capabilities.clone()) {
        std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
        std::collections::btree_map::Entry::Vacant(v) => {
            v.insert(sandbox::linker(runtime.engine(), &p.capabilities)?)
        }
    };
    let pre = link(linker, p)?;
    Ok(PluginSlot {
        name: p.info.name.clone(),
        file: p.file.clone(),
        stem: p.stem(),
        pre,
        instance: None,
    })
}

/// Executes nodes through their plugins on one robot.
pub struct SkillRunner<'r> {
    runtime: &'r Runtime,
    robot: Arc<dyn Robot>,
    scene: Option<Scene>,
    slots: Vec<PluginSlot>,
    owner: HashMap<String, usize>,
    cancel: Arc<AtomicBool>,
    trace: bool,
}

impl std::fmt::Debug for SkillRunner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillRunner")
            .field("nodes", &self.owner.len())
            .finish_non_exhaustive()
    }
}

impl<'r> SkillRunner<'r> {
    /// A runner for the loaded skill plugins over `robot`. Each plugin is
    /// linked with exactly the capabilities it was granted at load.
    ///
    /// # Errors
    /// [`Error::SkillLink`] when a plugin cannot be linked (a host bug:
    /// loading already linked it).
    pub fn new(
        runtime: &'r Runtime,
        plugins: &[LoadedPlugin],
        robot: Arc<dyn Robot>,
        scene: Option<&Scene>,
    ) -> Result<SkillRunner<'r>> {
        let mut slots = Vec::new();
        let mut owner = HashMap::new();
        let mut linkers = Linkers::new();
        for p in plugins.iter().filter(|p| p.kind == PluginKind::Skill) {
            for n in &p.nodes {
                owner.insert(n.id.to_string(), slots.len());
            }
            slots.push(slot_for(runtime, &mut linkers, p)?);
        }
        Ok(SkillRunner {
            runtime,
            robot,
            scene: scene.cloned(),
            slots,
            owner,
            cancel: Arc::new(AtomicBool::new(false)),
            trace: false,
        })
    }

    /// Record every capability call in the step outcomes.
    pub fn set_trace(&mut self, on: bool) {
        self.trace = on;
    }

    /// Swap in a reloaded plugin set between steps: plugins of changed
    /// files get fresh instances of their new version, removed ones are
    /// dropped, the others keep their live instances.
    ///
    /// # Errors
    /// [`Error::SkillLink`] when a new component cannot be linked; the
    /// runner is unchanged then.
    pub fn apply(&mut self, update: &Update) -> Result<()> {
        let skills: Vec<&LoadedPlugin> = update
            .plugins
            .iter()
            .filter(|p| p.kind == PluginKind::Skill)
            .collect();
        // Link every new version first: a failure leaves the runner as it was.
        let mut linkers = Linkers::new();
        let mut fresh: HashMap<PathBuf, PluginSlot> = HashMap::new();
        for p in &skills {
            let known = self.slots.iter().any(|s| s.file == p.file);
            if update.changed.contains(&p.file) || !known {
                fresh.insert(p.file.clone(), slot_for(self.runtime, &mut linkers, p)?);
            }
        }
        let mut old: HashMap<PathBuf, PluginSlot> =
            self.slots.drain(..).map(|s| (s.file.clone(), s)).collect();
        let mut owner = HashMap::new();
        for p in skills {
            let Some(slot) = fresh.remove(&p.file).or_else(|| old.remove(&p.file)) else {
                continue;
            };
            for n in &p.nodes {
                owner.insert(n.id.to_string(), self.slots.len());
            }
            self.slots.push(slot);
        }
        self.owner = owner;
        Ok(())
    }

    /// The flag that cancels the running step.
    #[must_use]
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.cancel.clone()
    }

    /// The plugin serving `node`.
    #[must_use]
    pub fn plugin_of(&self, node: &str) -> Option<&str> {
        self.owner.get(node).map(|&i| self.slots[i].name.as_str())
    }

    /// Whether the plugin serving `node` has a live instance (one is made
    /// on first use and after any call that left it dead).
    #[must_use]
    pub fn is_live(&self, node: &str) -> bool {
        self.owner
            .get(node)
            .is_some_and(|&i| self.slots[i].instance.is_some())
    }

    /// The live instance of `slot`, taken out of it for one call (made on
    /// first use and after a call that left it dead). The caller puts it
    /// back when the call leaves it usable, so an instance whose call
    /// unwound is dropped with it.
    fn take_instance(&mut self, slot: usize) -> Result<SkillInstance, CallFailure> {
        if let Some(instance) = self.slots[slot].instance.take() {
            return Ok(instance);
        }
        let s = &self.slots[slot];
        let mut instance = SkillInstance::new(self.runtime, &s.pre, &s.name, self.robot.clone())?;
        // A fresh instance learns its nodes again before it executes.
        let ctx = crate::plugin::scene_context(self.scene.as_ref(), &s.stem);
        instance
            .describe(&ctx, self.runtime.limits())
            .map_err(|f| CallFailure {
                kind: f.kind,
                message: format!("on re-instantiation: {}", f.message),
            })?;
        Ok(instance)
    }

    /// Execute one node. The call runs under the node's time budget, capped
    /// by the host's [`Limits::max_skill_budget`] (robot time, through the
    /// capabilities and the epoch callback), a wall-clock guard against a
    /// component that never returns, the cancel flag and the sandbox's
    /// limits; the robot is made safe afterwards, whatever happened, and
    /// also when the call unwinds (a panic in the host outside a
    /// capability call, which would otherwise skip the stop). A call that
    /// traps, overruns or hits a limit discards the instance: the next
    /// call instantiates afresh.
    pub fn execute(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome {
        let stop = StopOnUnwind::new(self.robot.clone(), node.id.as_str());
        let started = self.robot.now();
        let mut outcome = self.call(node, args);
        let report = stop.make_safe();
        if !report.ok() {
            outcome.unsafe_after = Some(report);
        }
        outcome.duration_ms =
            u64::try_from(self.robot.now().saturating_sub(started).as_millis()).unwrap_or(u64::MAX);
        outcome
    }

    /// The time budget a call of `node` runs under: its declared budget,
    /// at most the host's cap.
    #[must_use]
    pub fn budget_of(&self, node: &ssg::SkillNode) -> Duration {
        effective_budget(node, self.runtime.limits())
    }

    fn call(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome {
        let Some(&slot) = self.owner.get(node.id.as_str()) else {
            return StepOutcome::failed(
                FailureKind::Other,
                format!("no loaded plugin serves {}", node.id),
            );
        };
        if self.cancel.load(Ordering::SeqCst) {
            return StepOutcome::failed(
                FailureKind::Cancelled,
                format!("{} was not started: the run is cancelled", node.id),
            );
        }
        let spec = CallSpec::execute(
            node.id.as_str(),
            self.budget_of(node),
            self.runtime.limits(),
            self.cancel.clone(),
        );
        let trace = self.trace;
        let mut instance = match self.take_instance(slot) {
            Ok(i) => i,
            Err(f) => return StepOutcome::failed(f.kind, f.message),
        };
        let out = instance.execute(node.id.as_str(), args, &spec, trace);
        // A dead instance (after a trap) is dropped here; the next call
        // instantiates afresh from the pre-linked component.
        if !instance.is_dead() {
            self.slots[slot].instance = Some(instance);
        }
        out
    }
}

/// `node`'s declared time budget (at least 1 ms), at most `limits`' cap.
#[must_use]
pub fn effective_budget(node: &ssg::SkillNode, limits: &Limits) -> Duration {
    Duration::from_millis(u64::from(node.time_budget_ms.max(1))).min(limits.max_skill_budget)
}

/// Makes the robot safe once a skill call is over: explicitly through
/// [`StopOnUnwind::make_safe`] when the call returns, or from `Drop` when
/// it unwinds, so no way out of a call skips the stop.
struct StopOnUnwind {
    robot: Arc<dyn Robot>,
    node: String,
    armed: bool,
}

impl StopOnUnwind {
    fn new(robot: Arc<dyn Robot>, node: &str) -> StopOnUnwind {
        StopOnUnwind {
            robot,
            node: node.to_owned(),
            armed: true,
        }
    }

    /// Make the robot safe and disarm; a failed stop is logged. Should the
    /// backend's stop itself panic, the guard is still armed and tries
    /// once more while unwinding.
    fn make_safe(mut self) -> crate::caps::SafeStop {
        let stop = self.robot.make_safe();
        self.armed = false;
        if !stop.ok() {
            tracing::error!(node = %self.node, report = %stop, "the robot could not be made safe after the step");
        }
        stop
    }
}

impl Drop for StopOnUnwind {
    fn drop(&mut self) {
        if !self.armed {
            return;
        }
        // Unwinding already: a second panic here would abort the process,
        // so the stop's own panic is caught and logged.
        let robot = &self.robot;
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| robot.make_safe())) {
            Ok(stop) if stop.ok() => tracing::error!(
                node = %self.node,
                report = %stop,
                "the skill call unwound; the robot was made safe"
            ),
            Ok(stop) => tracing::error!(
                node = %self.node,
                report = %stop,
                "the skill call unwound and the robot could not be made safe"
            ),
            Err(_) => tracing::error!(
                node = %self.node,
                "the skill call unwound and making the robot safe panicked"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_call_runs_under_the_smaller_of_the_declared_budget_and_the_cap() {
        let limits = Limits {
            max_skill_budget: Duration::from_secs(120),
            ..Limits::default()
        };
        let node = |ms| {
            ssg::SkillNode::new(
                ssg::SkillId::new("n").expect("id"),
                ssg::SkillKind::Action,
                "a node",
            )
            .with_time_budget_ms(ms)
        };
        assert_eq!(
            effective_budget(&node(60_000), &limits),
            Duration::from_secs(60)
        );
        assert_eq!(
            effective_budget(&node(600_000), &limits),
            Duration::from_secs(120)
        );
        assert_eq!(
            effective_budget(&node(0), &limits),
            Duration::from_millis(1)
        );
    }
}
