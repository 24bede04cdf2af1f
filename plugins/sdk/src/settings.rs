//! Typed access to the settings the host passes to `configure`.

use std::str::FromStr;

use crate::bindings::adapter::exports::momastage::platform::adapter::{AdapterError, Setting};

/// The settings of one `configure` call.
#[derive(Debug, Clone, Default)]
pub struct Settings<'a>(&'a [Setting]);

impl<'a> Settings<'a> {
    /// Wrap what `configure` received.
    #[must_use]
    pub fn new(settings: &'a [Setting]) -> Settings<'a> {
        Settings(settings)
    }

    /// The value of `key`, if set (the last one wins), trimmed; an empty
    /// value counts as unset.
    #[must_use]
    pub fn get(&self, key: &str) -> Option<&'a str> {
        self.0
            .iter()
            .rev()
            .find(|s| s.key == key)
            .map(|s| s.value.trim())
            .filter(|v| !v.is_empty())
    }

    /// The value of `key`.
    ///
    /// # Errors
    /// `not-configured` naming the missing key.
    pub fn require(&self, key: &str) -> Result<&'a str, AdapterError> {
        self.get(key)
            .ok_or_else(|| AdapterError::NotConfigured(format!("the setting {key} is required")))
    }

    /// The value of `key` parsed as `T`, if set.
    ///
    /// # Errors
    /// `not-configured` naming the key and the value that did not parse.
    pub fn parse<T: FromStr>(&self, key: &str) -> Result<Option<T>, AdapterError> {
        match self.get(key) {
            None => Ok(None),
            Some(v) => v.parse().map(Some).map_err(|_| {
                AdapterError::NotConfigured(format!(
                    "the setting {key} = {v:?} is not a valid {}",
                    std::any::type_name::<T>()
                ))
            }),
        }
    }

    /// Every key, for rejecting unknown ones.
    pub fn keys(&self) -> impl Iterator<Item = &'a str> + 'a {
        self.0.iter().map(|s| s.key.as_str())
    }
}

/// The settings every model back end shares. Keys (all optional unless
/// said):
///
/// | key | meaning |
/// | --- | --- |
/// | `endpoint` | base URL of the API; required unless the adapter has a default |
/// | `model` | model name; required |
/// | `temperature` | sampling temperature |
/// | `max-tokens` | cap on generated tokens |
/// | `seed` | sampling seed, for back ends that take one |
/// | `timeout-ms` | per-request timeout (default 60000) |
/// | `max-response-bytes` | response body cap (default 8 MiB) |
/// | `structured-output` | `true` (default) asks for the JSON schema; `false` relies on the prompt and tolerant parsing |
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSettings {
    pub endpoint: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub seed: Option<i64>,
    pub timeout_ms: u64,
    pub max_response_bytes: usize,
    pub structured_output: bool,
}

/// The default `timeout-ms`.
pub const DEFAULT_TIMEOUT_MS: u64 = 60_000;

impl ModelSettings {
    /// Read the shared keys; `default_endpoint` is used when `endpoint` is
    /// not set.
    ///
    /// # Errors
    /// `not-configured` naming a missing or invalid setting.
    pub fn from_settings(
        settings: &[Setting],
        default_endpoint: Option<&str>,
    ) -> Result<ModelSettings, AdapterError> {
        let s = Settings::new(settings);
        let endpoint = match s.get("endpoint").or(default_endpoint) {
            Some(e) => e.trim_end_matches('/').to_owned(),
            None => {
                return Err(AdapterError::NotConfigured(
                    "the setting endpoint is required".into(),
                ));
            }
        };
        crate::http::Url::parse(&endpoint)?;
        let structured_output = match s.get("structured-output") {
            None | Some("true") => true,
            Some("false") => false,
            Some(v) => {
                return Err(AdapterError::NotConfigured(format!(
                    "the setting structured-output = {v:?} must be true or false"
                )));
            }
        };
        Ok(ModelSettings {
            endpoint,
            model: s.require("model")?.to_owned(),
            temperature: s.parse("temperature")?,
            max_tokens: s.parse("max-tokens")?,
            seed: s.parse("seed")?,
            timeout_ms: s.parse("timeout-ms")?.unwrap_or(DEFAULT_TIMEOUT_MS),
            max_response_bytes: s
                .parse("max-response-bytes")?
                .unwrap_or(crate::http::DEFAULT_MAX_RESPONSE_BYTES),
            structured_output,
        })
    }
}
