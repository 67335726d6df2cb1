//! Optimisation settings shared by every model, and the learning-rate schedule.

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::limits::{self, MAX_BATCH, MAX_STEPS};

/// How a model is optimised. Defaults are the encoder's `default` preset; each
/// model's presets override what differs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Optimizer steps in the whole run.
    pub steps: usize,
    /// Samples per step.
    pub batch_size: usize,
    /// Peak learning rate, reached at the end of warm-up.
    pub lr: f64,
    /// Learning rate at the last step (cosine floor).
    pub min_lr: f64,
    /// Steps of linear warm-up from 0 to `lr`.
    pub warmup_steps: usize,
    /// AdamW decoupled weight decay. PyTorch's default is 0.01 (burn's 1e-4).
    pub weight_decay: f32,
    /// AdamW epsilon. PyTorch's default 1e-8 (burn's 1e-5).
    pub adam_eps: f32,
    /// Clip each parameter tensor's gradient to this L2 norm; `None` disables.
    pub grad_clip_norm: Option<f32>,
    /// Seed of initialisation and of every step's randomness.
    pub seed: u64,
    /// Steps between `metrics.jsonl` lines and progress-bar updates.
    pub log_every: usize,
    /// Steps between validations; 0 validates only at the end.
    pub valid_every: usize,
    /// Batches of the validation set used per validation (in order, fixed).
    pub valid_batches: usize,
    /// Steps between checkpoints; the last step is always saved.
    pub save_every: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            steps: 2000,
            batch_size: 256,
            lr: 1e-3,
            min_lr: 1e-5,
            warmup_steps: 100,
            weight_decay: 0.01,
            adam_eps: 1e-8,
            grad_clip_norm: Some(1.0),
            seed: 0,
            log_every: 10,
            valid_every: 250,
            valid_batches: 4,
            save_every: 500,
        }
    }
}

impl TrainConfig {
    /// Refuses values that cannot work; `prefix` names the config section.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        limits::counts(
            prefix,
            &[
                ("steps", self.steps, MAX_STEPS),
                ("batch_size", self.batch_size, MAX_BATCH),
                ("log_every", self.log_every, usize::MAX),
                ("valid_batches", self.valid_batches, usize::MAX),
                ("save_every", self.save_every, usize::MAX),
            ],
        )?;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(ModelError::config(format!("{prefix}.lr"), self.lr, "must be finite and positive"));
        }
        if !(self.min_lr.is_finite() && (0.0..=self.lr).contains(&self.min_lr)) {
            return Err(ModelError::config(format!("{prefix}.min_lr"), self.min_lr, "must lie in [0, lr]"));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(ModelError::config(format!("{prefix}.weight_decay"), self.weight_decay, "must be >= 0"));
        }
        if !(self.adam_eps.is_finite() && self.adam_eps > 0.0) {
            return Err(ModelError::config(format!("{prefix}.adam_eps"), self.adam_eps, "must be positive"));
        }
        if let Some(c) = self.grad_clip_norm
            && !(c.is_finite() && c > 0.0)
        {
            return Err(ModelError::config(format!("{prefix}.grad_clip_norm"), c, "must be positive"));
        }
        Ok(())
    }
}

/// Learning rate of the step that follows `step` completed steps: linear warm-up
/// to `lr` over `warmup_steps`, then half a cosine down to `min_lr` at the last
/// step.
pub fn lr_at(cfg: &TrainConfig, step: usize) -> f64 {
    if step < cfg.warmup_steps {
        return cfg.lr * (step + 1) as f64 / cfg.warmup_steps as f64;
    }
    let decay_steps = cfg.steps.saturating_sub(cfg.warmup_steps).max(1);
    let progress = ((step - cfg.warmup_steps) as f64 / decay_steps as f64).min(1.0);
    cfg.min_lr + 0.5 * (cfg.lr - cfg.min_lr) * (1.0 + (std::f64::consts::PI * progress).cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_warms_up_then_decays_to_the_floor() {
        let cfg = TrainConfig { steps: 110, warmup_steps: 10, lr: 1.0, min_lr: 0.1, ..TrainConfig::default() };
        assert!((lr_at(&cfg, 0) - 0.1).abs() < 1e-12);
        assert!((lr_at(&cfg, 9) - 1.0).abs() < 1e-12);
        assert!((lr_at(&cfg, 10) - 1.0).abs() < 1e-12);
        // Half-way through the decay: the mean of peak and floor.
        assert!((lr_at(&cfg, 60) - 0.55).abs() < 1e-12);
        assert!((lr_at(&cfg, 110) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn bad_values_name_their_field() {
        let cfg = TrainConfig { batch_size: 0, ..TrainConfig::default() };
        let err = cfg.validate("encoder.train").unwrap_err().to_string();
        assert!(err.contains("encoder.train.batch_size"), "{err}");
        let cfg = TrainConfig { min_lr: 1.0, lr: 0.1, ..TrainConfig::default() };
        assert!(cfg.validate("t").unwrap_err().to_string().contains("t.min_lr"));
    }
}
