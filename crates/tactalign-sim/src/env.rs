//! Closed-loop task environments for policy rollouts.
//!
//! `Env::reset` builds a task with an object and a seed, the robot hand at the
//! demonstrations' start pose and a fresh skin session (its baseline recorded); for a
//! grasped part, the scripted demonstrator first picks it up off its holder, so the
//! policy starts with the part in hand.
//! `Env::step` applies one action (SPEC 1.6 action space, robot base frame) for one
//! control period (`1 / Task::control_hz`) and returns the robot's observations at
//! 100 fps over that period, in the datasets' form: raw tactile counts
//! `[K * 30 * 3]`, fingertip positions `[K * 3]`, wrist pose `[6]`, and the
//! simulator's ground truth, which a real robot does not observe: the object pose
//! `[6]` and the fingertips' contact forces `[K * 3]` (for privileged policies, the
//! diagnosis of `docs/notes/policies.md`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Rotation, Vector};
use tactalign_data::recording::{Embodiment, SensorLayout};
use tactalign_data::task::Task;

use crate::hand::{Hand, add_fingers, command_fingers};
use crate::objects::ObjectSpec;
use crate::sensors::skin::{Skin, SkinParams, SkinSession};
use crate::tasks::{Command, Scene, WristCommand, build_scene};
use crate::world::{FingertipContact, PHYSICS_DT_S, World};

/// Robot observation rate, frames per second.
pub const ROBOT_FPS: u32 = Embodiment::Robot.default_fps();

pub use tactalign_data::recording::Frame;

/// Why an environment could not be made or stepped.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    /// The object belongs to another task.
    #[error("object {object} belongs to {belongs}, not {task}")]
    WrongObject {
        /// The object.
        object: String,
        /// Its task.
        belongs: Task,
        /// The task asked for.
        task: Task,
    },
    /// The action has the wrong length or a non-finite value.
    #[error("action must be {expected} finite values, got {found:?}")]
    BadAction {
        /// Expected length.
        expected: usize,
        /// What was passed.
        found: Vec<f32>,
    },
}

/// A task environment with the robot hand.
pub struct Env {
    task: Task,
    world: World,
    scene: Box<dyn Scene>,
    hand: Hand,
    skin: Skin,
    session: SkinSession,
    rng: ChaCha8Rng,
    steps: usize,
    /// The last command.
    last_command: Command,
}

impl Env {
    /// Builds `task` with `object`, deterministic in `seed`.
    pub fn reset(task: Task, object: &ObjectSpec, seed: u64) -> Result<Self, EnvError> {
        if object.task != task {
            return Err(EnvError::WrongObject { object: object.name.into(), belongs: object.task, task });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let hand = Hand::of(Embodiment::Robot);
        let mut world = World::new();
        let mut scene = build_scene(task, &mut world, object, &hand, &mut rng);
        let skin = Skin::new(SensorLayout::skin(), SkinParams::default(), &mut rng);
        let session = skin.start_session(&mut rng);
        let contacts = vec![FingertipContact::default(); scene.placements().len()];
        let start = scene.expert(&world, &contacts, 0.0).unwrap_or(Command::Wrist(WristCommand {
            index_pos: Vector::new(0.0, 0.0, 0.2),
            rotation: Rotation::IDENTITY,
        }));
        let grip = scene.grip(0.0);
        add_fingers(&mut world, hand.tip, scene.placements(), &start.targets(scene.placements(), grip), grip);
        let mut env = Self { task, world, scene, hand, skin, session, rng, steps: 0, last_command: start };
        // A grasped part is picked up by the scripted demonstrator; the policy takes
        // over with it in hand (as the paper's rollouts start from a grasped object).
        while !env.scene.in_hand() && env.time_s() < env.time_limit_s() {
            let Some(action) = env.expert_action() else { break };
            env.step(&action)?;
        }
        Ok(env)
    }

    /// The session's recorded skin baseline, `[K * n * 3]`.
    pub fn baseline(&self) -> &[f32] {
        &self.session.recorded_baseline
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.world.time_s
    }

    /// Longest episode of the task's scene, seconds (rollouts run this long).
    pub fn time_limit_s(&self) -> f64 {
        self.scene.time_limit_s()
    }

    /// The object's pose now: position (m) and rotation vector (rad).
    pub fn object_pose(&self) -> [f32; 6] {
        self.scene.object_pose(&self.world)
    }

    /// One robot frame now, without advancing time (the observation before the
    /// first action).
    pub fn observe(&mut self) -> Frame {
        self.frame()
    }

    /// Applies `action` for one control period and returns the frames observed.
    /// Wrist tasks: `[index x, y, z, wrist rotation vector]`; light bulb: every
    /// fingertip's `[x, y, z]`.
    pub fn step(&mut self, action: &[f32]) -> Result<Vec<Frame>, EnvError> {
        let expected = self.task.action_names().len();
        if action.len() != expected || action.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::BadAction { expected, found: action.to_vec() });
        }
        self.last_command = self.scene.command(action);
        let steps_per_frame = ((1.0 / PHYSICS_DT_S) / ROBOT_FPS as f32).round() as usize;
        let period_steps = ((1.0 / PHYSICS_DT_S) / self.task.control_hz() as f32).round() as usize;
        let mut frames = Vec::new();
        for _ in 0..period_steps {
            // The grip closes on its own schedule (it is not in the action space).
            let grip = self.scene.grip(self.world.time_s);
            command_fingers(&mut self.world, &self.last_command.targets(self.scene.placements(), grip));
            self.scene.drive(&mut self.world);
            self.world.step();
            self.scene.observe_step(&self.world);
            self.steps += 1;
            if self.steps.is_multiple_of(steps_per_frame) {
                frames.push(self.frame());
            }
        }
        Ok(frames)
    }

    fn frame(&mut self) -> Frame {
        let contacts: Vec<FingertipContact> = self.world.fingertips.iter().map(|f| f.contact()).collect();
        let mut tactile = Vec::new();
        let dt = 1.0 / ROBOT_FPS as f32;
        self.skin.read(&mut self.session, &contacts, dt, &mut self.rng, &mut tactile);
        let fingertip_pos = self
            .world
            .fingertips
            .iter()
            .flat_map(|f| {
                let p = f.position(&self.world);
                [p.x, p.y, p.z]
            })
            .collect();
        let (wrist, rotation) = self.last_command.targets(self.scene.placements(), 1.0).wrist;
        let r = (rotation * self.hand.wrist_offset).to_scaled_axis();
        let force =
            contacts.iter().flat_map(|c| [c.force_sensor_n.x, c.force_sensor_n.y, c.force_sensor_n.z]).collect();
        Frame {
            tactile,
            fingertip_pos,
            wrist_pose: [wrist.x, wrist.y, wrist.z, r.x, r.y, r.z],
            object_pose: self.object_pose(),
            force,
        }
    }

    /// Whether the task has succeeded.
    pub fn success(&self) -> bool {
        self.scene.success(&self.world)
    }

    /// The scripted demonstrator's action now, reading the fingertips' contacts (for
    /// testing the environment and as a reference policy).
    pub fn expert_action(&mut self) -> Option<Vec<f32>> {
        let contacts: Vec<FingertipContact> = self.world.fingertips.iter().map(|f| f.contact()).collect();
        Some(self.scene.expert(&self.world, &contacts, self.world.time_s)?.action(self.hand.wrist_offset))
    }
}
