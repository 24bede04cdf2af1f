//! File change to new version serving, with a warm compile cache
//! (target ≤ 500 ms): a skill file in a watched folder is replaced by its
//! other version, and the clock runs until the watcher's validated update
//! is swapped into a skill runner and the node answers as the new version.
//! Beside it, the baseline: loading and validating the same file directly
//! (what a reload cannot avoid), so the watcher's own share shows.
//!
//! Needs the test programs: `cargo xtask build`, then
//! `cargo bench -p momastage-host --bench reload`.

#![allow(clippy::unwrap_used, clippy::expect_used, reason = "benchmark set-up")]

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use momastage_runtime::caps::{Detached, Robot};
use momastage_runtime::engine::{CompileCache, Runtime};
use momastage_runtime::grants::Grants;
use momastage_runtime::plugin::Loader;
use momastage_runtime::reload::{self, ReloadEvent, Reloader};
use momastage_runtime::skills::SkillRunner;
use momastage_ssg as ssg;

const ROUNDS: usize = 30;

fn program(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::var_os("CARGO_MANIFEST_DIR")
                .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
                .join("../../target")
        });
    let p = target.join("test-programs").join(format!("{name}.wasm"));
    assert!(
        p.exists(),
        "{} is missing: run `cargo xtask build`",
        p.display()
    );
    p
}

fn replace(file: &Path, bytes: &[u8]) {
    let tmp = file.with_extension("part");
    std::fs::write(&tmp, bytes).unwrap();
    std::fs::rename(&tmp, file).unwrap();
}

fn stats(name: &str, mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let median = v[v.len() / 2];
    let p95 = v[(v.len() * 95 / 100).min(v.len() - 1)];
    println!(
        "{name:<58} median {median:>7.1} ms   p95 {p95:>7.1} ms   max {:>7.1} ms",
        v[v.len() - 1]
    );
    median
}

fn main() {
    // `cargo bench` passes `--bench`; `--test` (from `cargo test --benches
    // -- --test`) runs two rounds, to check the bench works.
    let rounds = if std::env::args().any(|a| a == "--test") {
        2
    } else {
        ROUNDS
    };
    let runtime = Runtime::new(Some(CompileCache::default_dir())).unwrap();
    let versions = [program("versioned-one"), program("versioned-two")];
    let bytes: Vec<Vec<u8>> = versions.iter().map(|p| std::fs::read(p).unwrap()).collect();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("versioned.wasm");
    std::fs::write(&file, &bytes[0]).unwrap();
    let manifests: Vec<Vec<u8>> = versions
        .iter()
        .map(|p| std::fs::read(p.with_extension("toml")).unwrap())
        .collect();
    std::fs::write(file.with_extension("toml"), &manifests[0]).unwrap();

    // Warm the cache with both versions, and time the baseline.
    // The test programs are the developer's own: grant what they declare.
    let loader = Loader::new(&runtime)
        .unwrap()
        .with_grants(Grants::as_declared());
    for v in &versions {
        assert!(
            loader
                .load_files(std::slice::from_ref(v), None)
                .failures
                .is_empty()
        );
    }
    let mut direct = Vec::new();
    for i in 0..rounds {
        let t = Instant::now();
        let r = loader.load_files(std::slice::from_ref(&versions[i % 2]), None);
        assert!(r.failures.is_empty());
        direct.push(t.elapsed().as_secs_f64() * 1e3);
    }

    let plugins = loader.load_files(std::slice::from_ref(&file), None).plugins;
    let robot: Arc<dyn Robot> = Arc::new(Detached::default());
    let mut runner = SkillRunner::new(&runtime, &plugins, robot, None).unwrap();
    let reloader = Reloader::new(&runtime, None, &plugins)
        .unwrap()
        .with_grants(Grants::as_declared());
    let node = ssg::SkillNode::new(
        ssg::SkillId::new("report-version").unwrap(),
        ssg::SkillKind::Action,
        "",
    );
    let (tx, rx) = std::sync::mpsc::channel();
    let stop = AtomicBool::new(false);
    let mut serving = Vec::new();
    std::thread::scope(|scope| {
        let watched = dir.path().to_path_buf();
        let stop = &stop;
        let (watching_tx, watching) = std::sync::mpsc::channel();
        scope.spawn(move || {
            reload::watch_with(reloader, &watched, &tx, stop, move || {
                let _ = watching_tx.send(());
            })
            .unwrap();
        });
        watching
            .recv_timeout(Duration::from_secs(20))
            .expect("the folder watched");
        for i in 1..=rounds {
            let want = if i % 2 == 1 { "version 2" } else { "version 1" };
            let t = Instant::now();
            std::fs::write(file.with_extension("toml"), &manifests[i % 2]).unwrap();
            replace(&file, &bytes[i % 2]);
            let update = match rx.recv_timeout(Duration::from_secs(10)).expect("a reload") {
                ReloadEvent::Updated(u) => u,
                other => panic!("unexpected {other:?}"),
            };
            runner.apply(&update).unwrap();
            let out = runner.execute(&node, &[]);
            assert_eq!(out.message, want);
            serving.push(t.elapsed().as_secs_f64() * 1e3);
        }
        stop.store(true, Ordering::SeqCst);
    });
    println!("reload, warm compile cache, {rounds} rounds");
    let base = stats("baseline: load and validate the file directly", direct);
    let m = stats(
        "file change -> new version serving (watch, debounce, swap)",
        serving,
    );
    println!(
        "ratio {:.1}x the direct load; debounce {} ms; target <= 500 ms",
        m / base,
        reload::DEBOUNCE.as_millis()
    );
}
