//! Exact EMD (W1, Euclidean, uniform weights) between two random point sets of
//! 2,000 points, in the latent dimension (128) and on a 2-D embedding: the cost
//! matrix and the network simplex, one thread. Run with
//! `cargo bench -p tactalign-models --bench emd`; `bench/emd_pot.py` times POT's
//! `ot.emd2` on the same shapes.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tactalign_models::eval::emd::emd;

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for (n, dim, runs) in [(1000, 128, 5), (2000, 128, 3), (1000, 2, 5), (2000, 2, 3)] {
        // Two Gaussian-ish clouds (sums of uniforms), offset by 0.5 along every axis.
        let mut cloud = |offset: f32| -> Vec<f32> {
            (0..n * dim).map(|_| (0..4).map(|_| rng.random::<f32>()).sum::<f32>() - 2.0 + offset).collect()
        };
        let (a, b) = (cloud(0.0), cloud(0.5));
        let mut secs = Vec::with_capacity(runs);
        let mut value = 0.0;
        for _ in 0..runs {
            let start = Instant::now();
            value = match emd(&a, &b, dim) {
                Ok(v) => v,
                Err(e) => return eprintln!("{e}"),
            };
            secs.push(start.elapsed().as_secs_f64());
        }
        secs.sort_by(f64::total_cmp);
        println!("emd {n} x {n}, dim {dim:>3}: median {:.3} s over {runs} runs (W1 = {value:.4})", secs[runs / 2]);
    }
}
