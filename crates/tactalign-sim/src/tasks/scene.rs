//! What every scene shares: the commands a demonstrator or a policy gives the hand,
//! and the [`Scene`] trait the recorder and the closed-loop environment drive.

use rapier3d::math::{Rotation, Vector};

use crate::hand::{FingerPlacement, Targets, place_fingers};
use crate::world::{FingertipContact, World};

/// Index fingertip slot in sensor order (thumb, index, middle, ring).
pub const INDEX_SLOT: usize = 1;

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
