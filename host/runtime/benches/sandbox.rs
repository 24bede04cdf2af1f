//! The sandbox's costs, each beside its baseline in the same run.
//!
//! - `instantiate+execute`: a fresh instance of the `one-call` test
//!   program (a Rust skill whose `execute` reads the left gripper once)
//!   and one `execute`, through the host's sandbox (`SkillInstance`: the
//!   store constructor with its limiter and robot-clock WASI, the
//!   granted-only linker, the per-call epoch callback, the pool) — and
//!   through a bare wasmtime host doing the same: a default engine, stock
//!   WASI, a linker with just the gripper function, no limits — on demand
//!   (wasmtime's default) and from a pool with the host's reuse settings.
//!   Targets: ≤ 20 µs median and ≤ 1.5× the bare host. After criterion's
//!   figures the bench prints the medians from interleaved runs, their
//!   ratios, and the instantiation and the execute apart.
//! - `load-warm`: `load` of every bundled plugin (the Python and
//!   JavaScript components included) with the compile cache warm: a fresh
//!   runtime, then the loader over `plugins/`, as `momastage-host load`
//!   does. Target: ≤ 2 s. Beside it, the same load compiling afresh, and
//!   the Python component alone, warm.
//!
//! Needs the components: `cargo xtask build`, then
//! `cargo bench -p momastage-host --bench sandbox`.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "benchmark set-up")]

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use momastage_runtime::caps::{
    ActionChunk, ArmState, CallControl, CapabilityError, Detached, GripperReading, Image,
    Observation, OdometryReading, Pose, Pose2d, Robot,
};
use momastage_runtime::engine::{Runtime, RuntimeOptions};
use momastage_runtime::plugin::{LoadedPlugin, Loader};
use momastage_runtime::sandbox::CallSpec;
use momastage_runtime::skills::{SkillInstance, SkillPre, skill_pre};
use momastage_scene::Scene;
use wasmtime::component::{Component, Linker, ResourceTable};
use wasmtime::{Config, Engine, Store};
use wasmtime_wasi::{WasiCtx, WasiCtxView, WasiView};

/// The bare host's own bindings, generated from the same contract, as any
/// wasmtime embedder would.
mod skill {
    wasmtime::component::bindgen!({
        path: "../../wit",
        world: "momastage:platform/skill",
    });
}

use skill::momastage::platform::{errors, gripper};

const NODE: &str = "read-left-gripper";

fn root() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("../..")
}

fn one_call() -> PathBuf {
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root().join("target"), PathBuf::from);
    let p = target.join("test-programs").join("one-call.wasm");
    assert!(
        p.exists(),
        "{} is missing: run `cargo xtask build` first",
        p.display()
    );
    p
}

fn reading() -> GripperReading {
    GripperReading {
        width: 0.05,
        effort: 0.0,
        moving: false,
        max_width: 0.07,
    }
}

fn bare_reading() -> gripper::GripperReading {
    let r = reading();
    gripper::GripperReading {
        width: r.width,
        effort: r.effort,
        moving: r.moving,
        max_width: r.max_width,
    }
}

/// A robot standing still: the gripper reads the same every time, nothing
/// else is there.
#[derive(Debug, Default)]
struct Still(Detached);

impl Robot for Still {
    fn arms(&self) -> Vec<String> {
        self.0.arms()
    }
    fn move_joints(&self, a: &str, p: &[f64], s: f64) -> Result<(), CapabilityError> {
        self.0.move_joints(a, p, s)
    }
    fn move_pose(&self, a: &str, t: Pose, s: f64) -> Result<(), CapabilityError> {
        self.0.move_pose(a, t, s)
    }
    fn move_home(&self, a: &str, s: f64) -> Result<(), CapabilityError> {
        self.0.move_home(a, s)
    }
    fn arm_wait(&self, a: &str, t: Duration, c: &CallControl) -> Result<ArmState, CapabilityError> {
        self.0.arm_wait(a, t, c)
    }
    fn arm_halt(&self, a: &str) -> Result<(), CapabilityError> {
        self.0.arm_halt(a)
    }
    fn arm_state(&self, a: &str) -> Result<ArmState, CapabilityError> {
        self.0.arm_state(a)
    }
    fn grippers(&self) -> Vec<String> {
        vec!["left".into()]
    }
    fn gripper_command(&self, g: &str, w: f64, e: f64) -> Result<(), CapabilityError> {
        self.0.gripper_command(g, w, e)
    }
    fn gripper_wait(
        &self,
        g: &str,
        t: Duration,
        c: &CallControl,
    ) -> Result<GripperReading, CapabilityError> {
        self.0.gripper_wait(g, t, c)
    }
    fn gripper_state(&self, _g: &str) -> Result<GripperReading, CapabilityError> {
        Ok(reading())
    }
    fn base_set_velocity(&self, l: f64, a: f64) -> Result<(), CapabilityError> {
        self.0.base_set_velocity(l, a)
    }
    fn base_stop(&self) -> Result<(), CapabilityError> {
        self.0.base_stop()
    }
    fn base_odometry(&self) -> Result<OdometryReading, CapabilityError> {
        self.0.base_odometry()
    }
    fn region_goal(&self, r: &str) -> Result<Pose2d, CapabilityError> {
        self.0.region_goal(r)
    }
    fn cameras(&self) -> Vec<String> {
        Vec::new()
    }
    fn capture(&self, c: &str) -> Result<Image, CapabilityError> {
        self.0.capture(c)
    }
    fn run_policy(&self, n: &str, o: Observation) -> Result<ActionChunk, CapabilityError> {
        self.0.run_policy(n, o)
    }
    fn now(&self) -> Duration {
        self.0.now()
    }
    fn sleep(&self, d: Duration, c: &CallControl) -> Result<(), CapabilityError> {
        self.0.sleep(d, c)
    }
    fn make_safe(&self) -> momastage_runtime::caps::SafeStop {
        momastage_runtime::caps::SafeStop::default()
    }
}

/// The host's path: the loaded plugin, its pre-linked form, a robot.
struct Sandboxed {
    runtime: Runtime,
    pre: SkillPre,
    name: String,
    robot: Arc<dyn Robot>,
    spec: CallSpec,
}

impl Sandboxed {
    fn new() -> Sandboxed {
        let cache = tempfile::tempdir().unwrap();
        let runtime = Runtime::with_options(RuntimeOptions {
            cache_dir: Some(cache.path().to_owned()),
            ..RuntimeOptions::default()
        })
        .unwrap();
        assert!(runtime.pooling(), "the pool could not be reserved");
        let report = Loader::new(&runtime)
            .unwrap()
            .with_grants(momastage_runtime::grants::Grants::as_declared())
            .load_files(&[one_call()], None);
        assert!(report.failures.is_empty(), "{:?}", report.failures);
        let plugin: &LoadedPlugin = &report.plugins[0];
        let pre = skill_pre(&runtime, plugin).unwrap();
        let spec = CallSpec::execute(
            NODE,
            Duration::from_secs(1),
            runtime.limits(),
            Arc::new(AtomicBool::new(false)),
        );
        Sandboxed {
            pre,
            name: plugin.info.name.clone(),
            robot: Arc::new(Still::default()),
            spec,
            runtime,
        }
    }

    fn instantiate(&self) -> SkillInstance {
        SkillInstance::new(&self.runtime, &self.pre, &self.name, self.robot.clone()).unwrap()
    }

    fn execute(&self, i: &mut SkillInstance) {
        let out = i.execute(NODE, &[], &self.spec, false);
        assert!(out.ok(), "{out:?}");
        black_box(out);
    }

    fn run(&self) {
        let mut i = self.instantiate();
        self.execute(&mut i);
    }
}

/// The bare wasmtime host: stock engine and WASI, the one gripper
/// function, nothing else.
struct BareState {
    wasi: WasiCtx,
    table: ResourceTable,
}

impl WasiView for BareState {
    fn ctx(&mut self) -> WasiCtxView<'_> {
        WasiCtxView {
            ctx: &mut self.wasi,
            table: &mut self.table,
        }
    }
}

struct Bare {
    engine: Engine,
    pre: skill::SkillPre<BareState>,
}

impl Bare {
    /// On demand (wasmtime's default), or from a pool with wasmtime's
    /// default sizes and the host's reuse settings.
    fn new(pooled: bool) -> Bare {
        let mut config = Config::new();
        config.wasm_component_model(true);
        config.cranelift_opt_level(wasmtime::OptLevel::Speed);
        if pooled {
            let mut p = wasmtime::PoolingAllocationConfig::new();
            p.total_component_instances(64)
                .total_core_instances(1024)
                .total_memories(128)
                .total_tables(512)
                .linear_memory_keep_resident(1 << 20)
                .table_keep_resident(1 << 17)
                .pagemap_scan(wasmtime::Enabled::Auto);
            config.allocation_strategy(wasmtime::InstanceAllocationStrategy::Pooling(p));
        }
        let engine = Engine::new(&config).unwrap();
        let component = Component::from_file(&engine, one_call()).unwrap();
        let mut linker: Linker<BareState> = Linker::new(&engine);
        wasmtime_wasi::p2::add_to_linker_sync(&mut linker).unwrap();
        linker
            .instance("momastage:platform/gripper@0.2.0")
            .unwrap()
            .func_wrap(
                "state",
                |_,
                 (_g,): (String,)|
                 -> wasmtime::Result<(
                    Result<gripper::GripperReading, errors::CapabilityError>,
                )> { Ok((Ok(bare_reading()),)) },
            )
            .unwrap();
        let pre = skill::SkillPre::new(linker.instantiate_pre(&component).unwrap()).unwrap();
        Bare { engine, pre }
    }

    fn instantiate(&self) -> (Store<BareState>, skill::Skill) {
        let mut store = Store::new(
            &self.engine,
            BareState {
                wasi: WasiCtx::builder().build(),
                table: ResourceTable::new(),
            },
        );
        let i = self.pre.instantiate(&mut store).unwrap();
        (store, i)
    }

    fn execute(store: &mut Store<BareState>, i: &skill::Skill) {
        let out = i
            .momastage_platform_skill_plugin()
            .call_execute(store, &NODE.to_owned(), &[])
            .unwrap();
        assert!(out.is_ok(), "{out:?}");
        let _ = black_box(out);
    }

    fn run(&self) {
        let (mut store, i) = self.instantiate();
        Bare::execute(&mut store, &i);
    }
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn instantiate_execute(c: &mut Criterion) {
    let ours = Sandboxed::new();
    let bare = Bare::new(false);
    let pooled = Bare::new(true);
    // Warm the pools and caches.
    for _ in 0..200 {
        ours.run();
        bare.run();
        pooled.run();
    }
    let mut g = c.benchmark_group("instantiate+execute");
    g.bench_function("momastage-sandbox", |b| b.iter(|| ours.run()));
    g.bench_function("bare-wasmtime", |b| b.iter(|| bare.run()));
    g.bench_function("bare-wasmtime-pooled", |b| b.iter(|| pooled.run()));
    g.finish();

    // Interleaved, so all see the same machine.
    let (mut a, mut z, mut p) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..5_000 {
        let t = Instant::now();
        ours.run();
        a.push(t.elapsed());
        let t = Instant::now();
        bare.run();
        z.push(t.elapsed());
        let t = Instant::now();
        pooled.run();
        p.push(t.elapsed());
    }
    let (a, z, p) = (median(a), median(z), median(p));
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    println!(
        "instantiate+execute medians: momastage-sandbox {:.1} µs, bare-wasmtime {:.1} µs (ratio {:.2}), bare-wasmtime-pooled {:.1} µs (ratio {:.2}); targets: ≤ 20 µs, ≤ 1.5×",
        us(a),
        us(z),
        a.as_secs_f64() / z.as_secs_f64(),
        us(p),
        a.as_secs_f64() / p.as_secs_f64()
    );

    // The two halves apart: instantiation (store and instance, dropped
    // outside the timing) and one execute on a live instance.
    let (mut ia, mut iz, mut ea, mut ez) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut live = ours.instantiate();
    let (mut bare_store, bare_live) = bare.instantiate();
    for _ in 0..5_000 {
        let t = Instant::now();
        let i = ours.instantiate();
        ia.push(t.elapsed());
        drop(i);
        let t = Instant::now();
        let i = bare.instantiate();
        iz.push(t.elapsed());
        drop(i);
        let t = Instant::now();
        ours.execute(&mut live);
        ea.push(t.elapsed());
        let t = Instant::now();
        Bare::execute(&mut bare_store, &bare_live);
        ez.push(t.elapsed());
    }
    println!(
        "  instantiate alone: momastage-sandbox {:.1} µs, bare-wasmtime {:.1} µs; execute alone: {:.1} µs, {:.1} µs",
        us(median(ia)),
        us(median(iz)),
        us(median(ea)),
        us(median(ez))
    );
}

fn load_one(cache: &Path, scene: &Scene, file: &Path) {
    let runtime = Runtime::new(Some(cache.to_owned())).unwrap();
    let report = Loader::new(&runtime)
        .unwrap()
        .load_files(&[file.to_owned()], Some(scene));
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    assert!(report.plugins[0].cached);
}

fn load_all(cache: &Path, scene: &Scene) -> usize {
    let runtime = Runtime::new(Some(cache.to_owned())).unwrap();
    let report = Loader::new(&runtime)
        .unwrap()
        .load_dir(&root().join("plugins"), Some(scene))
        .unwrap();
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    report.plugins.len()
}

fn load_warm(c: &mut Criterion) {
    let scene = Scene::load("cobot-magic-kitchen").unwrap();
    let cache = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let n = load_all(cache.path(), &scene);
    let cold = t.elapsed();
    let mut g = c.benchmark_group("load");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.bench_function(format!("warm-{n}-plugins"), |b| {
        b.iter(|| load_all(cache.path(), &scene));
    });
    g.finish();
    let mut warm = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        black_box(load_all(cache.path(), &scene));
        warm.push(t.elapsed());
    }
    println!(
        "load of {n} bundled plugins: warm median {:.0} ms, cold (compiling) {:.0} ms (target warm: ≤ 2000 ms)",
        median(warm).as_secs_f64() * 1e3,
        cold.as_secs_f64() * 1e3
    );
    // The Python component alone (18 MB), warm, a fresh runtime included.
    let wave = root().join("plugins").join("wave.wasm");
    let mut one = Vec::new();
    for _ in 0..10 {
        let t = Instant::now();
        load_one(cache.path(), &scene, &wave);
        one.push(t.elapsed());
    }
    println!(
        "load of the Python component alone: warm median {:.0} ms",
        median(one).as_secs_f64() * 1e3
    );
}

criterion_group!(benches, instantiate_execute, load_warm);
criterion_main!(benches);
