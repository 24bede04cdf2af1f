//! Binding, the token rule, and running the server on a runtime of its own.

use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;

use crate::SessionRequest;
use crate::SessionSource;
use crate::api::eval::EvalSource;
use crate::api::runs::Runs;
use crate::api::{App, router};
use crate::auth::Token;
use crate::catalog::Catalog;
use crate::error::{Error, Result};

/// The port `serve` listens on by default.
pub const DEFAULT_PORT: u16 = 8765;
/// The largest request body taken by default, in bytes.
pub const DEFAULT_BODY_LIMIT: usize = 64 * 1024;

/// How the server listens.
#[derive(Clone, PartialEq, Eq)]
pub struct ServeConfig {
    /// Default 127.0.0.1:[`DEFAULT_PORT`]; any address beyond loopback
    /// needs `token`.
    pub bind: SocketAddr,
    /// The bearer token every request must carry; checked whenever set.
    pub token: Option<String>,
    pub body_limit: usize,
}

impl std::fmt::Debug for ServeConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServeConfig")
            .field("bind", &self.bind)
            .field("token", &self.token.as_ref().map(|_| ".."))
            .field("body_limit", &self.body_limit)
            .finish()
    }
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            bind: SocketAddr::from((Ipv4Addr::LOCALHOST, DEFAULT_PORT)),
            token: None,
            body_limit: DEFAULT_BODY_LIMIT,
        }
    }
}

/// A server bound to its address, not yet serving.
#[derive(Debug)]
pub struct Server {
    listener: std::net::TcpListener,
    app: App,
    token: Option<Token>,
    body_limit: usize,
}

impl Server {
    /// Check the token rule, read the catalogue through `source` (a
    /// session without a robot, with the `offline` adapter) and bind.
    ///
    /// # Errors
    /// An address beyond loopback without a token, an empty token, a
    /// catalogue session that does not open, or an address that cannot be
    /// bound.
    pub fn bind(config: ServeConfig, source: impl SessionSource) -> Result<Server> {
        let token = match config.token {
            Some(t) if t.is_empty() => return Err(Error::EmptyToken),
            Some(t) => Some(Token(t.into())),
            None if !config.bind.ip().is_loopback() => {
                return Err(Error::TokenRequired { addr: config.bind });
            }
            None => None,
        };
        let session = source
            .open(&SessionRequest {
                adapter: "offline".to_owned(),
                robot: None,
            })
            .map_err(|e| Error::Catalogue(e.to_string()))?;
        let catalog =
            Catalog::of(&session, source.configured_adapters()).map_err(Error::Catalogue)?;
        drop(session);
        let listener = std::net::TcpListener::bind(config.bind).map_err(|source| Error::Bind {
            addr: config.bind,
            source,
        })?;
        Ok(Server {
            listener,
            app: App {
                catalog,
                source: Arc::new(source),
                runs: Runs::default(),
                eval: None,
            },
            token,
            body_limit: config.body_limit,
        })
    }

    /// Serve the evaluation report of `source` at `/eval`.
    #[must_use]
    pub fn eval(mut self, source: impl EvalSource) -> Server {
        self.app.eval = Some(Arc::new(source));
        self
    }

    /// The address bound (the port chosen, for port 0).
    #[must_use]
    pub fn local_addr(&self) -> SocketAddr {
        self.listener
            .local_addr()
            .unwrap_or_else(|_| SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0)))
    }

    /// Serve until the process ends.
    ///
    /// # Errors
    /// The runtime does not start or the listener fails.
    pub fn run(self) -> Result<()> {
        let rt = runtime()?;
        rt.block_on(self.serve(std::future::pending()))
    }

    /// Serve on a thread of its own until the handle is dropped or
    /// [`ServerHandle::shutdown`].
    ///
    /// # Errors
    /// The runtime or the thread does not start.
    pub fn spawn(self) -> Result<ServerHandle> {
        let addr = self.local_addr();
        let rt = runtime()?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("momastage-serve".to_owned())
            .spawn(move || {
                let stopped = async {
                    let _ = rx.await;
                };
                if let Err(e) = rt.block_on(self.serve(stopped)) {
                    tracing::error!(error = %e, "the server stopped");
                }
            })
            .map_err(Error::Runtime)?;
        Ok(ServerHandle {
            addr,
            stop: Some(tx),
            thread: Some(thread),
        })
    }

    async fn serve(
        self,
        until: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<()> {
        self.listener.set_nonblocking(true).map_err(Error::Serve)?;
        let listener = tokio::net::TcpListener::from_std(self.listener).map_err(Error::Serve)?;
        let app = router(Arc::new(self.app), self.token, self.body_limit);
        axum::serve(listener, app)
            .with_graceful_shutdown(until)
            .await
            .map_err(Error::Serve)
    }
}

fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("momastage-serve-io")
        .enable_all()
        .build()
        .map_err(Error::Runtime)
}

/// A server serving on its own thread; dropping it shuts the server down
/// (runs under way go on to their end on their own threads).
#[derive(Debug)]
pub struct ServerHandle {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ServerHandle {
    #[must_use]
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop accepting, finish the requests under way, and return.
    pub fn shutdown(mut self) {
        self.stop_now();
    }

    fn stop_now(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop_now();
    }
}
