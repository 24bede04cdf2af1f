//! Evaluation protocols: which scenes, configurations, tasks, methods and
//! adapters, how many groups of how many episodes, the seeds, and the
//! outcome model — one TOML file, checked before anything runs.
//!
//! ```toml
//! name = "smoke"
//! groups = 2
//! episodes = 2
//! seed = 7
//! adapters = ["offline"]
//! methods = ["gt", "momastage"]
//! plan-only = ["vlm-direct"]   # planning validity only, nothing executed
//!
//! [[configurations]]
//! name = "RL:Per_Obj"
//! skills = "per-object"        # scene = "<scene>-per-object"
//! outcomes = "paper"           # calibrated to this configuration's GT rows
//!
//! [[suites]]
//! scene = "prepare-groceries"
//! tasks = ["put-milk-away"]    # default: the task named like the scene
//! ```

use std::collections::BTreeSet;
use std::path::Path;

use momastage_core::planner::Method;
use momastage_core::prompt::PromptProfile;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The bundled protocols, by name.
pub const BUNDLED: [(&str, &str); 5] = [
    ("smoke", include_str!("../protocols/smoke.toml")),
    ("paper-main", include_str!("../protocols/paper-main.toml")),
    ("paper-cost", include_str!("../protocols/paper-cost.toml")),
    (
        "paper-validity",
        include_str!("../protocols/paper-validity.toml"),
    ),
    (
        "kitchen-tiers",
        include_str!("../protocols/kitchen-tiers.toml"),
    ),
];

/// A skill configuration: which scene variant, which outcome model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Configuration {
    /// As reports print it, e.g. `RL:Per_Obj`.
    pub name: String,
    /// The scene variant: `per-object` or `agnostic` (the scene is
    /// `<scene>-<skills>`); none for a scene used as it is.
    #[serde(default)]
    pub skills: Option<String>,
    /// `off`, `paper` (fitted to the paper's GT rows of the configuration
    /// of this name), `paper:<configuration>`, or an outcome model file.
    #[serde(default = "default_outcomes")]
    pub outcomes: String,
}

fn default_outcomes() -> String {
    "off".to_owned()
}

/// Scenes and their tasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Suite {
    /// A scene family (`prepare-groceries`) or a scene (`cobot-magic-kitchen`).
    pub scene: String,
    /// Task ids; default: the task named like the scene.
    #[serde(default)]
    pub tasks: Vec<String>,
    /// Every task of the scene with this tier (`easy`, `medium`, `hard`).
    #[serde(default)]
    pub tiers: Vec<String>,
    /// The configurations it runs under; default: all of them.
    #[serde(default)]
    pub configurations: Vec<String>,
}

/// A protocol as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct Protocol {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub groups: usize,
    pub episodes: usize,
    /// The base seed: each episode's simulation seed derives from it and
    /// the episode's scene, task, group and number — not its method or
    /// adapter, so every method meets the same episodes.
    #[serde(default)]
    pub seed: u64,
    /// Adapter names (the host configuration's `[adapters]` tables, or an
    /// adapter plugin by name).
    pub adapters: Vec<String>,
    /// Methods planned and executed.
    #[serde(default)]
    pub methods: Vec<String>,
    /// Methods only planned (planning validity and cost; nothing moves).
    #[serde(default)]
    pub plan_only: Vec<String>,
    #[serde(default = "default_profile")]
    pub prompt_profile: String,
    #[serde(default = "default_attempts")]
    pub max_attempts: usize,
    #[serde(default = "default_recoveries")]
    pub max_recoveries: usize,
    /// Episodes in flight at once for a model back end over the network
    /// (simulated episodes with the offline planner use one per core).
    #[serde(default = "default_concurrency")]
    pub concurrency: usize,
    pub configurations: Vec<Configuration>,
    pub suites: Vec<Suite>,
}

fn default_profile() -> String {
    "paper".to_owned()
}
fn default_attempts() -> usize {
    3
}
fn default_recoveries() -> usize {
    6
}
fn default_concurrency() -> usize {
    4
}

/// What identifies one episode.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct EpisodeKey {
    pub configuration: String,
    pub scene: String,
    pub task: String,
    pub method: String,
    pub adapter: String,
    pub group: usize,
    pub episode: usize,
}

impl EpisodeKey {
    /// `configuration/scene/task/method/adapter/group/episode`.
    #[must_use]
    pub fn id(&self) -> String {
        format!(
            "{}/{}/{}/{}/{}/{}/{}",
            self.configuration,
            self.scene,
            self.task,
            self.method,
            self.adapter,
            self.group,
            self.episode
        )
    }

    /// The cell the episode is scored in (everything but group and
    /// episode).
    #[must_use]
    pub fn cell(&self) -> CellKey {
        CellKey {
            configuration: self.configuration.clone(),
            scene: self.scene.clone(),
            task: self.task.clone(),
            method: self.method.clone(),
            adapter: self.adapter.clone(),
        }
    }
}

/// A table cell: one configuration, scene, task, method and adapter.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct CellKey {
    pub configuration: String,
    pub scene: String,
    pub task: String,
    pub method: String,
    pub adapter: String,
}

/// One episode to run.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub key: EpisodeKey,
    pub method: Method,
    /// Planned only.
    pub plan_only: bool,
    pub seed: u64,
    /// The configuration's outcome model reference.
    pub outcomes: String,
}

impl Protocol {
    /// A bundled protocol by name, or a protocol file.
    ///
    /// # Errors
    /// No such bundled protocol or file, a file that does not parse (the
    /// error names the file and the field), or one that does not validate.
    pub fn load(name_or_path: &str) -> Result<Protocol> {
        if let Some((_, text)) = BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            return Protocol::parse(text, &format!("bundled protocol {name_or_path}"));
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
            return Err(Error::Protocol(format!(
                "{name_or_path}: no such file, and not a bundled protocol ({})",
                names.join(", ")
            )));
        }
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Protocol(format!("{}: cannot be read: {e}", path.display())))?;
        Protocol::parse(&text, &path.display().to_string())
    }

    /// Parse and validate `text`; `origin` names it in errors.
    ///
    /// # Errors
    /// As [`Protocol::load`].
    pub fn parse(text: &str, origin: &str) -> Result<Protocol> {
        let p: Protocol = toml::from_str(text)
            .map_err(|e| Error::Protocol(format!("{origin}: {}", e.to_string().trim_end())))?;
        p.validate()
            .map_err(|e| Error::Protocol(format!("{origin}: {e}")))?;
        Ok(p)
    }

    /// The protocol's canonical text (what the results database keeps).
    ///
    /// # Errors
    /// When it cannot be serialised (it always can).
    pub fn canonical(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Protocol(format!("serialising: {e}")))
    }

    fn validate(&self) -> std::result::Result<(), String> {
        if self.groups == 0 {
            return Err("groups: must be at least 1".into());
        }
        if self.episodes == 0 {
            return Err("episodes: must be at least 1".into());
        }
        if self.adapters.is_empty() {
            return Err("adapters: name at least one adapter".into());
        }
        if self.methods.is_empty() && self.plan_only.is_empty() {
            return Err("methods: name at least one method (or plan-only method)".into());
        }
        for (field, list) in [("methods", &self.methods), ("plan-only", &self.plan_only)] {
            for m in list {
                m.parse::<Method>().map_err(|e| format!("{field}: {e}"))?;
            }
        }
        self.prompt_profile
            .parse::<PromptProfile>()
            .map_err(|e| format!("prompt-profile: {e}"))?;
        if self.max_attempts == 0 {
            return Err("max-attempts: must be at least 1".into());
        }
        if self.concurrency == 0 {
            return Err("concurrency: must be at least 1".into());
        }
        let mut names = BTreeSet::new();
        for (i, c) in self.configurations.iter().enumerate() {
            if !names.insert(c.name.as_str()) {
                return Err(format!("configurations[{i}]: {:?} is named twice", c.name));
            }
            if let Some(s) = &c.skills
                && s != "per-object"
                && s != "agnostic"
            {
                return Err(format!(
                    "configurations[{i}].skills: {s:?} is not `per-object` or `agnostic`"
                ));
            }
        }
        if self.configurations.is_empty() {
            return Err("configurations: name at least one".into());
        }
        if self.suites.is_empty() {
            return Err("suites: name at least one".into());
        }
        for (i, s) in self.suites.iter().enumerate() {
            for c in &s.configurations {
                if !names.contains(c.as_str()) {
                    return Err(format!(
                        "suites[{i}].configurations: {c:?} is not one of the protocol's configurations"
                    ));
                }
            }
        }
        Ok(())
    }

    /// The scene a suite runs under a configuration.
    #[must_use]
    pub fn scene_of(suite: &Suite, config: &Configuration) -> String {
        match &config.skills {
            Some(s) => format!("{}-{s}", suite.scene),
            None => suite.scene.clone(),
        }
    }

    /// Every episode, in a fixed order; each suite's task list resolved
    /// against its scene.
    ///
    /// # Errors
    /// A scene that does not load, or a task or tier it does not have.
    pub fn episodes(&self) -> Result<Vec<Episode>> {
        let mut out = Vec::new();
        let methods = self
            .methods
            .iter()
            .map(|m| (m, false))
            .chain(self.plan_only.iter().map(|m| (m, true)));
        let methods: Vec<(Method, bool)> = methods
            .map(|(m, p)| m.parse::<Method>().map(|m| (m, p)).map_err(Error::Protocol))
            .collect::<Result<_>>()?;
        for (si, suite) in self.suites.iter().enumerate() {
            for config in self.configurations.iter().filter(|c| {
                suite.configurations.is_empty() || suite.configurations.contains(&c.name)
            }) {
                let scene = Protocol::scene_of(suite, config);
                let tasks = tasks_of(suite, &scene)
                    .map_err(|e| Error::Protocol(format!("{}: suites[{si}]: {e}", self.name)))?;
                for task in &tasks {
                    for &(method, plan_only) in &methods {
                        for adapter in &self.adapters {
                            for group in 0..self.groups {
                                for episode in 0..self.episodes {
                                    let key = EpisodeKey {
                                        configuration: config.name.clone(),
                                        scene: scene.clone(),
                                        task: task.clone(),
                                        method: method.as_str().to_owned(),
                                        adapter: adapter.clone(),
                                        group,
                                        episode,
                                    };
                                    let seed = seed_of(self.seed, &key);
                                    out.push(Episode {
                                        key,
                                        method,
                                        plan_only,
                                        seed,
                                        outcomes: config.outcomes.clone(),
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
    }
}

/// The task ids of `suite` in `scene`.
fn tasks_of(suite: &Suite, scene: &str) -> std::result::Result<Vec<String>, String> {
    let loaded =
        momastage_scene::Scene::load(scene).map_err(|e| format!("scene {scene:?}: {e}"))?;
    let mut tasks = suite.tasks.clone();
    for tier in &suite.tiers {
        let of_tier: Vec<String> = loaded
            .tasks()
            .iter()
            .filter(|t| t.tier.as_str() == tier)
            .map(|t| t.id.clone())
            .collect();
        if of_tier.is_empty() {
            return Err(format!("scene {scene:?} has no task of tier {tier:?}"));
        }
        tasks.extend(of_tier);
    }
    if tasks.is_empty() {
        tasks.push(suite.scene.clone());
    }
    for t in &tasks {
        if loaded.task(t).is_none() {
            let ids: Vec<&str> = loaded.tasks().iter().map(|t| t.id.as_str()).collect();
            return Err(format!(
                "scene {scene:?} has no task {t:?} (tasks: {})",
                ids.join(", ")
            ));
        }
    }
    Ok(tasks)
}

/// A stable seed for `key` (FNV-1a over the fields that make an episode,
/// leaving out the method and the adapter).
#[must_use]
pub fn seed_of(base: u64, key: &EpisodeKey) -> u64 {
    let text = format!(
        "{base}\u{1f}{}\u{1f}{}\u{1f}{}\u{1f}{}\u{1f}{}",
        key.configuration, key.scene, key.task, key.group, key.episode
    );
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// `K/N` (1-based K) of a sharded run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Everything.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether the `i`-th episode (in [`Protocol::episodes`] order) is this
    /// shard's.
    #[must_use]
    pub fn takes(self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Shard, String> {
        let bad = || format!("--shard {s:?}: expected K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bundled_protocol_parses_and_paper_main_has_10800_episodes() {
        for (name, _) in BUNDLED {
            let p = Protocol::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(p.name, name);
            let n = p.episodes().unwrap_or_else(|e| panic!("{name}: {e}")).len();
            assert!(n > 0, "{name}");
        }
        let main = Protocol::load("paper-main").expect("bundled");
        let eps = main.episodes().expect("episodes");
        assert_eq!(eps.iter().filter(|e| !e.plan_only).count(), 10_800);
    }

    #[test]
    fn errors_name_the_field_and_the_file() {
        let base = r#"
name = "x"
groups = 1
episodes = 1
adapters = ["offline"]
methods = ["gt"]
[[configurations]]
name = "A"
[[suites]]
scene = "prepare-groceries-per-object"
tasks = ["prepare-groceries"]
"#;
        assert!(Protocol::parse(base, "p.toml").is_ok());
        let e = Protocol::parse(&base.replace("\"gt\"", "\"gtt\""), "p.toml").expect_err("method");
        assert!(
            e.to_string()
                .starts_with("protocol: p.toml: methods: unknown method \"gtt\""),
            "{e}"
        );
        let e =
            Protocol::parse(&base.replace("groups = 1", "groups = 0"), "p.toml").expect_err("0");
        assert_eq!(
            e.to_string(),
            "protocol: p.toml: groups: must be at least 1"
        );
        let e = Protocol::parse(
            &base.replace("episodes = 1", "episodes = 1\ncolour = 2"),
            "p.toml",
        )
        .expect_err("unknown field");
        assert!(e.to_string().contains("unknown field `colour`"), "{e}");
        let p = Protocol::parse(
            &base.replace("[\"prepare-groceries\"]", "[\"cook\"]"),
            "p.toml",
        )
        .expect("parses");
        let e = p.episodes().expect_err("no such task");
        assert!(e.to_string().contains("has no task \"cook\""), "{e}");
    }

    #[test]
    fn seeds_pair_methods_and_shards_split_evenly() {
        let mut a = EpisodeKey {
            configuration: "A".into(),
            scene: "s".into(),
            task: "t".into(),
            method: "gt".into(),
            adapter: "offline".into(),
            group: 0,
            episode: 3,
        };
        let s = seed_of(1, &a);
        a.method = "momastage".into();
        assert_eq!(seed_of(1, &a), s, "the method does not change the episode");
        a.episode = 4;
        assert_ne!(seed_of(1, &a), s);
        let shard: Shard = "2/3".parse().expect("shard");
        let taken: Vec<usize> = (0..9).filter(|i| shard.takes(*i)).collect();
        assert_eq!(taken, vec![1, 4, 7]);
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
    }
}
