//! The wasmtime engine, the epoch ticker that enforces call deadlines, the
//! instance allocator, and the on-disk cache of compiled components.
//!
//! # Instance allocation
//!
//! By default the engine instantiates from a pool
//! ([`wasmtime::InstanceAllocationStrategy::Pooling`]) reserved once at
//! start: [`PoolSize`] concurrent component instances, each linear memory
//! slot capped at the store memory limit, tables and instance records
//! sized for the bundled plugins (the Python component included).
//! Instantiating from warm pool slots costs a few microseconds; a dropped
//! store gives its slots back. When the pool cannot be reserved (a
//! restricted address space, say) the host warns once and instantiates on
//! demand.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context, Result};
use sha2::{Digest, Sha256};
use wasmtime::component::Component;
use wasmtime::{Config, Engine, InstanceAllocationStrategy, PoolingAllocationConfig};

use crate::sandbox::Limits;

/// Bytes of each memory slot kept resident between instances.
const KEEP_RESIDENT: usize = 1 << 20;

/// How often the epoch advances; call deadlines are counted in ticks.
pub const EPOCH_TICK: Duration = Duration::from_millis(10);

/// The size of the instance pool.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PoolSize {
    /// Component instances alive at once (every live skill and adapter
    /// instance, and the one `describe` of the loader).
    pub components: u32,
    /// Core instances alive at once, over all components.
    pub core_instances: u32,
    /// Linear memories alive at once.
    pub memories: u32,
    /// Tables alive at once.
    pub tables: u32,
}

impl Default for PoolSize {
    fn default() -> Self {
        PoolSize {
            components: 64,
            core_instances: 1024,
            memories: 128,
            tables: 512,
        }
    }
}

/// How to build the runtime.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeOptions {
    /// The compile cache's folder; `None` compiles every time.
    pub cache_dir: Option<PathBuf>,
    /// The limits of every store and call.
    pub limits: Limits,
    /// Instantiate from a pool of this size; `None` on demand.
    pub pool: Option<PoolSize>,
}

impl Default for RuntimeOptions {
    fn default() -> Self {
        RuntimeOptions {
            cache_dir: None,
            limits: Limits::default(),
            pool: Some(PoolSize::default()),
        }
    }
}

/// One engine per process, with its epoch ticker and compile cache.
#[derive(Debug)]
pub struct Runtime {
    engine: Engine,
    cache: Option<CompileCache>,
    ticker: Option<Ticker>,
    limits: Limits,
    pooling: bool,
}

fn engine_config(limits: &Limits, pool: Option<PoolSize>) -> Config {
    let mut config = Config::new();
    config.wasm_component_model(true);
    config.epoch_interruption(true);
    config.consume_fuel(limits.fuel.is_some());
    config.cranelift_opt_level(wasmtime::OptLevel::Speed);
    if let Some(size) = pool {
        let mut p = PoolingAllocationConfig::new();
        p.total_component_instances(size.components)
            .total_core_instances(size.core_instances)
            .total_memories(size.memories)
            .total_tables(size.tables)
            // No async calls, so no fiber stacks.
            .total_stacks(0)
            .max_memory_size(limits.memory)
            .table_elements(limits.table_elements)
            .max_tables_per_module(4)
            .max_memories_per_module(1)
            .max_core_instances_per_component(64)
            .max_memories_per_component(limits.memories.try_into().unwrap_or(u32::MAX))
            .max_tables_per_component(limits.tables.try_into().unwrap_or(u32::MAX))
            // The Python component's instance records are the largest.
            .max_component_instance_size(4 << 20)
            .max_core_instance_size(4 << 20)
            // Reset the pages a guest dirtied in place (found with Linux's
            // PAGEMAP_SCAN where the kernel has it) rather than hand them
            // back to the kernel: the next instance in the slot does not
            // fault them in again.
            .linear_memory_keep_resident(KEEP_RESIDENT)
            .table_keep_resident(KEEP_RESIDENT / 8)
            .pagemap_scan(wasmtime::Enabled::Auto);
        config.allocation_strategy(InstanceAllocationStrategy::Pooling(p));
    }
    config
}

impl Runtime {
    /// Build the engine with the default limits and pool. `cache_dir` of
    /// `None` disables the compile cache.
    ///
    /// # Errors
    /// When the engine cannot be configured.
    pub fn new(cache_dir: Option<PathBuf>) -> Result<Runtime> {
        Runtime::with_options(RuntimeOptions {
            cache_dir,
            ..RuntimeOptions::default()
        })
    }

    /// Build the engine as `options` say. A pool that cannot be reserved
    /// falls back to on-demand instantiation with a warning on stderr.
    ///
    /// # Errors
    /// When the engine cannot be configured even on demand.
    pub fn with_options(options: RuntimeOptions) -> Result<Runtime> {
        let limits = options.limits;
        let (engine, pooling) = match options.pool {
            Some(size) => match Engine::new(&engine_config(&limits, Some(size))) {
                Ok(e) => (e, true),
                Err(e) => {
                    eprintln!(
                        "warning: cannot reserve the instance pool ({}); instantiating on demand",
                        crate::sandbox::one_line(&format!("{e:#}"))
                    );
                    (on_demand(&limits)?, false)
                }
            },
            None => (on_demand(&limits)?, false),
        };
        let ticker = Ticker::start(engine.clone()).context("starting the epoch thread")?;
        let cache = options.cache_dir.map(|dir| CompileCache::new(dir, &engine));
        Ok(Runtime {
            engine,
            cache,
            ticker: Some(ticker),
            limits,
            pooling,
        })
    }

    /// The engine.
    #[must_use]
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The limits of every store and call.
    #[must_use]
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Whether instances come from the pool (else on demand).
    #[must_use]
    pub fn pooling(&self) -> bool {
        self.pooling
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

fn on_demand(limits: &Limits) -> Result<Engine> {
    Engine::new(&engine_config(limits, None))
        .map_err(anyhow::Error::from)
        .context("configuring the wasmtime engine")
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
/// bytes and a SHA-256 of the engine's compatibility hash (wasmtime
/// version, target, and every setting that affects compiled code: fuel,
/// epoch interruption, optimisation level, memory reservation, …), so a
/// change to either compiles afresh. The instance allocator does not
/// affect code and shares entries.
#[derive(Debug, Clone)]
pub struct CompileCache {
    dir: PathBuf,
    engine_key: String,
}

/// A [`Hasher`] feeding SHA-256, so that keys are stable across builds of
/// the host (unlike `DefaultHasher`).
struct ShaHasher(Sha256);

impl Hasher for ShaHasher {
    fn finish(&self) -> u64 {
        let d = self.0.clone().finalize();
        u64::from_le_bytes(d[..8].try_into().unwrap_or_default())
    }

    fn write(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }
}

impl CompileCache {
    /// A cache in `dir` for `engine`.
    #[must_use]
    pub fn new(dir: PathBuf, engine: &Engine) -> CompileCache {
        CompileCache {
            dir,
            engine_key: engine_key(engine),
        }
    }

    /// The file a component with `bytes` is cached in.
    #[must_use]
    pub fn path_for(&self, bytes: &[u8]) -> PathBuf {
        let digest = Sha256::digest(bytes);
        self.dir.join(format!(
            "{}-{}.cwasm",
            hex::encode(&digest[..16]),
            self.engine_key
        ))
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

/// The engine's part of cache keys.
fn engine_key(engine: &Engine) -> String {
    let mut h = ShaHasher(Sha256::new());
    engine.precompile_compatibility_hash().hash(&mut h);
    hex::encode(&h.0.finalize()[..8])
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn runtime(fuel: Option<u64>, pool: Option<PoolSize>, cache: &Path) -> Runtime {
        Runtime::with_options(RuntimeOptions {
            cache_dir: Some(cache.to_owned()),
            limits: Limits {
                fuel,
                ..Limits::default()
            },
            pool,
        })
        .unwrap()
    }

    #[test]
    fn cache_keys_follow_the_settings_that_change_code() {
        let dir = tempfile::tempdir().unwrap();
        let plain = runtime(None, None, dir.path());
        let again = runtime(None, Some(PoolSize::default()), dir.path());
        let fuel = runtime(Some(1_000), None, dir.path());
        let key = |r: &Runtime| engine_key(r.engine());
        // The allocator does not change code: one entry serves both.
        assert_eq!(key(&plain), key(&again));
        // Fuel does.
        assert_ne!(key(&plain), key(&fuel));
        // Stable across engines built alike.
        assert_eq!(key(&fuel), key(&runtime(Some(5), None, dir.path())));
        assert_eq!(key(&plain).len(), 16);
    }

    #[test]
    fn a_component_cached_for_one_engine_is_compiled_afresh_for_another() {
        let dir = tempfile::tempdir().unwrap();
        // The smallest component there is.
        let bytes = b"\0asm\x0d\0\x01\0";
        let plain = runtime(None, None, dir.path());
        assert!(!plain.compile(bytes).unwrap().1);
        assert!(
            plain.compile(bytes).unwrap().1,
            "second time from the cache"
        );
        let fuel = runtime(Some(1_000), None, dir.path());
        assert!(
            !fuel.compile(bytes).unwrap().1,
            "other settings, other entry"
        );
        assert!(fuel.compile(bytes).unwrap().1);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }

    #[test]
    fn the_pool_is_used_and_an_impossible_one_falls_back() {
        let dir = tempfile::tempdir().unwrap();
        assert!(runtime(None, Some(PoolSize::default()), dir.path()).pooling());
        assert!(!runtime(None, None, dir.path()).pooling());
        // Far more address space than a 64-bit process has.
        let huge = PoolSize {
            memories: u32::MAX,
            ..PoolSize::default()
        };
        let r = runtime(None, Some(huge), dir.path());
        assert!(!r.pooling());
        assert!(!r.compile(b"\0asm\x0d\0\x01\0").unwrap().1);
    }
}
