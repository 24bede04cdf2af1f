//! Running vision-language-model adapter components: configuration, one
//! sandboxed instance per adapter, `plan` and `check` under a deadline with
//! latency and token accounting.
//!
//! # Configuration
//!
//! The adapter part of the host configuration file, one table per
//! configured adapter:
//!
//! ```toml
//! [adapters.local]                      # the name the planner refers to
//! plugin = "openai-compatible"          # the component (default: the table's name)
//! endpoint = "http://127.0.0.1:8080/v1"
//! model = "qwen2.5-vl-7b-instruct"
//! api-key-env = "LOCAL_LLM_KEY"         # optional: the variable holding the key
//! auth = "bearer"                       # or "x-goog-api-key"; default by plugin
//! allow = ["127.0.0.1:8080"]            # default: the endpoint's host[:port]
//! temperature = 0.0
//! max-tokens = 1024
//! seed = 7
//! timeout-ms = 60000                    # per call, HTTP included
//! connect-timeout-ms = 10000
//! max-response-bytes = 8388608
//! structured-output = true              # ask for the JSON schema
//! [adapters.local.settings]             # passed to `configure` as they are
//! some-key = "value"
//! ```
//!
//! The key is read from the environment when the adapter starts and is
//! only ever held by the host's [`HttpPolicy`], which adds it to requests
//! bound for the endpoint; the component is configured with everything
//! above except the key (see [`AdapterConfig::settings`] and [`http_policy`]).
//!
//! # Use
//!
//! ```no_run
//! use momastage_runtime::adapter::{Adapter, AdapterConfig};
//! use momastage_runtime::{engine::Runtime, plugin::Loader};
//! use momastage_runtime::adapter::contract::PlanRequest;
//! # fn main() {}
//! // `request` comes from `momastage_core::prompt::plan_request`.
//! fn plan_once(request: &PlanRequest) -> momastage_runtime::Result<()> {
//! let runtime = Runtime::new(None)?;
//! let report = Loader::new(&runtime)?.load_dir("plugins".as_ref(), None)?;
//! let plugin = momastage_runtime::adapter::find(&report, "offline").expect("built");
//! let mut adapter = Adapter::start(&runtime, plugin, "offline", &AdapterConfig::default())?;
//! let call = adapter.plan(request)?;
//! println!("{:?} in {:?}, {:?} tokens", call.result.is_ok(), call.latency, call.usage);
//! Ok(())
//! }
//! ```

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use wasmtime::{Engine, Store};

use crate::caps::{Detached, LogLine, PluginState};
use crate::compat::adapter::{VlmAdapter, VlmAdapterPre};
use crate::engine::Runtime;
use crate::error::{At as _, Error, Result};
use crate::http::{
    Credential, DEFAULT_CONNECT_TIMEOUT, DEFAULT_MAX_RESPONSE_BYTES, HttpEvent, HttpPolicy,
};
use crate::limits::{CallFailure, CallSpec, FailureKind, Limits};
use crate::plugin::{LoadReport, LoadedPlugin, PluginKind};
use crate::sandbox;

pub use crate::contract;
mod wire;

use crate::bindings::adapter::exports::momastage::platform::adapter::Setting;
use contract::{
    AdapterError, CheckRequest, DecomposeRequest, Decomposition, PlanRequest, Proposal, Usage,
    Verdict,
};

pub use momastage_config::adapter::{
    AdapterConfig, AdaptersConfig, DEFAULT_TIMEOUT, GEMINI_ENDPOINT,
};

/// Extra time the guest gets past the HTTP timeout before the host
/// interrupts it, so a slow reply ends as `timeout`, not as a trap.
pub const DEADLINE_GRACE: Duration = Duration::from_secs(2);
/// The HTTP policy of adapter table `name`, served by `plugin`, taking the
/// key from `env`.
///
/// # Errors
/// [`Error::Config`] for an endpoint that is not a URL or
/// `api-key-env` without an endpoint, [`Error::KeyNotSet`] for a
/// variable that is not set, and a key that cannot be sent
/// ([`Error::At`] the `api-key-env` setting).
pub fn http_policy(
    config: &AdapterConfig,
    name: &str,
    plugin: &str,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<HttpPolicy> {
    let endpoint = config.endpoint_uri(name, plugin).map_err(Error::Config)?;
    let mut policy = HttpPolicy::allowing(config.allow_list(endpoint.as_ref()))
        .with_total_timeout(config.timeout())
        .with_connect_timeout(
            config
                .connect_timeout_ms
                .map_or(DEFAULT_CONNECT_TIMEOUT, Duration::from_millis),
        )
        .with_max_response_bytes(
            config
                .max_response_bytes
                .unwrap_or(DEFAULT_MAX_RESPONSE_BYTES),
        );
    if let Some(var) = &config.api_key_env {
        let Some(uri) = &endpoint else {
            return Err(Error::Config(format!(
                "adapters.{name}.api-key-env is set but there is no endpoint to send the key to"
            )));
        };
        let secret = env(var)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| Error::KeyNotSet {
                var: var.clone(),
                adapter: name.to_owned(),
            })?;
        policy = policy.with_credential(
            Credential::for_endpoint(uri, config.scheme(plugin), secret)
                .map_err(Error::Config)
                .at(|| format!("adapters.{name}.api-key-env"))?,
        );
    }
    Ok(policy)
}

/// The loaded adapter component called `plugin`: by adapter name, else by
/// file stem.
#[must_use]
pub fn find<'a>(report: &'a LoadReport, plugin: &str) -> Option<&'a LoadedPlugin> {
    let adapters = || {
        report
            .plugins
            .iter()
            .filter(|p| p.kind == PluginKind::Adapter)
    };
    adapters()
        .find(|p| p.info.name == plugin)
        .or_else(|| adapters().find(|p| p.file.file_stem().is_some_and(|s| s == plugin)))
}

/// How an adapter is run, whichever version of its component.
struct Setup {
    name: String,
    engine: Engine,
    limits: Limits,
    settings: Vec<(String, String)>,
    policy: HttpPolicy,
    timeout: Duration,
}

/// What an adapter says about itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub struct AdapterInfo {
    pub name: String,
    pub version: String,
    pub description: String,
    pub accepts_images: bool,
    pub wants_full_graph: bool,
}

/// The outcome of one `plan` or `check` call.
#[derive(Debug, Clone)]
pub struct Call<T> {
    /// The adapter's answer or its error.
    pub result: Result<T, AdapterError>,
    /// Wall time of the call, HTTP included.
    pub latency: Duration,
    /// Tokens the back end reported (none when the call failed).
    pub usage: Option<Usage>,
    /// What the adapter logged during the call.
    pub logs: Vec<LogLine>,
    /// Every HTTP request it made, denied ones included.
    pub http: Vec<HttpEvent>,
}

struct Live {
    store: Store<PluginState>,
    instance: VlmAdapter,
}

/// A configured adapter instance. Calls run one at a time; after a trap or
/// an overrun the instance is dropped and the next call starts (and
/// configures) a fresh one.
pub struct Adapter {
    name: String,
    info: AdapterInfo,
    engine: Engine,
    limits: Limits,
    pre: VlmAdapterPre<PluginState>,
    settings: Vec<(String, String)>,
    policy: HttpPolicy,
    timeout: Duration,
    live: Option<Live>,
}

impl std::fmt::Debug for Adapter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adapter")
            .field("name", &self.name)
            .field("info", &self.info)
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

impl Adapter {
    /// Start the adapter `name` from `plugin` with `config`, reading the
    /// key (if any) from the process environment.
    ///
    /// # Errors
    /// As [`Adapter::start_with_env`].
    pub fn start(
        runtime: &Runtime,
        plugin: &LoadedPlugin,
        name: &str,
        config: &AdapterConfig,
    ) -> Result<Adapter> {
        Self::start_with_env(runtime, plugin, name, config, &|var| {
            std::env::var(var).ok()
        })
    }

    /// Start the adapter, taking environment variables from `env`:
    /// instantiate, `describe`, `configure`.
    ///
    /// # Errors
    /// A component that is not an adapter ([`Error::NotAnAdapter`]) or
    /// does not link ([`Error::AdapterLink`]), a bad configuration or a
    /// missing key variable ([`Error::At`] the adapter, naming the field),
    /// and a `configure` that fails ([`Error::ConfigureFailed`]) or traps
    /// ([`Error::AdapterCall`]) — each naming the adapter.
    pub fn start_with_env(
        runtime: &Runtime,
        plugin: &LoadedPlugin,
        name: &str,
        config: &AdapterConfig,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Adapter> {
        if plugin.kind != PluginKind::Adapter {
            return Err(Error::NotAnAdapter {
                adapter: name.to_owned(),
                file: plugin.file.clone(),
                kind: plugin.kind,
            });
        }
        let plugin_name = plugin.info.name.clone();
        let policy =
            http_policy(config, name, &plugin_name, env).at(|| format!("adapter {name}"))?;
        Adapter::on(
            plugin,
            Setup {
                name: name.to_owned(),
                engine: runtime.engine().clone(),
                limits: runtime.limits().clone(),
                settings: config.settings(&plugin_name),
                policy,
                timeout: config.timeout(),
            },
        )
    }

    /// An adapter set up as `setup` says on `plugin`: linked,
    /// instantiated, described and configured.
    fn on(plugin: &LoadedPlugin, setup: Setup) -> Result<Adapter> {
        let pre = sandbox::linker(&setup.engine, &plugin.capabilities)?
            .instantiate_pre(&plugin.component)
            .map_err(|source| Error::AdapterLink {
                adapter: setup.name.clone(),
                file: plugin.file.clone(),
                source,
            })?;
        let pre = VlmAdapterPre::new(pre).map_err(Error::Bindings)?;
        let mut adapter = Adapter {
            info: AdapterInfo {
                name: plugin.info.name.clone(),
                version: plugin.info.version.clone(),
                description: plugin.info.description.clone(),
                accepts_images: false,
                wants_full_graph: false,
            },
            pre,
            live: None,
            name: setup.name,
            engine: setup.engine,
            limits: setup.limits,
            settings: setup.settings,
            policy: setup.policy,
            timeout: setup.timeout,
        };
        adapter.ensure_live()?;
        Ok(adapter)
    }

    /// Restart on `plugin` when it is a new version of this adapter's
    /// component (the same plugin name): link it, instantiate it, and run
    /// `describe` and `configure` with the same settings and HTTP policy;
    /// only when all of that succeeds does it replace the running version.
    /// Returns `false`, changing nothing, for another plugin.
    ///
    /// # Errors
    /// Why the new version cannot start; the old one keeps serving.
    pub fn replace(&mut self, plugin: &LoadedPlugin) -> Result<bool> {
        if plugin.kind != PluginKind::Adapter || plugin.info.name != self.info.name {
            return Ok(false);
        }
        let next = Adapter::on(
            plugin,
            Setup {
                name: self.name.clone(),
                engine: self.engine.clone(),
                limits: self.limits.clone(),
                settings: self.settings.clone(),
                policy: self.policy.clone(),
                timeout: self.timeout,
            },
        )?;
        *self = next;
        Ok(true)
    }

    /// The configured name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// What the component said in `describe`.
    #[must_use]
    pub fn info(&self) -> &AdapterInfo {
        &self.info
    }

    /// The settings the component was configured with.
    #[must_use]
    pub fn settings(&self) -> &[(String, String)] {
        &self.settings
    }

    /// The HTTP policy its stores get.
    #[must_use]
    pub fn policy(&self) -> &HttpPolicy {
        &self.policy
    }

    fn new_store(&self) -> Store<PluginState> {
        sandbox::store_on(
            &self.engine,
            &self.limits,
            &self.info.name,
            Arc::new(Detached::default()),
            self.policy.clone(),
        )
    }

    fn ensure_live(&mut self) -> Result<&mut Live> {
        let live = match self.live.take() {
            Some(live) => live,
            None => self.start_instance()?,
        };
        Ok(self.live.insert(live))
    }

    /// A fresh instance, described and configured.
    fn start_instance(&mut self) -> Result<Live> {
        let name = self.name.clone();
        let trapped = |store: &Store<PluginState>, e: &wasmtime::Error| Error::AdapterCall {
            adapter: name.clone(),
            failure: sandbox::failure(store, e),
        };
        let mut store = self.new_store();
        let instance = self
            .pre
            .instantiate(&mut store)
            .map_err(|e| trapped(&store, &e))?;
        let iface = instance.momastage_platform_adapter();
        sandbox::begin_call(&mut store, &CallSpec::describe(&self.limits));
        let info = iface
            .call_describe(&mut store)
            .map_err(|e| trapped(&store, &e))?;
        let mut configure = CallSpec::describe(&self.limits);
        configure.label = "configure".to_owned();
        sandbox::begin_call(&mut store, &configure);
        self.info.accepts_images = info.accepts_images;
        self.info.wants_full_graph = info.wants_full_graph;
        let settings: Vec<Setting> = self
            .settings
            .iter()
            .map(|(key, value)| Setting {
                key: key.clone(),
                value: value.clone(),
            })
            .collect();
        iface
            .call_configure(&mut store, &settings)
            .map_err(|e| trapped(&store, &e))?
            .map_err(|e| Error::ConfigureFailed {
                adapter: name.clone(),
                error: wire::error(e),
            })?;
        sandbox::end_call(&mut store);
        let _ = self.policy.log.take();
        store.data_mut().logs.clear();
        Ok(Live { store, instance })
    }

    fn run<T>(
        &mut self,
        what: &str,
        usage_of: impl Fn(&T) -> Usage,
        call: impl FnOnce(
            &VlmAdapter,
            &mut Store<PluginState>,
        ) -> wasmtime::Result<Result<T, AdapterError>>,
    ) -> Result<Call<T>> {
        let spec = CallSpec::deadline(what, self.timeout + DEADLINE_GRACE, &self.limits);
        let name = self.name.clone();
        let log = self.policy.log.clone();
        let live = self.ensure_live()?;
        sandbox::begin_call(&mut live.store, &spec);
        let start = Instant::now();
        let outcome = call(&live.instance, &mut live.store);
        let latency = start.elapsed();
        let failure = outcome
            .as_ref()
            .err()
            .map(|e| sandbox::failure(&live.store, e));
        sandbox::end_call(&mut live.store);
        let logs = std::mem::take(&mut live.store.data_mut().logs);
        let http = log.take();
        match outcome {
            Ok(result) => Ok(Call {
                usage: result.as_ref().ok().map(&usage_of),
                result,
                latency,
                logs,
                http,
            }),
            Err(_) => {
                // The instance is in an unknown state: drop it.
                self.live = None;
                Err(Error::AdapterCall {
                    adapter: name,
                    failure: failure.unwrap_or_else(|| CallFailure {
                        kind: FailureKind::Trap,
                        message: format!("{what} failed"),
                    }),
                })
            }
        }
    }

    /// Ask for a plan. Images are dropped when the adapter does not take
    /// them.
    ///
    /// # Errors
    /// Only [`Error::AdapterCall`], for a trap or an overrun of the
    /// deadline (the instance is then replaced on the next call); an
    /// adapter's own error is in [`Call::result`].
    pub fn plan(&mut self, request: &PlanRequest) -> Result<Call<Proposal>> {
        let stripped;
        let request = if !self.info.accepts_images && !request.images.is_empty() {
            stripped = PlanRequest {
                images: Vec::new(),
                ..request.clone()
            };
            &stripped
        } else {
            request
        };
        let request = wire::plan_request(request);
        self.run(
            "plan",
            |p: &Proposal| p.usage,
            |i, store| {
                let r = i.momastage_platform_adapter().call_plan(store, &request)?;
                Ok(r.map(wire::proposal).map_err(wire::error))
            },
        )
    }

    /// Ask for a scene check.
    ///
    /// # Errors
    /// As [`Adapter::plan`].
    pub fn check(&mut self, request: &CheckRequest) -> Result<Call<Verdict>> {
        let stripped;
        let request = if !self.info.accepts_images && !request.images.is_empty() {
            stripped = CheckRequest {
                images: Vec::new(),
                ..request.clone()
            };
            &stripped
        } else {
            request
        };
        let request = wire::check_request(request);
        self.run(
            "check",
            |v: &Verdict| v.usage,
            |i, store| {
                let r = i.momastage_platform_adapter().call_check(store, &request)?;
                Ok(r.map(wire::verdict).map_err(wire::error))
            },
        )
    }

    /// Ask for a decomposition of the instruction into subgoal
    /// instructions (the `deco` baseline). An adapter of the 0.1.0
    /// contract, which has no `decompose`, answers
    /// [`AdapterError::Refused`] without a call; so may any adapter that
    /// cannot decompose.
    ///
    /// # Errors
    /// As [`Adapter::plan`].
    pub fn decompose(&mut self, request: &DecomposeRequest) -> Result<Call<Decomposition>> {
        let stripped;
        let request = if !self.info.accepts_images && !request.images.is_empty() {
            stripped = DecomposeRequest {
                images: Vec::new(),
                ..request.clone()
            };
            &stripped
        } else {
            request
        };
        let request = wire::decompose_request(request);
        self.run(
            "decompose",
            |d: &Decomposition| d.usage,
            |i, store| {
                let r = i
                    .momastage_platform_adapter()
                    .call_decompose(store, &request)?;
                Ok(r.map(wire::decomposition).map_err(wire::error))
            },
        )
    }

    /// The bytes of every linear memory in the live instance's store, as
    /// the component left them after its last call: for audits, such as
    /// that no credential ever reached the component. Empty when no
    /// instance is live (none was started, or the last one trapped).
    ///
    /// Wasmtime lists a store's memories only in the core dump of a trap,
    /// so this interrupts the instance at its next epoch check and reads
    /// the memories from the dump; the next call starts a fresh instance.
    ///
    /// # Errors
    /// [`Error::AdapterCall`] when the runtime does not take core dumps
    /// ([`RuntimeOptions::coredumps`](crate::engine::RuntimeOptions::coredumps)).
    pub fn linear_memories(&mut self) -> Result<Vec<Vec<u8>>> {
        let Some(mut live) = self.live.take() else {
            return Ok(Vec::new());
        };
        live.store.epoch_deadline_trap();
        live.store.set_epoch_deadline(0);
        let outcome = live
            .instance
            .momastage_platform_adapter()
            .call_describe(&mut live.store);
        let failed = |message: String| Error::AdapterCall {
            adapter: self.name.clone(),
            failure: CallFailure {
                kind: FailureKind::Trap,
                message,
            },
        };
        let e = match outcome {
            Ok(_) => return Err(failed("the instance was not interrupted".to_owned())),
            Err(e) => e,
        };
        let dump = e.downcast_ref::<wasmtime::WasmCoreDump>().ok_or_else(|| {
            failed(
                "no core dump: the runtime was built without RuntimeOptions::coredumps".to_owned(),
            )
        })?;
        Ok(dump
            .memories()
            .iter()
            .map(|m| m.data(&live.store).to_vec())
            .collect())
    }

    /// Whether the adapter's component has `decompose` (contract 0.2.0 or
    /// later).
    #[must_use]
    pub fn can_decompose(&self) -> bool {
        self.pre.contract() >= crate::compat::Contract::V0_2
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn config_parses_from_toml() {
        let text = r#"
            [local]
            plugin = "openai-compatible"
            endpoint = "http://127.0.0.1:8080/v1"
            model = "m"
            api-key-env = "KEY"
            temperature = 0.2
            max-tokens = 512
            seed = 7
            timeout-ms = 5000
            [local.settings]
            extra = "x"
        "#;
        let all: AdaptersConfig = toml::from_str(text).unwrap();
        let c = &all["local"];
        assert_eq!(c.plugin_name("local"), "openai-compatible");
        let s = c.settings("openai-compatible");
        assert!(s.contains(&("model".into(), "m".into())));
        assert!(s.contains(&("timeout-ms".into(), "5000".into())));
        assert!(s.contains(&("extra".into(), "x".into())));
        assert!(s.iter().all(|(k, _)| k != "api-key-env"));
        assert!(toml::from_str::<AdaptersConfig>("[x]\napi-key = \"k\"").is_err());
    }

    #[test]
    fn policy_defaults_to_the_endpoint_and_reads_the_key() {
        let c = AdapterConfig {
            endpoint: Some("http://127.0.0.1:8080/v1".into()),
            api_key_env: Some("KEY".into()),
            ..AdapterConfig::default()
        };
        let p = http_policy(&c, "local", "openai-compatible", &|v| {
            (v == "KEY").then(|| "sk".to_owned())
        })
        .unwrap();
        assert_eq!(p.allow, vec!["127.0.0.1:8080".to_owned()]);
        assert_eq!(p.credentials.len(), 1);
        let missing = http_policy(&c, "local", "openai-compatible", &|_| None).unwrap_err();
        assert_eq!(
            missing.to_string(),
            "the environment variable KEY (adapters.local.api-key-env) is not set"
        );
        let g = AdapterConfig {
            api_key_env: Some("KEY".into()),
            ..AdapterConfig::default()
        };
        let p = http_policy(&g, "g", "gemini", &|_| Some("k".into())).unwrap();
        assert_eq!(
            p.allow,
            vec!["generativelanguage.googleapis.com".to_owned()]
        );
        assert!(
            http_policy(&AdapterConfig::default(), "o", "offline", &|_| None)
                .unwrap()
                .allow
                .is_empty()
        );
    }
}
