//! Fused operations for burn's Flex CPU backend, as burn backend extensions.
//!
//! burn evaluates every element-wise operation as its own pass over memory, with
//! a fresh buffer for its result. Where a model makes many such passes in a row
//! over large tensors, one hand-written pass is much faster on the CPU:
//!
//! - [`silu()`]: SiLU and its gradient (the flow's velocity MLP);
//! - [`FusedAdamW`]: the AdamW update of one parameter tensor (every training run).
//!
//! Each keeps burn's composed definition for other backends (CUDA).

pub mod adamw;
pub mod silu;

pub use adamw::FusedAdamW;
pub use silu::silu;

/// The values of a contiguous f32 Flex tensor, in order.
fn f32_values(t: &burn::backend::flex::FlexTensor) -> &[f32] {
    let start = t.layout().start_offset();
    &t.storage::<f32>()[start..start + t.layout().num_elements()]
}
