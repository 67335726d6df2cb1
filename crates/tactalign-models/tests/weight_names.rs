//! Tensor names and shapes in `model.safetensors` are a contract: checkpoints
//! written before a rename must still load. This test compares them with the
//! golden list; after an intended change, regenerate it with
//! `TACTALIGN_BLESS=1 cargo test -p tactalign-models --test weight_names`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use burn::tensor::Device;
use safetensors::SafeTensors;
use tactalign_data::Preset;
use tactalign_data::recording::SensorLayout;
use tactalign_models::checkpoint::weights_bytes;
use tactalign_models::encoder::EncoderConfig;
use tactalign_models::encoder::jepa::Jepa;
use tactalign_models::encoder::tokens::TokenLayout;
use tactalign_models::policy::PolicyConfig;
use tactalign_models::policy::act::{Act, ActDims};

fn names(model: &impl burn::module::Module) -> String {
    let bytes = weights_bytes(model, Path::new("memory")).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let mut lines: Vec<String> =
        file.tensors().into_iter().map(|(name, t)| format!("{name} {:?}", t.shape())).collect();
    lines.sort();
    lines.join("\n") + "\n"
}

#[test]
fn encoder_tensor_names_are_stable() {
    let device = Device::flex();
    let cfg = EncoderConfig::preset(Preset::Tiny);
    let mut text = String::new();
    for (name, sensor, frames) in [("glove", SensorLayout::glove(), 3), ("skin", SensorLayout::skin(), 10)] {
        let layout = TokenLayout {
            frames,
            taxels: sensor.taxel_pos_in_fingertip_m.len(),
            taxel_pos_in_fingertip_m: sensor.taxel_pos_in_fingertip_m,
        };
        text.push_str(&format!("# {name}, tiny preset\n"));
        text.push_str(&names(&Jepa::new(&cfg, &layout, &device)));
    }
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/encoder_tensors.txt");
    if std::env::var_os("TACTALIGN_BLESS").is_some() {
        std::fs::write(&golden, &text).unwrap();
    }
    let expected = std::fs::read_to_string(&golden).unwrap_or_default();
    assert!(text == expected, "tensor names changed; old checkpoints would not load:\n{text}");
}

#[test]
fn policy_tensor_names_are_stable() {
    let device = Device::flex();
    let cfg = PolicyConfig::preset(Preset::Tiny);
    let mut text = String::new();
    for (name, fingers) in [("tactile", 4), ("without tactile", 0)] {
        let dims = ActDims { proprio: 15, fingers, latent: 8, action: 6 };
        text.push_str(&format!("# ACT {name}, tiny preset\n"));
        text.push_str(&names(&Act::new(&cfg, dims, &device)));
    }
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/policy_tensors.txt");
    if std::env::var_os("TACTALIGN_BLESS").is_some() {
        std::fs::write(&golden, &text).unwrap();
    }
    let expected = std::fs::read_to_string(&golden).unwrap_or_default();
    assert!(text == expected, "tensor names changed; old checkpoints would not load:\n{text}");
}
