//! A small blocking HTTP client over `wasi:http/outgoing-handler`, for
//! adapters.
//!
//! The host decides what actually leaves the sandbox: only hosts on the
//! plugin's allow-list are reachable, its timeouts and response size cap
//! apply on top of the ones set here, and it adds the credentials for the
//! configured endpoint itself. A component can neither set nor read the
//! `authorization`, `x-goog-api-key`, `api-key` and `x-api-key` headers.
//!
//! Every failure is already an [`AdapterError`], so `?` works inside
//! [`VlmAdapter::plan`](crate::VlmAdapter::plan):
//!
//! ```ignore
//! use momastage_sdk::http::Request;
//!
//! let reply = Request::post("http://127.0.0.1:8080/v1/chat/completions")
//!     .header("content-type", "application/json")
//!     .body(br#"{"model":"m","messages":[]}"#.to_vec())
//!     .timeout_ms(30_000)
//!     .send()?
//!     .error_for_status()?;
//! let text = reply.text();
//! ```

use std::time::Duration;

use crate::bindings::adapter::exports::momastage::platform::adapter::{AdapterError, HttpFailure};
use crate::bindings::adapter::wasi::http::outgoing_handler;
use crate::bindings::adapter::wasi::http::types::{
    ErrorCode, Fields, HeaderError, IncomingBody, Method as WasiMethod, OutgoingBody,
    OutgoingRequest, RequestOptions, Scheme,
};
use crate::bindings::adapter::wasi::io::streams::StreamError;

/// The default cap on a response body, bytes.
pub const DEFAULT_MAX_RESPONSE_BYTES: usize = 8 << 20;
/// How much of an error response's body an [`AdapterError`] keeps, bytes.
pub const ERROR_BODY_PREFIX: usize = 512;

/// An HTTP method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    Get,
    Post,
}

/// An outgoing request. Build it with [`Request::get`] or [`Request::post`].
#[derive(Debug, Clone)]
pub struct Request {
    method: Method,
    url: String,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
    timeout: Option<Duration>,
    max_response_bytes: usize,
}

/// A response with its whole body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Response {
    pub status: u16,
    /// Header names in lower case, in the order received.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

/// The parts of a URL the client needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Url {
    pub https: bool,
    /// `host` or `host:port`, as written.
    pub authority: String,
    /// The path with the query, starting with `/`.
    pub path_with_query: String,
}

impl Url {
    /// Split an `http://` or `https://` URL.
    ///
    /// # Errors
    /// `not-configured` naming the URL and what is wrong with it.
    pub fn parse(url: &str) -> Result<Url, AdapterError> {
        let bad = |why: &str| AdapterError::NotConfigured(format!("invalid URL {url:?}: {why}"));
        let (https, rest) = if let Some(r) = url.strip_prefix("https://") {
            (true, r)
        } else if let Some(r) = url.strip_prefix("http://") {
            (false, r)
        } else {
            return Err(bad("it must start with http:// or https://"));
        };
        let (authority, path) = match rest.find(['/', '?']) {
            Some(i) => (&rest[..i], &rest[i..]),
            None => (rest, "/"),
        };
        if authority.is_empty() || authority.contains(['@', ' ']) {
            return Err(bad("no valid host"));
        }
        let path_with_query = if path.starts_with('?') {
            format!("/{path}")
        } else {
            path.to_owned()
        };
        Ok(Url {
            https,
            authority: authority.to_owned(),
            path_with_query,
        })
    }
}

impl Request {
    fn new(method: Method, url: impl Into<String>) -> Request {
        Request {
            method,
            url: url.into(),
            headers: Vec::new(),
            body: Vec::new(),
            timeout: None,
            max_response_bytes: DEFAULT_MAX_RESPONSE_BYTES,
        }
    }

    /// A `GET` request.
    #[must_use]
    pub fn get(url: impl Into<String>) -> Request {
        Request::new(Method::Get, url)
    }

    /// A `POST` request.
    #[must_use]
    pub fn post(url: impl Into<String>) -> Request {
        Request::new(Method::Post, url)
    }

    /// Adds a header.
    #[must_use]
    pub fn header(mut self, name: impl Into<String>, value: impl Into<String>) -> Request {
        self.headers.push((name.into(), value.into()));
        self
    }

    /// Sets the body.
    #[must_use]
    pub fn body(mut self, body: Vec<u8>) -> Request {
        self.body = body;
        self
    }

    /// Sets a JSON body and its `content-type`.
    #[must_use]
    pub fn json(self, value: &serde_json::Value) -> Request {
        self.header("content-type", "application/json")
            .body(value.to_string().into_bytes())
    }

    /// Gives up waiting for the connection, the first byte and between
    /// bytes after `ms` milliseconds each. The host's own limits still
    /// apply.
    #[must_use]
    pub fn timeout_ms(mut self, ms: u64) -> Request {
        self.timeout = Some(Duration::from_millis(ms));
        self
    }

    /// Caps the response body (default [`DEFAULT_MAX_RESPONSE_BYTES`]).
    #[must_use]
    pub fn max_response_bytes(mut self, n: usize) -> Request {
        self.max_response_bytes = n;
        self
    }

    /// The headers set so far, for logging what was sent.
    #[must_use]
    pub fn headers(&self) -> &[(String, String)] {
        &self.headers
    }

    /// The URL.
    #[must_use]
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Send the request and read the whole response.
    ///
    /// A response with an error status is still `Ok`; see
    /// [`Response::error_for_status`].
    ///
    /// # Errors
    /// `not-configured` for an invalid URL; `network` for a forbidden
    /// header, a host that is not on the allow-list (naming it), a refused
    /// or broken connection and a body over the size cap; `timeout` when a
    /// timeout ran out.
    pub fn send(&self) -> Result<Response, AdapterError> {
        let url = Url::parse(&self.url)?;
        let headers = Fields::new();
        // A known length, so servers need not accept chunked requests.
        if !self.body.is_empty() || self.method == Method::Post {
            headers
                .append("content-length", self.body.len().to_string().as_bytes())
                .map_err(|e| header_error("content-length", e))?;
        }
        for (name, value) in &self.headers {
            if name.eq_ignore_ascii_case("content-length") {
                continue;
            }
            headers
                .append(&name.to_ascii_lowercase(), value.as_bytes())
                .map_err(|e| header_error(name, e))?;
        }
        let request = OutgoingRequest::new(headers);
        let method = match self.method {
            Method::Get => WasiMethod::Get,
            Method::Post => WasiMethod::Post,
        };
        let invalid =
            |what: &str| AdapterError::NotConfigured(format!("invalid {what} in {}", self.url));
        request
            .set_method(&method)
            .map_err(|()| invalid("method"))?;
        request
            .set_scheme(Some(if url.https {
                &Scheme::Https
            } else {
                &Scheme::Http
            }))
            .map_err(|()| invalid("scheme"))?;
        request
            .set_authority(Some(url.authority.as_str()))
            .map_err(|()| invalid("host"))?;
        request
            .set_path_with_query(Some(url.path_with_query.as_str()))
            .map_err(|()| invalid("path"))?;
        let out_body = request
            .body()
            .map_err(|()| AdapterError::Network("cannot open the request body".into()))?;

        let options = self.timeout.map(|t| {
            let ns = u64::try_from(t.as_nanos()).unwrap_or(u64::MAX);
            let o = RequestOptions::new();
            // The host may refuse an option it does not support; its own
            // limits apply either way.
            let _ = o.set_connect_timeout(Some(ns));
            let _ = o.set_first_byte_timeout(Some(ns));
            let _ = o.set_between_bytes_timeout(Some(ns));
            o
        });
        let max = self.max_response_bytes;
        let pending = outgoing_handler::handle(request, options)
            .map_err(|code| map_error_code(&code, &url.authority, max))?;
        let written = write_body(out_body, &self.body);

        pending.subscribe().block();
        let outcome = pending.get();
        if let Err(code) = written {
            // A request the host refused or could not send also breaks the
            // body stream; the response future says why.
            return Err(match outcome {
                Some(Ok(Err(why))) => map_error_code(&why, &url.authority, max),
                _ => map_error_code(&code, &url.authority, max),
            });
        }
        let response = match outcome {
            Some(Ok(Ok(r))) => r,
            Some(Ok(Err(code))) => {
                return Err(map_error_code(
                    &code,
                    &url.authority,
                    self.max_response_bytes,
                ));
            }
            Some(Err(())) | None => {
                return Err(AdapterError::Network(format!(
                    "no response from {}",
                    url.authority
                )));
            }
        };
        let status = response.status();
        let headers = response
            .headers()
            .entries()
            .into_iter()
            .map(|(k, v)| {
                (
                    k.to_ascii_lowercase(),
                    String::from_utf8_lossy(&v).into_owned(),
                )
            })
            .collect();
        let body = response
            .consume()
            .map_err(|()| AdapterError::Network("cannot read the response body".into()))?;
        let body = read_body(body, self.max_response_bytes, &url.authority)?;
        Ok(Response {
            status,
            headers,
            body,
        })
    }
}

fn header_error(name: &str, e: HeaderError) -> AdapterError {
    match e {
        HeaderError::Forbidden | HeaderError::Immutable => AdapterError::Network(format!(
            "header {name} may not be set by a component (the host adds credentials itself)"
        )),
        HeaderError::InvalidSyntax => {
            AdapterError::Network(format!("header {name} has an invalid name or value"))
        }
    }
}

fn write_body(body: OutgoingBody, bytes: &[u8]) -> Result<(), ErrorCode> {
    {
        let stream = body
            .write()
            .map_err(|()| ErrorCode::InternalError(Some("cannot write the request body".into())))?;
        // `blocking-write-and-flush` takes at most 4096 bytes per call.
        for chunk in bytes.chunks(4096) {
            stream
                .blocking_write_and_flush(chunk)
                .map_err(|e| stream_error_code(&e))?;
        }
    }
    OutgoingBody::finish(body, None)
}

fn read_body(body: IncomingBody, max: usize, authority: &str) -> Result<Vec<u8>, AdapterError> {
    let mut out = Vec::new();
    {
        let stream = body
            .stream()
            .map_err(|()| AdapterError::Network("cannot read the response body".into()))?;
        loop {
            match stream.blocking_read(64 * 1024) {
                Ok(chunk) => {
                    if out.len() + chunk.len() > max {
                        return Err(too_large(max));
                    }
                    out.extend_from_slice(&chunk);
                }
                Err(StreamError::Closed) => break,
                Err(e) => return Err(map_error_code(&stream_error_code(&e), authority, max)),
            }
        }
    }
    drop(IncomingBody::finish(body));
    Ok(out)
}

fn stream_error_code(e: &StreamError) -> ErrorCode {
    match e {
        StreamError::Closed => ErrorCode::ConnectionTerminated,
        StreamError::LastOperationFailed(err) => {
            crate::bindings::adapter::wasi::http::types::http_error_code(err)
                .unwrap_or_else(|| ErrorCode::InternalError(Some(err.to_debug_string())))
        }
    }
}

fn too_large(max: usize) -> AdapterError {
    AdapterError::Network(format!(
        "the response body exceeds the limit of {max} bytes"
    ))
}

/// The [`AdapterError`] for a `wasi:http` error code on a request to
/// `authority`.
#[must_use]
pub fn map_error_code(code: &ErrorCode, authority: &str, max: usize) -> AdapterError {
    use ErrorCode as E;
    match code {
        E::HttpRequestDenied => AdapterError::Network(format!(
            "host {authority} is not on this plugin's allow-list"
        )),
        E::ConnectionTimeout
        | E::ConnectionReadTimeout
        | E::ConnectionWriteTimeout
        | E::HttpResponseTimeout
        | E::DnsTimeout => AdapterError::Timeout,
        E::HttpResponseBodySize(limit) => {
            too_large(limit.and_then(|l| usize::try_from(l).ok()).unwrap_or(max))
        }
        E::ConnectionRefused => {
            AdapterError::Network(format!("{authority} refused the connection"))
        }
        E::ConnectionTerminated | E::HttpResponseIncomplete => AdapterError::Network(format!(
            "the connection to {authority} closed before the response was complete"
        )),
        E::DnsError(_) | E::DestinationNotFound => {
            AdapterError::Network(format!("cannot resolve {authority}"))
        }
        E::TlsProtocolError | E::TlsCertificateError | E::TlsAlertReceived(_) => {
            AdapterError::Network(format!("TLS with {authority} failed: {code:?}"))
        }
        E::InternalError(Some(msg)) => {
            AdapterError::Network(format!("request to {authority} failed: {msg}"))
        }
        other => AdapterError::Network(format!("request to {authority} failed: {other:?}")),
    }
}

impl Response {
    /// The first value of header `name` (any case).
    #[must_use]
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    /// The body as text (invalid UTF-8 replaced).
    #[must_use]
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    /// Whether the status is 2xx.
    #[must_use]
    pub fn is_success(&self) -> bool {
        (200..300).contains(&self.status)
    }

    /// `Ok(self)` for a 2xx status, else the matching error.
    ///
    /// # Errors
    /// `rate-limited` for 429 (with `Retry-After` in seconds when given),
    /// `http-status` with the start of the body for any other non-2xx.
    pub fn error_for_status(self) -> Result<Response, AdapterError> {
        if self.is_success() {
            return Ok(self);
        }
        if self.status == 429 {
            let after = self
                .header("retry-after")
                .and_then(|v| v.trim().parse::<u32>().ok());
            return Err(AdapterError::RateLimited(after));
        }
        Err(AdapterError::HttpStatus(HttpFailure {
            status: self.status,
            body: prefix(&self.text(), ERROR_BODY_PREFIX),
        }))
    }
}

/// The first `max` bytes of `s`, cut at a character boundary.
#[must_use]
pub fn prefix(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_owned();
    }
    let mut cut = max;
    while !s.is_char_boundary(cut) {
        cut -= 1;
    }
    s[..cut].to_owned()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    #[test]
    fn urls_split_into_parts() {
        let u = Url::parse("http://127.0.0.1:8080/v1/chat?x=1").unwrap();
        assert_eq!(
            u,
            Url {
                https: false,
                authority: "127.0.0.1:8080".into(),
                path_with_query: "/v1/chat?x=1".into()
            }
        );
        let u = Url::parse("https://api.example.com").unwrap();
        assert_eq!(u.path_with_query, "/");
        assert!(Url::parse("ftp://x").is_err());
        assert!(Url::parse("http:///path").is_err());
    }

    #[test]
    fn statuses_become_errors() {
        let r = |status, headers: Vec<(String, String)>| Response {
            status,
            headers,
            body: b"oops".to_vec(),
        };
        assert_eq!(
            r(429, vec![("retry-after".into(), "7".into())]).error_for_status(),
            Err(AdapterError::RateLimited(Some(7)))
        );
        assert_eq!(
            r(503, vec![]).error_for_status(),
            Err(AdapterError::HttpStatus(HttpFailure {
                status: 503,
                body: "oops".into()
            }))
        );
        assert!(r(200, vec![]).error_for_status().is_ok());
    }
}
