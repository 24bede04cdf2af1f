//! Every checked-in corpus file and regression case, through the same check
//! its fuzz target runs: the fuzzing's findings stay fixed on stable.

use std::path::{Path, PathBuf};

use momastage_fuzz_checks::TARGETS;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

/// The files of `dir`, sorted; none when it does not exist.
fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

fn replay(folder: &str, at_least: usize) {
    for (target, check) in TARGETS {
        let dir = fuzz_dir().join(folder).join(target);
        let inputs = files(&dir);
        assert!(
            inputs.len() >= at_least,
            "{}: {} inputs, expected at least {at_least}",
            dir.display(),
            inputs.len()
        );
        for path in inputs {
            let data = std::fs::read(&path)
                .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
            let outcome = std::panic::catch_unwind(|| check(&data));
            assert!(
                outcome.is_ok(),
                "{target}: {} fails its check",
                path.display()
            );
        }
    }
}

#[test]
fn every_target_has_a_seed_corpus_that_passes() {
    replay("corpus", 5);
}

#[test]
fn every_regression_case_passes() {
    replay("regressions", 0);
}

#[test]
fn every_fuzz_target_is_replayed() {
    let dir = fuzz_dir().join("fuzz_targets");
    let mut targets: Vec<String> = files(&dir)
        .iter()
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    targets.sort();
    let mut replayed: Vec<String> = TARGETS.iter().map(|(t, _)| (*t).to_owned()).collect();
    replayed.sort();
    assert_eq!(targets, replayed);
}
