//! Maps from glove latents to robot latents that use no pairs (SPEC 1.7), the
//! baselines every alignment figure is reported beside. Both are affine,
//! `g(h) = mean_r + A (h - mean_h)`, fitted on the two latent sets alone:
//!
//! - [`Baseline::MomentMatching`]: per dimension, `A = diag(std_r / std_h)`, so each
//!   glove coordinate gets the robot's mean and spread;
//! - [`Baseline::GaussianOt`]: the optimal-transport map between the two Gaussians
//!   with full covariances, `A = S_h^-1/2 (S_h^1/2 S_r S_h^1/2)^1/2 S_h^-1/2`, which
//!   also matches the correlations.
//!
//! A flow that does not beat them has learned nothing the pairs could teach.
//!
//! Degenerate statistics are defined: a glove coordinate that never varies (a dead
//! taxel's latent, a single-window set) has its std floored at [`MIN_STD`], and the
//! covariances' eigenvalues are floored at [`MIN_EIGEN`] times their mean, so a
//! constant direction maps to the robot mean instead of to NaN.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// The floor on a glove coordinate's std in moment matching (the latent
/// standardisers' floor).
pub const MIN_STD: f64 = 1e-6;

/// The floor on a covariance's eigenvalues, relative to their mean.
pub const MIN_EIGEN: f64 = 1e-9;

/// Which no-pair map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    /// Per-dimension moment matching: `(h - mean_h) / std_h * std_r + mean_r`.
    MomentMatching,
    /// The optimal-transport map between the two Gaussians (full covariances).
    GaussianOt,
}

impl Baseline {
    /// Both, in the order the reports list them.
    pub const ALL: [Baseline; 2] = [Baseline::MomentMatching, Baseline::GaussianOt];

    /// The report's key (`baselines.<key>`).
    pub fn key(self) -> &'static str {
        match self {
            Baseline::MomentMatching => "moment_matching",
            Baseline::GaussianOt => "gaussian_ot",
        }
    }

    /// The name a reader sees.
    pub fn title(self) -> &'static str {
        match self {
            Baseline::MomentMatching => "moment matching",
            Baseline::GaussianOt => "Gaussian OT",
        }
    }
}

/// `g(h) = mean_out + A (h - mean_in)` on `d`-dimensional latents.
#[derive(Debug, Clone, PartialEq)]
pub struct AffineMap {
    /// Which baseline this is.
    pub kind: Baseline,
    /// Glove mean, `(d,)`.
    pub mean_in: Vec<f64>,
    /// Robot mean, `(d,)`.
    pub mean_out: Vec<f64>,
    /// `A`, `(d, d)`.
    pub matrix: DMatrix<f64>,
}

impl AffineMap {
    /// Fits `kind` on `(N_h, d)` glove and `(N_r, d)` robot latents, row-major.
    /// Either set empty, or a non-finite value in either, is an error.
    pub fn fit(kind: Baseline, human: &[f32], robot: &[f32], d: usize) -> Result<Self> {
        let (h, r) = (Moments::of(human, d, "glove")?, Moments::of(robot, d, "robot")?);
        let matrix = match kind {
            Baseline::MomentMatching => {
                let ratio = |i: usize| r.cov[(i, i)].max(0.0).sqrt() / h.cov[(i, i)].max(0.0).sqrt().max(MIN_STD);
                DMatrix::from_diagonal(&DVector::from_fn(d, |i, _| ratio(i)))
            }
            Baseline::GaussianOt => {
                let (h_half, h_inv_half) = sqrt_and_inverse(&h.cov);
                let (middle, _) = sqrt_and_inverse(&(&h_half * &r.cov * &h_half));
                &h_inv_half * middle * &h_inv_half
            }
        };
        Ok(Self { kind, mean_in: h.mean.iter().copied().collect(), mean_out: r.mean.iter().copied().collect(), matrix })
    }

    /// `g` of every row of `(N, d)` row-major values.
    pub fn apply(&self, values: &[f32]) -> Vec<f32> {
        let d = self.mean_in.len().max(1);
        let mut out = Vec::with_capacity(values.len());
        let mut centred = DVector::zeros(d);
        for row in values.chunks_exact(d) {
            centred.iter_mut().zip(row.iter().zip(&self.mean_in)).for_each(|(c, (&v, m))| *c = f64::from(v) - m);
            let mapped = &self.matrix * &centred;
            out.extend(mapped.iter().zip(&self.mean_out).map(|(v, m)| (v + m) as f32));
        }
        out
    }
}

/// Both baselines fitted on the same two latent sets, in [`Baseline::ALL`]'s order.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineMaps {
    /// Per-dimension moment matching.
    pub moment_matching: AffineMap,
    /// The Gaussian optimal-transport map.
    pub gaussian_ot: AffineMap,
}

impl BaselineMaps {
    /// Fits both on `(N_h, d)` glove and `(N_r, d)` robot latents, row-major.
    pub fn fit(human: &[f32], robot: &[f32], d: usize) -> Result<Self> {
        let fit = |kind| AffineMap::fit(kind, human, robot, d);
        Ok(Self { moment_matching: fit(Baseline::MomentMatching)?, gaussian_ot: fit(Baseline::GaussianOt)? })
    }

    /// Both, in [`Baseline::ALL`]'s order.
    pub fn all(&self) -> [&AffineMap; 2] {
        [&self.moment_matching, &self.gaussian_ot]
    }
}

/// Mean `(d,)` and population covariance `(d, d)` of a latent set.
struct Moments {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
}

impl Moments {
    fn of(values: &[f32], d: usize, side: &str) -> Result<Self> {
        let n = values.len().checked_div(d).unwrap_or(0);
        if n == 0 {
            return Err(ModelError::config("latents", format!("{side}: none"), "a baseline needs at least one latent"));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let at = format!("{side}: row {}, column {} is {}", i / d, i % d, values[i]);
            return Err(ModelError::config("latents", at, "must be finite"));
        }
        let rows = DMatrix::from_row_iterator(n, d, values.iter().map(|&v| f64::from(v)));
        let mean = rows.row_mean().transpose();
        let centred = DMatrix::from_fn(n, d, |i, j| rows[(i, j)] - mean[j]);
        let cov = centred.tr_mul(&centred) / n as f64;
        Ok(Self { mean, cov })
    }
}

/// `M^1/2` and `M^-1/2` of a symmetric positive semi-definite matrix, its
/// eigenvalues floored at [`MIN_EIGEN`] times their mean.
fn sqrt_and_inverse(m: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let eigen = m.clone().symmetric_eigen();
    let mean = eigen.eigenvalues.mean().max(0.0);
    let floor = (MIN_EIGEN * mean).max(f64::MIN_POSITIVE);
    let values = eigen.eigenvalues.map(|v| v.max(floor));
    let v = &eigen.eigenvectors;
    let with = |f: &dyn Fn(f64) -> f64| v * DMatrix::from_diagonal(&values.map(f)) * v.transpose();
    (with(&f64::sqrt), with(&|x| 1.0 / x.sqrt()))
}

#[cfg(test)]
mod tests {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// `(n, 2)` samples of `x = a z + b`, `z` standard normal-ish (uniform).
    fn sample(n: usize, a: [[f64; 2]; 2], b: [f64; 2], seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .flat_map(|_| {
                let z: [f64; 2] = [rng.random_range(-1.7..1.7), rng.random_range(-1.7..1.7)];
                [0, 1].map(|i| (a[i][0] * z[0] + a[i][1] * z[1] + b[i]) as f32)
            })
            .collect()
    }

    fn moments(values: &[f32]) -> Moments {
        Moments::of(values, 2, "test").unwrap()
    }

    #[test]
    fn both_maps_carry_the_glove_moments_onto_the_robot_ones() {
        let human = sample(4000, [[2.0, 0.0], [0.0, 0.5]], [3.0, -1.0], 1);
        let robot = sample(4000, [[1.0, 0.6], [0.6, 1.0]], [-2.0, 4.0], 2);
        let r = moments(&robot);
        for kind in Baseline::ALL {
            let mapped = moments(&AffineMap::fit(kind, &human, &robot, 2).unwrap().apply(&human));
            for i in 0..2 {
                assert!((mapped.mean[i] - r.mean[i]).abs() < 1e-4, "{kind:?} mean {i}");
                assert!((mapped.cov[(i, i)] - r.cov[(i, i)]).abs() < 1e-3, "{kind:?} variance {i}");
            }
            // Only the full-covariance map matches the correlation as well.
            let off = (mapped.cov[(0, 1)] - r.cov[(0, 1)]).abs();
            assert_eq!(off < 1e-3, kind == Baseline::GaussianOt, "{kind:?} covariance {off}");
        }
    }

    #[test]
    fn gaussian_ot_is_the_symmetric_positive_map() {
        let human = sample(3000, [[1.0, 0.3], [0.0, 0.8]], [0.0, 0.0], 3);
        let robot = sample(3000, [[0.5, 0.0], [0.2, 1.5]], [1.0, 1.0], 4);
        let a = AffineMap::fit(Baseline::GaussianOt, &human, &robot, 2).unwrap().matrix;
        assert!((a[(0, 1)] - a[(1, 0)]).abs() < 1e-9, "{a}");
        assert!(a.clone().symmetric_eigen().eigenvalues.iter().all(|&v| v > 0.0), "{a}");
    }

    #[test]
    fn a_constant_glove_coordinate_maps_to_the_robot_mean() {
        // A dead taxel: the glove's second coordinate never moves.
        let human: Vec<f32> = sample(500, [[1.0, 0.0], [0.0, 0.0]], [0.0, 7.0], 5);
        let robot = sample(500, [[1.0, 0.0], [0.0, 2.0]], [0.0, -3.0], 6);
        let robot_mean = moments(&robot).mean[1];
        for kind in Baseline::ALL {
            let mapped = AffineMap::fit(kind, &human, &robot, 2).unwrap().apply(&human);
            assert!(mapped.iter().all(|v| v.is_finite()), "{kind:?}");
            assert!((moments(&mapped).mean[1] - robot_mean).abs() < 1e-4, "{kind:?}");
            if kind == Baseline::MomentMatching {
                assert!(mapped.chunks_exact(2).all(|p| (f64::from(p[1]) - robot_mean).abs() < 1e-4));
            }
        }
        // One window per side.
        let one = AffineMap::fit(Baseline::GaussianOt, &[1.0, 2.0], &[3.0, 4.0], 2).unwrap();
        assert_eq!(one.apply(&[1.0, 2.0]), vec![3.0, 4.0]);
    }

    #[test]
    fn empty_or_non_finite_latents_are_refused() {
        assert!(AffineMap::fit(Baseline::MomentMatching, &[], &[1.0, 2.0], 2).is_err());
        let err = AffineMap::fit(Baseline::GaussianOt, &[1.0, f32::NAN], &[1.0, 2.0], 2).unwrap_err();
        assert!(err.to_string().contains("glove: row 0, column 1"), "{err}");
    }
}
