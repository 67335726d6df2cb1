//! Self-supervised training of a [`TactileEncoder`]: JEPA-style masked latent
//! prediction plus an online reconstruction decoder (paper Sec. "Tactile
//! Self-supervised Learning"; I-JEPA, Assran et al. 2023; Sparsh's online probe).
//!
//! One step on a batch of normalised windows `x`:
//! 1. per window, hide `target_blocks` contiguous blocks of tokens
//!    (`target_ratio` of them) from the context encoder;
//! 2. the EMA target encoder sees the whole window; its token features,
//!    layer-normalised without affine parameters, are the regression targets;
//! 3. the predictor gets the context features with a learned mask token (plus the
//!    token's position) at every hidden position and regresses the targets there:
//!    `loss_jepa = mean over hidden tokens of |pred - target|^2 / d_model`;
//! 4. the pooled latent of the whole window feeds a decoder that reconstructs the
//!    window: `loss_recon = mean |decoder(encoder(x)) - x|^2`;
//! 5. `loss = loss_jepa + recon_weight * loss_recon`; after the optimizer step the
//!    target encoder moves towards the online one by EMA.

use burn::module::{Initializer, Module, ModuleMapper, ModuleVisitor, Param};
use burn::nn::transformer::{TransformerEncoder, TransformerEncoderInput};
use burn::nn::{Gelu, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::encoder::EncoderConfig;
use crate::encoder::model::{TactileEncoder, transformer};
use crate::encoder::tokens::TokenLayout;
use crate::train::{Objective, StepOutput};

/// Regresses the target features of hidden tokens from the visible ones.
#[derive(Module, Debug)]
pub struct Predictor {
    /// Stands in for every hidden token, `(1, 1, d_model)`.
    pub mask_token: Param<Tensor<3>>,
    /// The transformer.
    pub blocks: TransformerEncoder,
    /// Output normalisation.
    pub norm: LayerNorm,
    /// Output projection.
    pub proj: Linear,
}

/// Reconstructs a window from its latent (two GELU layers).
#[derive(Module, Debug)]
pub struct Decoder {
    /// `d` to hidden.
    pub input: Linear,
    /// Hidden to hidden.
    pub hidden: Linear,
    /// Hidden to `W * n * 3`.
    pub output: Linear,
    /// Activation.
    pub act: Gelu,
}

impl Decoder {
    /// # Shapes
    /// - `latent`: `(B, d)`
    /// - output: `(B, W * n * 3)`
    pub fn forward(&self, latent: Tensor<2>) -> Tensor<2> {
        let h = self.act.forward(self.input.forward(latent));
        let h = self.act.forward(self.hidden.forward(h));
        self.output.forward(h)
    }
}

/// Masking, EMA and loss weights of a [`Jepa`] (copied from the config).
#[derive(Debug, Clone)]
struct Settings {
    n_tokens: usize,
    target_ratio: f64,
    target_blocks: usize,
    ema_start: f64,
    ema_end: f64,
    recon_weight: f64,
}

/// The encoder with everything its self-supervised training needs. Tensor names
/// in `model.safetensors` start with `online.` (the encoder used downstream),
/// `target.`, `predictor.` and `decoder.`.
#[derive(Module, Debug)]
pub struct Jepa {
    /// The encoder being trained; the one used downstream.
    pub online: TactileEncoder,
    /// Its EMA copy, which provides the regression targets; never gets gradients.
    pub target: TactileEncoder,
    /// The JEPA predictor.
    pub predictor: Predictor,
    /// The reconstruction decoder.
    pub decoder: Decoder,
    #[module(skip)]
    settings: Settings,
}

impl Jepa {
    /// A freshly initialised model; the target starts as a copy of the online
    /// encoder.
    pub fn new(cfg: &EncoderConfig, layout: &TokenLayout, device: &Device) -> Self {
        let online = TactileEncoder::new(cfg, layout, device);
        // Separate parameters (own ids), then the online values copied in.
        let target = ema_update(TactileEncoder::new(cfg, layout, device), &online, 0.0).no_grad();
        let predictor = Predictor {
            mask_token: Initializer::Normal { mean: 0.0, std: 0.02 }.init([1, 1, cfg.d_model], device),
            blocks: transformer(cfg, cfg.predictor_layers, device),
            norm: LayerNormConfig::new(cfg.d_model).init(device),
            proj: LinearConfig::new(cfg.d_model, cfg.d_model).init(device),
        };
        let decoder = Decoder {
            input: LinearConfig::new(cfg.latent_dim, cfg.decoder_hidden).init(device),
            hidden: LinearConfig::new(cfg.decoder_hidden, cfg.decoder_hidden).init(device),
            output: LinearConfig::new(cfg.decoder_hidden, layout.window_len()).init(device),
            act: Gelu::new(),
        };
        let settings = Settings {
            n_tokens: layout.n_tokens(),
            target_ratio: cfg.target_ratio,
            target_blocks: cfg.target_blocks,
            ema_start: cfg.ema_start,
            ema_end: cfg.ema_end,
            recon_weight: cfg.recon_weight,
        };
        Self { online, target, predictor, decoder, settings }
    }

    /// Reconstruction of each window from its latent.
    ///
    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`, normalised
    /// - output: `(B, W * n * 3)`
    pub fn reconstruct(&self, windows: Tensor<2>) -> Tensor<2> {
        self.decoder.forward(self.online.forward(windows))
    }
}

impl Objective for Jepa {
    type Batch = Tensor<2>;

    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`, normalised
    fn forward_loss(&self, windows: Tensor<2>, rng: &mut ChaCha8Rng) -> StepOutput {
        let device = windows.device();
        let [batch, _] = windows.dims();
        let s = &self.settings;
        let n = s.n_tokens;
        let hidden: Vec<bool> = (0..batch).flat_map(|_| target_mask(n, s.target_ratio, s.target_blocks, rng)).collect();
        let hidden = Tensor::<2, Bool>::from_bool(TensorData::new(hidden, [batch, n]), &device);

        let target = layer_norm(self.target.features(windows.clone(), None)).detach(); // (B, N, D)
        let [_, _, d_model] = target.dims();
        let context = self.online.features(windows.clone(), Some(hidden.clone())); // (B, N, D)
        let queries =
            (self.predictor.mask_token.val() + self.online.embed.positions(&device)).expand([batch, n, d_model]);
        let hidden_3d = hidden.clone().reshape([batch, n, 1]).expand([batch, n, d_model]);
        let tokens = context.mask_where(hidden_3d, queries);
        let predicted = self.predictor.blocks.forward(TransformerEncoderInput::new(tokens));
        let predicted = self.predictor.proj.forward(self.predictor.norm.forward(predicted));
        let weight = hidden.float(); // (B, N)
        let squared = (predicted - target).square().mean_dim(2).reshape([batch, n]);
        let loss_jepa = (squared * weight.clone()).sum() / weight.sum();

        let loss_recon = (self.reconstruct(windows.clone()) - windows).square().mean();
        let loss = loss_jepa.clone() + loss_recon.clone().mul_scalar(s.recon_weight);
        StepOutput { loss, parts: vec![("loss_jepa", loss_jepa), ("loss_recon", loss_recon)] }
    }

    fn after_step(mut self, progress: f64) -> Self {
        let s = &self.settings;
        let momentum = s.ema_start + (s.ema_end - s.ema_start) * progress;
        self.target = ema_update(self.target, &self.online, momentum);
        self
    }
}

/// Layer normalisation over the last axis without affine parameters.
fn layer_norm(x: Tensor<3>) -> Tensor<3> {
    let (var, mean) = x.clone().var_mean_bias(2);
    (x - mean) / (var + 1e-6).sqrt()
}

/// `target <- momentum * target + (1 - momentum) * online`, parameter by
/// parameter (both have the same structure, so visiting order matches).
fn ema_update(target: TactileEncoder, online: &TactileEncoder, momentum: f64) -> TactileEncoder {
    struct Collect(Vec<Tensor<1>>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.push(param.val().detach().flatten::<1>(0, D - 1));
        }
    }
    struct Blend {
        online: std::vec::IntoIter<Tensor<1>>,
        momentum: f64,
    }
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let Some(online) = self.online.next() else { return param };
            let m = self.momentum;
            param.map(|t| {
                let shape = t.shape();
                (t.mul_scalar(m) + online.reshape(shape).mul_scalar(1.0 - m)).detach()
            })
        }
    }
    let mut collect = Collect(Vec::new());
    online.visit(&mut collect);
    target.map(&mut Blend { online: collect.0.into_iter(), momentum })
}

/// Which of `n` tokens are hidden: `blocks` contiguous runs (in token order) of
/// about `ratio * n` tokens in all, placed at random; at least one token stays
/// visible and at least one is hidden.
pub fn target_mask(n: usize, ratio: f64, blocks: usize, rng: &mut ChaCha8Rng) -> Vec<bool> {
    let mut hidden = vec![false; n];
    if n < 2 {
        return hidden;
    }
    let total = ((ratio * n as f64).round() as usize).clamp(1, n - 1);
    let blocks = blocks.clamp(1, total);
    for b in 0..blocks {
        // Split `total` into near-equal block lengths.
        let len = total / blocks + usize::from(b < total % blocks);
        let start = rng.random_range(0..=n - len);
        hidden[start..start + len].iter_mut().for_each(|h| *h = true);
    }
    if hidden.iter().all(|&h| h) {
        let keep = rng.random_range(0..n);
        hidden[keep] = false;
    }
    hidden
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    #[test]
    fn masks_hide_contiguous_blocks_and_keep_context() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let mask = target_mask(30, 0.3, 2, &mut rng);
            let hidden = mask.iter().filter(|&&h| h).count();
            assert!((5..=9).contains(&hidden), "{hidden}");
            let runs = mask.windows(2).filter(|w| !w[0] && w[1]).count() + usize::from(mask[0]);
            assert!((1..=2).contains(&runs), "{mask:?}");
        }
        // Nine glove tokens, a third hidden.
        let mask = target_mask(9, 0.3, 1, &mut rng);
        assert_eq!(mask.iter().filter(|&&h| h).count(), 3);
        assert!(target_mask(2, 0.9, 4, &mut rng).iter().any(|&h| !h));
    }

    #[test]
    fn ema_moves_the_target_towards_the_online_encoder() {
        let device = Device::flex();
        let cfg = EncoderConfig::preset(tactalign_data::Preset::Tiny);
        let layout = TokenLayout { frames: 3, taxels: 1, taxel_pos_in_fingertip_m: vec![[0.0; 3]] };
        let a = TactileEncoder::new(&cfg, &layout, &device);
        let b = TactileEncoder::new(&cfg, &layout, &device);
        let value = |e: &TactileEncoder| e.pool.proj.weight.val().into_data().try_to_vec::<f32>().unwrap();
        let (va, vb) = (value(&a), value(&b));
        let mixed = value(&ema_update(b, &a, 0.75));
        for ((m, x), y) in mixed.iter().zip(&va).zip(&vb) {
            assert!((m - (0.75 * y + 0.25 * x)).abs() < 1e-6);
        }
    }
}
