//! The `tactalign` binary, run as a user would, in a temporary directory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Command, Output};

fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tactalign")).args(args).current_dir(cwd).output().unwrap()
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

#[test]
fn sample_then_info_reports_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out =
        tactalign(&["sample", "--embodiment", "human", "--episodes", "3", "--frames", "20", "--out", "ds"], dir.path());
    assert!(out.status.success(), "{}", text(&out));
    let out = tactalign(&["info", "ds", "--json"], dir.path());
    assert!(out.status.success(), "{}", text(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["episodes"], 3);
    assert_eq!(summary["frames"], 60);
    assert_eq!(summary["fps"], 30);
    assert_eq!(summary["embodiment"], "human");
    assert_eq!(summary["contact_fraction"].as_array().unwrap().len(), 4);
}

#[test]
fn same_seed_writes_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["a", "b"] {
        let out = tactalign(&["sample", "--frames", "10", "--seed", "5", "--out", name], dir.path());
        assert!(out.status.success(), "{}", text(&out));
    }
    for file in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        let a = std::fs::read(dir.path().join("a").join(file)).unwrap();
        let b = std::fs::read(dir.path().join("b").join(file)).unwrap();
        assert!(a == b, "{file} differs");
    }
}

#[test]
fn bad_dataset_fails_with_named_file_and_nonzero_exit() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tactalign-data/tests/corpus/bad/nan_tactile");
    let out = tactalign(&["info", corpus.to_str().unwrap()], Path::new("."));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with("error: "), "{err}");
    assert!(
        err.contains("episode 1, frame 2") && err.contains("observation.tactile") && err.contains("file-000.parquet"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn sample_refuses_to_overwrite_without_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    assert!(tactalign(&["sample", "--frames", "5", "--out", "ds"], dir.path()).status.success());
    let out = tactalign(&["sample", "--frames", "5", "--out", "ds"], dir.path());
    assert!(!out.status.success());
    assert!(text(&out).contains("refusing to overwrite"), "{}", text(&out));
    assert!(tactalign(&["sample", "--frames", "5", "--out", "ds", "--overwrite"], dir.path()).status.success());
}

#[test]
fn help_says_what_the_tool_does_and_version_names_the_commit() {
    let out = tactalign(&["--help"], Path::new("."));
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(help.starts_with("Turn tactile-glove demonstrations into policies"), "{help}");
    let out = tactalign(&["--version"], Path::new("."));
    let version = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(version.starts_with(&format!("tactalign {} (commit ", env!("CARGO_PKG_VERSION"))), "{version}");
}
