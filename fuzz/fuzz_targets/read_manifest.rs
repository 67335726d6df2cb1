//! Feeds arbitrary bytes to the manifest reader as `manifest.json` in a directory
//! that holds one valid dataset, and requires an `Ok` or an error, never a panic.
//!
//! ```text
//! RUSTC_BOOTSTRAP=1 cargo fuzz run read_manifest -- -max_total_time=600
//! ```

#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use tactalign_data::lerobot::{WriteOptions, write_dataset};
use tactalign_data::recording::Embodiment;
use tactalign_data::sample::sample_dataset;
use tactalign_sim::synth::{MANIFEST, Manifest};

/// A directory with one dataset, `play_robot`.
fn template() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("tactalign-fuzz-manifest-{}", std::process::id()));
        let ds = sample_dataset(Embodiment::Robot, 2, 6, 0).unwrap();
        write_dataset(&ds, &dir.join("play_robot"), &WriteOptions { overwrite: true, ..Default::default() }).unwrap();
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let dir = template();
    std::fs::write(dir.join(MANIFEST), data).unwrap();
    let _ = Manifest::read(dir);
});
