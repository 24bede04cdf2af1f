//! What can keep the server from starting or serving.

/// Why the server did not start or stopped serving.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(
        "binding to {addr} reaches beyond this machine: set a bearer token (MOMASTAGE_SERVE_TOKEN or `[serve] token` in the configuration)"
    )]
    TokenRequired { addr: std::net::SocketAddr },
    #[error("the bearer token is empty")]
    EmptyToken,
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: std::net::SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot start the server's runtime: {0}")]
    Runtime(std::io::Error),
    #[error("the catalogue session did not open: {0}")]
    Catalogue(String),
    #[error("serving stopped: {0}")]
    Serve(std::io::Error),
}

/// The crate's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;
