//! [`Harness`]: load one built component, describe it, execute its nodes
//! against a [`MockRobot`].

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Result, anyhow, bail};
use momastage_ssg as ssg;

use crate::mock::{MockRobot, RobotSetup};
use momastage_runtime::caps::Robot;
use momastage_runtime::engine::{CompileCache, Runtime, RuntimeOptions};
use momastage_runtime::grants::Grants;
use momastage_runtime::plugin::{LoadedPlugin, Loader, PluginInfo, PluginKind};
use momastage_runtime::sandbox::Limits;
use momastage_runtime::skills::{FailureKind, SkillRunner, StepOutcome};
use momastage_scene::{DEFAULT_SCENE, Scene};

/// One call of a node: its id, its arguments and, optionally, a time
/// budget that replaces the node's own.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Step {
    pub node: String,
    pub args: Vec<(String, String)>,
    pub budget_ms: Option<u32>,
}

impl Step {
    /// A call of `node` with no arguments.
    #[must_use]
    pub fn new(node: impl Into<String>) -> Step {
        Step {
            node: node.into(),
            args: Vec::new(),
            budget_ms: None,
        }
    }

    /// Add an argument.
    #[must_use]
    pub fn arg(mut self, name: impl Into<String>, value: impl Into<String>) -> Step {
        self.args.push((name.into(), value.into()));
        self
    }

    /// Run under this time budget instead of the node's.
    #[must_use]
    pub fn budget_ms(mut self, ms: u32) -> Step {
        self.budget_ms = Some(ms);
        self
    }
}

impl From<&str> for Step {
    fn from(node: &str) -> Step {
        Step::new(node)
    }
}

impl From<String> for Step {
    fn from(node: String) -> Step {
        Step::new(node)
    }
}

/// What one execution did: the outcome as the host sees it and the
/// capability calls the component made, as the host traced them.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    pub node: String,
    pub outcome: StepOutcome,
}

impl Run {
    /// Whether the node succeeded.
    #[must_use]
    pub fn ok(&self) -> bool {
        self.outcome.ok()
    }

    /// The failure kind, `None` on success.
    #[must_use]
    pub fn failure(&self) -> Option<FailureKind> {
        self.outcome.failure
    }

    /// The success or failure message.
    #[must_use]
    pub fn message(&self) -> &str {
        &self.outcome.message
    }

    /// A measurement the component reported, by name.
    #[must_use]
    pub fn observed(&self, name: &str) -> Option<f64> {
        self.outcome
            .observed
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, v, _)| *v)
    }

    /// The capability calls, in order, as `interface.function(args)`: the
    /// host's trace, the same lines `momastage-host run-skill` prints.
    #[must_use]
    pub fn calls(&self) -> &[String] {
        &self.outcome.calls
    }

    /// What the component logged, as `level: message`.
    #[must_use]
    pub fn logs(&self) -> &[String] {
        &self.outcome.logs
    }

    /// How many traced calls match `pattern` (`*` matches any text).
    #[must_use]
    pub fn count_calls(&self, pattern: &str) -> usize {
        self.calls().iter().filter(|c| matches(pattern, c)).count()
    }

    /// Whether some traced call matches `pattern` (`*` matches any text).
    #[must_use]
    pub fn called(&self, pattern: &str) -> bool {
        self.count_calls(pattern) > 0
    }

    /// Virtual time the call took, ms.
    #[must_use]
    pub fn duration_ms(&self) -> u64 {
        self.outcome.duration_ms
    }

    /// Panic, showing the run, unless the node succeeded.
    ///
    /// # Panics
    /// As above.
    #[track_caller]
    pub fn assert_success(&self) -> &Run {
        assert!(self.ok(), "expected success, got:\n{self}");
        self
    }

    /// Panic, showing the run, unless the node failed with `kind`.
    ///
    /// # Panics
    /// As above.
    #[track_caller]
    pub fn assert_failure(&self, kind: FailureKind) -> &Run {
        assert_eq!(
            self.failure(),
            Some(kind),
            "expected failure {}, got:\n{self}",
            kind.as_str()
        );
        self
    }

    /// Panic, showing the run, unless a traced call matches `pattern`.
    ///
    /// # Panics
    /// As above.
    #[track_caller]
    pub fn assert_called(&self, pattern: &str) -> &Run {
        assert!(
            self.called(pattern),
            "expected a call matching {pattern:?}, got:\n{self}"
        );
        self
    }
}

/// Collapse runs of identical lines: `base.odometry() ×40`.
#[must_use]
pub fn collapse(lines: &[String]) -> Vec<String> {
    let mut out: Vec<(&String, usize)> = Vec::new();
    for c in lines {
        match out.last_mut() {
            Some((last, n)) if *last == c => *n += 1,
            _ => out.push((c, 1)),
        }
    }
    out.into_iter()
        .map(|(c, n)| {
            if n > 1 {
                format!("{c} ×{n}")
            } else {
                c.clone()
            }
        })
        .collect()
}

impl std::fmt::Display for Run {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.failure() {
            None => writeln!(f, "{}: success: {}", self.node, self.message())?,
            Some(k) => writeln!(f, "{}: {}: {}", self.node, k.as_str(), self.message())?,
        }
        for (n, v, u) in &self.outcome.observed {
            writeln!(f, "  observed {n} = {v} {u}")?;
        }
        writeln!(f, "  calls:")?;
        for c in collapse(self.calls()) {
            writeln!(f, "    {c}")?;
        }
        for l in self.logs() {
            writeln!(f, "  log {l}")?;
        }
        write!(f, "  took {} ms of robot time", self.duration_ms())
    }
}

/// Whether `text` matches `pattern`, where `*` stands for any run of
/// characters (also none) and everything else is literal.
#[must_use]
pub fn matches(pattern: &str, text: &str) -> bool {
    let parts: Vec<&str> = pattern.split('*').collect();
    if parts.len() == 1 {
        return pattern == text;
    }
    let (first, rest) = (parts[0], &parts[1..]);
    let Some(mut tail) = text.strip_prefix(first) else {
        return false;
    };
    let (last, middle) = rest.split_last().unwrap_or((&"", &[]));
    for part in middle {
        match tail.find(part) {
            Some(i) => tail = &tail[i + part.len()..],
            None => return false,
        }
    }
    tail.len() >= last.len() && tail.ends_with(last)
}

/// Which scene the component is described with.
#[derive(Debug, Clone)]
enum SceneChoice {
    Default,
    Given(Box<Scene>),
    None,
}

/// Options for [`Harness`]: the scene, the compile cache, the grants and
/// the sandbox's limits.
#[derive(Debug, Clone)]
pub struct HarnessBuilder {
    file: PathBuf,
    scene: SceneChoice,
    cache: Option<PathBuf>,
    grants: Grants,
    limits: Limits,
}

impl HarnessBuilder {
    /// Describe the component with `scene` instead of the built-in kitchen.
    #[must_use]
    pub fn scene(mut self, scene: Scene) -> HarnessBuilder {
        self.scene = SceneChoice::Given(Box::new(scene));
        self
    }

    /// Describe the component with no scene (empty regions and objects).
    #[must_use]
    pub fn no_scene(mut self) -> HarnessBuilder {
        self.scene = SceneChoice::None;
        self
    }

    /// Grant as `grants` say. By default the harness grants the
    /// component what its manifest declares: it is the developer's own
    /// component on a mock robot; a test of a refusal narrows it here.
    #[must_use]
    pub fn grants(mut self, grants: Grants) -> HarnessBuilder {
        self.grants = grants;
        self
    }

    /// Run the component under `limits` (shorter deadlines, fuel, a
    /// smaller memory cap) instead of the host's defaults.
    #[must_use]
    pub fn limits(mut self, limits: Limits) -> HarnessBuilder {
        self.limits = limits;
        self
    }

    /// Keep compiled components in `dir`.
    #[must_use]
    pub fn cache_dir(mut self, dir: impl Into<PathBuf>) -> HarnessBuilder {
        self.cache = Some(dir.into());
        self
    }

    /// Compile every time.
    #[must_use]
    pub fn no_cache(mut self) -> HarnessBuilder {
        self.cache = None;
        self
    }

    /// Load the component: compile it (or take it from the cache), check
    /// its world and imports, instantiate it and call `describe`, exactly
    /// as the host does.
    ///
    /// # Errors
    /// When the scene does not load or the component does not load, with
    /// the host's one-line reason (corrupt, wrong world, an import it may
    /// not have, `describe` failed, invalid metadata).
    pub fn load(self) -> Result<Harness> {
        let scene = match self.scene {
            SceneChoice::Default => Some(Scene::load(DEFAULT_SCENE)?),
            SceneChoice::Given(s) => Some(*s),
            SceneChoice::None => None,
        };
        let runtime = Runtime::with_options(RuntimeOptions {
            cache_dir: self.cache,
            limits: self.limits,
            ..RuntimeOptions::default()
        })?;
        let report = Loader::new(&runtime)?
            .with_grants(self.grants)
            .load_files(std::slice::from_ref(&self.file), scene.as_ref());
        if let Some(f) = report.failures.first() {
            bail!("{}: {}", f.file.display(), f.reason);
        }
        let Some(plugin) = report.plugins.into_iter().next() else {
            bail!("{}: nothing loaded", self.file.display());
        };
        if plugin.kind != PluginKind::Skill {
            bail!(
                "{}: a {} component; the harness runs skill components",
                self.file.display(),
                plugin.kind.world()
            );
        }
        Ok(Harness {
            runtime,
            plugin,
            scene,
        })
    }
}

/// A skill component loaded for testing, in any language: the host's
/// loader, linker and capability implementations over a [`MockRobot`].
///
/// ```no_run
/// use momastage_harness::{Harness, RobotSetup};
/// use momastage_runtime::skills::FailureKind;
///
/// # fn main() -> anyhow::Result<()> {
/// let h = Harness::load("plugins/arm-actions.wasm")?;
/// assert!(h.node("left-arm-open-gripper").is_some());
/// let robot = h.robot(&RobotSetup::default());
/// let run = h.execute(&robot, "left-arm-open-gripper")?;
/// run.assert_success().assert_called("gripper.command(left, *)");
/// assert_eq!(run.observed("left-gripper-width"), Some(0.07));
/// # Ok(()) }
/// ```
pub struct Harness {
    runtime: Runtime,
    plugin: LoadedPlugin,
    scene: Option<Scene>,
}

impl std::fmt::Debug for Harness {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Harness")
            .field("plugin", &self.plugin)
            .finish_non_exhaustive()
    }
}

impl Harness {
    /// Load `file` described with the built-in kitchen scene, compiling
    /// through the host's default cache.
    ///
    /// # Errors
    /// As [`HarnessBuilder::load`].
    pub fn load(file: impl AsRef<Path>) -> Result<Harness> {
        Harness::builder(file).load()
    }

    /// Options before loading `file`.
    #[must_use]
    pub fn builder(file: impl AsRef<Path>) -> HarnessBuilder {
        HarnessBuilder {
            file: file.as_ref().to_owned(),
            scene: SceneChoice::Default,
            cache: Some(CompileCache::default_dir()),
            grants: Grants::as_declared(),
            limits: Limits::default(),
        }
    }

    /// What the component says about itself.
    #[must_use]
    pub fn plugin(&self) -> &PluginInfo {
        &self.plugin.info
    }

    /// The nodes `describe` returned, validated as the host validates them.
    #[must_use]
    pub fn nodes(&self) -> &[ssg::SkillNode] {
        &self.plugin.nodes
    }

    /// One node by id.
    #[must_use]
    pub fn node(&self, id: &str) -> Option<&ssg::SkillNode> {
        self.plugin.nodes.iter().find(|n| n.id.as_str() == id)
    }

    /// The node ids, in the order described.
    #[must_use]
    pub fn node_ids(&self) -> Vec<&str> {
        self.plugin.nodes.iter().map(|n| n.id.as_str()).collect()
    }

    /// The interfaces the component imports.
    #[must_use]
    pub fn imports(&self) -> &[String] {
        &self.plugin.imports
    }

    /// The scene it was described with.
    #[must_use]
    pub fn scene(&self) -> Option<&Scene> {
        self.scene.as_ref()
    }

    /// A mock robot for this harness's scene, scripted by `setup`.
    #[must_use]
    pub fn robot(&self, setup: &RobotSetup) -> MockRobot {
        match &self.scene {
            Some(s) => MockRobot::new(s, setup),
            None => MockRobot::without_scene(setup),
        }
    }

    /// A fresh instance of the component over `robot`, for several calls
    /// in a row (state the component keeps between calls is kept).
    ///
    /// # Errors
    /// When the component cannot be linked (a host bug: loading linked it).
    pub fn session(&self, robot: &MockRobot) -> Result<Session<'_>> {
        let robot_dyn: Arc<dyn Robot> = Arc::new(robot.clone());
        let mut runner = SkillRunner::new(
            &self.runtime,
            std::slice::from_ref(&self.plugin),
            robot_dyn,
            self.scene.as_ref(),
        )?;
        runner.set_trace(true);
        Ok(Session {
            harness: self,
            runner,
        })
    }

    /// Execute one node on a fresh instance over `robot`.
    ///
    /// # Errors
    /// When the component serves no such node. Everything the component
    /// does, traps and timeouts included, is in the [`Run`].
    pub fn execute(&self, robot: &MockRobot, step: impl Into<Step>) -> Result<Run> {
        self.session(robot)?.execute(step)
    }
}

/// One instance of a component over one robot: calls share its state.
pub struct Session<'h> {
    harness: &'h Harness,
    runner: SkillRunner<'h>,
}

impl std::fmt::Debug for Session<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session").finish_non_exhaustive()
    }
}

impl Session<'_> {
    /// Execute one node under its time budget (or the step's), then make
    /// the robot safe, as the host's executor does.
    ///
    /// # Errors
    /// When the component serves no such node.
    pub fn execute(&mut self, step: impl Into<Step>) -> Result<Run> {
        let step = step.into();
        let Some(node) = self.harness.node(&step.node) else {
            let ids = self.harness.node_ids();
            return Err(anyhow!(
                "{} serves no node {:?}; it serves: {}",
                self.harness.plugin().name,
                step.node,
                if ids.is_empty() {
                    "nothing".to_owned()
                } else {
                    ids.join(", ")
                }
            ));
        };
        let mut node = node.clone();
        if let Some(b) = step.budget_ms {
            node.time_budget_ms = b;
        }
        let args: Vec<ssg::Argument> = step
            .args
            .iter()
            .map(|(name, value)| ssg::Argument {
                name: name.clone(),
                value: value.clone(),
            })
            .collect();
        let outcome = self.runner.execute(&node, &args);
        Ok(Run {
            node: step.node,
            outcome,
        })
    }

    /// The flag that cancels the running call, as the host's e-stop does.
    #[must_use]
    pub fn cancel_flag(&self) -> Arc<std::sync::atomic::AtomicBool> {
        self.runner.cancel_flag()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wildcards() {
        assert!(matches("base.stop()", "base.stop()"));
        assert!(!matches("base.stop()", "base.stop() "));
        assert!(matches(
            "gripper.command(left, *)",
            "gripper.command(left, width 0.070 m, effort 0.00)"
        ));
        assert!(matches("*", ""));
        assert!(matches("a*b*c", "abc"));
        assert!(matches("a*b*c", "a-b-b-c"));
        assert!(!matches("a*b*c", "a-c"));
        assert!(!matches("ab*ba", "aba"));
        assert!(matches("*.wait(*", "arm.wait(left, 12000 ms)"));
    }

    #[test]
    fn collapse_counts_repeats() {
        let lines: Vec<String> = ["a", "a", "b", "a"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect();
        assert_eq!(collapse(&lines), ["a ×2", "b", "a"]);
    }
}
