//! Outgoing HTTP for adapter components: the [`HttpPolicy`] a plugin's
//! store enforces through `wasi:http`.
//!
//! - **Deny by default.** Only hosts on the plugin's allow-list are
//!   reachable; any other request fails with `HTTP-request-denied` before
//!   a connection is made, and the denial is recorded (naming the host) in
//!   the policy's [`HttpLog`].
//! - **Timeouts.** A connect timeout, and a total timeout from sending the
//!   request to the last byte of the body. The guest's own request options
//!   can only shorten them.
//! - **A response size cap**, checked against `content-length` and while
//!   the body is read. The host reads the whole body before the guest sees
//!   the response, so every failure reaches the guest as a `wasi:http`
//!   error code.
//! - **Credentials never enter a component.** A [`Credential`] binds a
//!   secret to one endpoint (scheme, host, port); the host adds its header
//!   (`authorization: Bearer …` or `x-goog-api-key: …`) to requests bound
//!   there after the request has left the guest. Guests may neither set
//!   nor read [`CREDENTIAL_HEADERS`], so they cannot spoof or see one.
//!
//! ```
//! use std::time::Duration;
//! use momastage_runtime::http::{AuthScheme, Credential, HttpPolicy};
//!
//! let endpoint: http::Uri = "http://127.0.0.1:8080/v1".parse().unwrap();
//! let policy = HttpPolicy::allowing(["127.0.0.1:8080"])
//!     .with_total_timeout(Duration::from_secs(30))
//!     .with_credential(Credential::for_endpoint(&endpoint, AuthScheme::Bearer, "sk-local").unwrap());
//! assert!(policy.allows("127.0.0.1", Some(8080)));
//! assert!(!policy.allows("example.com", None));
//! ```

use std::fmt;
use std::future::poll_fn;
use std::pin::pin;
use std::sync::{Arc, Mutex};
use std::task::Poll;
use std::time::Duration;

use bytes::Bytes;
use http::header::HeaderName;
use http_body_util::{BodyExt, Full};
use serde::Serialize;
use wasmtime_wasi_http::{
    DEFAULT_FORBIDDEN_HEADERS, Error as HttpError, ForbiddenHeaderFilter, RequestOptions, WasiBody,
    WasiHttpHooks,
};

/// The default connect timeout.
pub const DEFAULT_CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
/// The default total timeout of one request.
pub const DEFAULT_TOTAL_TIMEOUT: Duration = Duration::from_secs(120);
/// The default response size cap, bytes.
pub const DEFAULT_MAX_RESPONSE_BYTES: u64 = 8 << 20;

/// Headers that carry credentials. Only the host sets them; a guest that
/// tries gets `header-error.forbidden`, and they are stripped from the
/// responses a guest reads.
pub const CREDENTIAL_HEADERS: [HeaderName; 5] = [
    http::header::AUTHORIZATION,
    HeaderName::from_static("x-goog-api-key"),
    HeaderName::from_static("api-key"),
    HeaderName::from_static("x-api-key"),
    http::header::COOKIE,
];

/// Whether a guest may not set or see header `name`.
#[must_use]
pub fn is_forbidden_header(name: &HeaderName) -> bool {
    DEFAULT_FORBIDDEN_HEADERS.contains(name) || CREDENTIAL_HEADERS.contains(name)
}

pub use momastage_config::AuthScheme;

/// A secret bound to one endpoint. Its `Debug` form hides the secret.
#[derive(Clone, PartialEq, Eq)]
pub struct Credential {
    https: bool,
    host: String,
    port: u16,
    scheme: AuthScheme,
    secret: String,
}

impl fmt::Debug for Credential {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Credential")
            .field("endpoint", &self.endpoint())
            .field("scheme", &self.scheme)
            .field("secret", &"<hidden>")
            .finish()
    }
}

fn effective_port(uri: &http::Uri) -> Option<u16> {
    uri.port_u16().or(match uri.scheme_str() {
        Some("https") => Some(443),
        Some("http") => Some(80),
        _ => None,
    })
}

impl Credential {
    /// The credential for requests to `endpoint`'s scheme, host and port.
    ///
    /// # Errors
    /// What is wrong, in a sentence, when the endpoint has no
    /// `http`/`https` scheme or host, or the secret cannot be a header
    /// value (a newline, say).
    pub fn for_endpoint(
        endpoint: &http::Uri,
        scheme: AuthScheme,
        secret: impl Into<String>,
    ) -> Result<Credential, String> {
        let secret = secret.into();
        let host = endpoint
            .host()
            .ok_or_else(|| format!("endpoint {endpoint} has no host"))?;
        let port = effective_port(endpoint)
            .ok_or_else(|| format!("endpoint {endpoint} is neither http nor https"))?;
        if scheme.value(&secret).is_none() {
            return Err(format!(
                "the credential for {endpoint} is not a valid header value"
            ));
        }
        Ok(Credential {
            https: endpoint.scheme_str() == Some("https"),
            host: host.to_ascii_lowercase(),
            port,
            scheme,
            secret,
        })
    }

    /// `scheme://host:port` it is bound to.
    #[must_use]
    pub fn endpoint(&self) -> String {
        let scheme = if self.https { "https" } else { "http" };
        format!("{scheme}://{}:{}", self.host, self.port)
    }

    fn matches(&self, uri: &http::Uri) -> bool {
        uri.host()
            .is_some_and(|h| h.eq_ignore_ascii_case(&self.host))
            && effective_port(uri) == Some(self.port)
            && (uri.scheme_str() == Some("https")) == self.https
    }
}

/// What happened to one outgoing request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub struct HttpEvent {
    pub method: String,
    /// `host` or `host:port` as requested.
    pub authority: String,
    pub path: String,
    pub outcome: HttpOutcome,
    /// Whether the host added a credential.
    pub credential_added: bool,
}

/// How an outgoing request ended (as far as the policy saw it).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum HttpOutcome {
    /// The host is not on the allow-list; nothing was sent.
    Denied,
    /// The response headers arrived with this status.
    Status(u16),
    /// The response declared a body over the cap.
    TooLarge,
    /// The request failed; the error in words.
    Failed(String),
}

impl fmt::Display for HttpEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.outcome {
            HttpOutcome::Denied => write!(
                f,
                "{} {}{}: denied, host {} is not on this plugin's allow-list",
                self.method, self.authority, self.path, self.authority
            ),
            HttpOutcome::Status(s) => {
                write!(f, "{} {}{}: {s}", self.method, self.authority, self.path)
            }
            HttpOutcome::TooLarge => write!(
                f,
                "{} {}{}: response over the size cap",
                self.method, self.authority, self.path
            ),
            HttpOutcome::Failed(e) => {
                write!(f, "{} {}{}: {e}", self.method, self.authority, self.path)
            }
        }
    }
}

/// The requests a policy has seen, shared with the host that reads them.
#[derive(Debug, Clone, Default)]
pub struct HttpLog(Arc<Mutex<Vec<HttpEvent>>>);

/// The most events an [`HttpLog`] keeps.
pub const MAX_HTTP_EVENTS: usize = 1000;

impl HttpLog {
    fn push(&self, e: HttpEvent) {
        if let Ok(mut v) = self.0.lock()
            && v.len() < MAX_HTTP_EVENTS
        {
            v.push(e);
        }
    }

    /// Forget the events recorded so far.
    pub fn clear(&self) {
        if let Ok(mut v) = self.0.lock() {
            v.clear();
        }
    }

    /// Take the events recorded so far.
    #[must_use]
    pub fn take(&self) -> Vec<HttpEvent> {
        self.0
            .lock()
            .map(|mut v| std::mem::take(&mut *v))
            .unwrap_or_default()
    }
}

/// What one plugin may reach over HTTP, and how. The default denies
/// everything.
#[derive(Debug, Clone)]
pub struct HttpPolicy {
    /// Host names, or `host:port`, the plugin may send requests to.
    pub allow: Vec<String>,
    pub connect_timeout: Duration,
    /// From sending the request to the end of the response body.
    pub total_timeout: Duration,
    pub max_response_bytes: u64,
    pub credentials: Vec<Credential>,
    pub log: HttpLog,
}

impl Default for HttpPolicy {
    fn default() -> Self {
        HttpPolicy {
            allow: Vec::new(),
            connect_timeout: DEFAULT_CONNECT_TIMEOUT,
            total_timeout: DEFAULT_TOTAL_TIMEOUT,
            max_response_bytes: DEFAULT_MAX_RESPONSE_BYTES,
            credentials: Vec::new(),
            log: HttpLog::default(),
        }
    }
}

impl HttpPolicy {
    /// A policy allowing exactly `hosts`, with default limits.
    #[must_use]
    pub fn allowing<S: Into<String>>(hosts: impl IntoIterator<Item = S>) -> HttpPolicy {
        HttpPolicy {
            allow: hosts.into_iter().map(Into::into).collect(),
            ..HttpPolicy::default()
        }
    }

    /// Sets the connect timeout.
    #[must_use]
    pub fn with_connect_timeout(mut self, d: Duration) -> Self {
        self.connect_timeout = d;
        self
    }

    /// Sets the total timeout.
    #[must_use]
    pub fn with_total_timeout(mut self, d: Duration) -> Self {
        self.total_timeout = d;
        self
    }

    /// Sets the response size cap.
    #[must_use]
    pub fn with_max_response_bytes(mut self, n: u64) -> Self {
        self.max_response_bytes = n;
        self
    }

    /// Adds a credential.
    #[must_use]
    pub fn with_credential(mut self, c: Credential) -> Self {
        self.credentials.push(c);
        self
    }

    /// Whether a request to `host` (with `port`, if given) is allowed. An
    /// entry without a port allows every port of the host.
    #[must_use]
    pub fn allows(&self, host: &str, port: Option<u16>) -> bool {
        let host = host.trim_start_matches('[').trim_end_matches(']');
        self.allow.iter().any(|a| match a.rsplit_once(':') {
            Some((h, p)) if p.parse::<u16>().is_ok() && !h.ends_with(':') => {
                let h = h.trim_start_matches('[').trim_end_matches(']');
                h.eq_ignore_ascii_case(host) && port.map(|x| x.to_string()) == Some(p.to_owned())
            }
            _ => a
                .trim_start_matches('[')
                .trim_end_matches(']')
                .eq_ignore_ascii_case(host),
        })
    }

    /// The guest's request options capped by the policy's limits.
    fn options(&self, guest: Option<RequestOptions>) -> RequestOptions {
        let cap = |g: Option<Duration>, limit: Duration| Some(g.map_or(limit, |g| g.min(limit)));
        let g = guest.unwrap_or_default();
        RequestOptions {
            connect_timeout: cap(g.connect_timeout, self.connect_timeout),
            first_byte_timeout: cap(g.first_byte_timeout, self.total_timeout),
            between_bytes_timeout: cap(g.between_bytes_timeout, self.total_timeout),
        }
    }
}

type ResponseFuture = Box<
    dyn Future<
            Output = wasmtime_wasi_http::Result<(
                http::Response<WasiBody>,
                Box<dyn Future<Output = wasmtime_wasi_http::Result<()>> + Send>,
            )>,
        > + Send,
>;

impl WasiHttpHooks for HttpPolicy {
    fn forbidden_header_filter(&mut self) -> ForbiddenHeaderFilter {
        Arc::new(is_forbidden_header)
    }

    fn is_forbidden_header(&mut self, name: &HeaderName) -> bool {
        is_forbidden_header(name)
    }

    fn send_request(
        &mut self,
        mut request: http::Request<WasiBody>,
        options: Option<RequestOptions>,
        fut: Box<dyn Future<Output = wasmtime_wasi_http::Result<()>> + Send>,
    ) -> ResponseFuture {
        _ = fut;
        let uri = request.uri().clone();
        let host = uri.host().unwrap_or_default().to_owned();
        let mut event = HttpEvent {
            method: request.method().to_string(),
            authority: uri.authority().map(ToString::to_string).unwrap_or_default(),
            path: uri.path().to_owned(),
            outcome: HttpOutcome::Denied,
            credential_added: false,
        };
        let log = self.log.clone();
        if !self.allows(&host, uri.port_u16()) {
            log.push(event);
            return Box::new(async move { Err(HttpError::HttpRequestDenied) });
        }
        event.credential_added = self.add_credential(&mut request, &uri);
        let options = self.options(options);
        let total = self.total_timeout;
        let max = self.max_response_bytes;
        Box::new(async move {
            let res = match tokio::time::timeout(total, exchange(request, options, max)).await {
                Ok(Ok(r)) => r,
                Ok(Err(e)) => {
                    event.outcome = match e {
                        HttpError::HttpResponseBodySize(_) => HttpOutcome::TooLarge,
                        ref other => HttpOutcome::Failed(other.to_string()),
                    };
                    log.push(event);
                    return Err(e);
                }
                Err(_) => {
                    event.outcome = HttpOutcome::Failed("total timeout".into());
                    log.push(event);
                    return Err(HttpError::HttpResponseTimeout);
                }
            };
            event.outcome = HttpOutcome::Status(res.status().as_u16());
            log.push(event);
            Ok(guest_response(res))
        })
    }
}

impl HttpPolicy {
    /// Put the credential bound to `uri`'s endpoint, if any, on `request`;
    /// whether one was added.
    fn add_credential(&self, request: &mut http::Request<WasiBody>, uri: &http::Uri) -> bool {
        // The guest cannot have set these (they are forbidden); remove any
        // all the same, so only the host's value reaches the wire.
        for h in &CREDENTIAL_HEADERS {
            request.headers_mut().remove(h);
        }
        if let Some(c) = self.credentials.iter().find(|c| c.matches(uri))
            && let Some(value) = c.scheme.value(&c.secret)
        {
            request.headers_mut().insert(c.scheme.header(), value);
            return true;
        }
        false
    }
}

/// Send `request` and read the whole response body, capped at `max`
/// bytes. The body is read here, under the caller's total deadline, so
/// every failure reaches the guest as a `wasi:http` error code (errors
/// inside a streaming body would not).
async fn exchange(
    request: http::Request<WasiBody>,
    options: RequestOptions,
    max: u64,
) -> Result<http::Response<Bytes>, HttpError> {
    let (res, io) = wasmtime_wasi_http::default_send_request(request, Some(options)).await?;
    let (parts, body) = res.into_parts();
    let declared = parts
        .headers
        .get(http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > max) {
        return Err(HttpError::HttpResponseBodySize(Some(max)));
    }
    let bytes = drive(read_capped(body.boxed_unsync(), max), io).await?;
    Ok(http::Response::from_parts(parts, bytes))
}

/// A response read in full, as the guest receives it: its body, and a
/// connection future that is already done.
fn guest_response(
    res: http::Response<Bytes>,
) -> (
    http::Response<WasiBody>,
    Box<dyn Future<Output = wasmtime_wasi_http::Result<()>> + Send>,
) {
    let res = res.map(|bytes| {
        Full::new(bytes)
            .map_err(|never| -> HttpError { match never {} })
            .boxed_unsync()
    });
    let done: Box<dyn Future<Output = wasmtime_wasi_http::Result<()>> + Send> =
        Box::new(async { Ok(()) });
    (res, done)
}

/// The body's bytes, failing past `max`.
async fn read_capped(mut body: WasiBody, max: u64) -> Result<Bytes, HttpError> {
    let mut out = Vec::new();
    while let Some(frame) = body.frame().await {
        if let Ok(data) = frame?.into_data() {
            if (out.len() + data.len()) as u64 > max {
                return Err(HttpError::HttpResponseBodySize(Some(max)));
            }
            out.extend_from_slice(&data);
        }
    }
    Ok(Bytes::from(out))
}

/// Run `work` while driving the connection future `io`, which moves the
/// bytes `work` reads.
async fn drive<T>(
    work: impl Future<Output = Result<T, HttpError>>,
    io: impl Future<Output = Result<(), HttpError>>,
) -> Result<T, HttpError> {
    let mut work = pin!(work);
    let mut io = pin!(io);
    let mut io_done = false;
    poll_fn(|cx| {
        if let Poll::Ready(r) = work.as_mut().poll(cx) {
            return Poll::Ready(r);
        }
        if !io_done && let Poll::Ready(r) = io.as_mut().poll(cx) {
            io_done = true;
            if let Err(e) = r {
                return Poll::Ready(Err(e));
            }
            // The connection is done, so the body has ended: read the rest.
            return work.as_mut().poll(cx);
        }
        Poll::Pending
    })
    .await
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn deny_by_default_and_match_hosts() {
        assert!(!HttpPolicy::default().allows("example.com", None));
        let p = HttpPolicy::allowing(["api.example.com", "127.0.0.1:8080"]);
        assert!(p.allows("API.example.com", Some(443)));
        assert!(p.allows("127.0.0.1", Some(8080)));
        assert!(!p.allows("127.0.0.1", Some(9090)));
        assert!(!p.allows("127.0.0.1", None));
        assert!(!p.allows("evil.example.com", None));
        assert!(!p.allows("api.example.com.evil.net", None));
    }

    #[test]
    fn credential_headers_are_forbidden_to_guests() {
        for h in [
            "authorization",
            "x-goog-api-key",
            "api-key",
            "x-api-key",
            "host",
        ] {
            assert!(is_forbidden_header(&HeaderName::from_static(h)), "{h}");
        }
        assert!(!is_forbidden_header(&http::header::CONTENT_TYPE));
        let mut p = HttpPolicy::default();
        assert!((p.forbidden_header_filter())(&http::header::AUTHORIZATION));
        assert!(WasiHttpHooks::is_forbidden_header(
            &mut p,
            &HeaderName::from_static("x-goog-api-key")
        ));
    }

    #[test]
    fn credentials_bind_to_one_endpoint() {
        let ep: http::Uri = "https://api.example.com/v1".parse().unwrap();
        let c = Credential::for_endpoint(&ep, AuthScheme::Bearer, "sk-1").unwrap();
        assert!(c.matches(&"https://api.example.com:443/v1/chat".parse().unwrap()));
        assert!(!c.matches(&"http://api.example.com/v1".parse().unwrap()));
        assert!(!c.matches(&"https://api.example.com:8443/v1".parse().unwrap()));
        assert!(!c.matches(&"https://other.example.com/v1".parse().unwrap()));
        assert!(!format!("{c:?}").contains("sk-1"));
        assert_eq!(c.endpoint(), "https://api.example.com:443");
        assert!(Credential::for_endpoint(&ep, AuthScheme::Bearer, "a\nb").is_err());
        assert_eq!(
            AuthScheme::Bearer.value("k").unwrap().to_str().unwrap(),
            "Bearer k"
        );
        assert_eq!(AuthScheme::GoogApiKey.header().as_str(), "x-goog-api-key");
    }

    #[test]
    fn guest_options_only_shorten_the_limits() {
        let p = HttpPolicy::default()
            .with_connect_timeout(Duration::from_secs(2))
            .with_total_timeout(Duration::from_secs(5));
        let o = p.options(None);
        assert_eq!(o.connect_timeout, Some(Duration::from_secs(2)));
        assert_eq!(o.first_byte_timeout, Some(Duration::from_secs(5)));
        let o = p.options(Some(RequestOptions {
            connect_timeout: Some(Duration::from_secs(60)),
            first_byte_timeout: Some(Duration::from_secs(1)),
            between_bytes_timeout: None,
        }));
        assert_eq!(o.connect_timeout, Some(Duration::from_secs(2)));
        assert_eq!(o.first_byte_timeout, Some(Duration::from_secs(1)));
        assert_eq!(o.between_bytes_timeout, Some(Duration::from_secs(5)));
    }

    #[test]
    fn denials_are_logged_with_the_host() {
        let mut p = HttpPolicy::allowing(["127.0.0.1"]);
        let req = http::Request::builder()
            .uri("http://api.elsewhere.net/v1/x")
            .body(
                http_body_util::Empty::<Bytes>::new()
                    .map_err(|never| -> HttpError { match never {} })
                    .boxed_unsync(),
            )
            .unwrap();
        let fut = p.send_request(req, None, Box::new(async { Ok(()) }));
        drop(fut);
        let events = p.log.take();
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].outcome, HttpOutcome::Denied);
        assert!(
            events[0]
                .to_string()
                .contains("host api.elsewhere.net is not on this plugin's allow-list")
        );
    }
}
