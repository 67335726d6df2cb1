//! Tactile alignment (SPEC 1.4, 1.5): pseudo-pairs from hand–object motion, then a
//! rectified flow from glove latents to robot latents trained on them.
//!
//! - [`pairs`]: the pairing stage on two recordings (the search itself is
//!   `tactalign_data::pairs`), and the pairs file;
//! - [`flow`]: the velocity network, its loss, the Euler sampler, the stage.

pub mod flow;
pub mod pairs;
