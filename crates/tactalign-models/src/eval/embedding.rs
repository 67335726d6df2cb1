//! The 2-D embedding of the latent plots and of the 2-D EMD (SPEC 1.7): sets of
//! latents embedded together in two dimensions, coordinates scaled so that all
//! their points fill the unit box.
//!
//! [`Method::Umap`] (the default, as the paper) is UMAP: the fuzzy graph of
//! `umap-rs` on the exact 15 nearest neighbours of every point (self included,
//! as `umap-learn`), then `umap-learn`'s gradient descent (`layout`: 500
//! epochs, `min_dist` 0.1) from the PCA coordinates, seeded, so that every
//! figure repeats. UMAP cannot place new points, so every figure embeds its sets
//! together. [`Method::Pca`] is the first two principal components (power
//! iteration): linear and repeatable, but its first axis is the glove-robot
//! separation, which squeezes each embodiment onto a line.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use umap_rs::{Umap, UmapConfig};

/// How sets of latents are embedded in 2-D.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// UMAP, as the paper (see the module docs).
    #[default]
    Umap,
    /// The first two principal components.
    Pca,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Umap => "umap",
            Self::Pca => "pca",
        })
    }
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "umap" => Ok(Self::Umap),
            "pca" => Ok(Self::Pca),
            _ => Err(format!("unknown embedding {s:?} (umap or pca)")),
        }
    }
}

/// Power-iteration sweeps per principal component (the covariance is at most a
/// few hundred dimensions wide; convergence is checked too).
const MAX_ITERATIONS: usize = 1000;

/// UMAP's neighbourhood size, self included (`umap-learn`'s default).
const NEIGHBOURS: usize = 15;

/// UMAP's gradient-descent epochs (`umap-learn`'s for up to 10,000 points).
const EPOCHS: usize = 500;

/// Unit-box coordinates `(n_i, 2)` of the sets `(n_i, d)` (row-major) embedded
/// together: all their points fill `[0, 1]^2`.
pub fn embed(sets: &[&[f32]], d: usize, method: Method) -> Vec<Vec<f32>> {
    let all = sets.concat();
    let n = all.len() / d.max(1);
    let pca = principal_components(&all, d);
    let flat: Vec<f64> = match method {
        // UMAP needs more points than neighbours.
        Method::Umap if n > NEIGHBOURS => umap(&all, d, unit_box(&pca)).into_iter().map(f64::from).collect(),
        _ => pca,
    };
    let flat = unit_box(&flat);
    let mut out = Vec::with_capacity(sets.len());
    let mut start = 0;
    for set in sets {
        let rows = set.len() / d.max(1);
        out.push(flat[2 * start..2 * (start + rows)].to_vec());
        start += rows;
    }
    out
}

/// UMAP coordinates `(n, 2)` of `(n, d)` values (`n > NEIGHBOURS`), started
/// from their principal components `start` `(n, 2)` in the unit box.
fn umap(values: &[f32], d: usize, start: Vec<f32>) -> Vec<f32> {
    let n = values.len() / d;
    let (indices, distances) = nearest_neighbours(values, d, NEIGHBOURS);
    let (Ok(data), Ok(indices), Ok(distances)) = (
        ndarray::ArrayView2::from_shape((n, d), values),
        ndarray::Array2::from_shape_vec((n, NEIGHBOURS), indices),
        ndarray::Array2::from_shape_vec((n, NEIGHBOURS), distances),
    ) else {
        unreachable!("the shapes are built to fit");
    };
    let mut config = UmapConfig::default();
    config.graph.n_neighbors = NEIGHBOURS;
    let manifold = Umap::new(config).learn_manifold(data, indices.view(), distances.view());
    let (a, b) = manifold.curve_params();
    // The fuzzy graph's edges (both directions, as it is symmetric) with weights.
    let mut edges = Vec::new();
    for (i, row) in manifold.graph().outer_iterator().enumerate() {
        edges.extend(row.iter().map(|(j, &w)| (i, j, w)));
    }
    // umap-learn scales every start to [0, 10] per axis.
    let mut embedding = start;
    embedding.iter_mut().for_each(|v| *v *= 10.0);
    layout(&mut embedding, &edges, (a, b));
    embedding
}

/// UMAP's stochastic gradient descent on `(n, 2)` coordinates, as `umap-learn`'s
/// `optimize_layout_euclidean` (learning rate 1 decaying linearly, 5 negative
/// samples per positive, repulsion 1, gradients clipped to 4), with a seeded
/// generator so that every figure repeats. `edges` are `(i, j, weight)`; `(a, b)`
/// the curve `1 / (1 + a d^2b)` of `min_dist` 0.1.
///
/// `umap-rs`'s own optimiser is not used: its 0.4.5 release divides both
/// gradients by `a d^(2b+2) + 1` instead of `a d^2b + 1`, and moves each point
/// against a stale copy of the others.
fn layout(embedding: &mut [f32], edges: &[(usize, usize, f32)], (a, b): (f32, f32)) {
    const NEGATIVE_RATE: f64 = 5.0;
    let n = embedding.len() / 2;
    let max_weight = edges.iter().map(|e| e.2).fold(0.0, f32::max);
    // As umap-learn, edges too weak to be sampled once in all the epochs are dropped.
    let edges: Vec<_> = edges.iter().filter(|e| e.2 >= max_weight / EPOCHS as f32).collect();
    let per_sample: Vec<f64> = edges.iter().map(|e| f64::from(max_weight / e.2)).collect();
    let per_negative: Vec<f64> = per_sample.iter().map(|p| p / NEGATIVE_RATE).collect();
    let (mut next_sample, mut next_negative) = (per_sample.clone(), per_negative.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let clip = |g: f32| g.clamp(-4.0, 4.0);
    // Point i minus point j, and its squared length.
    let offset = |e: &[f32], i: usize, j: usize| {
        let diff = [e[2 * i] - e[2 * j], e[2 * i + 1] - e[2 * j + 1]];
        (diff, diff[0] * diff[0] + diff[1] * diff[1])
    };
    for epoch in 0..EPOCHS {
        let alpha = 1.0 - epoch as f32 / EPOCHS as f32;
        let now = epoch as f64;
        for (e, &&(i, j, _)) in edges.iter().enumerate() {
            if next_sample[e] > now {
                continue;
            }
            // Attraction along the edge, both ends.
            let (diff, d2) = offset(embedding, i, j);
            let coeff = if d2 > 0.0 { -2.0 * a * b * d2.powf(b - 1.0) / (a * d2.powf(b) + 1.0) } else { 0.0 };
            for (c, delta) in diff.into_iter().enumerate() {
                let g = clip(coeff * delta) * alpha;
                embedding[2 * i + c] += g;
                embedding[2 * j + c] -= g;
            }
            next_sample[e] += per_sample[e];
            // Repulsion from random points, this end only.
            let negatives = ((now - next_negative[e]) / per_negative[e]) as usize;
            for _ in 0..negatives {
                let (diff, d2) = offset(embedding, i, rng.random_range(0..n));
                // Coincident points have no direction to push along.
                if d2 > 0.0 {
                    let coeff = 2.0 * b / ((0.001 + d2) * (a * d2.powf(b) + 1.0));
                    for (c, delta) in diff.into_iter().enumerate() {
                        embedding[2 * i + c] += clip(coeff * delta) * alpha;
                    }
                }
            }
            next_negative[e] += negatives as f64 * per_negative[e];
        }
    }
}

/// The `k` exact Euclidean nearest neighbours of every row of `(n, d)` values,
/// itself first: indices `(n, k)` and distances `(n, k)`, nearest first (ties
/// by index). Brute force on every core: the plots' few thousand points need
/// no tree.
fn nearest_neighbours(values: &[f32], d: usize, k: usize) -> (Vec<u32>, Vec<f32>) {
    let rows: Vec<&[f32]> = values.chunks_exact(d).collect();
    let found: Vec<Vec<(f32, u32)>> = rows
        .par_iter()
        .enumerate()
        .map(|(i, a)| {
            let mut all: Vec<(f32, u32)> = rows
                .iter()
                .enumerate()
                .map(|(j, b)| {
                    let sq: f32 = a.iter().zip(*b).map(|(x, y)| (x - y) * (x - y)).sum();
                    // Itself first even where another point coincides with it.
                    (if i == j { -1.0 } else { sq }, j as u32)
                })
                .collect();
            let cmp = |x: &(f32, u32), y: &(f32, u32)| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1));
            all.select_nth_unstable_by(k - 1, cmp);
            all.truncate(k);
            all.sort_unstable_by(cmp);
            all
        })
        .collect();
    let indices = found.iter().flatten().map(|&(_, j)| j).collect();
    let distances = found.iter().flatten().map(|&(sq, _)| sq.max(0.0).sqrt()).collect();
    (indices, distances)
}

/// `(n, 2)` coordinates shifted and scaled per axis so that their finite points
/// fill `[0, 1]^2`.
fn unit_box(flat: &[f64]) -> Vec<f32> {
    let mut out = vec![0.0; flat.len()];
    for a in 0..2 {
        let axis = flat.iter().skip(a).step_by(2).filter(|v| v.is_finite());
        let (lo, hi) = axis.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        let (lo, width) = if lo.is_finite() { (lo, (hi - lo).max(1e-12)) } else { (0.0, 1.0) };
        for (o, v) in out.iter_mut().zip(flat).skip(a).step_by(2) {
            *o = ((v - lo) / width) as f32;
        }
    }
    out
}

/// The first two principal-component coordinates `(N, 2)` of `(N, d)`
/// row-major `values`, unscaled.
fn principal_components(values: &[f32], d: usize) -> Vec<f64> {
    let (mean, [first, second]) = principal_axes(values, d);
    let mut out = Vec::with_capacity(values.len() / d.max(1) * 2);
    for row in values.chunks_exact(d.max(1)) {
        for axis in [&first, &second] {
            out.push(row.iter().zip(&mean).zip(axis).map(|((&v, m), a)| (f64::from(v) - m) * a).sum());
        }
    }
    out
}

/// The mean `(d,)` and the two principal axes (unit vectors `(d,)`, orthogonal)
/// of `(N, d)` row-major values.
fn principal_axes(values: &[f32], d: usize) -> (Vec<f64>, [Vec<f64>; 2]) {
    let n = values.len() / d.max(1);
    let mut mean = vec![0.0; d];
    for row in values.chunks_exact(d.max(1)) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += f64::from(v) / n.max(1) as f64;
        }
    }
    // Covariance (d x d), row-major.
    let mut cov = vec![0.0; d * d];
    let mut centred = vec![0.0; d];
    for row in values.chunks_exact(d.max(1)) {
        for ((c, &v), m) in centred.iter_mut().zip(row).zip(&mean) {
            *c = f64::from(v) - m;
        }
        for i in 0..d {
            let ci = centred[i];
            for (j, &cj) in centred.iter().enumerate().skip(i) {
                cov[i * d + j] += ci * cj;
            }
        }
    }
    for i in 0..d {
        for j in i..d {
            cov[i * d + j] /= n.max(1) as f64;
            cov[j * d + i] = cov[i * d + j];
        }
    }
    let first = leading_eigenvector(&cov, d, None);
    let second = leading_eigenvector(&cov, d, Some(&first));
    (mean, [first, second])
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn mat_vec(m: &[f64], d: usize, v: &[f64]) -> Vec<f64> {
    m.chunks_exact(d).map(|row| dot(row, v)).collect()
}

/// The unit eigenvector of the largest eigenvalue of the symmetric `(d, d)`
/// matrix `m`, orthogonal to `against` when given (power iteration with the
/// earlier axis projected out each sweep). Its sign is fixed so that its
/// largest-magnitude entry is positive.
fn leading_eigenvector(m: &[f64], d: usize, against: Option<&[f64]>) -> Vec<f64> {
    let orthogonalise = |v: &mut Vec<f64>| {
        if let Some(a) = against {
            let p = dot(v, a);
            v.iter_mut().zip(a).for_each(|(x, y)| *x -= p * y);
        }
        let norm = dot(v, v).sqrt();
        if norm > 0.0 {
            v.iter_mut().for_each(|x| *x /= norm);
        }
    };
    // A deterministic start that is unlikely to be orthogonal to any axis.
    let mut v: Vec<f64> = (0..d).map(|i| 1.0 + 0.1 * ((i * 7919) % 13) as f64).collect();
    orthogonalise(&mut v);
    for _ in 0..MAX_ITERATIONS {
        let mut next = mat_vec(m, d, &v);
        orthogonalise(&mut next);
        let change: f64 = next.iter().zip(&v).map(|(a, b)| (a - b).abs()).sum();
        v = next;
        if change < 1e-12 {
            break;
        }
    }
    let largest = v.iter().copied().fold(0.0_f64, |best, x| if x.abs() > best.abs() { x } else { best });
    if largest < 0.0 {
        v.iter_mut().for_each(|x| *x = -*x);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_the_axes_of_an_elongated_cloud() {
        // Points spread 10x more along (1, 1, 0) / sqrt 2 than along (0, 0, 1),
        // with a little spread along (1, -1, 0), offset from the origin.
        // A full grid over the three coordinates, so they are exactly uncorrelated.
        let mut values = Vec::new();
        for i in 0..600 {
            let (a, b, c) = ((i % 20) as f32 - 9.5, ((i / 20) % 10) as f32 - 4.5, (i / 200) as f32 - 1.0);
            let (u, w, z) = (a, 0.2 * b, 0.05 * c);
            values.extend([5.0 + (u + z) / 2f32.sqrt(), -3.0 + (u - z) / 2f32.sqrt(), 1.0 + w]);
        }
        let (_, axes) = principal_axes(&values, 3);
        let s = 1.0 / 2f64.sqrt();
        assert!((axes[0][0] - s).abs() < 1e-6 && (axes[0][1] - s).abs() < 1e-6, "{:?}", axes[0]);
        assert!(axes[1][2].abs() > 1.0 - 1e-6, "{:?}", axes[1]);
        assert!(dot(&axes[0], &axes[1]).abs() < 1e-9);
        // The components are centred, the first spread the most.
        let p = principal_components(&values, 3);
        let spread = |a: usize| p.iter().skip(a).step_by(2).map(|v| v * v).sum::<f64>();
        let mean = p.iter().step_by(2).sum::<f64>() / 600.0;
        assert!(mean.abs() < 1e-4 && spread(0) > 10.0 * spread(1), "{mean}");
    }

    /// Two tight clouds in 8-D, far apart, `n` points each.
    fn two_clouds(n: usize) -> Vec<f32> {
        let mut values = Vec::new();
        for c in 0..2 {
            for i in 0..n {
                values.extend((0..8).map(|a| 10.0 * c as f32 + 0.01 * ((i * 31 + a * 17) % 23) as f32));
            }
        }
        values
    }

    #[test]
    fn neighbours_are_exact_and_start_with_the_point_itself() {
        let values = [0.0, 0.0, 3.0, 0.0, 1.0, 0.0, 1.0, 0.0, 10.0, 0.0];
        let (indices, distances) = nearest_neighbours(&values, 2, 3);
        // Rows 2 and 3 coincide: each is still its own first neighbour.
        assert_eq!(indices, [0, 2, 3, 1, 2, 3, 2, 3, 0, 3, 2, 0, 4, 1, 2]);
        assert_eq!(distances[..3], [0.0, 1.0, 1.0]);
        assert_eq!(distances[6..9], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn umap_keeps_separate_clouds_apart_in_the_unit_box() {
        let values = two_clouds(60);
        let (a, b) = values.split_at(values.len() / 2);
        for method in [Method::Umap, Method::Pca] {
            let flat = embed(&[a, b], 8, method);
            assert_eq!((flat[0].len(), flat[1].len()), (120, 120), "{method}");
            assert_eq!(embed(&[a, b], 8, method), flat, "{method}: not repeatable");
            let all: Vec<f32> = flat.concat();
            assert!(all.iter().all(|v| (-1e-6..=1.0 + 1e-6).contains(v)), "{method}");
            // Every point's nearest other point in 2-D is one of its own cloud.
            let (nearest, _) = nearest_neighbours(&all, 2, 2);
            let cloud = |i: u32| i / 60;
            let mixed = nearest.chunks_exact(2).filter(|p| cloud(p[0]) != cloud(p[1])).count();
            assert_eq!(mixed, 0, "{method}");
        }
    }
}
