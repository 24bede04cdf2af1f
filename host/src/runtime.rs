//! The wasmtime engine, the epoch ticker that enforces call deadlines, and
//! the on-disk cache of compiled components.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use wasmtime::component::Component;
use wasmtime::{Config, Engine};

/// How often the epoch advances; call deadlines are counted in ticks.
pub const EPOCH_TICK: Duration = Duration::from_millis(10);

/// One engine per process, with its epoch ticker and compile cache.
#[derive(Debug)]
pub struct Runtime {
    engine: Engine,
    cache: Option<CompileCache>,
    ticker: Option<Ticker>,
}

impl Runtime {
    /// Build the engine. `cache_dir` of `None` disables the compile cache.
    ///
    /// # Errors
    /// When the engine cannot be configured.
    pub fn new(cache_dir: Option<PathBuf>) -> Result<Runtime> {
        let mut config = Config::new();
        config.wasm_component_model(true);
        config.epoch_interruption(true);
        config.cranelift_opt_level(wasmtime::OptLevel::Speed);
        let engine = Engine::new(&config)
            .map_err(anyhow::Error::from)
            .context("configuring the wasmtime engine")?;
        let ticker = Ticker::start(engine.clone()).context("starting the epoch thread")?;
        let cache = cache_dir.map(|dir| CompileCache::new(dir, &engine));
        Ok(Runtime {
            engine,
            cache,
            ticker: Some(ticker),
        })
    }

    /// The engine.
    #[must_use]
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// Compile `bytes`, or load the compiled form from the cache. Returns
    /// the component and whether it came from the cache.
    ///
    /// # Errors
    /// When the bytes are not a valid component.
    pub fn compile(&self, bytes: &[u8]) -> Result<(Component, bool)> {
        match &self.cache {
            Some(cache) => cache.get_or_compile(&self.engine, bytes),
            None => Ok((Component::new(&self.engine, bytes)?, false)),
        }
    }

    /// Epoch ticks for a deadline `d` from now (at least one).
    #[must_use]
    pub fn ticks(d: Duration) -> u64 {
        (d.as_millis() / EPOCH_TICK.as_millis()).max(1) as u64 + 1
    }
}

impl Drop for Runtime {
    fn drop(&mut self) {
        if let Some(t) = self.ticker.take() {
            t.stop();
        }
    }
}

/// Advances the engine's epoch every [`EPOCH_TICK`] until stopped.
#[derive(Debug)]
struct Ticker {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<()>,
}

impl Ticker {
    fn start(engine: Engine) -> std::io::Result<Ticker> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("momastage-epoch".into())
            .spawn(move || {
                while !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(EPOCH_TICK);
                    engine.increment_epoch();
                }
            })?;
        Ok(Ticker { stop, handle })
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.handle.join();
    }
}

/// Compiled components on disk, keyed by the SHA-256 of the component
/// bytes and the engine's compatibility hash (wasmtime version, target and
/// every setting that affects code), so a change to either recompiles.
#[derive(Debug, Clone)]
pub struct CompileCache {
    dir: PathBuf,
    engine_key: String,
}

impl CompileCache {
    /// A cache in `dir` for `engine`.
    #[must_use]
    pub fn new(dir: PathBuf, engine: &Engine) -> CompileCache {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        engine.precompile_compatibility_hash().hash(&mut h);
        CompileCache {
            dir,
            engine_key: format!("{:016x}", h.finish()),
        }
    }

    /// The default location: `$MOMASTAGE_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/momastage/components`, else
    /// `$HOME/.cache/momastage/components`, else `.momastage/cache`.
    #[must_use]
    pub fn default_dir() -> PathBuf {
        if let Some(d) = std::env::var_os("MOMASTAGE_CACHE_DIR") {
            return PathBuf::from(d);
        }
        if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
            return Path::new(&d).join("momastage").join("components");
        }
        if let Some(d) = std::env::var_os("HOME") {
            return Path::new(&d)
                .join(".cache")
                .join("momastage")
                .join("components");
        }
        PathBuf::from(".momastage").join("cache")
    }

    fn path_for(&self, bytes: &[u8]) -> PathBuf {
        let digest = Sha256::digest(bytes);
        self.dir.join(format!(
            "{}-{}.cwasm",
            hex::encode(&digest[..16]),
            self.engine_key
        ))
    }

    fn get_or_compile(&self, engine: &Engine, bytes: &[u8]) -> Result<(Component, bool)> {
        let path = self.path_for(bytes);
        if let Ok(cached) = std::fs::read(&path) {
            // Read into memory rather than mapping the file, so that a cache
            // entry replaced or truncated while the host runs cannot pull
            // code out from under a live component.
            // SAFETY: the bytes were written by `store` below from
            // `Component::serialize` of this engine configuration (the name
            // carries the engine's compatibility hash) into a cache directory
            // only this user writes; wasmtime checks the header and version.
            #[allow(unsafe_code, reason = "loading our own precompiled artifact")]
            let loaded = unsafe { Component::deserialize(engine, &cached) };
            if let Ok(c) = loaded {
                return Ok((c, true));
            }
            // A stale or damaged entry: fall through and replace it.
            let _ = std::fs::remove_file(&path);
        }
        let component = Component::new(engine, bytes)?;
        // The cache is an optimisation: failing to write it is not an error.
        let _ = self.store(&path, &component);
        Ok((component, false))
    }

    fn store(&self, path: &Path, component: &Component) -> Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        let bytes = component.serialize()?;
        static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let seq = SEQ.fetch_add(1, Ordering::Relaxed);
        let tmp = path.with_extension(format!("tmp{}-{seq}", std::process::id()));
        std::fs::write(&tmp, bytes)?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    }
}
