//! How far the flow carries glove latents towards the robot's (SPEC 1.7, the
//! latent-space part of `report/alignment.json`).
//!
//! In the latent space standardised by the robot latents' statistics, on
//! equal-size seeded subsamples (averaged over seeds):
//! `emd_before = EMD(H, R)`, `emd_after = EMD(g(H), R)`, the floor
//! `EMD(R_a, R_b)` between two disjoint robot subsamples,
//! `emd_reduction = 1 - after / before` and
//! `emd_gap_closed = (before - after) / (before - floor)`. Pair coverage is the
//! share of each side's latents that appear in at least one pseudo-pair.

use std::collections::HashSet;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tactalign_data::pairs::Pairs;
use tactalign_data::preprocess::WindowIndex;

use crate::error::{ModelError, Result};
use crate::eval::emd::emd;
use crate::latents::Latents;
use crate::norm::Standardizer;

/// Share of each side's latents used by at least one pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairCoverage {
    /// Human latents in a pair / all human latents.
    pub human: f64,
    /// Robot latents in a pair / all robot latents.
    pub robot: f64,
}

/// The latent-space alignment figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignmentReport {
    /// `EMD(H, R)`.
    pub emd_before: f64,
    /// `EMD(g(H), R)`.
    pub emd_after: f64,
    /// `EMD(R_a, R_b)`.
    pub emd_floor: f64,
    /// `1 - emd_after / emd_before`.
    pub emd_reduction: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
    /// Points per side in each subsample.
    pub n_samples: usize,
    /// Seeded subsamples averaged.
    pub n_seeds: usize,
    /// Pseudo-pairs after filtering.
    pub n_pairs: usize,
    /// Which share of each side the pairs use.
    pub pair_coverage: PairCoverage,
}

/// Alignment figures for human latents `human`, their aligned copy `aligned`
/// (same rows) and robot latents `robot`.
pub fn evaluate_alignment(
    human: &Latents,
    aligned: &Latents,
    robot: &Latents,
    pairs: &Pairs,
    samples: usize,
    seeds: usize,
) -> Result<AlignmentReport> {
    let d = robot.dim;
    if human.dim != d || aligned.dim != d || aligned.len() != human.len() {
        return Err(ModelError::config("latents", format!("dims {} / {} / {d}", human.dim, aligned.dim), "must agree"));
    }
    let n = samples.min(human.len()).min(robot.len() / 2);
    if n == 0 || seeds == 0 {
        return Err(ModelError::config("samples", n, "needs at least one sample per side and one seed"));
    }
    let std = Standardizer::fit(&robot.values, d, 1e-6);
    let (h, g, r) = (std.apply(&human.values), std.apply(&aligned.values), std.apply(&robot.values));
    let pick = |values: &[f32], rows: &[usize]| -> Vec<f32> {
        rows.iter().flat_map(|&i| values[i * d..(i + 1) * d].iter().copied()).collect()
    };
    let (mut before, mut after, mut floor) = (0.0, 0.0, 0.0);
    for seed in 0..seeds {
        let mut rng = ChaCha8Rng::seed_from_u64(seed as u64);
        let mut h_rows: Vec<usize> = (0..human.len()).collect();
        h_rows.shuffle(&mut rng);
        h_rows.truncate(n);
        let mut r_rows: Vec<usize> = (0..robot.len()).collect();
        r_rows.shuffle(&mut rng);
        let (r_a, r_b) = (&r_rows[..n], &r_rows[n..2 * n]);
        let r_set = pick(&r, r_a);
        before += emd(&pick(&h, &h_rows), &r_set, d)?;
        after += emd(&pick(&g, &h_rows), &r_set, d)?;
        floor += emd(&pick(&r, r_b), &r_set, d)?;
    }
    let k = seeds as f64;
    let (before, after, floor) = (before / k, after / k, floor / k);
    let coverage = |latents: &Latents, used: HashSet<WindowIndex>| {
        latents.index.iter().filter(|w| used.contains(w)).count() as f64 / latents.len().max(1) as f64
    };
    Ok(AlignmentReport {
        emd_before: before,
        emd_after: after,
        emd_floor: floor,
        emd_reduction: 1.0 - after / before,
        emd_gap_closed: (before - after) / (before - floor),
        n_samples: n,
        n_seeds: seeds,
        n_pairs: pairs.pairs.len(),
        pair_coverage: PairCoverage {
            human: coverage(human, pairs.pairs.iter().map(|p| p.human).collect()),
            robot: coverage(robot, pairs.pairs.iter().map(|p| p.robot).collect()),
        },
    })
}
