//! Pivoting: a box stands on the table in front of a wall; the index fingertip
//! pushes its upper face towards the wall until the box pivots about its bottom
//! edge and comes to rest leaning on the wall, without being dropped (slammed) or
//! pushed off its pivot.
//!
//! The push has a window: below `m g (T/2) / h` the box does not tip, above the
//! table's friction `mu m g` its base slides instead (T box thickness, h push
//! height). Touch tells the demonstrator when contact begins and how hard it
//! pushes.
//!
//! Frames: world x points at the wall, z up; the box's thickness is along x, its
//! standing height (the paper's Length) along z.

use rand::Rng;
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::*;

use crate::hand::{FingerPlacement, Hand};
use crate::objects::ObjectSpec;
use crate::sensors::uniform;
use crate::tasks::scene::INDEX_SLOT;
use crate::tasks::scene::{Command, Scene, WristCommand};
use crate::world::{FingertipContact, World};

/// How far past its balance angle the box leans on the wall, radians: the wall stands
/// where the box, once tipped past balance, comes to rest on it (the goal state).
pub const LEAN_PAST_BALANCE_RAD: f32 = 0.15;
/// Success: the box's pivot edge slid less than this, metres.
pub const MAX_BASE_SLIDE_M: f32 = 0.02;
/// Success: before reaching the wall the box never turned faster than its free fall
/// from the balance point would make it, plus this margin, rad/s. A gently pushed box
/// stays under it; a box that is shoved over, or dropped, does not.
pub const ANGULAR_SPEED_MARGIN: f32 = 1.2;

/// The quantities the success test checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PivotOutcome {
    /// Tilt towards the wall, radians.
    pub tilt_rad: f32,
    /// Height of the pivot edge above the table, metres.
    pub edge_height_m: f32,
    /// How far the pivot edge slid on the table, metres.
    pub edge_slide_m: f32,
    /// Peak angular speed over the episode, rad/s.
    pub peak_angular_speed: f32,
}

/// The pivoting scene.
#[derive(Debug, Clone)]
pub struct Pivoting {
    /// The box.
    pub object: ObjectSpec,
    box_body: RigidBodyHandle,
    lean_rad: f32,
    max_angular_speed: f32,
    base_start: Vector,
    peak_angular_speed: f32,
    reached_wall: bool,
    placements: Vec<FingerPlacement>,
    expert: Expert,
}

/// The scripted demonstrator's plan for one episode.
#[derive(Debug, Clone, Copy)]
struct Expert {
    /// Push height as a share of the box height.
    height_share: f32,
    /// Approach and push speed, m/s.
    speed: f32,
    /// Press force held against the face while tipping, newtons.
    press_n: f32,
    /// Planned tipping rate, rad/s.
    tip_rate: f32,
    /// Fingertip stiffness, N/m (press depth = force / stiffness).
    stiffness: f32,
    /// Commanded tilt and when it was commanded, once pushing.
    tilt_cmd: Option<(f32, f64)>,
    /// Wrist tilt about y during the push, radians.
    tilt: f32,
    /// Time of first contact, seconds since the start.
    contact_at: Option<f64>,
    /// Time the box reached the wall.
    leaned_at: Option<f64>,
    /// Where the push line started along x.
    start_x: f32,
    /// Fingertip radius: the fingertip's centre stays this far behind the face.
    radius_m: f32,
}

/// Box half extents: thickness along x, width along y, standing height along z.
fn half_extents(object: &ObjectSpec) -> Vector {
    Vector::new(object.size_m[2] / 2.0, object.size_m[1] / 2.0, object.size_m[0] / 2.0)
}

impl Pivoting {
    /// Builds the scene in `world` for `object`; the demonstrator's plan is drawn
    /// from `rng`, scaled by the hand's speed and variability.
    pub fn build(world: &mut World, object: ObjectSpec, hand: &Hand, rng: &mut impl Rng) -> Self {
        let half = half_extents(&object);
        let height = 2.0 * half.z;
        // The wall stands where the box's top corner touches it at the lean angle.
        let lean_rad = (half.x / half.z).atan() + LEAN_PAST_BALANCE_RAD;
        let wall_x = 2.0 * half.x + height * lean_rad.sin();
        // Free fall about the pivot edge from balance to where the speed is checked:
        // I = m (T^2 + H^2) / 3 about an edge, the centre of mass drops d (1 - cos a).
        let d = (half.x * half.x + half.z * half.z).sqrt();
        let drop = d * (1.0 - (LEAN_PAST_BALANCE_RAD - 0.05).cos());
        let free_fall = (2.0 * 9.81 * drop / (4.0 * d * d / 3.0)).sqrt();
        let max_angular_speed = free_fall + ANGULAR_SPEED_MARGIN;
        let table = ColliderBuilder::cuboid(0.6, 0.6, 0.05).translation(Vector::new(0.0, 0.0, -0.05)).friction(0.6);
        world.physics.insert_collider(table.build(), None);
        let wall =
            ColliderBuilder::cuboid(0.02, 0.6, 0.3).translation(Vector::new(wall_x + 0.02, 0.0, 0.3)).friction(0.5);
        world.physics.insert_collider(wall.build(), None);
        let y = uniform(rng, -0.01, 0.01) * hand.variability;
        let body = RigidBodyBuilder::dynamic().translation(Vector::new(half.x, y, half.z)).can_sleep(false).build();
        let box_body = world.physics.insert_body(body);
        let collider = ColliderBuilder::cuboid(half.x, half.y, half.z).mass(object.mass_kg).friction(object.friction);
        world.physics.insert_collider(collider.build(), Some(box_body));

        // Index fingertip pointing down, its pad facing the wall (+x); the other
        // fingers curled back and up, clear of the box.
        let pad_forward = Rotation::from_mat3(&Mat3::from_cols(
            Vector::new(0.0, 0.0, -1.0),
            Vector::new(0.0, 1.0, 0.0),
            Vector::new(1.0, 0.0, 0.0),
        ));
        let pitch = match hand.embodiment {
            tactalign_data::recording::Embodiment::Human => Rotation::from_rotation_y(-0.25),
            tactalign_data::recording::Embodiment::Robot => Rotation::IDENTITY,
        };
        let placements = [(-0.05, 0.035, 0.07), (0.0, 0.0, 0.0), (-0.045, -0.02, 0.06), (-0.05, -0.045, 0.055)]
            .map(|(x, y, z)| FingerPlacement {
                pos_in_wrist_m: Vector::new(x, y, z),
                frame_in_wrist: pad_forward * pitch,
                press_m: 0.0,
            })
            .to_vec();
        let v = hand.variability;
        let expert = Expert {
            height_share: uniform(rng, 0.86 - 0.06 * v, 0.9 + 0.05 * v),
            speed: hand.speed * uniform(rng, 0.025 - 0.005 * v, 0.03 + 0.005 * v),
            press_n: uniform(rng, 0.4, 0.6 + 0.5 * v),
            tip_rate: hand.speed * uniform(rng, 0.22 - 0.05 * v, 0.28 + 0.1 * v),
            stiffness: hand.tip.stiffness_n_per_m,
            tilt_cmd: None,
            tilt: uniform(rng, -0.1, 0.1) * v,
            contact_at: None,
            leaned_at: None,
            start_x: -0.03 - hand.tip.radius_m,
            radius_m: hand.tip.radius_m,
        };
        let base_start = Vector::new(2.0 * half.x, y, 0.0);
        Self {
            object,
            box_body,
            lean_rad,
            max_angular_speed,
            base_start,
            peak_angular_speed: 0.0,
            reached_wall: false,
            placements,
            expert,
        }
    }

    fn box_pose(&self, world: &World) -> Pose {
        world.physics.bodies.get(self.box_body).map_or(Pose::IDENTITY, |b| *b.position())
    }

    /// Tilt of the box towards the wall, radians (0 upright, [`Self::lean_rad`] leaning).
    pub fn tilt(&self, world: &World) -> f32 {
        let up = self.box_pose(world).rotation * Vector::Z;
        up.x.atan2(up.z)
    }

    /// The tilt at which the box rests on the wall, radians.
    pub fn lean_rad(&self) -> f32 {
        self.lean_rad
    }

    /// What the success test looks at: tilt (rad), pivot edge height (m), how far
    /// the pivot edge slid (m), peak angular speed (rad/s).
    pub fn outcome(&self, world: &World) -> PivotOutcome {
        let pose = self.box_pose(world);
        let half = half_extents(&self.object);
        // The pivot edge: the box's bottom edge on the wall side.
        let edge = pose.transform_point(Vector::new(half.x, 0.0, -half.z));
        PivotOutcome {
            tilt_rad: self.tilt(world),
            edge_height_m: edge.z,
            edge_slide_m: (Vector::new(edge.x, edge.y, 0.0) - self.base_start).length(),
            peak_angular_speed: self.peak_angular_speed,
        }
    }

    /// The demonstrator's command at time `t_s`, reading the index fingertip's
    /// contact (as a person feels it); `None` once the demonstration is over.
    fn demonstrate(&mut self, world: &World, index_force_n: f32, t_s: f64) -> Option<WristCommand> {
        let e = &mut self.expert;
        let pose = world.physics.bodies.get(self.box_body).map_or(Pose::IDENTITY, |b| *b.position());
        let half = half_extents(&self.object);
        let h = 2.0 * half.z * e.height_share;
        let tilt = Rotation::from_rotation_y(e.tilt);
        // Retreat after holding the leaned box for half a second.
        if let Some(leaned) = e.leaned_at {
            let since = (t_s - leaned) as f32;
            if since > 1.5 {
                return None;
            }
            // Hold the leaning box lightly on its face, then draw back.
            let face = pose.transform_point(Vector::new(-half.x, 0.0, h - half.z));
            let normal = pose.rotation * Vector::X;
            let back = if since > 0.5 { (since - 0.5) * 0.06 } else { 0.0 };
            let depth = 0.5 * e.press_n / e.stiffness - back;
            return Some(WristCommand {
                index_pos: face + normal * (depth - e.radius_m) + Vector::new(0.0, 0.0, back * 0.5),
                rotation: tilt,
            });
        }
        if e.contact_at.is_none() {
            if index_force_n > 0.15 {
                e.contact_at = Some(t_s);
            }
            // Approach along x at the push height.
            let x = e.start_x + e.speed * t_s as f32;
            return Some(WristCommand { index_pos: Vector::new(x, pose.translation.y, h), rotation: tilt });
        }
        // Push: drive the face along the arc about the pivot edge at the planned
        // tipping rate (position control, as a hand does), pressed in by a light depth.
        let lean = {
            let up = pose.rotation * Vector::Z;
            up.x.atan2(up.z)
        };
        if lean > self.lean_rad - 0.03 {
            e.leaned_at = Some(t_s);
        }
        let (last_cmd, last_t) = *e.tilt_cmd.get_or_insert((lean, t_s));
        let dt = (t_s - last_t).max(0.0) as f32;
        // Past its balance point the box falls ahead of the finger on its own; the
        // finger keeps to its pace and lets it go.
        let tilt_cmd = (last_cmd + e.tip_rate * dt).min(self.lean_rad);
        e.tilt_cmd = Some((tilt_cmd, t_s));
        // The push point on the upright box, relative to the pivot edge (x = 2 hx, z = 0).
        let local = Vector::new(-2.0 * half.x, 0.0, h);
        let arc = Rotation::from_rotation_y(tilt_cmd);
        let pivot = Vector::new(self.base_start.x, pose.translation.y, 0.0);
        let face = pivot + arc * local;
        let normal = arc * Vector::X;
        let depth = e.press_n / e.stiffness;
        Some(WristCommand { index_pos: face + normal * (depth - e.radius_m), rotation: tilt })
    }
}

impl Scene for Pivoting {
    fn placements(&self) -> &[FingerPlacement] {
        &self.placements
    }

    /// The box's pose: centre position (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6] {
        let Some(body) = world.physics.bodies.get(self.box_body) else { return [f32::NAN; 6] };
        let p = body.translation();
        let r = body.rotation().to_scaled_axis();
        [p.x, p.y, p.z, r.x, r.y, r.z]
    }

    /// Tracks the peak angular speed before the box reaches the wall; call once per
    /// physics step.
    fn observe_step(&mut self, world: &World) {
        self.reached_wall |= self.tilt(world) >= self.lean_rad - 0.05;
        if !self.reached_wall
            && let Some(body) = world.physics.bodies.get(self.box_body)
        {
            self.peak_angular_speed = self.peak_angular_speed.max(body.angvel().length());
        }
    }

    /// Whether the box rests leaning on the wall, on its pivot edge, and was never
    /// slammed.
    fn success(&self, world: &World) -> bool {
        let o = self.outcome(world);
        (o.tilt_rad - self.lean_rad).abs() < 0.08
            && o.edge_height_m < 0.01
            && o.edge_slide_m < MAX_BASE_SLIDE_M
            && o.peak_angular_speed < self.max_angular_speed
    }

    /// Feels the index fingertip's contact force, as a person would.
    fn expert(&mut self, world: &World, contacts: &[FingertipContact], t_s: f64) -> Option<Command> {
        let force = contacts.get(INDEX_SLOT).map_or(0.0, |c| c.force_world_n.length());
        self.demonstrate(world, force, t_s).map(Command::from)
    }

    fn time_limit_s(&self) -> f64 {
        12.0
    }
}
