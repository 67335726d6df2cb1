//! Per-column standardisation `(v - mean[c]) / std[c]`, with statistics fitted on
//! `(N, width)` row-major values in f64 and a floor on the std. Used for encoder
//! windows (`normalization.json`, channels of one frame), probe features and
//! latents (the flow's `standardizer.json` and `glove_standardizer.json`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// Column means and standard deviations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Standardizer {
    /// Column means.
    pub mean: Vec<f32>,
    /// Column standard deviations (population), at least the floor given to `fit`.
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Statistics of `(N, width)` row-major values; no std below `min_std`.
    /// Each column's statistics are over its finite values (a pose unknown on
    /// some frames); a column with none gets mean 0 and std `min_std`, so its
    /// statistics are always defined.
    pub fn fit(values: &[f32], width: usize, min_std: f32) -> Self {
        let width = width.max(1);
        let mut n = vec![0_u64; width];
        let mut mean = vec![0.0_f64; width];
        let mut sq = vec![0.0_f64; width];
        for row in values.chunks_exact(width) {
            for (((k, m), q), &v) in n.iter_mut().zip(&mut mean).zip(&mut sq).zip(row) {
                if v.is_finite() {
                    *k += 1;
                    *m += f64::from(v);
                    *q += f64::from(v) * f64::from(v);
                }
            }
        }
        let count = |k: u64| k.max(1) as f64;
        let mean: Vec<f64> = mean.iter().zip(&n).map(|(m, &k)| m / count(k)).collect();
        let var = sq.iter().zip(&mean).zip(&n).map(|((q, m), &k)| (q / count(k) - m * m).max(0.0));
        let std = var.map(|v| (v.sqrt() as f32).max(min_std)).collect();
        Self { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    /// Refuses statistics read from `path` unless both have `width` entries, every
    /// mean is finite and every std finite and positive, naming `field` and the
    /// column (a zero std would turn its column into NaN or infinity).
    pub fn check(&self, width: usize, field: &str, path: &Path) -> Result<()> {
        let bad = |reason: String| ModelError::Input { reason: format!("{field}: {reason}"), path: path.into() };
        if self.mean.len() != width || self.std.len() != width {
            return Err(bad(format!("mean/std have {}/{} entries, expected {width}", self.mean.len(), self.std.len())));
        }
        if let Some(c) = self.mean.iter().position(|m| !m.is_finite()) {
            return Err(bad(format!("mean[{c}] is {}; it must be finite", self.mean[c])));
        }
        if let Some(c) = self.std.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(bad(format!("std[{c}] is {}; it must be finite and positive", self.std[c])));
        }
        Ok(())
    }

    /// Standardises whole rows of `values` in place.
    pub fn apply_in_place(&self, values: &mut [f32]) {
        for row in values.chunks_exact_mut(self.mean.len().max(1)) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }

    /// Undoes [`Self::apply_in_place`] on whole rows of `values`.
    pub fn unapply_in_place(&self, values: &mut [f32]) {
        for row in values.chunks_exact_mut(self.mean.len().max(1)) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }

    /// Standardised copy of `values`.
    pub fn apply(&self, values: &[f32]) -> Vec<f32> {
        let mut out = values.to_vec();
        self.apply_in_place(&mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardisation_is_per_column_with_a_floor() {
        // Column 0 alternates 0 and 4 (mean 2, std 2); column 1 is constant.
        let s = Standardizer::fit(&[0.0, 7.0, 4.0, 7.0], 2, 1.0);
        assert_eq!(s.mean, vec![2.0, 7.0]);
        assert_eq!(s.std, vec![2.0, 1.0]);
        assert_eq!(s.apply(&[4.0, 8.0]), vec![1.0, 1.0]);
        assert!(s.check(2, "s", Path::new("s.json")).is_ok());
    }

    #[test]
    fn statistics_are_defined_for_constant_unknown_and_single_rows() {
        // Column 0 unknown on one row of three, column 1 unknown everywhere.
        let s = Standardizer::fit(&[1.0, f32::NAN, f32::NAN, f32::NAN, 3.0, f32::INFINITY], 2, 1e-3);
        assert_eq!((s.mean.clone(), s.std.clone()), (vec![2.0, 0.0], vec![1.0, 1e-3]));
        // One row (a single-frame set): mean is the row, std the floor.
        let one = Standardizer::fit(&[4.0, -2.0], 2, 1e-6);
        assert_eq!((one.mean.clone(), one.std.clone()), (vec![4.0, -2.0], vec![1e-6, 1e-6]));
        // No rows at all.
        let none = Standardizer::fit(&[], 3, 0.5);
        assert_eq!((none.mean.clone(), none.std.clone()), (vec![0.0; 3], vec![0.5; 3]));
        for st in [s, one, none] {
            let w = st.mean.len();
            assert!(st.check(w, "x", Path::new("x.json")).is_ok());
        }
    }

    #[test]
    fn statistics_that_would_make_nan_are_refused_by_column() {
        let path = Path::new("norm.json");
        let good = Standardizer { mean: vec![0.0, 1.0], std: vec![1.0, 2.0] };
        assert!(good.check(3, "x", path).unwrap_err().to_string().contains("expected 3"));
        for (mean, std, says) in [
            (f32::NAN, 1.0, "x: mean[1] is NaN"),
            (1.0, 0.0, "x: std[1] is 0"),
            (1.0, -1.0, "x: std[1] is -1"),
            (1.0, f32::INFINITY, "x: std[1] is inf"),
        ] {
            let s = Standardizer { mean: vec![0.0, mean], std: vec![1.0, std] };
            let err = s.check(2, "x", path).unwrap_err().to_string();
            assert!(err.contains(says) && err.ends_with("(norm.json)"), "{err}");
        }
    }
}
