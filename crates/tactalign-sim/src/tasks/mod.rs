//! The task scenes: the factory that builds one, and each task's scene, demonstrator
//! and success test in its own module. The tasks themselves (names, control rates,
//! action spaces) are [`tactalign_data::task`]; what scenes share is [`scene`] (re-exported
//! here).

pub mod grasped;
pub mod insertion;
pub mod lid_closing;
pub mod light_bulb;
pub mod pivoting;
pub mod scene;
pub mod touch;

pub use scene::{Command, INDEX_SLOT, Scene, WristCommand};
use tactalign_data::task::Task;

use crate::world::World;

/// Builds `task`'s scene for `object` in `world`.
pub fn build_scene(
    task: Task,
    world: &mut World,
    object: &crate::objects::ObjectSpec,
    hand: &crate::hand::Hand,
    rng: &mut impl rand::Rng,
) -> Box<dyn Scene> {
    match task {
        Task::Pivoting => Box::new(pivoting::Pivoting::build(world, *object, hand, rng)),
        Task::Insertion => Box::new(insertion::Insertion::build(world, *object, hand, rng)),
        Task::LidClosing => Box::new(lid_closing::LidClosing::build(world, *object, hand, rng)),
        Task::LightBulb => Box::new(light_bulb::LightBulb::build(world, *object, hand, rng)),
    }
}
