//! The bad-input corpus (`tests/corpus`, written by `scripts/make_corpus.py` with
//! pyarrow alone): the good dataset loads, and every bad one is refused with an
//! error naming its file, episode and field.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use tactalign_data::lerobot::read_dataset;
use tactalign_data::recording::{Embodiment, ObjectCategory};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")
}

#[test]
fn dataset_written_by_pyarrow_loads() {
    let ds = read_dataset(&corpus().join("good_python")).unwrap();
    assert_eq!(ds.spec().embodiment, Embodiment::Human);
    assert_eq!(ds.spec().fps, 30);
    assert_eq!(ds.episodes().len(), 2);
    assert_eq!(ds.num_frames(), 9);
    let second = &ds.episodes()[1];
    assert_eq!(second.meta().category, ObjectCategory::HumanOnly);
    assert_eq!(second.meta().goal_id, 1);
    assert!(!second.object_pose_known());
    assert!(ds.episodes()[0].object_pose_known());
    assert_eq!(ds.episodes()[0].columns().tactile.row(1).unwrap()[1], 23100.0);
}

fn check(case: &str) {
    let dir = corpus().join("bad").join(case);
    let expect = std::fs::read_to_string(dir.join("EXPECT")).unwrap();
    let err = read_dataset(&dir).expect_err(case);
    let message = err.to_string();
    for needle in expect.lines().filter(|l| !l.is_empty()) {
        assert!(message.contains(needle), "{case}: {message:?} does not mention {needle:?}");
    }
}

macro_rules! bad_cases {
    ($($case:ident),* $(,)?) => {$(
        #[test]
        fn $case() {
            check(stringify!($case));
        }
    )*};
}

bad_cases!(
    missing_feature,
    missing_column,
    wrong_feature_shape,
    wrong_column_shape,
    nan_tactile,
    inf_tactile,
    off_grid_timestamp,
    frame_index_gap,
    episode_index_gap,
    unknown_category,
    short_session_baseline,
    unknown_version,
    missing_tactalign_block,
    truncated_parquet,
    corrupt_parquet,
);

#[test]
fn every_corpus_case_has_a_test() {
    let mut cases: Vec<String> = std::fs::read_dir(corpus().join("bad"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    cases.sort();
    assert_eq!(cases.len(), 15, "{cases:?}: add a test for each new case");
}
