//! Exact earth mover's distance (W1) between two point sets of equal size with
//! uniform weights, Euclidean ground cost (SPEC 1.7).
//!
//! With `n` points on each side and weights `1/n`, an optimal transport plan can
//! be taken to be a permutation (Birkhoff–von Neumann: the transport polytope's
//! vertices are permutation matrices), so W1 is the optimal assignment's mean
//! cost, solved exactly by the Jonker–Volgenant algorithm (`lapjv`). Checked
//! against POT's `ot.emd2` in `tests/emd.rs`.

use lapjv::lapjv;

use crate::error::{ModelError, Result};

/// W1 between `a` and `b`, each `(n, dim)` row-major with the same `n`.
pub fn emd(a: &[f32], b: &[f32], dim: usize) -> Result<f64> {
    let n = a.len() / dim.max(1);
    if dim == 0 || a.len() != b.len() || !a.len().is_multiple_of(dim) || n == 0 {
        return Err(ModelError::config(
            "emd",
            format!("{} and {} values of dimension {dim}", a.len(), b.len()),
            "needs two non-empty sets of the same size",
        ));
    }
    let mut cost = ndarray::Array2::<f64>::zeros((n, n));
    for (i, p) in a.chunks_exact(dim).enumerate() {
        for (j, q) in b.chunks_exact(dim).enumerate() {
            cost[[i, j]] = p.iter().zip(q).map(|(x, y)| f64::from(x - y).powi(2)).sum::<f64>().sqrt();
        }
    }
    let (rows, _) = lapjv(&cost).map_err(|e| ModelError::config("emd", n, format!("assignment failed: {e}")))?;
    Ok(rows.iter().enumerate().map(|(i, &j)| cost[[i, j]]).sum::<f64>() / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every permutation of `0..n`.
    fn permutations(n: usize) -> Vec<Vec<usize>> {
        if n == 0 {
            return vec![vec![]];
        }
        let mut out = Vec::new();
        for p in permutations(n - 1) {
            for i in 0..n {
                let mut q = p.clone();
                q.insert(i, n - 1);
                out.push(q);
            }
        }
        out
    }

    #[test]
    fn matches_the_best_permutation() {
        let a: [f32; 12] = [0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 3.0, 1.0, -1.0, 0.5, 2.0, 2.0];
        let b: [f32; 12] = [0.5, 0.5, 2.0, 0.0, 0.0, -1.0, 1.0, 1.0, 4.0, 4.0, -2.0, 0.0];
        let dist = |i: usize, j: usize| {
            f64::from((a[2 * i] - b[2 * j]).powi(2) + (a[2 * i + 1] - b[2 * j + 1]).powi(2)).sqrt()
        };
        let best = permutations(6)
            .iter()
            .map(|p| p.iter().enumerate().map(|(i, &j)| dist(i, j)).sum::<f64>() / 6.0)
            .fold(f64::INFINITY, f64::min);
        assert!((emd(&a, &b, 2).unwrap() - best).abs() < 1e-12);
        assert!(emd(&a, &a, 2).unwrap().abs() < 1e-12);
        assert!(emd(&a, &b[..10], 2).is_err());
    }
}
