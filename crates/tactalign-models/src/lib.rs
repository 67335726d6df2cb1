//! Learned models of tactalign on burn: the tactile encoders, the rectified
//! flow and the ACT policy, the one training loop they share, the checkpoint
//! layer, and the evaluations (closed-loop rollouts in the benchmark included).
//!
//! Model code is backend-agnostic (burn's `Tensor` on a `Device`); [`device`]
//! picks the backend: burn's pure-Rust Flex CPU backend by default, CUDA with the
//! `cuda` feature.

pub mod align;
pub mod checkpoint;
pub mod encoder;
pub mod error;
pub mod eval;
pub mod fs;
pub mod fused;
pub mod latents;
pub mod limits;
pub mod norm;
pub mod policy;
pub mod probe;
pub mod progress;
pub mod train;

pub use burn::tensor::Device;
pub use error::{ModelError, Result};

/// Where models run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// burn's Flex backend on the CPU (pure Rust; AVX-512 kernels with the
    /// `x86-v4` feature, chosen at run time where the CPU has them).
    #[default]
    Cpu,
    /// burn's CUDA backend on GPU 0 (needs the `cuda` feature).
    Cuda,
}

/// The burn device of `backend`.
pub fn device(backend: Backend) -> Result<Device> {
    match backend {
        Backend::Cpu => Ok(Device::flex()),
        #[cfg(feature = "cuda")]
        Backend::Cuda => Ok(Device::cuda(0)),
        #[cfg(not(feature = "cuda"))]
        Backend::Cuda => {
            Err(ModelError::config("device", "cuda", "this build has no CUDA backend; rebuild with --features cuda"))
        }
    }
}

impl std::str::FromStr for Backend {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            other => Err(format!("unknown device {other:?}, expected cpu or cuda")),
        }
    }
}
