//! `[adapters.<name>]`: the model back ends the planner calls, by name.
//!
//! ```toml
//! [adapters.local]                      # the name the planner refers to
//! plugin = "openai-compatible"          # the component (default: the table's name)
//! endpoint = "http://127.0.0.1:8080/v1"
//! model = "qwen2.5-vl-7b-instruct"
//! api-key-env = "LOCAL_LLM_KEY"         # optional: the variable holding the key
//! auth = "bearer"                       # or "x-goog-api-key"; default by plugin
//! allow = ["127.0.0.1:8080"]            # default: the endpoint's host[:port]
//! ```
//!
//! The runtime turns a table into the adapter's HTTP policy (reading the
//! key from the environment) and the settings its component is configured
//! with; everything that needs neither is here.

use std::collections::BTreeMap;
use std::time::Duration;

use http::header::{HeaderName, HeaderValue};
use serde::{Deserialize, Serialize};

/// The default `timeout-ms` of one call.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(120);
/// Google's Gemini endpoint, the `gemini` plugin's default.
pub const GEMINI_ENDPOINT: &str = "https://generativelanguage.googleapis.com/v1beta";

/// How a credential is presented to the endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AuthScheme {
    /// `authorization: Bearer <key>` (OpenAI and compatible servers).
    Bearer,
    /// `x-goog-api-key: <key>` (Gemini).
    #[serde(rename = "x-goog-api-key")]
    GoogApiKey,
}

impl AuthScheme {
    /// The header it sets.
    #[must_use]
    pub fn header(self) -> HeaderName {
        match self {
            AuthScheme::Bearer => http::header::AUTHORIZATION,
            AuthScheme::GoogApiKey => HeaderName::from_static("x-goog-api-key"),
        }
    }

    /// The header's value for `secret`, marked sensitive; `None` when the
    /// secret cannot be a header value (a newline, say).
    #[must_use]
    pub fn value(self, secret: &str) -> Option<HeaderValue> {
        let text = match self {
            AuthScheme::Bearer => format!("Bearer {secret}"),
            AuthScheme::GoogApiKey => secret.to_owned(),
        };
        let mut v = HeaderValue::from_str(&text).ok()?;
        v.set_sensitive(true);
        Some(v)
    }
}

/// One `[adapters.<name>]` table of the host configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct AdapterConfig {
    /// The component: its adapter name or file stem. Default: the table's
    /// name.
    pub plugin: Option<String>,
    /// Base URL of the model API.
    pub endpoint: Option<String>,
    pub model: Option<String>,
    /// The environment variable that holds the API key.
    pub api_key_env: Option<String>,
    /// How the key is sent. Default: `x-goog-api-key` for the `gemini`
    /// plugin, `bearer` otherwise.
    pub auth: Option<AuthScheme>,
    /// Hosts (or `host:port`) the adapter may reach. Default: the
    /// endpoint's; none without an endpoint.
    pub allow: Option<Vec<String>>,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub seed: Option<i64>,
    /// The time one call may take, HTTP included.
    pub timeout_ms: Option<u64>,
    pub connect_timeout_ms: Option<u64>,
    pub max_response_bytes: Option<u64>,
    /// Ask the back end for the JSON schema (default true).
    pub structured_output: Option<bool>,
    /// Further settings passed to `configure` as they are.
    #[serde(default)]
    pub settings: BTreeMap<String, String>,
    /// Requests a minute the host lets through to this adapter, over every
    /// run calling it (an evaluation's episodes in flight). Kept by the
    /// host, not passed to the component.
    pub requests_per_minute: Option<u32>,
    /// Model tokens (prompt and completion, as the back end reports them)
    /// a minute, likewise.
    pub tokens_per_minute: Option<u32>,
}

/// The `[adapters]` table: configured adapters by name.
pub type AdaptersConfig = BTreeMap<String, AdapterConfig>;

impl AdapterConfig {
    /// The component this table configures, for table `name`.
    #[must_use]
    pub fn plugin_name<'a>(&'a self, name: &'a str) -> &'a str {
        self.plugin.as_deref().unwrap_or(name)
    }

    /// The endpoint as written, else the plugin's default (Gemini's).
    #[must_use]
    pub fn endpoint_for(&self, plugin: &str) -> Option<String> {
        self.endpoint
            .clone()
            .or_else(|| (plugin == "gemini").then(|| GEMINI_ENDPOINT.to_owned()))
    }

    /// The endpoint of table `name` for `plugin`, parsed.
    ///
    /// # Errors
    /// An endpoint that is not an http(s) URL with a host, naming
    /// `adapters.<name>.endpoint`.
    pub fn endpoint_uri(&self, name: &str, plugin: &str) -> Result<Option<http::Uri>, String> {
        self.endpoint_for(plugin)
            .map(|e| {
                e.parse::<http::Uri>()
                    .ok()
                    .filter(|u| u.host().is_some())
                    .ok_or_else(|| format!("adapters.{name}.endpoint {e:?} is not an http(s) URL"))
            })
            .transpose()
    }

    /// The hosts the adapter may reach: `allow` as written, else the
    /// endpoint's `host[:port]`, else none.
    #[must_use]
    pub fn allow_list(&self, endpoint: Option<&http::Uri>) -> Vec<String> {
        match (&self.allow, endpoint) {
            (Some(a), _) => a.clone(),
            (None, Some(u)) => vec![match u.port_u16() {
                Some(p) => format!("{}:{p}", u.host().unwrap_or_default()),
                None => u.host().unwrap_or_default().to_owned(),
            }],
            (None, None) => Vec::new(),
        }
    }

    /// How the key is sent to `plugin`'s endpoint.
    #[must_use]
    pub fn scheme(&self, plugin: &str) -> AuthScheme {
        self.auth.unwrap_or(if plugin == "gemini" {
            AuthScheme::GoogApiKey
        } else {
            AuthScheme::Bearer
        })
    }

    /// The call timeout.
    #[must_use]
    pub fn timeout(&self) -> Duration {
        self.timeout_ms
            .map_or(DEFAULT_TIMEOUT, Duration::from_millis)
    }

    /// The settings `configure` receives for `plugin`: every key above but
    /// `plugin`, `api-key-env`, `auth` and `allow`, then `settings`. The
    /// key itself is never among them.
    #[must_use]
    pub fn settings(&self, plugin: &str) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                out.push((k.to_owned(), v));
            }
        };
        put("endpoint", self.endpoint_for(plugin));
        put("model", self.model.clone());
        put("temperature", self.temperature.map(|v| v.to_string()));
        put("max-tokens", self.max_tokens.map(|v| v.to_string()));
        put("seed", self.seed.map(|v| v.to_string()));
        put("timeout-ms", Some(self.timeout().as_millis().to_string()));
        put(
            "max-response-bytes",
            self.max_response_bytes.map(|v| v.to_string()),
        );
        put(
            "structured-output",
            self.structured_output.map(|v| v.to_string()),
        );
        for (k, v) in &self.settings {
            out.push((k.clone(), v.clone()));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_endpoint_gives_the_allow_list_and_the_plugin_the_scheme() {
        let c = AdapterConfig {
            endpoint: Some("http://127.0.0.1:8080/v1".into()),
            ..AdapterConfig::default()
        };
        let uri = c.endpoint_uri("local", "openai-compatible").unwrap();
        assert_eq!(c.allow_list(uri.as_ref()), ["127.0.0.1:8080"]);
        assert_eq!(c.scheme("openai-compatible"), AuthScheme::Bearer);

        let g = AdapterConfig::default();
        let uri = g.endpoint_uri("g", "gemini").unwrap();
        assert_eq!(
            g.allow_list(uri.as_ref()),
            ["generativelanguage.googleapis.com"]
        );
        assert_eq!(g.scheme("gemini"), AuthScheme::GoogApiKey);
        assert_eq!(g.endpoint_uri("o", "offline").unwrap(), None);
        assert!(g.allow_list(None).is_empty());

        let bad = AdapterConfig {
            endpoint: Some("/v1".into()),
            allow: Some(vec!["example.com".into()]),
            ..AdapterConfig::default()
        };
        assert_eq!(
            bad.endpoint_uri("x", "openai-compatible").unwrap_err(),
            "adapters.x.endpoint \"/v1\" is not an http(s) URL"
        );
        assert_eq!(bad.allow_list(None), ["example.com"]);
    }

    #[test]
    fn headers_carry_the_key_marked_sensitive() {
        assert_eq!(AuthScheme::GoogApiKey.header().as_str(), "x-goog-api-key");
        let v = AuthScheme::Bearer.value("k").unwrap();
        assert_eq!(v.to_str().unwrap(), "Bearer k");
        assert!(v.is_sensitive());
        assert!(AuthScheme::Bearer.value("a\nb").is_none());
    }
}
