//! Running skill nodes: one store and instance per plugin, calls under the
//! node's time budget, and a fresh instance after any trap.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use momastage_ssg as ssg;
use serde::Serialize;
use wasmtime::component::{HasSelf, Linker};
use wasmtime::{Store, StoreLimitsBuilder, UpdateDeadline};

use crate::bindings::skill;
use crate::bindings::wit;
use crate::caps::{CallControl, LogLine, PluginState, Robot};
use crate::http::HttpPolicy;
use crate::plugin::{LoadedPlugin, MEMORY_LIMIT, PluginKind};
use crate::runtime::Runtime;
use crate::scene::Scene;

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
}

impl StepOutcome {
    /// Whether the step succeeded.
    #[must_use]
    pub fn ok(&self) -> bool {
        self.failure.is_none()
    }
}

/// Why a step failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FailureKind {
    /// TLE.
    Timeout,
    /// FLE.
    ForceLimit,
    GraspMissed,
    Blocked,
    /// PTF.
    PrecedingFailed,
    Cancelled,
    Other,
    /// The component trapped or broke the sandbox's limits.
    Trap,
}

impl FailureKind {
    fn from_wit(k: wit::FailureKind) -> FailureKind {
        match k {
            wit::FailureKind::Timeout => FailureKind::Timeout,
            wit::FailureKind::ForceLimit => FailureKind::ForceLimit,
            wit::FailureKind::GraspMissed => FailureKind::GraspMissed,
            wit::FailureKind::Blocked => FailureKind::Blocked,
            wit::FailureKind::PrecedingFailed => FailureKind::PrecedingFailed,
            wit::FailureKind::Cancelled => FailureKind::Cancelled,
            wit::FailureKind::Other => FailureKind::Other,
        }
    }

    /// The short name used in logs and the run database.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            FailureKind::Timeout => "timeout",
            FailureKind::ForceLimit => "force-limit",
            FailureKind::GraspMissed => "grasp-missed",
            FailureKind::Blocked => "blocked",
            FailureKind::PrecedingFailed => "preceding-failed",
            FailureKind::Cancelled => "cancelled",
            FailureKind::Other => "other",
            FailureKind::Trap => "trap",
        }
    }
}

struct Instance {
    store: Store<PluginState>,
    bindings: skill::Skill,
}

struct PluginSlot {
    name: String,
    file: PathBuf,
    /// The component's file name without `.wasm`: the key of its scene
    /// settings, as when it was loaded.
    stem: String,
    pre: skill::SkillPre<PluginState>,
    instance: Option<Instance>,
}

/// Executes nodes through their plugins on one robot.
pub struct SkillRunner<'r> {
    runtime: &'r Runtime,
    robot: Arc<dyn Robot>,
    scene: Option<Scene>,
    linker: Linker<PluginState>,
    slots: Vec<PluginSlot>,
    owner: HashMap<String, usize>,
    cancel: Arc<AtomicBool>,
    trace: bool,
}

fn slot_for(linker: &Linker<PluginState>, p: &LoadedPlugin) -> Result<PluginSlot> {
    let pre = skill::SkillPre::new(linker.instantiate_pre(&p.component)?)
        .map_err(anyhow::Error::from)
        .with_context(|| format!("linking plugin {}", p.info.name))?;
    Ok(PluginSlot {
        name: p.info.name.clone(),
        file: p.file.clone(),
        stem: p
            .file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        pre,
        instance: None,
    })
}

impl std::fmt::Debug for SkillRunner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillRunner")
            .field("nodes", &self.owner.len())
            .finish_non_exhaustive()
    }
}

impl<'r> SkillRunner<'r> {
    /// A runner for the loaded skill plugins over `robot`.
    ///
    /// # Errors
    /// When a plugin cannot be linked (a host bug: loading already linked it).
    pub fn new(
        runtime: &'r Runtime,
        plugins: &[LoadedPlugin],
        robot: Arc<dyn Robot>,
        scene: Option<&Scene>,
    ) -> Result<SkillRunner<'r>> {
        let mut linker: Linker<PluginState> = Linker::new(runtime.engine());
        wasmtime_wasi::p2::add_to_linker_sync(&mut linker)?;
        skill::Skill::add_to_linker::<PluginState, HasSelf<PluginState>>(&mut linker, |s| s)?;
        let mut slots = Vec::new();
        let mut owner = HashMap::new();
        for p in plugins.iter().filter(|p| p.kind == PluginKind::Skill) {
            for n in &p.nodes {
                owner.insert(n.id.to_string(), slots.len());
            }
            slots.push(slot_for(&linker, p)?);
        }
        Ok(SkillRunner {
            runtime,
            robot,
            scene: scene.cloned(),
            linker,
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

    /// The flag that cancels the running step.
    #[must_use]
    pub fn cancel_flag(&self) -> Arc<AtomicBool> {
        self.cancel.clone()
    }

    /// Swap in a reloaded plugin set between steps: plugins of changed
    /// files get fresh instances of their new version, removed ones are
    /// dropped, the others keep their live instances.
    ///
    /// # Errors
    /// When a new component cannot be linked; the runner is unchanged then.
    pub fn apply(&mut self, update: &crate::reload::Update) -> Result<()> {
        let skills: Vec<&LoadedPlugin> = update
            .plugins
            .iter()
            .filter(|p| p.kind == PluginKind::Skill)
            .collect();
        // Link every new version first: a failure leaves the runner as it was.
        let mut fresh: HashMap<PathBuf, PluginSlot> = HashMap::new();
        for p in &skills {
            let known = self.slots.iter().any(|s| s.file == p.file);
            if update.changed.contains(&p.file) || !known {
                fresh.insert(p.file.clone(), slot_for(&self.linker, p)?);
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

    /// The plugin serving `node`.
    #[must_use]
    pub fn plugin_of(&self, node: &str) -> Option<&str> {
        self.owner.get(node).map(|&i| self.slots[i].name.as_str())
    }

    fn instance(&mut self, slot: usize) -> Result<&mut Instance> {
        if self.slots[slot].instance.is_none() {
            let limits = StoreLimitsBuilder::new()
                .memory_size(MEMORY_LIMIT)
                .instances(64)
                .tables(64)
                .table_elements(1 << 20)
                .trap_on_grow_failure(true)
                .build();
            let state = PluginState::new(
                self.slots[slot].name.clone(),
                self.robot.clone(),
                limits,
                HttpPolicy::default(),
            );
            let mut store = Store::new(self.runtime.engine(), state);
            store.limiter(|s| &mut s.limits);
            store.set_epoch_deadline(Runtime::ticks(Duration::from_secs(5)));
            let bindings = self.slots[slot].pre.instantiate(&mut store)?;
            // A fresh instance learns its nodes again before it executes.
            let ctx = crate::plugin::scene_context(self.scene.as_ref(), &self.slots[slot].stem);
            bindings
                .momastage_platform_skill_plugin()
                .call_describe(&mut store, &ctx)?
                .map_err(|m| anyhow!("describe failed on re-instantiation: {m}"))?;
            self.slots[slot].instance = Some(Instance { store, bindings });
        }
        self.slots[slot]
            .instance
            .as_mut()
            .ok_or_else(|| anyhow!("instance vanished"))
    }

    /// Execute one node. The call runs under the node's time budget (robot
    /// time, through the capabilities) and a wall-clock guard against a
    /// component that never returns; the robot is made safe afterwards,
    /// whatever happened.
    pub fn execute(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome {
        let started = self.robot.now();
        let outcome = self.call(node, args);
        self.robot.make_safe();
        let mut outcome = outcome;
        outcome.duration_ms =
            u64::try_from(self.robot.now().saturating_sub(started).as_millis()).unwrap_or(u64::MAX);
        outcome
    }

    fn call(&mut self, node: &ssg::SkillNode, args: &[ssg::Argument]) -> StepOutcome {
        let fail = |kind, message: String| StepOutcome {
            failure: Some(kind),
            message,
            observed: Vec::new(),
            logs: Vec::new(),
            calls: Vec::new(),
            duration_ms: 0,
        };
        let Some(&slot) = self.owner.get(node.id.as_str()) else {
            return fail(
                FailureKind::Other,
                format!("no loaded plugin serves {}", node.id),
            );
        };
        let budget = Duration::from_millis(u64::from(node.time_budget_ms.max(1)));
        let now = self.robot.now();
        let cancel = self.cancel.clone();
        let trace = self.trace;
        let instance = match self.instance(slot) {
            Ok(i) => i,
            Err(e) => {
                self.slots[slot].instance = None;
                return fail(FailureKind::Trap, format!("cannot instantiate: {e:#}"));
            }
        };
        instance.store.data_mut().control = CallControl {
            deadline: Some(now + budget),
            cancel: cancel.clone(),
        };
        instance.store.data_mut().logs.clear();
        instance.store.data_mut().calls.clear();
        instance.store.data_mut().trace = trace;
        // The wall-clock guard: generous, since simulated time may run
        // faster or slower than the wall clock. The engine's epoch ticks
        // every 10 ms; at each tick the guard also looks at the cancel
        // flag, so a cancel preempts even a component that never calls a
        // capability.
        let wall = budget.max(Duration::from_secs(1)) * 4;
        let wall_end = Instant::now() + wall;
        let guard_cancel = cancel.clone();
        instance.store.epoch_deadline_callback(move |_| {
            if guard_cancel.load(Ordering::SeqCst) || Instant::now() >= wall_end {
                Ok(UpdateDeadline::Interrupt)
            } else {
                Ok(UpdateDeadline::Continue(1))
            }
        });
        instance.store.set_epoch_deadline(1);
        let wit_args: Vec<wit::Argument> = args
            .iter()
            .map(|a| wit::Argument {
                name: a.name.clone(),
                value: a.value.clone(),
            })
            .collect();
        let t0 = Instant::now();
        let result = instance
            .bindings
            .momastage_platform_skill_plugin()
            .call_execute(&mut instance.store, &node.id.to_string(), &wit_args);
        let logs: Vec<String> = instance
            .store
            .data_mut()
            .logs
            .drain(..)
            .map(|LogLine { level, message }| format!("{level}: {message}"))
            .collect();
        let calls = std::mem::take(&mut instance.store.data_mut().calls);
        instance.store.data_mut().control = CallControl::default();
        match result {
            Ok(Ok(report)) => StepOutcome {
                failure: None,
                message: report.message,
                observed: report
                    .observed
                    .into_iter()
                    .map(|m| (m.name, m.value, m.unit))
                    .collect(),
                logs,
                calls,
                duration_ms: 0,
            },
            Ok(Err(f)) => StepOutcome {
                failure: Some(FailureKind::from_wit(f.kind)),
                message: f.message,
                observed: f
                    .observed
                    .into_iter()
                    .map(|m| (m.name, m.value, m.unit))
                    .collect(),
                logs,
                calls,
                duration_ms: 0,
            },
            Err(e) => {
                // The instance is dead after a trap: drop it; the next call
                // instantiates afresh from the pre-linked component.
                self.slots[slot].instance = None;
                let interrupted = e
                    .downcast_ref::<wasmtime::Trap>()
                    .is_some_and(|t| *t == wasmtime::Trap::Interrupt);
                let mut out = if interrupted && self.cancel.load(Ordering::SeqCst) {
                    fail(
                        FailureKind::Cancelled,
                        format!("{} was preempted by the cancel", node.id),
                    )
                } else if interrupted {
                    fail(
                        FailureKind::Timeout,
                        format!(
                            "{} did not return within {:.1} s of wall time",
                            node.id,
                            t0.elapsed().as_secs_f64()
                        ),
                    )
                } else {
                    fail(FailureKind::Trap, format!("{} trapped: {e:#}", node.id))
                };
                out.logs = logs;
                out.calls = calls;
                out
            }
        }
    }
}
