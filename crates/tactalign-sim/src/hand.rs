//! The two embodiments' hands: fingertip mechanics, where the fingertips sit
//! relative to the wrist, and the wrist orientation offset between them.
//!
//! Wrist tasks command the index fingertip position and the wrist rotation
//! (SPEC 1.6); the other fingertips follow rigidly from the task's grasp, and the
//! wrist position follows from the index fingertip ("a rigid transformation between
//! the wrist and the index fingertip", paper App. "Policy Rollouts").
//!
//! The human's wrist frame is the robot's turned by a constant [`Hand::wrist_offset`]
//! (a human holds the hand differently for the same fingertip motion); recorded
//! human wrist rotations carry it, and the policy removes its mean (SPEC 1.6).

use rapier3d::math::{Rotation, Vector};
use tactalign_data::recording::{Embodiment, GLOVE_TIP, SKIN_TIP};

use crate::world::{FingertipParams, World};

/// Where the hand goes: the wrist and every fingertip (see
/// [`crate::tasks::scene::Command::targets`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// Wrist position (m) and canonical rotation (before the embodiment's offset).
    pub wrist: (Vector, Rotation),
    /// Each fingertip's commanded position (m) and sensor frame, in sensor order.
    pub tips: Vec<(Vector, Rotation)>,
}

/// One fingertip's place in the wrist frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerPlacement {
    /// Fingertip position, metres, wrist frame.
    pub pos_in_wrist_m: Vector,
    /// Sensor frame in the wrist frame (wrist from sensor).
    pub frame_in_wrist: Rotation,
    /// How far the commanded position lies past the surface it grips, along the pad
    /// normal (sensor +z), metres: a grasp squeezes with `stiffness * press_m`. The
    /// fingertip starts this far back, touching, so a held object is held from the
    /// first step. Zero for fingertips that start free.
    pub press_m: f32,
}

/// A hand: its fingertips' mechanics and the wrist offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hand {
    /// Who it is.
    pub embodiment: Embodiment,
    /// Fingertip mechanics (all four alike).
    pub tip: FingertipParams,
    /// Recorded wrist rotation = canonical wrist rotation * `wrist_offset`.
    pub wrist_offset: Rotation,
    /// Demonstrator speed scale (human > 1: faster).
    pub speed: f32,
    /// Demonstrator variability scale (human > 1: more varied).
    pub variability: f32,
    /// Hand-pose estimation noise on recorded fingertip and wrist positions, metres.
    pub pose_noise_m: f32,
}

impl Hand {
    /// The hand of `embodiment`.
    pub fn of(embodiment: Embodiment) -> Self {
        match embodiment {
            // A human fingertip in the glove: small, soft, and a hand that moves fast.
            Embodiment::Human => Self {
                embodiment,
                tip: FingertipParams {
                    radius_m: GLOVE_TIP.radius_m,
                    half_length_m: GLOVE_TIP.half_length_m,
                    mass_kg: 0.015,
                    stiffness_n_per_m: 250.0,
                    damping_n_s_per_m: 2.5,
                    friction: 1.0,
                },
                wrist_offset: Rotation::from_rotation_z(0.35) * Rotation::from_rotation_x(-0.2),
                speed: 1.6,
                variability: 1.0,
                pose_noise_m: 0.0015,
            },
            // The Allegro-like fingertip under the skin: larger, stiffer, driven
            // kinesthetically, slowly and smoothly.
            Embodiment::Robot => Self {
                embodiment,
                tip: FingertipParams {
                    radius_m: SKIN_TIP.radius_m,
                    half_length_m: SKIN_TIP.half_length_m,
                    mass_kg: 0.03,
                    stiffness_n_per_m: 500.0,
                    damping_n_s_per_m: 6.0,
                    friction: 0.8,
                },
                wrist_offset: Rotation::IDENTITY,
                speed: 1.0,
                variability: 0.35,
                pose_noise_m: 0.0003,
            },
        }
    }
}

/// How far an open gripping fingertip stands off the surface it grips, metres.
pub const OPEN_GAP_M: f32 = 0.004;

/// World positions (commanded) and sensor frames of the fingertips for a wrist pose
/// given by the index fingertip position of the closed grip and the canonical wrist
/// rotation, with the grip `grip` closed (0 open, 1 closed): an open gripping
/// fingertip backs off along its pad normal to [`OPEN_GAP_M`] off the surface; closing,
/// every gripping fingertip reaches its surface at half way and presses in to its
/// [`FingerPlacement::press_m`] over the second half (so none pushes the part alone).
/// Also returns the wrist position.
pub fn place_fingers(
    placements: &[FingerPlacement],
    index_slot: usize,
    index_pos: Vector,
    wrist_rotation: Rotation,
    grip: f32,
) -> (Vector, Vec<(Vector, Rotation)>) {
    let index_offset = placements.get(index_slot).map_or(Vector::ZERO, |p| p.pos_in_wrist_m);
    let wrist_pos = index_pos - wrist_rotation * index_offset;
    let g = grip.clamp(0.0, 1.0);
    let tips = placements
        .iter()
        .map(|p| {
            let frame = wrist_rotation * p.frame_in_wrist;
            // Depth of the command past the surface: -gap at 0, 0 at 1/2, press at 1.
            let depth = if g < 0.5 { -OPEN_GAP_M * (1.0 - 2.0 * g) } else { p.press_m * (2.0 * g - 1.0) };
            let back = if p.press_m > 0.0 { p.press_m - depth } else { 0.0 };
            (wrist_pos + wrist_rotation * p.pos_in_wrist_m - frame * Vector::Z * back, frame)
        })
        .collect();
    (wrist_pos, tips)
}

/// Adds the hand's fingertips to `world` at `targets` (see [`crate::tasks::scene::Command::targets`]):
/// a gripping fingertip closed by `grip` starts touching, backed off by its
/// [`FingerPlacement::press_m`]; any other starts where it is commanded.
pub fn add_fingers(
    world: &mut World,
    tip: FingertipParams,
    placements: &[FingerPlacement],
    targets: &Targets,
    grip: f32,
) {
    let press = |k: usize| placements.get(k).map_or(0.0, |p| p.press_m);
    for (k, &(target, frame)) in targets.tips.iter().enumerate() {
        let start = target - frame * Vector::Z * (press(k) * grip.clamp(0.0, 1.0));
        let added = world.add_fingertip(tip, start, frame);
        world.command(added, target, frame);
    }
}

/// Commands every fingertip of `world` to `targets`.
pub fn command_fingers(world: &mut World, targets: &Targets) {
    for (k, &(target, frame)) in targets.tips.iter().enumerate() {
        world.command(k, target, frame);
    }
}
