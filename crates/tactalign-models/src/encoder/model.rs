//! The tactile encoder: tokens, a transformer, and cross-attention pooling with
//! one learnable query to a latent of dimension `d` (paper Sec. "Tactile
//! Self-supervised Learning", Fig. 2 left).

use burn::module::{Initializer, Module, Param};
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::transformer::{TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor};

use crate::encoder::EncoderConfig;
use crate::encoder::tokens::{TokenEmbed, TokenLayout};

/// A pre-norm transformer stack without dropout (the JEPA encoders use none).
pub(crate) fn transformer(cfg: &EncoderConfig, n_layers: usize, device: &Device) -> TransformerEncoder {
    TransformerEncoderConfig::new(cfg.d_model, cfg.d_model * cfg.ff_mult, cfg.n_heads, n_layers)
        .with_dropout(0.0)
        .with_norm_first(true)
        .init(device)
}

/// Cross-attention pooling: one learnable query attends over the tokens (the
/// paper's length-1 query, after Santos et al. 2016).
#[derive(Module, Debug)]
pub struct AttentionPool {
    /// The query, `(1, 1, d_model)`.
    pub query: Param<Tensor<3>>,
    /// Query-to-tokens attention.
    pub attn: MultiHeadAttention,
    /// Normalises the pooled token.
    pub norm: LayerNorm,
    /// `d_model` to the latent dimension `d`.
    pub proj: Linear,
}

impl AttentionPool {
    fn new(cfg: &EncoderConfig, device: &Device) -> Self {
        Self {
            query: Initializer::Normal { mean: 0.0, std: 0.02 }.init([1, 1, cfg.d_model], device),
            attn: MultiHeadAttentionConfig::new(cfg.d_model, cfg.n_heads).with_dropout(0.0).init(device),
            norm: LayerNormConfig::new(cfg.d_model).init(device),
            proj: LinearConfig::new(cfg.d_model, cfg.latent_dim).init(device),
        }
    }

    /// # Shapes
    /// - `tokens`: `(B, N, d_model)`
    /// - output: `(B, d)`
    pub fn forward(&self, tokens: Tensor<3>) -> Tensor<2> {
        let [batch, _, d_model] = tokens.dims();
        let query = self.query.val().expand([batch, 1, d_model]);
        let pooled = self.attn.forward(MhaInput::new(query, tokens.clone(), tokens)).context; // (B, 1, D)
        self.proj.forward(self.norm.forward(pooled.reshape([batch, d_model])))
    }
}

/// One embodiment's encoder: window to latent.
#[derive(Module, Debug)]
pub struct TactileEncoder {
    /// Tokens to embeddings.
    pub embed: TokenEmbed,
    /// The transformer.
    pub blocks: TransformerEncoder,
    /// Final normalisation of the token features.
    pub norm: LayerNorm,
    /// Tokens to the latent.
    pub pool: AttentionPool,
}

impl TactileEncoder {
    /// A freshly initialised encoder for windows of `layout`.
    pub fn new(cfg: &EncoderConfig, layout: &TokenLayout, device: &Device) -> Self {
        Self {
            embed: TokenEmbed::new(layout, cfg.d_model, device),
            blocks: transformer(cfg, cfg.n_layers, device),
            norm: LayerNormConfig::new(cfg.d_model).init(device),
            pool: AttentionPool::new(cfg, device),
        }
    }

    /// Token features; tokens where `hidden` is true are left out of attention
    /// (their own outputs are meaningless).
    ///
    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`, normalised
    /// - `hidden`: `(B, N)`
    /// - output: `(B, N, d_model)`
    pub fn features(&self, windows: Tensor<2>, hidden: Option<Tensor<2, Bool>>) -> Tensor<3> {
        let mut input = TransformerEncoderInput::new(self.embed.forward(windows));
        if let Some(hidden) = hidden {
            input = input.mask_pad(hidden);
        }
        self.norm.forward(self.blocks.forward(input))
    }

    /// The latent of each window.
    ///
    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`, normalised
    /// - output: `(B, d)`
    pub fn forward(&self, windows: Tensor<2>) -> Tensor<2> {
        self.pool.forward(self.features(windows, None))
    }
}
