//! AdamW with one pass over each parameter tensor.
//!
//! burn's AdamW updates a parameter in about a dozen element-wise operations (the
//! two moments, their bias corrections, the square root, the quotient, the decay
//! and the step), each a pass over memory with a fresh buffer, at every step
//! whatever the batch size. [`FusedAdamW`] computes the same float32 operations
//! in the same order in one pass (the moments in place), so its updates are
//! burn's bit for bit (tested). It keeps burn's state type, so the optimizer state in a checkpoint is
//! the same either way. Gradient clipping stays burn's
//! ([`ModuleOptimizer::with_grad_clipping`]).

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, Flex, backend_extension};
use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::tensor::{DType, Device, Tensor, TensorData};

use super::f32_values;

/// AdamW's first- and second-moment decay rates (burn's and PyTorch's defaults).
const BETAS: (f32, f32) = (0.9, 0.999);

/// AdamW (decoupled weight decay), fused on the Flex backend.
#[derive(Debug, Clone, Copy)]
pub struct FusedAdamW {
    /// Added to the root of the second moment.
    pub epsilon: f32,
    /// Decoupled weight decay per unit learning rate.
    pub weight_decay: f32,
}

impl FusedAdamW {
    /// The whole-module optimizer, with gradient clipping by norm where asked for.
    pub fn init(self, grad_clip_norm: Option<f32>) -> ModuleOptimizer {
        let optimizer = ModuleOptimizer::from(self);
        match grad_clip_norm {
            Some(norm) => optimizer.with_grad_clipping(GradientClippingConfig::Norm(norm).init()),
            None => optimizer,
        }
    }
}

impl Optimizer for FusedAdamW {
    type State<const D: usize> = AdamWState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<AdamWState<D>>,
    ) -> (Tensor<D>, Option<AdamWState<D>>) {
        // Zero moments make the first step burn's first step exactly
        // (`0 * beta + x = x`).
        let (time, moment_1, moment_2) = match state {
            Some(s) => (s.momentum.time + 1, s.momentum.moment_1, s.momentum.moment_2),
            None => (1, grad.zeros_like(), grad.zeros_like()),
        };
        let (beta_1, beta_2) = BETAS;
        let exponent = i32::try_from(time).unwrap_or(i32::MAX);
        let decay = lr * f64::from(self.weight_decay);
        let step = AdamWStep {
            beta_1,
            beta_2,
            epsilon: self.epsilon,
            correction_1: 1.0 - beta_1.powi(exponent),
            correction_2: 1.0 - beta_2.powi(exponent),
            lr: lr as f32,
            keep: (decay != 0.0).then_some((1.0 - decay) as f32),
        };
        let (param, moment_1, moment_2) = <Dispatch as AdamWBackend>::adamw_step(
            tensor.into_dispatch(),
            grad.into_dispatch(),
            moment_1.into_dispatch(),
            moment_2.into_dispatch(),
            step,
        );
        let momentum =
            AdaptiveMomentumState::new(time, Tensor::from_dispatch(moment_1), Tensor::from_dispatch(moment_2));
        (Tensor::from_dispatch(param), Some(AdamWState::new(momentum)))
    }

    fn to_device<const D: usize>(mut state: AdamWState<D>, device: &Device) -> AdamWState<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

/// The constants of one step, float32 as burn applies them.
#[derive(Debug, Clone, Copy)]
pub struct AdamWStep {
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Added to the root of the corrected second moment.
    pub epsilon: f32,
    /// `1 - beta_1^t`.
    pub correction_1: f32,
    /// `1 - beta_2^t`.
    pub correction_2: f32,
    /// The learning rate.
    pub lr: f32,
    /// `1 - lr * weight_decay`, or `None` without decay.
    pub keep: Option<f32>,
}

/// The backend operation: one AdamW step of one parameter tensor.
#[backend_extension(Flex, Cube: cfg(feature = "cuda"))]
pub trait AdamWBackend: Backend {
    /// `(param, moment_1, moment_2)` after one step, all of the parameter's shape.
    fn adamw_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamWStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        composed_step::<Self>(param, grad, moment_1, moment_2, step)
    }
}

#[cfg(feature = "cuda")]
impl AdamWBackend for burn::backend::Cube {}

impl AdamWBackend for Flex {
    fn adamw_step(
        param: FlexTensor,
        grad: FlexTensor,
        moment_1: FlexTensor,
        moment_2: FlexTensor,
        step: AdamWStep,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        if [&param, &grad, &moment_1, &moment_2].iter().any(|t| t.dtype() != DType::F32) {
            return composed_step::<Self>(param, grad, moment_1, moment_2, step);
        }
        // The moments are updated in place (the state owns them); the parameter
        // is still held by the module, so its update goes to a fresh buffer.
        let (mut moment_1, mut moment_2) = (owned(moment_1), owned(moment_2));
        let (param, grad) = (param.to_contiguous(), grad.to_contiguous());
        let n = param.layout().num_elements();
        let (factor_1, factor_2) = (1.0 - step.beta_1, 1.0 - step.beta_2);
        let m = &mut moment_1.storage_mut::<f32>()[..n];
        let v = &mut moment_2.storage_mut::<f32>()[..n];
        let updated: Vec<f32> = f32_values(&param)
            .iter()
            .zip(f32_values(&grad))
            .zip(m.iter_mut().zip(v.iter_mut()))
            .map(|((&p, &g), (m, v))| {
                *m = *m * step.beta_1 + g * factor_1;
                *v = *v * step.beta_2 + g * g * factor_2;
                let delta = (*m / step.correction_1) / ((*v / step.correction_2).sqrt() + step.epsilon);
                let decayed = step.keep.map_or(p, |keep| p * keep);
                decayed - delta * step.lr
            })
            .collect();
        let param = FlexTensor::from_data(TensorData::new(updated, param.layout().shape().clone()));
        (param, moment_1, moment_2)
    }
}

/// `t` contiguous, at offset 0 and the only owner of its buffer (copied if not).
fn owned(t: FlexTensor) -> FlexTensor {
    if t.is_unique() && t.is_contiguous() && t.layout().start_offset() == 0 {
        return t;
    }
    FlexTensor::from_data(TensorData::new(f32_values(&t.to_contiguous()).to_vec(), t.layout().shape().clone()))
}

/// The step from burn's primitives, in burn's AdamW's order (the trait's default).
fn composed_step<B: Backend>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    step: AdamWStep,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let scaled = |t: FloatTensor<B>, s: f32| B::float_mul_scalar(t, s.into());
    let moment_1 = B::float_add(scaled(moment_1, step.beta_1), scaled(grad.clone(), 1.0 - step.beta_1));
    let squared = B::float_mul(grad.clone(), grad);
    let moment_2 = B::float_add(scaled(moment_2, step.beta_2), scaled(squared, 1.0 - step.beta_2));
    let corrected_1 = B::float_div_scalar(moment_1.clone(), step.correction_1.into());
    let corrected_2 = B::float_div_scalar(moment_2.clone(), step.correction_2.into());
    let delta = B::float_div(corrected_1, B::float_add_scalar(B::float_sqrt(corrected_2), step.epsilon.into()));
    let decayed = match step.keep {
        Some(keep) => scaled(param, keep),
        None => param,
    };
    (B::float_sub(decayed, scaled(delta, step.lr)), moment_1, moment_2)
}

#[cfg(test)]
mod tests {
    use burn::nn::{Linear, LinearConfig};
    use burn::optim::{AdamWConfig, GradientsParams};

    use super::*;

    /// Twelve steps of a small linear layer, with and without decay and clipping:
    /// the fused optimizer's weights equal burn's AdamW's bit for bit.
    #[test]
    fn fused_adamw_is_burns_adamw_bit_for_bit() {
        let device = Device::flex().autodiff();
        for (weight_decay, clip) in [(0.0, None), (0.01, Some(1.0))] {
            device.seed(3);
            let start: Linear = LinearConfig::new(6, 5).init(&device);
            let mut burns = AdamWConfig::new()
                .with_epsilon(1e-8)
                .with_weight_decay(weight_decay)
                .with_grad_clipping(clip.map(GradientClippingConfig::Norm))
                .init();
            let mut fused = FusedAdamW { epsilon: 1e-8, weight_decay }.init(clip);
            let (mut a, mut b) = (start.clone(), start.clone());
            for i in 0..12 {
                let x: Vec<f32> = (0..24).map(|j| ((i * 24 + j) % 13) as f32 * 0.3 - 1.7).collect();
                let x = Tensor::<2>::from_data(TensorData::new(x, [4, 6]), &device);
                let grads = |m: &Linear| GradientsParams::from_grads(m.forward(x.clone()).square().sum().backward(), m);
                let (ga, gb) = (grads(&a), grads(&b));
                a = burns.step(1e-2, a, ga);
                b = fused.step(1e-2, b, gb);
            }
            let values = |m: &Linear| -> Vec<f32> {
                let bias = m.bias.as_ref().map(|p| p.val().into_data().iter::<f32>().collect::<Vec<_>>());
                [m.weight.val().into_data().iter::<f32>().collect(), bias.unwrap_or_default()].concat()
            };
            let (va, vb, v0) = (values(&a), values(&b), values(&start));
            assert_eq!(va.len(), 6 * 5 + 5);
            assert!(va.iter().zip(&v0).all(|(x, y)| x != y), "every weight moves");
            assert!(va.iter().zip(&vb).all(|(x, y)| x.to_bits() == y.to_bits()), "{va:?}\n{vb:?}");
        }
    }
}
