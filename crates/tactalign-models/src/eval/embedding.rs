//! The 2-D embedding of the latent plots and of the 2-D EMD (SPEC 1.7): the first
//! two principal components of the points it is fitted on, coordinates scaled so
//! those points fill the unit box.
//!
//! The paper embeds with UMAP; PCA is linear, deterministic and can place new
//! points (the flow's intermediate states, other recordings) in the same
//! coordinates, which is what the flow-over-t figure needs. Its EMD figures are
//! therefore not the paper's UMAP figures, only the same kind of number.

use serde::{Deserialize, Serialize};

/// Power-iteration sweeps per component (the covariance is at most a few hundred
/// dimensions wide; convergence is checked too).
const MAX_ITERATIONS: usize = 1000;

/// A fitted 2-D projection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Embedding2d {
    /// Mean of the fitted points, `(d,)`.
    pub mean: Vec<f64>,
    /// The two principal axes, unit vectors `(d,)` each.
    pub axes: [Vec<f64>; 2],
    /// Share of the fitted points' variance along each axis.
    pub explained: [f64; 2],
    /// Lower corner of the fitted points' bounding box, in component units.
    pub lo: [f64; 2],
    /// Width of that box per axis (at least a tiny positive number).
    pub width: [f64; 2],
}

impl Embedding2d {
    /// Fits the projection on `(N, d)` row-major `values`.
    pub fn fit(values: &[f32], d: usize) -> Self {
        let n = values.len() / d.max(1);
        let mut mean = vec![0.0; d];
        for row in values.chunks_exact(d) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += f64::from(v) / n.max(1) as f64;
            }
        }
        // Covariance (d x d), row-major.
        let mut cov = vec![0.0; d * d];
        let mut centred = vec![0.0; d];
        for row in values.chunks_exact(d) {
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
        let total: f64 = (0..d).map(|i| cov[i * d + i]).sum::<f64>().max(1e-300);
        let first = leading_eigenvector(&cov, d, None);
        let second = leading_eigenvector(&cov, d, Some(&first));
        let variance = |axis: &[f64]| dot(axis, &mat_vec(&cov, d, axis));
        let explained = [variance(&first) / total, variance(&second) / total];
        let mut embedding = Self { mean, axes: [first, second], explained, lo: [0.0; 2], width: [1.0; 2] };
        let raw = embedding.components(values);
        for a in 0..2 {
            let axis = raw.iter().skip(a).step_by(2);
            let (lo, hi) = axis.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
            if lo.is_finite() {
                embedding.lo[a] = lo;
                embedding.width[a] = (hi - lo).max(1e-12);
            }
        }
        embedding
    }

    /// Principal-component coordinates `(N, 2)` of `(N, d)` values, unscaled.
    fn components(&self, values: &[f32]) -> Vec<f64> {
        let d = self.mean.len();
        let mut out = Vec::with_capacity(values.len() / d.max(1) * 2);
        for row in values.chunks_exact(d.max(1)) {
            for axis in &self.axes {
                out.push(row.iter().zip(&self.mean).zip(axis).map(|((&v, m), a)| (f64::from(v) - m) * a).sum());
            }
        }
        out
    }

    /// Unit-box coordinates `(N, 2)` of `(N, d)` values (the fitted points fall
    /// in `[0, 1]^2`, other points may fall outside).
    pub fn project(&self, values: &[f32]) -> Vec<f32> {
        self.components(values)
            .chunks_exact(2)
            .flat_map(|c| [0, 1].map(|a| ((c[a] - self.lo[a]) / self.width[a]) as f32))
            .collect()
    }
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
        let e = Embedding2d::fit(&values, 3);
        let s = 1.0 / 2f64.sqrt();
        assert!((e.axes[0][0] - s).abs() < 1e-6 && (e.axes[0][1] - s).abs() < 1e-6, "{:?}", e.axes[0]);
        assert!(e.axes[1][2].abs() > 1.0 - 1e-6, "{:?}", e.axes[1]);
        assert!(dot(&e.axes[0], &e.axes[1]).abs() < 1e-9);
        assert!(e.explained[0] > e.explained[1] && e.explained[0] + e.explained[1] <= 1.0 + 1e-12);
        // The fitted points fill the unit box.
        let p = e.project(&values);
        let (lo, hi) = p.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
        assert!(lo.abs() < 1e-5 && (hi - 1.0).abs() < 1e-5, "{lo} {hi}");
    }
}
