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

use wasmtime::component::Component;
use wasmtime::{Config, Engine, InstanceAllocationStrategy, PoolingAllocationConfig};

use crate::error::{Error, Result};
use crate::limits::Limits;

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
    /// The compile cache's budget in bytes (see [`CompileCache`]).
    pub cache_budget: u64,
    /// The limits of every store and call.
    pub limits: Limits,
    /// Instantiate from a pool of this size; `None` on demand.
    pub pool: Option<PoolSize>,
    /// Attach a core dump to every trap: what
    /// [`Adapter::linear_memories`](crate::adapter::Adapter::linear_memories)
    /// needs to read a store's linear memories, for audits such as that no
    /// credential ever reaches a component. Off by default.
    pub coredumps: bool,
}

impl Default for RuntimeOptions {
    fn default() -> Self {
        RuntimeOptions {
            cache_dir: None,
            cache_budget: CompileCache::DEFAULT_BUDGET,
            limits: Limits::default(),
            pool: Some(PoolSize::default()),
            coredumps: false,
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

fn engine_config(limits: &Limits, pool: Option<PoolSize>, coredumps: bool) -> Config {
    let mut config = Config::new();
    config.wasm_component_model(true);
    config.coredump_on_trap(coredumps);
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
            Some(size) => match Engine::new(&engine_config(&limits, Some(size), options.coredumps))
            {
                Ok(e) => (e, true),
                Err(e) => {
                    tracing::warn!(
                        error = %crate::limits::one_line(&format!("{e:#}")),
                        "cannot reserve the instance pool; instantiating on demand"
                    );
                    (on_demand(&limits, options.coredumps)?, false)
                }
            },
            None => (on_demand(&limits, options.coredumps)?, false),
        };
        let ticker =
            Ticker::start(engine.clone()).map_err(|source| Error::EpochThread { source })?;
        let cache = options
            .cache_dir
            .map(|dir| CompileCache::new(dir, &engine).with_budget(options.cache_budget));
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
    /// [`Error::Compile`] when the bytes are not a valid component.
    pub fn compile(&self, bytes: &[u8]) -> Result<(Component, bool)> {
        self.compile_component(bytes).map_err(Error::Compile)
    }

    /// [`Runtime::compile`] with wasmtime's error, for the loader to name
    /// the file.
    pub(crate) fn compile_component(&self, bytes: &[u8]) -> wasmtime::Result<(Component, bool)> {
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

fn on_demand(limits: &Limits, coredumps: bool) -> Result<Engine> {
    Engine::new(&engine_config(limits, None, coredumps)).map_err(|source| Error::Engine { source })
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

/// Compiled components on disk.
///
/// An entry is keyed by the BLAKE3 digest of the component's bytes and a
/// digest of the engine's compatibility hash (wasmtime version, target,
/// and every setting that affects compiled code: fuel, epoch interruption,
/// optimisation level, memory reservation, …), so a change to either
/// compiles afresh. The instance allocator does not affect code and shares
/// entries.
///
/// A hit is copied, inside the kernel, into a sealed anonymous in-memory
/// file (Linux `memfd`) and mapped from there: the compiled code and the
/// linear-memory images (a Python component's pre-initialised heap) are
/// then used in place, without the parse-and-copy of deserialising from a
/// buffer, which is what makes a warm load of the 18 MB Python component
/// take a few tens of milliseconds rather than a hundred. Mapping the
/// entry itself would be faster still, but another process writing the
/// entry in place (an editor, a `cp` over it, a damaged disk) would then
/// pull code out from under the live component and crash the host with
/// `SIGBUS`; the sealed copy cannot be changed by anyone. Elsewhere the
/// entry is read into memory and deserialised from there. Entries are
/// written to a temporary name and renamed over, never in place.
///
/// The folder is bounded: after each new entry the least recently used
/// entries (by modification time, which a hit refreshes) are removed
/// until the folder is within its budget ([`CompileCache::DEFAULT_BUDGET`]
/// unless [`CompileCache::with_budget`] says otherwise). The entry just
/// written is never removed.
#[derive(Debug, Clone)]
pub struct CompileCache {
    dir: PathBuf,
    engine_key: String,
    budget: u64,
}

/// A [`Hasher`] feeding BLAKE3, so that keys are stable across builds of
/// the host (unlike `DefaultHasher`).
struct Blake3Hasher(blake3::Hasher);

impl Hasher for Blake3Hasher {
    fn finish(&self) -> u64 {
        let d = self.0.finalize();
        u64::from_le_bytes(d.as_bytes()[..8].try_into().unwrap_or_default())
    }

    fn write(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }
}

/// The file extension of cache entries.
const ENTRY_EXT: &str = "cwasm";

impl CompileCache {
    /// The default budget of the cache folder: 2 GiB, room for the bundled
    /// plugins (about 150 MB compiled) many times over.
    pub const DEFAULT_BUDGET: u64 = 2 << 30;

    /// A cache in `dir` for `engine`.
    #[must_use]
    pub fn new(dir: PathBuf, engine: &Engine) -> CompileCache {
        CompileCache {
            dir,
            engine_key: engine_key(engine),
            budget: Self::DEFAULT_BUDGET,
        }
    }

    /// The same cache, keeping at most `bytes` of entries.
    #[must_use]
    pub fn with_budget(mut self, bytes: u64) -> CompileCache {
        self.budget = bytes;
        self
    }

    /// The file a component with `bytes` is cached in.
    #[must_use]
    pub fn path_for(&self, bytes: &[u8]) -> PathBuf {
        let digest = blake3::hash(bytes);
        self.dir.join(format!(
            "{}-{}.{ENTRY_EXT}",
            hex::encode(&digest.as_bytes()[..16]),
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

    fn get_or_compile(&self, engine: &Engine, bytes: &[u8]) -> wasmtime::Result<(Component, bool)> {
        let path = self.path_for(bytes);
        if path.is_file() {
            if let Some(c) = load_entry(engine, &path) {
                touch(&path);
                return Ok((c, true));
            }
            // A stale or damaged entry: fall through and replace it.
            let _ = std::fs::remove_file(&path);
        }
        let component = Component::new(engine, bytes)?;
        // The cache is an optimisation: failing to write it is not an error.
        if self.store(&path, &component).is_ok() {
            let _ = self.prune(&path);
        }
        Ok((component, false))
    }

    fn store(&self, path: &Path, component: &Component) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.dir)?;
        let bytes = component.serialize().map_err(std::io::Error::other)?;
        static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let seq = SEQ.fetch_add(1, Ordering::Relaxed);
        let tmp = path.with_extension(format!("tmp{}-{seq}", std::process::id()));
        std::fs::write(&tmp, bytes)?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    }

    /// Remove the least recently used entries until the folder is within
    /// budget, sparing `keep`. Returns how many were removed.
    fn prune(&self, keep: &Path) -> std::io::Result<usize> {
        let mut entries = Vec::new();
        let mut total = 0u64;
        for e in std::fs::read_dir(&self.dir)? {
            let e = e?;
            let p = e.path();
            if p.extension().and_then(|x| x.to_str()) != Some(ENTRY_EXT) {
                continue;
            }
            let Ok(meta) = e.metadata() else { continue };
            total += meta.len();
            let used = meta.modified().unwrap_or(std::time::SystemTime::UNIX_EPOCH);
            entries.push((used, meta.len(), p));
        }
        if total <= self.budget {
            return Ok(0);
        }
        entries.sort();
        let mut removed = 0;
        for (_, len, p) in entries {
            if total <= self.budget {
                break;
            }
            if p == keep {
                continue;
            }
            // Unlinking leaves any live mapping of the entry intact.
            if std::fs::remove_file(&p).is_ok() {
                total -= len;
                removed += 1;
            }
        }
        Ok(removed)
    }
}

/// The component in cache entry `path`, or `None` when it cannot be loaded
/// (damaged, truncated, for another engine).
fn load_entry(engine: &Engine, path: &Path) -> Option<Component> {
    #[cfg(target_os = "linux")]
    if let Ok(copy) = sealed::copy(path) {
        // SAFETY: the bytes are an entry `CompileCache::store` wrote from
        // `Component::serialize` of this engine configuration (the name
        // carries the engine's compatibility hash) into a folder only this
        // user writes; wasmtime checks the header and version. The mapped
        // file is our sealed private copy, which nothing can change.
        #[allow(unsafe_code, reason = "loading our own precompiled artifact")]
        let loaded = unsafe { Component::deserialize_file(engine, copy.path()) };
        if let Ok(c) = loaded {
            return Some(c);
        }
        // Fall back to reading (no `/proc`, say); a damaged entry fails
        // there too.
    }
    let bytes = std::fs::read(path).ok()?;
    // SAFETY: as above; the bytes are copied into memory wasmtime owns.
    #[allow(unsafe_code, reason = "loading our own precompiled artifact")]
    let loaded = unsafe { Component::deserialize(engine, &bytes) };
    loaded.ok()
}

/// Sealed in-memory copies of cache entries.
#[cfg(target_os = "linux")]
mod sealed {
    use std::fs::File;
    use std::io;
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
    use std::path::{Path, PathBuf};

    /// A copy of a file in an anonymous memory file, sealed against any
    /// change, and the path wasmtime can open it by while this lives.
    #[derive(Debug)]
    pub(super) struct Copy {
        /// Holds the descriptor `path` names open.
        _open: File,
        path: PathBuf,
    }

    impl Copy {
        pub(super) fn path(&self) -> &Path {
            &self.path
        }
    }

    pub(super) fn copy(from: &Path) -> io::Result<Copy> {
        let mut src = File::open(from)?;
        // SAFETY: a static NUL-terminated name and flags; on success the
        // descriptor is new and owned by the `OwnedFd` below alone.
        #[allow(unsafe_code, reason = "memfd_create has no safe wrapper in std")]
        let fd = unsafe {
            libc::memfd_create(
                c"momastage-component".as_ptr(),
                libc::MFD_CLOEXEC | libc::MFD_ALLOW_SEALING,
            )
        };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: `fd` was just returned by memfd_create and is not owned
        // elsewhere.
        #[allow(unsafe_code, reason = "taking ownership of a new descriptor")]
        let mut file = File::from(unsafe { OwnedFd::from_raw_fd(fd) });
        // In the kernel (sendfile), no copy through user space.
        io::copy(&mut src, &mut file)?;
        let seals =
            libc::F_SEAL_SEAL | libc::F_SEAL_SHRINK | libc::F_SEAL_GROW | libc::F_SEAL_WRITE;
        // SAFETY: fcntl on a descriptor we own, with integer arguments.
        #[allow(unsafe_code, reason = "fcntl has no safe wrapper in std")]
        if unsafe { libc::fcntl(file.as_raw_fd(), libc::F_ADD_SEALS, seals) } != 0 {
            return Err(io::Error::last_os_error());
        }
        let path = PathBuf::from(format!("/proc/self/fd/{}", file.as_raw_fd()));
        Ok(Copy { _open: file, path })
    }
}

/// Mark a cache entry as just used (its modification time: the content is
/// never changed in place).
fn touch(path: &Path) {
    if let Ok(f) = std::fs::File::options().append(true).open(path) {
        let _ = f.set_modified(std::time::SystemTime::now());
    }
}

/// The engine's part of cache keys.
fn engine_key(engine: &Engine) -> String {
    let mut h = Blake3Hasher(blake3::Hasher::new());
    engine.precompile_compatibility_hash().hash(&mut h);
    hex::encode(&h.0.finalize().as_bytes()[..8])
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
            ..RuntimeOptions::default()
        })
        .unwrap()
    }

    /// `n` distinct smallest components: custom sections make them differ.
    fn components(n: u8) -> Vec<Vec<u8>> {
        (0..n)
            .map(|i| {
                let mut b = b"\0asm\x0d\0\x01\0".to_vec();
                // A custom section (id 0): size, name length, name "x", one byte.
                b.extend_from_slice(&[0, 3, 1, b'x', i]);
                b
            })
            .collect()
    }

    #[test]
    fn a_damaged_entry_is_replaced_not_trusted() {
        let dir = tempfile::tempdir().unwrap();
        let rt = runtime(None, None, dir.path());
        let bytes = &components(1)[0];
        assert!(!rt.compile(bytes).unwrap().1);
        let cache = rt.cache.as_ref().unwrap();
        let entry = cache.path_for(bytes);
        // Truncated entry (a crash mid-write by some other tool, say).
        let whole = std::fs::read(&entry).unwrap();
        std::fs::write(&entry, &whole[..whole.len() / 2]).unwrap();
        assert!(!rt.compile(bytes).unwrap().1, "compiled afresh");
        assert_eq!(std::fs::read(&entry).unwrap(), whole, "entry rewritten");
        assert!(rt.compile(bytes).unwrap().1);
        // Garbage.
        std::fs::write(&entry, b"not a compiled component").unwrap();
        assert!(!rt.compile(bytes).unwrap().1);
    }

    #[test]
    fn an_entry_changed_in_place_does_not_touch_a_component_loaded_from_it() {
        let dir = tempfile::tempdir().unwrap();
        let rt = runtime(None, None, dir.path());
        let bytes = &components(1)[0];
        let (_, cached) = rt.compile(bytes).unwrap();
        assert!(!cached);
        let (live, cached) = rt.compile(bytes).unwrap();
        assert!(cached);
        let entry = rt.cache.as_ref().unwrap().path_for(bytes);
        let whole = std::fs::read(&entry).unwrap();
        // Another process truncates the entry in place: a component mapped
        // from the entry itself would now fault (SIGBUS) reading its code.
        std::fs::File::options()
            .write(true)
            .open(&entry)
            .unwrap()
            .set_len(0)
            .unwrap();
        assert_eq!(live.serialize().unwrap(), whole, "code intact");
        std::fs::write(&entry, b"garbage").unwrap();
        assert_eq!(live.serialize().unwrap(), whole);
    }

    #[test]
    fn the_cache_keeps_within_its_budget_dropping_the_least_recently_used() {
        let dir = tempfile::tempdir().unwrap();
        let rt = runtime(None, None, dir.path());
        let all = components(4);
        assert!(!rt.compile(&all[0]).unwrap().1);
        let one = std::fs::metadata(rt.cache.as_ref().unwrap().path_for(&all[0]))
            .unwrap()
            .len();
        // Room for two entries and a half.
        let cache = rt.cache.clone().unwrap().with_budget(one * 5 / 2);
        let engine = rt.engine();
        let age = |bytes: &[u8], secs: u64| {
            let f = std::fs::File::options()
                .append(true)
                .open(cache.path_for(bytes))
                .unwrap();
            f.set_modified(std::time::SystemTime::now() - Duration::from_secs(secs))
                .unwrap();
        };
        assert!(!cache.get_or_compile(engine, &all[1]).unwrap().1);
        age(&all[0], 300);
        age(&all[1], 200);
        // A hit refreshes entry 0: entry 1 is now the least recently used.
        assert!(cache.get_or_compile(engine, &all[0]).unwrap().1);
        assert!(!cache.get_or_compile(engine, &all[2]).unwrap().1);
        let present = |b: &[u8]| cache.path_for(b).exists();
        assert!(present(&all[0]) && present(&all[2]));
        assert!(!present(&all[1]), "the least recently used entry went");
        // Even a budget below one entry keeps the one just written.
        let tiny = cache.clone().with_budget(1);
        assert!(!tiny.get_or_compile(engine, &all[3]).unwrap().1);
        assert!(present(&all[3]));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // Other files in the folder are not the cache's to remove.
        std::fs::write(dir.path().join("notes.txt"), vec![0u8; 4096]).unwrap();
        assert!(!tiny.get_or_compile(engine, &all[0]).unwrap().1);
        assert!(dir.path().join("notes.txt").exists());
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
