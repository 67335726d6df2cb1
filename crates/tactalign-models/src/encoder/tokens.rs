//! How a 0.1 s tactile window becomes transformer tokens (SPEC 1.2, 1.3).
//!
//! A window is `(W, n, 3)` (frames x taxels x axes), flattened frame-major.
//! - Skin (`n > 1`, robot `10 x 30 x 3`): one token per taxel holding its `W x 3`
//!   values; the token's position is the taxel's position on the fingertip
//!   (`taxel_pos_in_fingertip_m`, scaled to `[-1, 1]`), embedded linearly, so the
//!   encoder knows the curved pad's geometry.
//! - Glove (`n = 1`, `3 x 1 x 3`): a single taxel, so tokens come from time and
//!   axes: one token per (frame, axis) holding one value; its position is the
//!   one-hot frame and one-hot axis, embedded linearly (a learned table).

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// The shape of one embodiment's windows, stored in the encoder's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenLayout {
    /// `W`, frames per window.
    pub frames: usize,
    /// `n`, taxels per fingertip.
    pub taxels: usize,
    /// Taxel positions on the fingertip, metres, sensor frame (`n` entries).
    pub taxel_pos_in_fingertip_m: Vec<[f32; 3]>,
}

impl TokenLayout {
    /// What differs between `self` (found) and `expected`, naming the field
    /// (`None` when they are equal).
    pub fn difference(&self, expected: &TokenLayout) -> Option<String> {
        if self.taxels != expected.taxels {
            return Some(format!("{} taxels per fingertip, expected {}", self.taxels, expected.taxels));
        }
        if self.frames != expected.frames {
            return Some(format!(
                "{} frames per 0.1 s window (another fps), expected {}",
                self.frames, expected.frames
            ));
        }
        let pairs = self.taxel_pos_in_fingertip_m.iter().zip(&expected.taxel_pos_in_fingertip_m);
        pairs
            .enumerate()
            .find(|(_, (a, b))| a != b)
            .map(|(i, (a, b))| format!("tactalign.sensor.taxel_pos_in_fingertip_m[{i}] is {a:?}, expected {b:?}"))
    }

    /// Values in one window, `W * n * 3`.
    pub fn window_len(&self) -> usize {
        self.frames * self.taxels * 3
    }

    fn per_taxel(&self) -> bool {
        self.taxels > 1
    }

    /// `N`, tokens per window: `n` (skin) or `W * 3` (glove).
    pub fn n_tokens(&self) -> usize {
        if self.per_taxel() { self.taxels } else { self.frames * 3 }
    }

    /// Values per token: `W * 3` (skin) or 1 (glove).
    pub fn token_dim(&self) -> usize {
        if self.per_taxel() { self.frames * 3 } else { 1 }
    }

    /// Width of a token's position features: 3 (skin) or `W + 3` (glove).
    pub fn pos_dim(&self) -> usize {
        if self.per_taxel() { 3 } else { self.frames + 3 }
    }

    /// Position features, `(N, pos_dim)` row-major.
    pub fn position_features(&self) -> Vec<f32> {
        if self.per_taxel() {
            let scale = self.taxel_pos_in_fingertip_m.iter().flatten().fold(0.0_f32, |m, v| m.max(v.abs())).max(1e-6);
            self.taxel_pos_in_fingertip_m.iter().flatten().map(|v| v / scale).collect()
        } else {
            let width = self.pos_dim();
            let mut out = vec![0.0; self.n_tokens() * width];
            for frame in 0..self.frames {
                for axis in 0..3 {
                    let row = &mut out[(frame * 3 + axis) * width..][..width];
                    row[frame] = 1.0;
                    row[self.frames + axis] = 1.0;
                }
            }
            out
        }
    }

    /// Cuts windows into tokens.
    ///
    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`
    /// - output: `(B, N, token_dim)`
    pub fn tokens(&self, windows: Tensor<2>) -> Tensor<3> {
        let [batch, _] = windows.dims();
        if self.per_taxel() {
            windows
                .reshape([batch, self.frames, self.taxels, 3])
                .swap_dims(1, 2) // (B, n, W, 3)
                .reshape([batch, self.taxels, self.frames * 3])
        } else {
            windows.reshape([batch, self.frames * 3, 1])
        }
    }
}

/// Token values and positions to `d_model`-wide embeddings.
#[derive(Module, Debug)]
pub struct TokenEmbed {
    /// Token values to `d_model`.
    pub value: Linear,
    /// Position features to `d_model`.
    pub position: Linear,
    #[module(skip)]
    layout: TokenLayout,
}

impl TokenEmbed {
    /// A fresh embedding for `layout`.
    pub fn new(layout: &TokenLayout, d_model: usize, device: &Device) -> Self {
        Self {
            value: LinearConfig::new(layout.token_dim(), d_model).init(device),
            position: LinearConfig::new(layout.pos_dim(), d_model).init(device),
            layout: layout.clone(),
        }
    }

    /// Position embeddings of every token.
    ///
    /// # Shapes
    /// - output: `(1, N, d_model)`
    pub fn positions(&self, device: &Device) -> Tensor<3> {
        let n = self.layout.n_tokens();
        let features = TensorData::new(self.layout.position_features(), [n, self.layout.pos_dim()]);
        self.position.forward(Tensor::<2>::from_data(features, device)).unsqueeze::<3>()
    }

    /// Embedded tokens of `windows`.
    ///
    /// # Shapes
    /// - `windows`: `(B, W * n * 3)`
    /// - output: `(B, N, d_model)`
    pub fn forward(&self, windows: Tensor<2>) -> Tensor<3> {
        let device = windows.device();
        self.value.forward(self.layout.tokens(windows)) + self.positions(&device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skin() -> TokenLayout {
        TokenLayout { frames: 2, taxels: 2, taxel_pos_in_fingertip_m: vec![[0.01, 0.0, 0.0], [0.0, -0.02, 0.0]] }
    }

    #[test]
    fn skin_tokens_are_taxels_holding_their_frames() {
        let device = Device::flex();
        // (W=2, n=2, 3): value = 100 frame + 10 taxel + axis.
        let values: Vec<f32> =
            (0..2).flat_map(|t| (0..2).flat_map(move |k| (0..3).map(move |a| (100 * t + 10 * k + a) as f32))).collect();
        let x = Tensor::<2>::from_data(TensorData::new(values, [1, 12]), &device);
        let tokens = skin().tokens(x).into_data().try_to_vec::<f32>().unwrap();
        // Taxel 1: frame 0 axes, then frame 1 axes.
        assert_eq!(&tokens[6..], &[10.0, 11.0, 12.0, 110.0, 111.0, 112.0]);
        assert_eq!(skin().position_features(), vec![0.5, 0.0, 0.0, 0.0, -1.0, 0.0]);
    }

    #[test]
    fn a_layout_difference_names_the_field_that_differs() {
        assert_eq!(skin().difference(&skin()), None);
        let fewer = TokenLayout { taxels: 1, taxel_pos_in_fingertip_m: vec![[0.01, 0.0, 0.0]], ..skin() };
        assert_eq!(fewer.difference(&skin()).unwrap(), "1 taxels per fingertip, expected 2");
        let faster = TokenLayout { frames: 10, ..skin() };
        assert!(faster.difference(&skin()).unwrap().starts_with("10 frames per 0.1 s window"));
        let moved = TokenLayout { taxel_pos_in_fingertip_m: vec![[0.01, 0.0, 0.0], [0.0, 0.02, 0.0]], ..skin() };
        let says = moved.difference(&skin()).unwrap();
        assert!(says.starts_with("tactalign.sensor.taxel_pos_in_fingertip_m[1] is [0.0, 0.02, 0.0]"), "{says}");
    }

    #[test]
    fn glove_tokens_are_frame_axis_pairs() {
        let glove = TokenLayout { frames: 3, taxels: 1, taxel_pos_in_fingertip_m: vec![[0.0; 3]] };
        assert_eq!((glove.n_tokens(), glove.token_dim(), glove.pos_dim()), (9, 1, 6));
        let features = glove.position_features();
        // Token 5 = frame 1, axis 2.
        assert_eq!(&features[5 * 6..6 * 6], &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    }
}
