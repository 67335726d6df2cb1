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
pub mod light_bulb;
pub mod pivoting;
pub mod touch;

use rapier3d::math::{Rotation, Vector};
use serde::{Deserialize, Serialize};

use crate::hand::{FingerPlacement, place_fingers};
use crate::world::{FingertipContact, World};

/// Index fingertip slot in sensor order (thumb, index, middle, ring).
pub const INDEX_SLOT: usize = 1;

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

/// A wrist-task command: where the index fingertip goes and how the wrist turns
/// (canonical frame, before the embodiment's wrist offset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristCommand {
    /// Index fingertip position, metres, world frame.
    pub index_pos: Vector,
    /// Canonical wrist rotation (world from wrist).
    pub rotation: Rotation,
}

/// What a scene's hand is told to do, one per physics step.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Wrist tasks: the index fingertip and the wrist; the other fingertips follow
    /// rigidly from the grasp.
    Wrist(WristCommand),
    /// Light-bulb screwing: every fingertip on its own, the wrist held still.
    Fingertips {
        /// Wrist position (m) and canonical rotation, static.
        wrist: (Vector, Rotation),
        /// Each fingertip's commanded position (m, world) and sensor frame, in sensor order.
        tips: Vec<(Vector, Rotation)>,
    },
}

impl From<WristCommand> for Command {
    fn from(c: WristCommand) -> Self {
        Command::Wrist(c)
    }
}

/// Where a [`Command`] sends the hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// Wrist position (m) and canonical rotation (before the embodiment's offset).
    pub wrist: (Vector, Rotation),
    /// Each fingertip's commanded position (m) and sensor frame, in sensor order.
    pub tips: Vec<(Vector, Rotation)>,
}

impl Command {
    /// Where the fingertips go with the grip `grip` closed (see
    /// [`crate::hand::place_fingers`]; fingertip commands have no grip).
    pub fn targets(&self, placements: &[FingerPlacement], grip: f32) -> Targets {
        match self {
            Command::Wrist(c) => {
                let (wrist_pos, tips) = place_fingers(placements, INDEX_SLOT, c.index_pos, c.rotation, grip);
                Targets { wrist: (wrist_pos, c.rotation), tips }
            }
            Command::Fingertips { wrist, tips } => Targets { wrist: *wrist, tips: tips.clone() },
        }
    }

    /// The recorded action (SPEC 1.6): wrist tasks `[index x, y, z, rotation vector
    /// of the wrist turned by `wrist_offset`]`; light bulb every fingertip's `[x, y, z]`.
    pub fn action(&self, wrist_offset: Rotation) -> Vec<f32> {
        match self {
            Command::Wrist(c) => {
                let (p, r) = (c.index_pos, (c.rotation * wrist_offset).to_scaled_axis());
                vec![p.x, p.y, p.z, r.x, r.y, r.z]
            }
            Command::Fingertips { tips, .. } => tips.iter().flat_map(|(p, _)| [p.x, p.y, p.z]).collect(),
        }
    }
}

/// What every task scene offers the recorder and the closed-loop environment.
pub trait Scene {
    /// Fingertip placements in the wrist frame, in sensor order (index in slot 1).
    fn placements(&self) -> &[FingerPlacement];
    /// The object's pose: position (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6];
    /// Called after every physics step (for success tests that watch the motion).
    fn observe_step(&mut self, world: &World);
    /// Called before every physics step, for a scene that drives parts of its world
    /// (the lamp's thread).
    fn drive(&mut self, _world: &mut World) {}
    /// Whether the task is accomplished now.
    fn success(&self, world: &World) -> bool;
    /// The scripted demonstrator's command, from what the hand feels; `None` when done.
    fn expert(&mut self, world: &World, contacts: &[FingertipContact], t_s: f64) -> Option<Command>;
    /// The command an action stands for (SPEC 1.6 action space, robot base frame;
    /// its length checked by the caller). Wrist tasks: `[index x, y, z, wrist
    /// rotation vector]`.
    fn command(&self, action: &[f32]) -> Command {
        Command::Wrist(WristCommand {
            index_pos: Vector::new(action[0], action[1], action[2]),
            rotation: Rotation::from_scaled_axis(Vector::new(action[3], action[4], action[5])),
        })
    }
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

    /// Whether the task is learned from human demonstrations alone, with zero robot
    /// data (the light bulb, paper Table 3).
    pub fn human_only(self) -> bool {
        self == Task::LightBulb
    }

    /// Whether the action and the policy's proprioception carry the wrist (the
    /// light bulb's wrist stays still; paper App. "H2R Policy -- Lightbulb Screwing").
    pub fn has_wrist(self) -> bool {
        self != Task::LightBulb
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
