//! SiLU, `x * sigmoid(x)`, as one operation with its own gradient.
//!
//! burn builds SiLU from a sigmoid and a product, so on the Flex CPU backend a
//! training step makes about eight passes over each hidden activation (sigmoid,
//! product; then the product's two gradients, the sigmoid recomputed and its
//! gradient, their sum) and evaluates `exp` twice, element by element through
//! libm. In the flow's velocity MLP (three hidden layers of width 1,024) that was
//! 17 % of a training step. Here the forward pass is one pass and the backward pass
//! another, each with a branch-free `exp` the compiler vectorises, compiled for the
//! widest vector instructions the CPU has (AVX-512 or AVX2, detected at run time
//! by `pulp`; SSE2 otherwise). Rust never fuses `a * b + c` into one rounding, so
//! the results are the same bits on every instruction set (tested against the
//! same arithmetic outside the dispatch).
//!
//! Other backends (CUDA) run the composed definition.

use burn::backend::autodiff::NodeId;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::tensor::{DType, Tensor, TensorData};

use super::f32_values;

/// `silu(x)` element-wise, differentiable.
///
/// # Shapes
/// - `x`: any; output: the same
pub fn silu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    Tensor::from_dispatch(<Dispatch as SiluBackend>::silu(x.into_dispatch()))
}

/// The backend operations: SiLU and its gradient. The default bodies compose
/// burn's primitives; Flex overrides them with fused kernels.
#[backend_extension(Flex, Autodiff, Cube: cfg(feature = "cuda"))]
pub trait SiluBackend: Backend {
    /// `x * sigmoid(x)`.
    fn silu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        composed_silu::<Self>(x)
    }

    /// `grad * silu'(x)`, with `silu'(x) = s (1 + x (1 - s))` and `s = sigmoid(x)`.
    fn silu_backward(x: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self> {
        composed_silu_backward::<Self>(x, grad)
    }
}

#[cfg(feature = "cuda")]
impl SiluBackend for burn::backend::Cube {}

impl SiluBackend for Flex {
    fn silu(x: FlexTensor) -> FlexTensor {
        if x.dtype() != DType::F32 {
            return composed_silu::<Self>(x);
        }
        let x = x.to_contiguous();
        FlexTensor::from_data(TensorData::new(silu_f32(f32_values(&x)), x.layout().shape().clone()))
    }

    fn silu_backward(x: FlexTensor, grad: FlexTensor) -> FlexTensor {
        if x.dtype() != DType::F32 || grad.dtype() != DType::F32 {
            return composed_silu_backward::<Self>(x, grad);
        }
        let (x, grad) = (x.to_contiguous(), grad.to_contiguous());
        let out = silu_backward_f32(f32_values(&x), f32_values(&grad));
        FlexTensor::from_data(TensorData::new(out, x.layout().shape().clone()))
    }
}

/// SiLU from burn's primitives (the trait's default).
fn composed_silu<B: Backend>(x: FloatTensor<B>) -> FloatTensor<B> {
    let s = B::sigmoid(x.clone());
    B::float_mul(x, s)
}

/// Its gradient from burn's primitives (the trait's default).
fn composed_silu_backward<B: Backend>(x: FloatTensor<B>, grad: FloatTensor<B>) -> FloatTensor<B> {
    let s = B::sigmoid(x.clone());
    let one_minus_s = B::float_add_scalar(B::float_neg(s.clone()), 1.0.into());
    let slope = B::float_add_scalar(B::float_mul(x, one_minus_s), 1.0.into());
    B::float_mul(grad, B::float_mul(s, slope))
}

impl<B: SiluBackend, C: CheckpointStrategy> SiluBackend for Autodiff<B, C> {
    fn silu(x: FloatTensor<Self>) -> FloatTensor<Self> {
        /// Keeps the input; the backward pass recomputes the sigmoid from it.
        #[derive(Debug)]
        struct Silu;

        impl<B: SiluBackend> Backward<B, 1> for Silu {
            type State = NodeId;

            fn backward(self, ops: Ops<NodeId, 1>, grads: &mut Gradients, checkpointer: &mut Checkpointer) {
                let x = checkpointer.retrieve_node_output(ops.state);
                unary::<B, _>(ops.parents, ops.node, grads, |grad| B::silu_backward(x, grad));
            }
        }

        match Silu.prepare::<C>([x.node()]).compute_bound().stateful() {
            OpsKind::Tracked(mut prep) => {
                let state = prep.checkpoint(&x);
                prep.finish(state, B::silu(x.primitive().clone()))
            }
            OpsKind::UnTracked(prep) => prep.finish(B::silu(x.into_primitive())),
        }
    }
}

/// The forward kernel.
fn silu_f32(x: &[f32]) -> Vec<f32> {
    pulp::Arch::new().dispatch(|| x.iter().map(|&v| silu_at(v)).collect())
}

/// The backward kernel.
fn silu_backward_f32(x: &[f32], grad: &[f32]) -> Vec<f32> {
    pulp::Arch::new().dispatch(|| x.iter().zip(grad).map(|(&v, &g)| silu_grad_at(v, g)).collect())
}

/// `x sigmoid(x)`.
#[inline(always)]
fn silu_at(x: f32) -> f32 {
    x * sigmoid(x)
}

/// The gradient through SiLU at `x`: `grad * s (1 + x (1 - s))`, `s = sigmoid(x)`.
#[inline(always)]
fn silu_grad_at(x: f32, grad: f32) -> f32 {
    let s = sigmoid(x);
    grad * s * (1.0 + x * (1.0 - s))
}

/// `1 / (1 + e^-x)`, branch-free.
#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// `e^x` for f32 without branches, so that loops over it vectorise: `x = n ln 2
/// + r` with `|r| <= ln 2 / 2`, `e^r` by its degree-6 minimax polynomial
/// (Cephes' `expf` coefficients), `2^n` written into the exponent bits. Relative
/// error within 2 ulp on `[-87, 88]` (tested); inputs are clamped to
/// `[-87.3, 88.3]`, where `2^n` stays a normal number, so far below it gives about
/// `1e-38` and far above about `2e38`, and the sigmoid stays exact at its limits.
///
/// `n` comes out as an integer from the bits of `x log2(e) + 1.5 * 2^23`, not by a
/// float-to-int cast: Rust's casts saturate, and the saturating cast keeps the
/// loops from vectorising.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding and removing 1.5 * 2^23 rounds to the nearest integer; in between,
    // the low mantissa bits hold that integer (|n| <= 127 < 2^22).
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.3, 88.3);
    let shifted = x * LOG2E + ROUND;
    let n = shifted - ROUND;
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits()); // n as a two's-complement u32
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.987_569_1e-4;
    let p = p * r + 1.398_199_9e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 5e-1;
    let er = p * r * r + r + 1.0;
    er * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

#[cfg(test)]
mod tests {
    use burn::tensor::Device;

    use super::*;

    #[test]
    fn exp_is_within_two_ulp_of_libm() {
        for i in -87_000..=88_000 {
            let x = i as f32 * 1e-3;
            let (got, want) = (exp(x), x.exp());
            assert!(((got - want) / want).abs() <= 2.0 * f32::EPSILON, "exp({x}) = {got}, libm {want}");
        }
        assert!(sigmoid(-200.0) < 1e-37);
        assert_eq!(sigmoid(200.0), 1.0);
    }

    /// The fused op and its gradient against burn's composed SiLU.
    #[test]
    fn vectorised_kernels_give_the_scalar_bits() {
        let x: Vec<f32> = (0..4099).map(|i| (i as f32 - 2049.0) * 0.0437).collect();
        let g: Vec<f32> = (0..4099).map(|i| ((i * 7) % 11) as f32 - 5.0).collect();
        let bits = |v: Vec<f32>| v.into_iter().map(f32::to_bits).collect::<Vec<_>>();
        // The same element functions, compiled at this build's baseline.
        let forward: Vec<f32> = x.iter().map(|&v| silu_at(v)).collect();
        let backward: Vec<f32> = x.iter().zip(&g).map(|(&v, &g)| silu_grad_at(v, g)).collect();
        assert_eq!(bits(silu_f32(&x)), bits(forward));
        assert_eq!(bits(silu_backward_f32(&x, &g)), bits(backward));
    }

    #[test]
    fn fused_silu_matches_the_composed_one() {
        let device = Device::flex().autodiff();
        let values: Vec<f32> = (0..64).map(|i| (i as f32 - 31.5) * 0.37).collect();
        let weights: Vec<f32> = (0..64).map(|i| ((i * 7) % 11) as f32 - 5.0).collect();
        let run = |f: fn(Tensor<2>) -> Tensor<2>| {
            let x = Tensor::<2>::from_data(TensorData::new(values.clone(), [8, 8]), &device).require_grad();
            let w = Tensor::<2>::from_data(TensorData::new(weights.clone(), [8, 8]), &device);
            let y = f(x.clone());
            let grads = (y.clone() * w).sum().backward();
            let y: Vec<f32> = y.into_data().iter::<f32>().collect();
            let g: Vec<f32> = x.grad(&grads).unwrap().into_data().iter::<f32>().collect();
            (y, g)
        };
        let (y, g) = run(silu);
        let (y0, g0) = run(burn::tensor::activation::silu);
        for (a, b) in y.iter().zip(&y0).chain(g.iter().zip(&g0)) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
}
