//! The one training loop of the project: encoders, the flow, the force probe and
//! the policy all train through [`fit`]. Models compute their loss
//! ([`Objective::forward_loss`]) and own no loop.
//!
//! - AdamW ([`TrainConfig`]: learning rate, weight decay, epsilon), linear warm-up
//!   then cosine decay to `min_lr` ([`lr_at`]), gradient clipping by norm (per
//!   parameter tensor, burn's `GradientClipping::Norm`).
//! - Every random choice of step `s` (batch indices, masks, noise) comes from
//!   [`step_rng`]`(seed, s)`, so a step depends only on the weights, the
//!   optimizer state and `s`: a run resumed from a checkpoint continues exactly as
//!   the uninterrupted run would have.
//! - `metrics.jsonl` gets one line per `log_every` steps (`split: "train"`) and
//!   per validation (`split: "valid"`); checkpoints follow [`crate::checkpoint`].

mod config;
mod fit;

pub use config::{TrainConfig, lr_at};
pub use fit::{Batches, Objective, StepOutput, fit, gather_rows, optimizer, step_rng};
