//! Tactile alignment (SPEC 1.4, 1.5): pseudo-pairs from hand–object motion, then a
//! rectified flow from glove latents to robot latents trained on them.
//!
//! - [`pairs`]: the pairing stage on two recordings (the search itself is
//!   `tactalign_data::pairs`), and the pairs file;
//! - [`flow`]: the velocity network, its loss, the Euler sampler, the stage;
//! - [`baseline`]: the maps that use no pairs, which the flow is measured against.

pub mod baseline;
pub mod flow;
pub mod pairs;

/// A map from glove latents into the robot's latent space: the flow at its own
/// step count, or a [`baseline`].
pub trait LatentMap: Sync {
    /// The latent dimension `d` it maps.
    fn dim(&self) -> usize;
    /// `(N, d)` row-major glove latents carried into the robot's space, `(N, d)`.
    fn map_latents(&self, values: &[f32]) -> Vec<f32>;
}

impl LatentMap for flow::Flow {
    fn dim(&self) -> usize {
        self.spec.latent_dim
    }

    fn map_latents(&self, values: &[f32]) -> Vec<f32> {
        self.align_values(values, self.spec.flow.euler_steps)
    }
}

impl LatentMap for baseline::AffineMap {
    fn dim(&self) -> usize {
        self.mean_in.len()
    }

    fn map_latents(&self, values: &[f32]) -> Vec<f32> {
        self.apply(values)
    }
}
