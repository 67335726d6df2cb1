//! Feeds arbitrary bytes to the model loader in place of one file of a valid
//! encoder checkpoint (`config.json`, `normalization.json` or `model.safetensors`;
//! the first byte picks which) and requires an `Ok` or an error, never a panic or an
//! abort. Under a `-rss_limit_mb` it also catches unbounded allocations.
//!
//! ```text
//! RUSTC_BOOTSTRAP=1 cargo fuzz run load_model -- -max_total_time=600 -rss_limit_mb=2048
//! ```

#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use tactalign_data::Preset;
use tactalign_data::recording::{DatasetSpec, Embodiment, SensorLayout};
use tactalign_models::Device;
use tactalign_models::checkpoint::save_weights;
use tactalign_models::encoder::{Encoder, EncoderConfig, EncoderSpec};
use tactalign_models::norm::Standardizer;

const FILES: [&str; 3] = ["config.json", "normalization.json", "model.safetensors"];

/// A tiny untrained skin encoder's `pretrained_model` directory.
fn template() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("tactalign-fuzz-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sensor = SensorLayout::skin();
        let data = DatasetSpec { embodiment: Embodiment::Robot, fps: 100, sensor, action_names: Vec::new() };
        let spec = EncoderSpec::untrained(&data, EncoderConfig::preset(Preset::Tiny));
        let channels = spec.layout.taxels * 3;
        let norm = Standardizer { mean: vec![0.0; channels], std: vec![1.0; channels] };
        std::fs::write(dir.join(FILES[0]), serde_json::to_vec(&spec).unwrap()).unwrap();
        std::fs::write(dir.join(FILES[1]), serde_json::to_vec(&norm).unwrap()).unwrap();
        let encoder = Encoder::init(spec, norm, &Device::flex());
        save_weights(encoder.jepa(), &dir.join(FILES[2])).unwrap();
        assert!(Encoder::load(&dir, &Device::flex()).is_ok());
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&which, bytes)) = data.split_first() else { return };
    let work = tempfile::tempdir().unwrap();
    for file in FILES {
        std::fs::copy(template().join(file), work.path().join(file)).unwrap();
    }
    std::fs::write(work.path().join(FILES[usize::from(which) % FILES.len()]), bytes).unwrap();
    let _ = Encoder::load(work.path(), &Device::flex());
});
