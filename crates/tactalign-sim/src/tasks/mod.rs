//! The four tasks: their action spaces, control rates and shared vocabulary.
//!
//! | task | action (robot base frame) | control | executed per chunk |
//! |---|---|---|---|
//! | pivoting | index fingertip position + wrist rotation vector (6) | 10 Hz | 4 |
//! | insertion | same (6) | 10 Hz | 2 |
//! | lid closing | same (6) | 10 Hz | 8 |
//! | light bulb | four fingertip positions (12) | 30 Hz | 12 |

pub mod grasped;
pub mod insertion;
pub mod lid_closing;
pub mod pivoting;
pub mod touch;

use rapier3d::math::{Rotation, Vector};
use serde::{Deserialize, Serialize};

use crate::hand::FingerPlacement;
use crate::world::{FingertipContact, World};

/// Builds `task`'s scene for `object` in `world`, or `None` for a task whose scene
/// is not implemented yet.
pub fn build_scene(
    task: Task,
    world: &mut World,
    object: &crate::objects::ObjectSpec,
    hand: &crate::hand::Hand,
    rng: &mut impl rand::Rng,
) -> Option<Box<dyn Scene>> {
    match task {
        Task::Pivoting => Some(Box::new(pivoting::Pivoting::build(world, *object, hand, rng))),
        Task::Insertion => Some(Box::new(insertion::Insertion::build(world, *object, hand, rng))),
        Task::LidClosing => Some(Box::new(lid_closing::LidClosing::build(world, *object, hand, rng))),
        Task::LightBulb => None,
    }
}

/// A wrist-task command: where the index fingertip goes and how the wrist turns
/// (canonical frame, before the embodiment's wrist offset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristCommand {
    /// Index fingertip position, metres, world frame.
    pub index_pos: Vector,
    /// Canonical wrist rotation (world from wrist).
    pub rotation: Rotation,
}

/// What every task scene offers the recorder and the closed-loop environment.
pub trait Scene {
    /// Fingertip placements in the wrist frame, in sensor order (index in slot 1).
    fn placements(&self) -> &[FingerPlacement];
    /// The object's pose: position (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6];
    /// Called after every physics step (for success tests that watch the motion).
    fn observe_step(&mut self, world: &World);
    /// Whether the task is accomplished now.
    fn success(&self, world: &World) -> bool;
    /// The scripted demonstrator's command, from what the hand feels; `None` when done.
    fn expert(&mut self, world: &World, contacts: &[FingertipContact], t_s: f64) -> Option<WristCommand>;
    /// Longest episode, seconds.
    fn time_limit_s(&self) -> f64;
    /// How closed the grip is at `t_s` (0 open, 1 closed; see
    /// [`crate::hand::place_fingers`]). A grip closes and opens on the scene's
    /// schedule, not through the action.
    fn grip(&self, _t_s: f64) -> f32 {
        1.0
    }
    /// Whether the task proper has begun: a grasped part is gripped and lifted off its
    /// holder. Closed-loop rollouts hand over to the policy from here.
    fn in_hand(&self) -> bool {
        true
    }
}

/// A benchmark task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Push a box against a low wall until it pivots up, without dropping it.
    Pivoting,
    /// Search for and insert a grasped adapter into an outlet.
    Insertion,
    /// Search, align and close a grasped lid on a bottle.
    LidClosing,
    /// Turn a bulb with four fingertips until it is seated.
    LightBulb,
}

impl Task {
    /// All tasks.
    pub const ALL: [Task; 4] = [Task::Pivoting, Task::Insertion, Task::LidClosing, Task::LightBulb];

    /// The name used on disk (the LeRobot task string).
    pub fn name(self) -> &'static str {
        match self {
            Task::Pivoting => "pivoting",
            Task::Insertion => "insertion",
            Task::LidClosing => "lid_closing",
            Task::LightBulb => "light_bulb",
        }
    }

    /// The task named `name`.
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Policy control rate, Hz (paper App. "Policy Rollouts").
    pub fn control_hz(self) -> u32 {
        match self {
            Task::LightBulb => 30,
            _ => 10,
        }
    }

    /// Actions executed from each predicted chunk of 32.
    pub fn actions_per_chunk(self) -> usize {
        match self {
            Task::Pivoting => 4,
            Task::Insertion => 2,
            Task::LidClosing => 8,
            Task::LightBulb => 12,
        }
    }

    /// Whether the benchmark has this task's scene yet.
    pub fn has_scene(self) -> bool {
        !matches!(self, Task::LightBulb)
    }

    /// Names of the action dimensions.
    pub fn action_names(self) -> Vec<String> {
        match self {
            Task::LightBulb => ["thumb", "index", "middle", "ring"]
                .iter()
                .flat_map(|f| ["x", "y", "z"].map(|a| format!("{f}.pos.{a}")))
                .collect(),
            _ => ["index.pos.x", "index.pos.y", "index.pos.z", "wrist.rotvec.x", "wrist.rotvec.y", "wrist.rotvec.z"]
                .map(String::from)
                .to_vec(),
        }
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
