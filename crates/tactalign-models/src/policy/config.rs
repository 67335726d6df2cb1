//! The policy's size and training, by preset.

use serde::{Deserialize, Serialize};
use tactalign_data::Preset;

use crate::error::{ModelError, Result};
use crate::limits::{self, MAX_LAYERS, MAX_WIDTH};
use crate::train::TrainConfig;

/// ACT's architecture and training. LeRobot's ACT defaults, for comparison:
/// `dim_model` 512, 8 heads, feed-forward 3200, 4 encoder layers, **1 decoder
/// layer** (the original implementation built 7 but, by a bug, used only the
/// first one's output; LeRobot keeps 1, and so do we), 4 VAE encoder layers,
/// latent 32, KL weight 10, dropout 0.1, lr 1e-5, weight decay 1e-4.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Actions per predicted chunk (SPEC 1.6: 32), at the task's control rate.
    pub chunk: usize,
    /// Frames of proprioception the policy reads, one control period apart,
    /// newest first (1, every preset's: the current frame only, as ACT). More
    /// lets it see where it has been moving; tactile latents stay the current
    /// frame's.
    #[serde(default = "current_frame_only")]
    pub history: usize,
    /// Whether actions are predicted relative to where the hand is when the chunk
    /// is predicted (positions minus the current ones, the wrist rotation from the
    /// current one), standardised per chunk step, instead of as absolute targets
    /// in the robot base frame (false, every preset's, as ACT).
    #[serde(default)]
    pub relative_actions: bool,
    /// Whether human demonstrations are retimed to the robot's pace (the ratio of
    /// the embodiments' mean demonstration durations of the task), so that a human
    /// chunk covers as much of the task as a robot one (false, every preset's: both
    /// at the control rate in their own time, as the paper).
    #[serde(default)]
    pub retime_human: bool,
    /// Whether the policy also reads what only the simulator knows: the object
    /// pose `[6]` and the true contact force of each of its fingertips `[F * 3]`, of
    /// the current frame, appended to its proprioception (false, every preset's).
    /// For diagnosis only (the learnability ladder of `docs/notes/policies.md`): a
    /// real robot observes neither.
    #[serde(default)]
    pub privileged: bool,
    /// Whether a tactile variant reads its tactile latents (true, every preset's;
    /// false: proprioception only, so that a robot-only policy can be measured
    /// without touch, the ladder's lowest rung).
    #[serde(default = "reads_touch")]
    pub tactile: bool,
    /// Transformer width.
    pub d_model: usize,
    /// Attention heads.
    pub n_heads: usize,
    /// Feed-forward width as a multiple of `d_model`.
    pub ff_mult: usize,
    /// Layers of the observation encoder.
    pub encoder_layers: usize,
    /// Layers of the action decoder.
    pub decoder_layers: usize,
    /// Layers of the CVAE's action-sequence encoder (training only).
    pub vae_layers: usize,
    /// Dimension of the CVAE latent `z`.
    pub latent_dim: usize,
    /// Weight of the KL term against the L1 reconstruction.
    pub kl_weight: f64,
    /// Optimisation. Dropout is 0 everywhere, so that a step is a pure function of
    /// the weights, the batch and the step's seed (exact resume).
    pub train: TrainConfig,
}

fn current_frame_only() -> usize {
    1
}

fn reads_touch() -> bool {
    true
}

impl PolicyConfig {
    /// The named preset.
    pub fn preset(preset: Preset) -> Self {
        let train = TrainConfig {
            steps: 2000,
            batch_size: 64,
            lr: 3e-4,
            min_lr: 1e-6,
            warmup_steps: 200,
            weight_decay: 1e-4,
            grad_clip_norm: Some(10.0),
            log_every: 50,
            valid_every: 0,
            save_every: 1000,
            ..TrainConfig::default()
        };
        let act = Self {
            chunk: 32,
            history: 1,
            relative_actions: false,
            retime_human: false,
            privileged: false,
            tactile: true,
            d_model: 64,
            n_heads: 4,
            ff_mult: 4,
            encoder_layers: 2,
            decoder_layers: 1,
            vae_layers: 1,
            latent_dim: 32,
            kl_weight: 10.0,
            train,
        };
        match preset {
            Preset::Tiny => Self {
                d_model: 16,
                n_heads: 2,
                ff_mult: 2,
                encoder_layers: 1,
                vae_layers: 1,
                latent_dim: 4,
                train: TrainConfig {
                    steps: 20,
                    batch_size: 16,
                    warmup_steps: 2,
                    log_every: 5,
                    save_every: 10,
                    ..act.train
                },
                ..act
            },
            Preset::Default => act,
            Preset::Paper => Self {
                d_model: 512,
                n_heads: 8,
                ff_mult: 6,
                encoder_layers: 4,
                vae_layers: 4,
                train: TrainConfig { steps: 50_000, lr: 1e-4, save_every: 10_000, ..act.train },
                ..act
            },
        }
    }

    /// Refuses values that cannot work, naming the field.
    pub fn validate(&self) -> Result<()> {
        limits::counts(
            "policy",
            &[
                ("chunk", self.chunk, 10_000),
                ("history", self.history, 1_000),
                ("d_model", self.d_model, MAX_WIDTH),
                ("n_heads", self.n_heads, self.d_model.max(1)),
                ("ff_mult", self.ff_mult, 64),
                ("encoder_layers", self.encoder_layers, MAX_LAYERS),
                ("decoder_layers", self.decoder_layers, MAX_LAYERS),
                ("vae_layers", self.vae_layers, MAX_LAYERS),
                ("latent_dim", self.latent_dim, MAX_WIDTH),
            ],
        )?;
        let layers = self.encoder_layers + 2 * self.decoder_layers + self.vae_layers;
        limits::parameters(
            "policy",
            limits::transformer_parameters(layers, self.d_model, self.ff_mult) + (self.chunk * self.d_model) as f64,
        )?;
        if !self.d_model.is_multiple_of(self.n_heads) {
            return Err(ModelError::config("policy.n_heads", self.n_heads, "must divide policy.d_model"));
        }
        if !(self.kl_weight.is_finite() && self.kl_weight >= 0.0) {
            return Err(ModelError::config("policy.kl_weight", self.kl_weight, "must be finite and non-negative"));
        }
        self.train.validate("policy.train")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_keep_one_decoder_layer() {
        for preset in [Preset::Tiny, Preset::Default, Preset::Paper] {
            let cfg = PolicyConfig::preset(preset);
            assert!(cfg.validate().is_ok(), "{preset:?}");
            assert_eq!((cfg.chunk, cfg.decoder_layers), (32, 1));
        }
        let bad = PolicyConfig { n_heads: 3, ..PolicyConfig::preset(Preset::Default) };
        assert!(bad.validate().is_err());
    }
}
