//! Encoder configs and their presets (SPEC 1.3).

use serde::{Deserialize, Serialize};
use tactalign_data::Preset;

use crate::error::{ModelError, Result};
use crate::limits::{self, MAX_LAYERS, MAX_WIDTH};
use crate::train::TrainConfig;

/// The tactile encoder and its self-supervised training. Every field has a
/// preset value; see [`EncoderConfig::preset`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// `d`, the latent dimension, the same for both embodiments (paper: shared
    /// latent space; SPEC default 128).
    pub latent_dim: usize,
    /// Transformer width.
    pub d_model: usize,
    /// Attention heads; must divide `d_model`.
    pub n_heads: usize,
    /// Transformer layers of the context (and EMA target) encoder.
    pub n_layers: usize,
    /// Transformer layers of the JEPA predictor.
    pub predictor_layers: usize,
    /// Feed-forward width as a multiple of `d_model`.
    pub ff_mult: usize,
    /// Share of a window's tokens hidden from the context encoder and predicted
    /// (the target blocks).
    pub target_ratio: f64,
    /// Contiguous target blocks per window (in token order: taxel rows for the
    /// skin, frames for the glove).
    pub target_blocks: usize,
    /// EMA momentum of the target encoder at the first step; it rises linearly to
    /// `ema_end` (I-JEPA: 0.996 to 1.0).
    pub ema_start: f64,
    /// EMA momentum at the last step.
    pub ema_end: f64,
    /// Weight of the reconstruction loss (the decoder adapted from Sparsh's online
    /// probe) beside the JEPA loss.
    pub recon_weight: f64,
    /// Hidden width of the reconstruction decoder (two GELU layers).
    pub decoder_hidden: usize,
    /// Window stride when cutting training windows from the recordings, seconds.
    pub stride_secs: f64,
    /// Share of each episode's last frames whose windows are held out for validation.
    pub valid_share: f64,
    /// Optimisation.
    pub train: TrainConfig,
}

impl EncoderConfig {
    /// The named preset.
    pub fn preset(preset: Preset) -> Self {
        let base = Self {
            latent_dim: 128,
            d_model: 64,
            n_heads: 4,
            n_layers: 2,
            predictor_layers: 1,
            ff_mult: 4,
            target_ratio: 0.3,
            target_blocks: 2,
            ema_start: 0.996,
            ema_end: 1.0,
            recon_weight: 1.0,
            decoder_hidden: 256,
            stride_secs: 0.05,
            valid_share: 0.1,
            train: TrainConfig {
                steps: 1500,
                batch_size: 64,
                lr: 5e-4,
                min_lr: 1e-5,
                warmup_steps: 100,
                valid_every: 250,
                save_every: 500,
                ..TrainConfig::default()
            },
        };
        match preset {
            Preset::Tiny => Self {
                latent_dim: 16,
                d_model: 16,
                n_heads: 2,
                n_layers: 1,
                predictor_layers: 1,
                ff_mult: 2,
                decoder_hidden: 32,
                train: TrainConfig {
                    steps: 12,
                    batch_size: 16,
                    warmup_steps: 2,
                    log_every: 2,
                    valid_every: 6,
                    valid_batches: 1,
                    save_every: 4,
                    ..base.train.clone()
                },
                ..base
            },
            Preset::Default => base,
            // Sparsh's ViT-Small-sized encoder.
            Preset::Paper => Self {
                d_model: 384,
                n_heads: 6,
                n_layers: 12,
                predictor_layers: 6,
                decoder_hidden: 512,
                stride_secs: 0.02,
                train: TrainConfig {
                    steps: 50_000,
                    batch_size: 256,
                    lr: 3e-4,
                    warmup_steps: 2000,
                    ..base.train.clone()
                },
                ..base
            },
        }
    }

    /// Refuses values that cannot work, naming the field.
    pub fn validate(&self) -> Result<()> {
        limits::counts(
            "encoder",
            &[
                ("latent_dim", self.latent_dim, MAX_WIDTH),
                ("d_model", self.d_model, MAX_WIDTH),
                ("n_heads", self.n_heads, self.d_model.max(1)),
                ("n_layers", self.n_layers, MAX_LAYERS),
                ("predictor_layers", self.predictor_layers, MAX_LAYERS),
                ("ff_mult", self.ff_mult, 64),
                ("target_blocks", self.target_blocks, 1024),
                ("decoder_hidden", self.decoder_hidden, MAX_WIDTH),
            ],
        )?;
        limits::parameters(
            "encoder",
            limits::transformer_parameters(self.n_layers + self.predictor_layers, self.d_model, self.ff_mult)
                + (self.d_model * self.latent_dim + self.latent_dim * self.decoder_hidden) as f64,
        )?;
        if !self.d_model.is_multiple_of(self.n_heads) {
            return Err(ModelError::config("encoder.n_heads", self.n_heads, "must divide encoder.d_model"));
        }
        let unit = [
            ("target_ratio", self.target_ratio),
            ("ema_start", self.ema_start),
            ("ema_end", self.ema_end),
            ("valid_share", self.valid_share),
        ];
        for (name, value) in unit {
            if !(0.0..=1.0).contains(&value) {
                return Err(ModelError::config(format!("encoder.{name}"), value, "must lie in [0, 1]"));
            }
        }
        if !(self.target_ratio > 0.0 && self.target_ratio < 1.0) {
            return Err(ModelError::config("encoder.target_ratio", self.target_ratio, "must lie strictly in (0, 1)"));
        }
        if !(self.recon_weight.is_finite() && self.recon_weight >= 0.0) {
            return Err(ModelError::config("encoder.recon_weight", self.recon_weight, "must be >= 0"));
        }
        if !(self.stride_secs.is_finite() && self.stride_secs > 0.0) {
            return Err(ModelError::config("encoder.stride_secs", self.stride_secs, "must be positive"));
        }
        self.train.validate("encoder.train")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid() {
        for p in [Preset::Tiny, Preset::Default, Preset::Paper] {
            EncoderConfig::preset(p).validate().unwrap();
        }
    }

    #[test]
    fn heads_must_divide_the_width() {
        let cfg = EncoderConfig { n_heads: 3, ..EncoderConfig::preset(Preset::Tiny) };
        assert!(cfg.validate().unwrap_err().to_string().contains("encoder.n_heads = 3"));
    }
}
