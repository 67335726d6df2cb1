//! Touching a flat plate: the scene behind the force-labelled set and the play data.
//!
//! - [`TouchMode::ForcePlate`]: the index fingertip presses a plate mounted on a
//!   force/torque sensor (paper App. "Force Prediction Data-collection Setup"), the
//!   sensor aligned with the plate's +x, with random normal-force profiles, shear and
//!   contact locations; every frame carries its ground-truth force.
//! - [`TouchMode::Play`]: the whole hand explores a plate and a rounded edge with
//!   random wrist poses, so every fingertip touches with varied force, shear and
//!   location (the encoders' play data).

use rand::Rng;
use rapier3d::math::{Rotation, Vector};
use rapier3d::prelude::*;

use crate::hand::{FingerPlacement, Hand};
use crate::sensors::uniform;
use crate::tasks::scene::{Command, Scene, WristCommand};
use crate::world::{FingertipContact, World};

/// Which touching script runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TouchMode {
    /// Index fingertip on the force plate.
    ForcePlate,
    /// The whole hand, freely.
    Play,
}

/// One press or stroke: a target height below the surface and a lateral slide.
#[derive(Debug, Clone, Copy)]
struct Stroke {
    start_s: f64,
    duration_s: f64,
    centre: Vector,
    depth_m: f32,
    slide: Vector,
    rotation: Rotation,
}

/// The touch scene.
#[derive(Debug, Clone)]
pub struct Touch {
    mode: TouchMode,
    placements: Vec<FingerPlacement>,
    strokes: Vec<Stroke>,
    duration_s: f64,
}

impl Touch {
    /// Builds the plate (and, for play, a rounded edge) and plans `duration_s` of
    /// strokes from `rng`.
    pub fn build(world: &mut World, mode: TouchMode, hand: &Hand, duration_s: f64, rng: &mut impl Rng) -> Self {
        let plate = ColliderBuilder::cuboid(0.3, 0.3, 0.01).translation(Vector::new(0.0, 0.0, -0.01)).friction(0.7);
        world.physics.insert_collider(plate.build(), None);
        if mode == TouchMode::Play {
            let edge = ColliderBuilder::capsule_y(0.1, 0.015).translation(Vector::new(0.12, 0.0, 0.015)).friction(0.6);
            world.physics.insert_collider(edge.build(), None);
        }
        // Pads facing down, fingers pointing +x (the force plate's +x).
        let down = Rotation::from_rotation_x(std::f32::consts::PI);
        let placements: Vec<FingerPlacement> = match mode {
            TouchMode::ForcePlate => [(-0.04, 0.03, 0.06), (0.0, 0.0, 0.0), (-0.04, -0.02, 0.06), (-0.04, -0.04, 0.06)]
                .map(|(x, y, z)| FingerPlacement {
                    pos_in_wrist_m: Vector::new(x, y, z),
                    frame_in_wrist: down,
                    press_m: 0.0,
                })
                .to_vec(),
            TouchMode::Play => [(-0.03, 0.045, 0.005), (0.0, 0.0, 0.0), (0.005, -0.025, 0.0), (-0.005, -0.05, 0.004)]
                .map(|(x, y, z)| FingerPlacement {
                    pos_in_wrist_m: Vector::new(x, y, z),
                    frame_in_wrist: down,
                    press_m: 0.0,
                })
                .to_vec(),
        };
        let r = hand.tip.radius_m;
        let k = hand.tip.stiffness_n_per_m;
        let mut strokes = Vec::new();
        let mut t = 0.3;
        while t < duration_s - 0.5 {
            let duration = f64::from(uniform(rng, 0.6, 1.6)) / f64::from(hand.speed);
            let (centre, rotation) = match mode {
                TouchMode::ForcePlate => (
                    Vector::new(uniform(rng, -0.02, 0.02), uniform(rng, -0.02, 0.02), r),
                    Rotation::from_rotation_y(uniform(rng, -0.35, 0.35))
                        * Rotation::from_rotation_x(uniform(rng, -0.3, 0.3)),
                ),
                TouchMode::Play => (
                    Vector::new(uniform(rng, -0.05, 0.14), uniform(rng, -0.05, 0.05), r),
                    Rotation::from_rotation_y(uniform(rng, -0.5, 0.5))
                        * Rotation::from_rotation_x(uniform(rng, -0.5, 0.5)),
                ),
            };
            // Peak force 0.3 to 6 N, skewed to light touches: depth = force / k.
            let force = 0.3 + 5.7 * uniform(rng, 0.0, 1.0).powi(2);
            let slide = Vector::new(uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0), 0.0) * uniform(rng, 0.0, 0.012);
            strokes.push(Stroke { start_s: t, duration_s: duration, centre, depth_m: force / k, slide, rotation });
            t += duration + f64::from(uniform(rng, 0.1, 0.5));
        }
        Self { mode, placements, strokes, duration_s }
    }

    /// The mode.
    pub fn mode(&self) -> TouchMode {
        self.mode
    }
}

impl Scene for Touch {
    fn placements(&self) -> &[FingerPlacement] {
        &self.placements
    }

    /// Unknown: the plate is not tracked.
    fn object_pose(&self, _world: &World) -> [f32; 6] {
        [f32::NAN; 6]
    }

    fn observe_step(&mut self, _world: &World) {}

    /// Touching has no goal.
    fn success(&self, _world: &World) -> bool {
        true
    }

    fn time_limit_s(&self) -> f64 {
        self.duration_s + 0.1
    }

    /// The command at `t_s`: hover 6 mm above the next stroke, press along a smooth
    /// bump of the planned depth while sliding, lift.
    fn expert(&mut self, _world: &World, _contacts: &[FingertipContact], t_s: f64) -> Option<Command> {
        if t_s >= self.duration_s {
            return None;
        }
        let stroke = self.strokes.iter().find(|s| t_s < s.start_s + s.duration_s).or(self.strokes.last());
        let Some(s) = stroke else {
            return Some(WristCommand { index_pos: Vector::new(0.0, 0.0, 0.05), rotation: Rotation::IDENTITY }.into());
        };
        let u = ((t_s - s.start_s) / s.duration_s).clamp(0.0, 1.0) as f32;
        // 0 -> 1 -> 0 bump over the stroke; hover before it starts.
        let bump = (std::f32::consts::PI * u).sin().powi(2);
        let hover = 0.006 * (1.0 - bump);
        let press = -s.depth_m * bump;
        let pos = s.centre + s.slide * (u - 0.5) + Vector::new(0.0, 0.0, hover + press);
        Some(WristCommand { index_pos: pos, rotation: s.rotation }.into())
    }
}
