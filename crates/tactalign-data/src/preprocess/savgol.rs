//! Savitzky–Golay smoothing of pose trajectories (paper App. "Data Post Processing").
//!
//! Each window of `2m + 1` samples is fitted by least squares with a polynomial of
//! degree `p`, and the sample is replaced by the fit's value. Interior samples use
//! the fit centred on them; the first and last `m` samples use the fit of the first
//! and last full window evaluated off-centre (SciPy's `mode="interp"`), so a
//! polynomial of degree `<= p` passes through unchanged everywhere.

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::linalg::solve;

/// Savitzky–Golay parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavgolConfig {
    /// Window length in samples; odd, greater than `polyorder`.
    pub window: usize,
    /// Degree of the fitted polynomial.
    pub polyorder: usize,
}

impl Default for SavgolConfig {
    /// 9 samples, quadratic: 0.3 s of glove frames, 0.09 s of robot frames.
    fn default() -> Self {
        Self { window: 9, polyorder: 2 }
    }
}

impl SavgolConfig {
    /// Refuses even windows and orders the window cannot fit.
    pub fn validate(&self) -> Result<()> {
        if self.window.is_multiple_of(2) || self.window <= self.polyorder {
            return Err(DataError::Shape {
                field: "savgol.window".into(),
                reason: format!("{} must be odd and greater than polyorder {}", self.window, self.polyorder),
            });
        }
        Ok(())
    }

    /// Weights `w` such that the fit of the window `y[0..window]` evaluated at
    /// sample `pos` (0-based within the window) is `sum_i w[i] * y[i]`.
    fn weights_at(&self, pos: usize) -> Vec<f64> {
        let n = self.window;
        let order = self.polyorder + 1;
        let centre = (n / 2) as f64;
        // Vandermonde rows a_i = [1, x_i, x_i^2, ...] with x_i centred on the window.
        let xs: Vec<f64> = (0..n).map(|i| i as f64 - centre).collect();
        let mut ata = vec![vec![0.0_f64; order]; order];
        for &x in &xs {
            for (r, row) in ata.iter_mut().enumerate() {
                for (c, cell) in row.iter_mut().enumerate() {
                    *cell += x.powi((r + c) as i32);
                }
            }
        }
        // Solve (A^T A) c = e(x0) for c; then w_i = a_i . c.
        let x0 = pos as f64 - centre;
        let rhs: Vec<f64> = (0..order).map(|k| x0.powi(k as i32)).collect();
        let coef = solve(ata, rhs);
        xs.iter().map(|&x| (0..order).map(|k| x.powi(k as i32) * coef[k]).sum()).collect()
    }

    /// Smooths `series` (one channel, evenly sampled). Non-finite samples (a
    /// pose tracker that lost the object) stay as they are, and each run of finite
    /// samples between them is smoothed on its own; runs shorter than the window
    /// are left as they are.
    pub fn smooth(&self, series: &[f32]) -> Vec<f32> {
        let mut out = Vec::with_capacity(series.len());
        let mut rest = series;
        while !rest.is_empty() {
            let finite = rest.iter().position(|v| !v.is_finite()).unwrap_or(rest.len());
            out.extend(self.smooth_run(&rest[..finite]));
            let gap = rest[finite..].iter().position(|v| v.is_finite()).unwrap_or(rest.len() - finite);
            out.extend_from_slice(&rest[finite..finite + gap]);
            rest = &rest[finite + gap..];
        }
        out
    }

    /// [`Self::smooth`] on a run of finite samples.
    fn smooth_run(&self, series: &[f32]) -> Vec<f32> {
        let n = self.window;
        if series.len() < n {
            return series.to_vec();
        }
        let half = n / 2;
        let centre = self.weights_at(half);
        let apply = |start: usize, w: &[f64]| -> f32 {
            w.iter().zip(&series[start..start + n]).map(|(wi, &y)| wi * f64::from(y)).sum::<f64>() as f32
        };
        let mut out = Vec::with_capacity(series.len());
        for pos in 0..half {
            out.push(apply(0, &self.weights_at(pos)));
        }
        for t in half..series.len() - half {
            out.push(apply(t - half, &centre));
        }
        let last = series.len() - n;
        for pos in half + 1..n {
            out.push(apply(last, &self.weights_at(pos)));
        }
        out
    }

    /// Smooths every column of a row-major `(T, width)` array in place.
    pub fn smooth_columns(&self, values: &mut [f32], width: usize) {
        if width == 0 {
            return;
        }
        let frames = values.len() / width;
        let mut column = Vec::with_capacity(frames);
        for c in 0..width {
            column.clear();
            column.extend((0..frames).map(|t| values[t * width + c]));
            for (t, v) in self.smooth(&column).into_iter().enumerate() {
                values[t * width + c] = v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_weights_match_the_classic_table() {
        // Savitzky & Golay (1964), quadratic, 5 points: (-3, 12, 17, 12, -3) / 35.
        let cfg = SavgolConfig { window: 5, polyorder: 2 };
        let w = cfg.weights_at(2);
        let expected = [-3.0, 12.0, 17.0, 12.0, -3.0].map(|v: f64| v / 35.0);
        for (a, b) in w.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{w:?}");
        }
    }

    #[test]
    fn quadratic_passes_through_unchanged_including_edges() {
        let cfg = SavgolConfig { window: 7, polyorder: 2 };
        let y: Vec<f32> = (0..20).map(|t| 0.5 * (t * t) as f32 - 3.0 * t as f32 + 1.0).collect();
        let s = cfg.smooth(&y);
        for (a, b) in y.iter().zip(&s) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }

    #[test]
    fn spike_is_spread_by_centre_weights() {
        let cfg = SavgolConfig { window: 5, polyorder: 2 };
        let mut y = vec![0.0_f32; 9];
        y[4] = 35.0;
        let s = cfg.smooth(&y);
        // The impulse response of a symmetric filter is its weights.
        assert_eq!(s[2..7].iter().map(|v| v.round() as i32).collect::<Vec<_>>(), vec![-3, 12, 17, 12, -3]);
    }

    #[test]
    fn short_series_is_left_alone() {
        let cfg = SavgolConfig::default();
        assert_eq!(cfg.smooth(&[1.0, 5.0]), vec![1.0, 5.0]);
    }

    #[test]
    fn even_window_is_refused() {
        assert!(SavgolConfig { window: 4, polyorder: 2 }.validate().is_err());
        assert!(SavgolConfig { window: 3, polyorder: 3 }.validate().is_err());
    }

    #[test]
    fn each_finite_run_is_smoothed_on_its_own() {
        // A quadratic with a tracker gap of 3 frames: the gap stays NaN, every frame
        // around it keeps its value (a quadratic passes through), and a run too short
        // for the window is left as it is.
        let cfg = SavgolConfig { window: 5, polyorder: 2 };
        let mut y: Vec<f32> = (0..24).map(|t| 0.25 * (t * t) as f32 - t as f32).collect();
        let clean = y.clone();
        y[8..11].fill(f32::NAN);
        y[14] = f32::INFINITY;
        let out = cfg.smooth(&y);
        assert_eq!(out.len(), y.len());
        for (t, (o, c)) in out.iter().zip(&clean).enumerate() {
            match t {
                8..=10 => assert!(o.is_nan(), "{t}"),
                14 => assert!(o.is_infinite(), "{t}"),
                _ => assert!((o - c).abs() < 1e-3, "{t}: {o} against {c}"),
            }
        }
        let short = cfg.smooth(&[1.0, f32::NAN, 2.0, 9.0]);
        assert!(short[0] == 1.0 && short[1].is_nan() && short[2..] == [2.0, 9.0], "{short:?}");
    }
}
