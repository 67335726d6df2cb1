//! ACT: the action chunking transformer with a CVAE (Zhao et al. 2023; LeRobot's
//! `ACTPolicy` is the reference for the details).
//!
//! ```text
//! training only:  [CLS, proprio, a_1 .. a_C] ─► VAE encoder ─► CLS ─► (mu, log sigma^2) ─► z
//! policy:         [z, proprio, tactile_1 .. tactile_F] ─► encoder ─► memory
//!                 C learned queries ─► decoder (cross-attends to memory) ─► a_1 .. a_C
//! ```
//!
//! Loss: L1 between predicted and demonstrated chunks over the non-padded steps
//! (steps past an episode's end are padding), plus `kl_weight` times the KL
//! divergence of `N(mu, sigma^2)` from `N(0, 1)` (summed over `z`, mean over the
//! batch). At inference `z = 0`, the prior's mean.
//!
//! Differences from LeRobot's ACT, all deliberate: pre-norm layers (as our
//! encoders), no dropout (exact resume), no image backbone (the observation is
//! already a few tokens), learned positional embeddings throughout, and the L1
//! term averaged over the valid steps only.

use burn::module::{Initializer, Module, Param};
use burn::nn::transformer::{
    TransformerDecoder, TransformerDecoderConfig, TransformerDecoderInput, TransformerEncoder,
    TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::policy::PolicyConfig;
use crate::train::{Objective, StepOutput};

/// What the policy sees and does, in numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActDims {
    /// Proprioception: the policy's fingertip positions and, for wrist tasks, the
    /// wrist rotation vector: `F * 3 (+ 3)`.
    pub proprio: usize,
    /// Tactile tokens `F`, one per fingertip the policy reads (0 without tactile input).
    pub fingers: usize,
    /// Tactile latent dimension `d` (ignored without tactile input).
    pub latent: usize,
    /// Action dimension `A`.
    pub action: usize,
}

#[derive(Debug, Clone, Copy)]
struct Settings {
    kl_weight: f64,
    latent_dim: usize,
}

fn encoder(cfg: &PolicyConfig, layers: usize, device: &Device) -> TransformerEncoder {
    TransformerEncoderConfig::new(cfg.d_model, cfg.d_model * cfg.ff_mult, cfg.n_heads, layers)
        .with_dropout(0.0)
        .with_norm_first(true)
        .init(device)
}

fn embedding(shape: [usize; 3], device: &Device) -> Param<Tensor<3>> {
    Initializer::Normal { mean: 0.0, std: 0.02 }.init(shape, device)
}

/// The CVAE's encoder of demonstrated chunks (used in training only).
#[derive(Module, Debug)]
pub struct VaeEncoder {
    /// The CLS token, `(1, 1, D)`.
    pub cls: Param<Tensor<3>>,
    /// Proprioception to a token.
    pub proprio: Linear,
    /// Each action to a token.
    pub action: Linear,
    /// Positional embeddings of `[CLS, proprio, a_1 .. a_C]`, `(1, 2 + C, D)`.
    pub pos: Param<Tensor<3>>,
    /// The transformer.
    pub blocks: TransformerEncoder,
    /// CLS feature to `(mu, log sigma^2)`.
    pub head: Linear,
}

impl VaeEncoder {
    /// # Shapes
    /// - `proprio`: `(B, P)`; `actions`: `(B, C, A)`; `pad`: `(B, C)`, true past the episode
    /// - output: `mu` and `log sigma^2`, each `(B, z)`
    pub fn forward(&self, proprio: Tensor<2>, actions: Tensor<3>, pad: Tensor<2, Bool>) -> (Tensor<2>, Tensor<2>) {
        let [batch, chunk, _] = actions.dims();
        let [_, _, d] = self.cls.dims();
        let n = chunk + 2;
        let device = proprio.device();
        let tokens = Tensor::cat(
            vec![
                self.cls.val().expand([batch, 1, d]),
                self.proprio.forward(proprio).reshape([batch, 1, d]),
                self.action.forward(actions),
            ],
            1,
        ) + self.pos.val().expand([batch, n, d]);
        let keep = Tensor::<2, Bool>::from_bool(TensorData::new(vec![false; batch * 2], [batch, 2]), &device);
        let mask = Tensor::cat(vec![keep, pad], 1);
        let out = self.blocks.forward(TransformerEncoderInput::new(tokens).mask_pad(mask));
        let stats = self.head.forward(out.slice([0..batch, 0..1, 0..d]).reshape([batch, d]));
        let [_, two_z] = stats.dims();
        let z = two_z / 2;
        (stats.clone().slice([0..batch, 0..z]), stats.slice([0..batch, z..two_z]))
    }
}

/// The policy network.
#[derive(Module, Debug)]
pub struct Act {
    /// The CVAE encoder (training only).
    pub vae: VaeEncoder,
    /// `z` to a token.
    pub latent: Linear,
    /// Proprioception to a token.
    pub proprio: Linear,
    /// Each fingertip's tactile latent to a token (absent without tactile input).
    pub tactile: Option<Linear>,
    /// Positional embeddings of `[z, proprio, tactile_1 .. tactile_F]`.
    pub pos: Param<Tensor<3>>,
    /// The observation encoder.
    pub blocks: TransformerEncoder,
    /// Normalises the encoder's output (pre-norm stacks end unnormalised).
    pub norm: LayerNorm,
    /// One learned query per chunk step, `(1, C, D)`.
    pub queries: Param<Tensor<3>>,
    /// The action decoder.
    pub decoder: TransformerDecoder,
    /// Normalises the decoder's output.
    pub decoder_norm: LayerNorm,
    /// Decoder features to actions.
    pub head: Linear,
    #[module(skip)]
    settings: Settings,
}

impl Act {
    /// A freshly initialised policy.
    pub fn new(cfg: &PolicyConfig, dims: ActDims, device: &Device) -> Self {
        let d = cfg.d_model;
        let vae = VaeEncoder {
            cls: embedding([1, 1, d], device),
            proprio: LinearConfig::new(dims.proprio, d).init(device),
            action: LinearConfig::new(dims.action, d).init(device),
            pos: embedding([1, cfg.chunk + 2, d], device),
            blocks: encoder(cfg, cfg.vae_layers, device),
            head: LinearConfig::new(d, 2 * cfg.latent_dim).init(device),
        };
        Self {
            vae,
            latent: LinearConfig::new(cfg.latent_dim, d).init(device),
            proprio: LinearConfig::new(dims.proprio, d).init(device),
            tactile: (dims.fingers > 0).then(|| LinearConfig::new(dims.latent, d).init(device)),
            pos: embedding([1, 2 + dims.fingers, d], device),
            blocks: encoder(cfg, cfg.encoder_layers, device),
            norm: LayerNormConfig::new(d).init(device),
            queries: embedding([1, cfg.chunk, d], device),
            decoder: TransformerDecoderConfig::new(d, d * cfg.ff_mult, cfg.n_heads, cfg.decoder_layers)
                .with_dropout(0.0)
                .with_norm_first(true)
                .init(device),
            decoder_norm: LayerNormConfig::new(d).init(device),
            head: LinearConfig::new(d, dims.action).init(device),
            settings: Settings { kl_weight: cfg.kl_weight, latent_dim: cfg.latent_dim },
        }
    }

    /// The chunk for style variable `z`.
    ///
    /// # Shapes
    /// - `z`: `(B, z)`; `proprio`: `(B, P)`; `tactile`: `(B, F, d)`
    /// - output: `(B, C, A)`, normalised actions
    pub fn forward(&self, z: Tensor<2>, proprio: Tensor<2>, tactile: Option<Tensor<3>>) -> Tensor<3> {
        let [batch, _] = proprio.dims();
        let [_, chunk, d] = self.queries.dims();
        let mut tokens =
            vec![self.latent.forward(z).reshape([batch, 1, d]), self.proprio.forward(proprio).reshape([batch, 1, d])];
        if let (Some(proj), Some(tactile)) = (&self.tactile, tactile) {
            tokens.push(proj.forward(tactile));
        }
        let tokens = Tensor::cat(tokens, 1);
        let [_, n, _] = tokens.dims();
        let tokens = tokens + self.pos.val().slice([0..1, 0..n, 0..d]).expand([batch, n, d]);
        let memory = self.norm.forward(self.blocks.forward(TransformerEncoderInput::new(tokens)));
        let queries = self.queries.val().expand([batch, chunk, d]);
        let out = self.decoder.forward(TransformerDecoderInput::new(queries, memory));
        self.head.forward(self.decoder_norm.forward(out))
    }

    /// The chunk at the prior's mean `z = 0` (inference).
    ///
    /// # Shapes
    /// - `proprio`: `(B, P)`; `tactile`: `(B, F, d)`
    /// - output: `(B, C, A)`, normalised actions
    pub fn act(&self, proprio: Tensor<2>, tactile: Option<Tensor<3>>) -> Tensor<3> {
        let [batch, _] = proprio.dims();
        let z = Tensor::zeros([batch, self.settings.latent_dim], &proprio.device());
        self.forward(z, proprio, tactile)
    }

    /// Whether the policy takes tactile tokens.
    pub fn uses_tactile(&self) -> bool {
        self.tactile.is_some()
    }
}

/// One training batch, normalised.
pub struct ActBatch {
    /// `(B, P)`.
    pub proprio: Tensor<2>,
    /// `(B, F, d)`, or `None` without tactile input.
    pub tactile: Option<Tensor<3>>,
    /// Demonstrated chunks, `(B, C, A)`.
    pub actions: Tensor<3>,
    /// True at chunk steps past the episode's end, `(B, C)`.
    pub pad: Tensor<2, Bool>,
}

impl Objective for Act {
    type Batch = ActBatch;

    fn forward_loss(&self, batch: ActBatch, rng: &mut ChaCha8Rng) -> StepOutput {
        let device = batch.proprio.device();
        let [b, c, a] = batch.actions.dims();
        let (mu, log_var) = self.vae.forward(batch.proprio.clone(), batch.actions.clone(), batch.pad.clone());
        let z_dim = self.settings.latent_dim;
        let eps: Vec<f32> = (0..b * z_dim).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
        let eps = Tensor::<2>::from_data(TensorData::new(eps, [b, z_dim]), &device);
        let z = mu.clone() + log_var.clone().mul_scalar(0.5).exp() * eps;
        let predicted = self.forward(z, batch.proprio, batch.tactile);

        let valid = batch.pad.bool_not().float().reshape([b, c, 1]).expand([b, c, a]);
        let count = valid.clone().sum().clamp_min(1.0);
        let l1 = ((predicted - batch.actions).abs() * valid).sum() / count;
        let kl = (log_var.clone().exp() + mu.square() - log_var).sub_scalar(1.0).mul_scalar(0.5).sum_dim(1).mean();
        let loss = l1.clone() + kl.clone().mul_scalar(self.settings.kl_weight);
        StepOutput { loss, parts: vec![("l1", l1), ("kl", kl)] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tactalign_data::Preset;

    #[test]
    fn chunks_have_the_configured_shape_with_and_without_tactile() {
        let device = Device::flex();
        let cfg = PolicyConfig::preset(Preset::Tiny);
        for fingers in [0, 4] {
            let dims = ActDims { proprio: 15, fingers, latent: 8, action: 6 };
            let act = Act::new(&cfg, dims, &device);
            let tactile = (fingers > 0).then(|| Tensor::<3>::zeros([3, fingers, 8], &device));
            let out = act.act(Tensor::zeros([3, 15], &device), tactile);
            assert_eq!(out.dims(), [3, cfg.chunk, 6]);
            assert_eq!(act.uses_tactile(), fingers > 0);
        }
    }

    #[test]
    fn padded_steps_do_not_change_the_loss() {
        let device = Device::flex().autodiff();
        let cfg = PolicyConfig::preset(Preset::Tiny);
        let act = Act::new(&cfg, ActDims { proprio: 3, fingers: 0, latent: 1, action: 2 }, &device);
        let (b, c) = (2, cfg.chunk);
        let pad: Vec<bool> = (0..b * c).map(|i| i % c >= c / 2).collect();
        let loss_with = |fill: f32| {
            let actions: Vec<f32> = (0..b * c * 2).map(|i| if (i / 2) % c >= c / 2 { fill } else { 0.1 }).collect();
            let batch = ActBatch {
                proprio: Tensor::zeros([b, 3], &device),
                tactile: None,
                actions: Tensor::from_data(TensorData::new(actions, [b, c, 2]), &device),
                pad: Tensor::from_bool(TensorData::new(pad.clone(), [b, c]), &device),
            };
            let out = act.forward_loss(batch, &mut crate::train::step_rng(0, 1));
            out.parts[0].1.clone().into_scalar::<f32>()
        };
        // The VAE sees padded actions only through masked attention, the L1 term not at all.
        assert!((loss_with(0.0) - loss_with(100.0)).abs() < 1e-5);
    }
}
