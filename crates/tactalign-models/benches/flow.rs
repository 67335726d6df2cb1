//! Throughput and latency of the rectified flow at the default preset's shapes
//! (velocity MLP 129 -> 3 x 1024 -> 128, SiLU), on burn's CPU backend (one thread):
//!
//! - training: steps per second at batch 512 and 4096 (forward, loss, backward,
//!   AdamW update with gradient clipping, as in `train::fit`, without its
//!   checkpoints and logging);
//! - alignment of 4 latents (one control step of the four fingertips) with 100,
//!   16, 8, 4, 2 and 1 Euler steps: p50 and p99.
//!
//! Weights are freshly initialised: speed depends on the shapes only. Run with
//! `cargo bench -p tactalign-models --bench flow`; `bench/flow_torch.py` measures
//! PyTorch on the same shapes.

use std::time::Instant;

use burn::optim::GradientsParams;
use burn::tensor::Device;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tactalign_data::Preset;
use tactalign_models::align::flow::{Flow, FlowConfig, FlowSpec, PairedLatents, Scaling, VelocityField};
use tactalign_models::norm::Standardizer;
use tactalign_models::train::{Batches, Objective, optimizer};

/// The allocator of the `tactalign` binary.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

const LATENT: usize = 128;

fn percentiles(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (ms[ms.len() / 2], ms[(ms.len() * 99) / 100])
}

fn training(cfg: &FlowConfig, batch: usize, steps: usize) -> f64 {
    let device = Device::flex().autodiff();
    device.seed(0);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let pairs = 8192;
    let mut random = |n: usize| (0..n).map(|_| rng.random::<f32>() - 0.5).collect::<Vec<f32>>();
    let data = PairedLatents { dim: LATENT, h: random(pairs * LATENT), r: random(pairs * LATENT) };
    let mut model = VelocityField::new(cfg, LATENT, &device);
    let mut optimizer = optimizer(&cfg.train);
    let mut run = |model: VelocityField, step: usize| {
        let mut rng = ChaCha8Rng::seed_from_u64(step as u64);
        let indices: Vec<usize> = (0..batch).map(|_| rng.random_range(0..data.len())).collect();
        let out = model.forward_loss(data.batch(&indices, &device), &mut rng);
        let grads = GradientsParams::from_grads(out.loss.backward(), &model);
        optimizer.step(cfg.train.lr, model, grads)
    };
    model = run(model, 0); // warm-up
    let start = Instant::now();
    for step in 1..=steps {
        model = run(model, step);
    }
    std::hint::black_box(&model);
    steps as f64 / start.elapsed().as_secs_f64()
}

fn main() {
    let cfg = FlowConfig::preset(Preset::Default);
    for (batch, steps) in [(512, 40), (4096, 8)] {
        let rate = training(&cfg, batch, steps);
        println!("flow train batch {batch}: {rate:.2} steps/s ({:.0} pairs/s, {steps} steps)", rate * batch as f64);
    }
    let device = Device::flex();
    let identity = Standardizer { mean: vec![0.0; LATENT], std: vec![1.0; LATENT] };
    let spec = FlowSpec { latent_dim: LATENT, inputs: Default::default(), n_pairs: 0, reflow_of: None, flow: cfg };
    let flow = Flow::init(spec, Scaling::same(identity), &device);
    let latents: Vec<f32> = (0..4 * LATENT).map(|i| ((i % 37) as f32 - 18.0) / 10.0).collect();
    for steps in [100, 16, 8, 4, 2, 1] {
        let iters = (2000 / steps).clamp(100, 1000);
        let mut ms = Vec::with_capacity(iters);
        for i in 0..iters + 5 {
            let start = Instant::now();
            std::hint::black_box(flow.align_values(&latents, steps));
            if i >= 5 {
                ms.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        let (p50, p99) = percentiles(ms);
        println!("flow align 4 latents, {steps:>3} Euler steps: p50 {p50:.3} ms, p99 {p99:.3} ms ({iters} runs)");
    }
}
