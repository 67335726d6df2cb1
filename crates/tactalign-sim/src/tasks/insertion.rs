//! Insertion: an adapter held by thumb, index and middle fingertips (the ring
//! fingertip curled clear, paper App. "H2R Policy -- Insertion") is searched over an
//! outlet, aligned and pushed in until its body seats on the outlet's face.
//!
//! The adapter is a box (the paper's height, 40 or 50 mm square) with a plug block
//! under it; the outlet is a block with a rectangular hole [`CLEARANCE_M`] wider than
//! the plug on each side, placed a few millimetres differently each episode. The adapter
//! starts on a holder [`HOLDER_DISTANCE_M`] away; the grip height, its offset along the
//! adapter and the squeeze are drawn per episode.
//!
//! Frames: world z up; the adapter's length along x, width along y (gripped on its
//! ±y faces), height along z.

use rand::Rng;
use rapier3d::math::{Pose, Vector};
use rapier3d::prelude::*;

use crate::hand::{FingerPlacement, Hand};
use crate::objects::ObjectSpec;
use crate::sensors::uniform;
use crate::tasks::grasped::{GripPoint, MateExpert, MatePlan, grip_placements, static_box, tilt_rad};
use crate::tasks::scene::INDEX_SLOT;
use crate::tasks::scene::{Command, Scene};
use crate::world::{FingertipContact, World, pose_vector};

/// The outlet's face, metres above the table.
pub const OUTLET_TOP_M: f32 = 0.04;
/// Hole depth, metres.
pub const HOLE_DEPTH_M: f32 = 0.02;
/// Plug block half extents (x, y, z), metres: 8 x 16 mm, 16 mm long.
pub const PLUG_HALF_M: [f32; 3] = [0.004, 0.008, 0.008];
/// Play between plug and hole on each side, metres.
pub const CLEARANCE_M: f32 = 0.0008;
/// How far the holder stands from the hole (-x), metres.
pub const HOLDER_DISTANCE_M: f32 = 0.07;
/// Friction between the plug and the outlet.
pub const PLUG_FRICTION: f32 = 0.1;
/// Success: the plug is in at least this share of its length.
pub const MIN_INSERTED_SHARE: f32 = 0.75;
/// Success: the adapter stands within this tilt, radians.
pub const MAX_TILT_RAD: f32 = 0.15;

/// The insertion scene.
#[derive(Debug, Clone)]
pub struct Insertion {
    /// The adapter.
    pub object: ObjectSpec,
    adapter: RigidBodyHandle,
    /// The hole's centre (x, y) and the outlet's face height (z), metres.
    hole: Vector,
    placements: Vec<FingerPlacement>,
    expert: MateExpert,
}

fn body_half(object: &ObjectSpec) -> Vector {
    Vector::new(object.size_m[0] / 2.0, object.size_m[1] / 2.0, object.size_m[2] / 2.0)
}

impl Insertion {
    /// Builds the outlet and the gripped adapter in `world`; the grasp and the
    /// demonstrator's plan are drawn from `rng`, scaled by the hand's speed and
    /// variability.
    pub fn build(world: &mut World, object: ObjectSpec, hand: &Hand, rng: &mut impl Rng) -> Self {
        let v = hand.variability;
        let table = ColliderBuilder::cuboid(0.6, 0.6, 0.05).translation(Vector::new(0.0, 0.0, -0.05)).friction(0.6);
        world.physics.insert_collider(table.build(), None);

        // The outlet, its hole somewhere near the origin.
        let [px, py, pz] = PLUG_HALF_M;
        let hole = Vector::new(uniform(rng, -0.005, 0.005), uniform(rng, -0.005, 0.005), OUTLET_TOP_M);
        let (hx, hy) = (px + CLEARANCE_M, py + CLEARANCE_M);
        let (bottom, top, e) = (OUTLET_TOP_M - HOLE_DEPTH_M, OUTLET_TOP_M, 0.05);
        static_box(world, Vector::new(-e, -e, 0.0), Vector::new(e, e, bottom), 0.5);
        static_box(world, Vector::new(-e, -e, bottom), Vector::new(hole.x - hx, e, top), 0.5);
        static_box(world, Vector::new(hole.x + hx, -e, bottom), Vector::new(e, e, top), 0.5);
        static_box(world, Vector::new(hole.x - hx, -e, bottom), Vector::new(hole.x + hx, hole.y - hy, top), 0.5);
        static_box(world, Vector::new(hole.x - hx, hole.y + hy, bottom), Vector::new(hole.x + hx, e, top), 0.5);

        // The adapter stands on a holder beside the outlet, its plug's tip 15-30 mm
        // above the outlet's face.
        let half = body_half(&object);
        let offset = Vector::new(-HOLDER_DISTANCE_M, uniform(rng, -0.01, 0.01), 0.0);
        let tip_z = OUTLET_TOP_M + uniform(rng, 0.015, 0.03);
        let centre = hole + offset + Vector::new(0.0, 0.0, tip_z - OUTLET_TOP_M + 2.0 * pz + half.z);
        let (at, post) = (Vector::new(centre.x, centre.y, 0.0), Vector::new(0.9 * px, 0.9 * py, 0.0));
        static_box(world, at - post, at + post + Vector::new(0.0, 0.0, tip_z), 0.5);
        let body = RigidBodyBuilder::dynamic().translation(centre).can_sleep(false).build();
        let adapter = world.physics.insert_body(body);
        let collider = ColliderBuilder::cuboid(half.x, half.y, half.z).mass(0.9 * object.mass_kg);
        world.physics.insert_collider(collider.friction(object.friction).build(), Some(adapter));
        let plug = ColliderBuilder::cuboid(px, py, pz).translation(Vector::new(0.0, 0.0, -half.z - pz));
        // A moulded plug on a smooth faceplate slides easily.
        let plug =
            plug.mass(0.1 * object.mass_kg).friction(PLUG_FRICTION).friction_combine_rule(CoefficientCombineRule::Min);
        world.physics.insert_collider(plug.build(), Some(adapter));

        // The grip: thumb on -y, index and middle side by side on +y, the ring clear.
        // The fingertips stay above the outlet once the adapter is seated.
        let r = hand.tip.radius_m;
        let reach = hand.tip.half_length_m + r + 0.004;
        let z = centre.z + uniform(rng, -half.z + reach, (half.z - 0.006).max(-half.z + reach + 0.002));
        let x = centre.x + uniform(rng, -0.003, 0.003) * v;
        let s = r + 0.0005;
        let squeeze = uniform(rng, 3.5, 4.0 + v);
        let (plus, minus) = (Vector::new(0.0, 1.0, 0.0), Vector::new(0.0, -1.0, 0.0));
        let grip = [
            GripPoint { point: Vector::new(x, centre.y - half.y, z), inward: plus, force_n: squeeze },
            GripPoint { point: Vector::new(x + s, centre.y + half.y, z), inward: minus, force_n: squeeze / 2.0 },
            GripPoint { point: Vector::new(x - s, centre.y + half.y, z), inward: minus, force_n: squeeze / 2.0 },
            GripPoint {
                point: Vector::new(x - 3.0 * s, centre.y + half.y + 0.02, z + 0.02),
                inward: minus,
                force_n: 0.0,
            },
        ];
        let (placements, index_target) = grip_placements(&grip, INDEX_SLOT, hand);

        let tip = Vector::new(centre.x, centre.y, tip_z);
        let aim_error = 0.0015 + 0.0025 * v;
        let (a, rho) = (uniform(rng, 0.0, std::f32::consts::TAU), aim_error * uniform(rng, 0.0, 1.0).sqrt());
        let plan = MatePlan {
            mate_offset: tip - index_target,
            start: tip,
            lift_m: 0.01,
            aim: hole + Vector::new(rho * a.cos(), rho * a.sin(), 0.0), // z: the outlet's face
            speed: hand.speed * uniform(rng, 0.02 - 0.004 * v, 0.026 + 0.004 * v),
            press_n: uniform(rng, 0.4, 0.5 + 0.3 * v),
            grip_stiffness: 3.0 * hand.tip.stiffness_n_per_m,
            pitch_m: 0.0012,
            search_speed: hand.speed * uniform(rng, 0.007, 0.009 + 0.002 * v),
            search_radius_m: 0.007,
            seat_depth_m: 2.0 * pz,
            hold_s: 0.4,
        };
        Self { object, adapter, hole, placements, expert: MateExpert::new(plan) }
    }

    fn pose(&self, world: &World) -> Pose {
        world.body_pose(self.adapter)
    }

    /// The plug's tip, metres, world frame.
    fn plug_tip(&self, world: &World) -> Vector {
        let half = body_half(&self.object);
        self.pose(world).transform_point(Vector::new(0.0, 0.0, -half.z - 2.0 * PLUG_HALF_M[2]))
    }

    /// How far the plug's tip is below the outlet's face, metres (negative above it).
    pub fn inserted_m(&self, world: &World) -> f32 {
        self.hole.z - self.plug_tip(world).z
    }
}

impl Scene for Insertion {
    fn placements(&self) -> &[FingerPlacement] {
        &self.placements
    }

    /// The adapter's pose: body centre (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6] {
        pose_vector(self.pose(world))
    }

    fn observe_step(&mut self, _world: &World) {}

    /// Whether the plug is in the hole to most of its length, the adapter upright.
    fn success(&self, world: &World) -> bool {
        let tip = self.plug_tip(world);
        let off = Vector::new(tip.x - self.hole.x, tip.y - self.hole.y, 0.0).length();
        self.inserted_m(world) >= MIN_INSERTED_SHARE * 2.0 * PLUG_HALF_M[2]
            && off < CLEARANCE_M + 0.002
            && tilt_rad(self.pose(world).rotation) < MAX_TILT_RAD
    }

    fn expert(&mut self, _world: &World, contacts: &[FingertipContact], t_s: f64) -> Option<Command> {
        self.expert.command(contacts, t_s).map(Command::from)
    }

    fn time_limit_s(&self) -> f64 {
        30.0
    }

    fn grip(&self, t_s: f64) -> f32 {
        self.expert.grip(t_s)
    }

    fn in_hand(&self) -> bool {
        self.expert.in_hand()
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use tactalign_data::recording::Embodiment;

    use super::*;
    use crate::objects::seen_object;
    use tactalign_data::task::Task;

    /// The scene with its adapter released upright at `offset` (x) from the hole, the
    /// plug's tip 2 mm above the outlet, after 0.5 s.
    fn drop_adapter(offset: f32) -> (World, Insertion) {
        let mut world = World::new();
        let object = *seen_object(Task::Insertion).unwrap();
        let scene =
            Insertion::build(&mut world, object, &Hand::of(Embodiment::Robot), &mut ChaCha8Rng::seed_from_u64(0));
        let z = OUTLET_TOP_M + 0.002 + 2.0 * PLUG_HALF_M[2] + body_half(&object).z;
        world.release(scene.adapter, Vector::new(scene.hole.x + offset, scene.hole.y, z), 0.5);
        (world, scene)
    }

    #[test]
    fn a_plug_over_the_hole_drops_in_and_seats() {
        let (world, scene) = drop_adapter(0.0);
        let inserted = scene.inserted_m(&world);
        assert!((inserted - 2.0 * PLUG_HALF_M[2]).abs() < 0.001, "{inserted}");
        assert!(scene.success(&world));
    }

    #[test]
    fn a_plug_beside_the_hole_stays_on_the_face() {
        let (world, scene) = drop_adapter(2.0 * PLUG_HALF_M[0] + CLEARANCE_M + 0.001);
        assert!(scene.inserted_m(&world).abs() < 0.001, "{}", scene.inserted_m(&world));
        assert!(!scene.success(&world));
    }
}
