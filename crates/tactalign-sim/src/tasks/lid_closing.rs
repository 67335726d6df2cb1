//! Lid closing: a lid held by all four fingertips (paper App. "H2R Policy -- Lid
//! Closing") is searched over a bottle's neck, aligned so its skirt drops over the
//! neck, and pressed down until it seats.
//!
//! The bottle stands on the table (the paper's height and width) with a neck of 30 %
//! of its width and [`NECK_HEIGHT_M`] tall; the lid is a top with a skirt
//! [`CLEARANCE_M`] wider than the neck. Bottle, neck and lid are square in section
//! (Rapier's cylinders kept stale face contacts against flat faces). The thumb holds the
//! skirt on -y, the index, middle and ring fingertips side by side on +y. The lid starts
//! on a holder [`HOLDER_DISTANCE_M`] away; the grip height and squeeze are drawn per
//! episode, and the bottle stands a few millimetres differently each time.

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

/// The neck's height above the bottle's shoulder, metres.
pub const NECK_HEIGHT_M: f32 = 0.035;
/// Neck radius as a share of the bottle's width.
pub const NECK_SHARE: f32 = 0.3;
/// Play between the skirt and the neck, metres.
pub const CLEARANCE_M: f32 = 0.0012;
/// Skirt wall thickness, metres.
pub const SKIRT_WALL_M: f32 = 0.0025;
/// Skirt height below the lid's top, metres.
pub const SKIRT_HEIGHT_M: f32 = 0.012;
/// Thickness of the lid's top, metres.
pub const TOP_THICKNESS_M: f32 = 0.004;
/// How far the lid's holder stands from the neck (-x), metres.
pub const HOLDER_DISTANCE_M: f32 = 0.1;
/// Friction between lid and neck (smooth plastic).
pub const NECK_FRICTION: f32 = 0.1;
/// Success: the lid's top rests within this of the neck's rim, metres.
pub const MAX_SEAT_GAP_M: f32 = 0.0025;
/// Success: the lid stands within this tilt, radians.
pub const MAX_TILT_RAD: f32 = 0.12;

/// The lid-closing scene.
#[derive(Debug, Clone)]
pub struct LidClosing {
    /// The bottle and lid.
    pub object: ObjectSpec,
    lid: RigidBodyHandle,
    /// The neck's axis (x, y) and rim height (z), metres.
    neck: Vector,
    placements: Vec<FingerPlacement>,
    expert: MateExpert,
}

impl LidClosing {
    /// Builds the bottle and the gripped lid in `world`; the grasp and the
    /// demonstrator's plan are drawn from `rng`, scaled by the hand's speed and
    /// variability.
    pub fn build(world: &mut World, object: ObjectSpec, hand: &Hand, rng: &mut impl Rng) -> Self {
        let v = hand.variability;
        let table = ColliderBuilder::cuboid(0.6, 0.6, 0.05).translation(Vector::new(0.0, 0.0, -0.05)).friction(0.6);
        world.physics.insert_collider(table.build(), None);

        // The bottle and its neck, square in section: Rapier's round shapes keep stale
        // face contacts against flat ones, boxes meet boxes reliably.
        let (width, height) = (object.size_m[0], object.size_m[2]);
        let neck_r = NECK_SHARE * width;
        let neck = Vector::new(uniform(rng, -0.005, 0.005), uniform(rng, -0.005, 0.005), height);
        let body_top = height - NECK_HEIGHT_M;
        let w = Vector::new(width / 2.0, width / 2.0, 0.0);
        let ground = Vector::new(neck.x, neck.y, 0.0);
        static_box(world, ground - w, ground + w + Vector::new(0.0, 0.0, body_top), 0.5);
        let neck_box = ColliderBuilder::cuboid(neck_r, neck_r, NECK_HEIGHT_M / 2.0)
            .translation(Vector::new(neck.x, neck.y, height - NECK_HEIGHT_M / 2.0))
            .friction(NECK_FRICTION)
            .friction_combine_rule(CoefficientCombineRule::Min);
        world.physics.insert_collider(neck_box.build(), None);

        // The lid on a holder beside the bottle, its skirt's rim 15-30 mm above the
        // neck. Body origin: the centre of the top.
        let inner = neck_r + CLEARANCE_M;
        let outer = inner + SKIRT_WALL_M;
        let offset = Vector::new(-HOLDER_DISTANCE_M, uniform(rng, -0.01, 0.01), 0.0);
        let rim_z = height + uniform(rng, 0.015, 0.03);
        let centre = Vector::new(neck.x + offset.x, neck.y + offset.y, rim_z + SKIRT_HEIGHT_M + TOP_THICKNESS_M / 2.0);
        let (at, post) = (Vector::new(centre.x, centre.y, 0.0), Vector::new(0.008, 0.008, 0.0));
        static_box(world, at - post, at + post + Vector::new(0.0, 0.0, rim_z + SKIRT_HEIGHT_M), 0.5);
        let body = RigidBodyBuilder::dynamic().translation(centre).can_sleep(false).build();
        let lid = world.physics.insert_body(body);
        let top = ColliderBuilder::cuboid(outer, outer, TOP_THICKNESS_M / 2.0);
        world.physics.insert_collider(top.mass(0.4 * object.mass_kg).friction(object.friction).build(), Some(lid));
        let skirt_z = -TOP_THICKNESS_M / 2.0 - SKIRT_HEIGHT_M / 2.0;
        let mid = inner + SKIRT_WALL_M / 2.0;
        for (at, half) in [
            (Vector::new(mid, 0.0, skirt_z), Vector::new(SKIRT_WALL_M / 2.0, outer, SKIRT_HEIGHT_M / 2.0)),
            (Vector::new(-mid, 0.0, skirt_z), Vector::new(SKIRT_WALL_M / 2.0, outer, SKIRT_HEIGHT_M / 2.0)),
            (Vector::new(0.0, mid, skirt_z), Vector::new(inner, SKIRT_WALL_M / 2.0, SKIRT_HEIGHT_M / 2.0)),
            (Vector::new(0.0, -mid, skirt_z), Vector::new(inner, SKIRT_WALL_M / 2.0, SKIRT_HEIGHT_M / 2.0)),
        ] {
            let wall = ColliderBuilder::cuboid(half.x, half.y, half.z)
                .translation(at)
                .mass(0.15 * object.mass_kg)
                .friction(object.friction);
            world.physics.insert_collider(wall.build(), Some(lid));
        }

        // The grip on the skirt's outside, around its middle height: the thumb on -y,
        // index, middle and ring side by side on +y, a third of its squeeze each.
        let z = rim_z + SKIRT_HEIGHT_M / 2.0 + uniform(rng, -0.002, 0.002);
        let squeeze = uniform(rng, 3.0, 3.5 + v);
        // Spread 25 mm apart (the robot's fingertips, 24 mm wide, just clear each other).
        let s = 0.025;
        let (plus, minus) = (Vector::new(0.0, 1.0, 0.0), Vector::new(0.0, -1.0, 0.0));
        let on_plus = |dx: f32| GripPoint {
            point: Vector::new(centre.x + dx, centre.y + outer, z),
            inward: minus,
            force_n: squeeze / 3.0,
        };
        let thumb = GripPoint { point: Vector::new(centre.x, centre.y - outer, z), inward: plus, force_n: squeeze };
        let grip = [thumb, on_plus(s), on_plus(0.0), on_plus(-s)];
        let (placements, index_target) = grip_placements(&grip, INDEX_SLOT, hand);

        let rim = Vector::new(centre.x, centre.y, rim_z);
        let aim_error = 0.0015 + 0.0025 * v;
        let (a, rho) = (uniform(rng, 0.0, std::f32::consts::TAU), aim_error * uniform(rng, 0.0, 1.0).sqrt());
        let plan = MatePlan {
            mate_offset: rim - index_target,
            start: rim,
            lift_m: SKIRT_HEIGHT_M + 0.008,
            aim: neck + Vector::new(rho * a.cos(), rho * a.sin(), 0.0), // z: the neck's rim
            speed: hand.speed * uniform(rng, 0.02 - 0.004 * v, 0.026 + 0.004 * v),
            press_n: uniform(rng, 0.4, 0.5 + 0.3 * v),
            grip_stiffness: 4.0 * hand.tip.stiffness_n_per_m,
            pitch_m: 0.0015,
            search_speed: hand.speed * uniform(rng, 0.007, 0.009 + 0.002 * v),
            search_radius_m: 0.007,
            seat_depth_m: SKIRT_HEIGHT_M,
            hold_s: 0.4,
        };
        Self { object, lid, neck, placements, expert: MateExpert::new(plan) }
    }

    fn pose(&self, world: &World) -> Pose {
        world.body_pose(self.lid)
    }

    /// The gap between the lid's top (underside) and the neck's rim, metres, and how
    /// far the lid's axis is off the neck's, metres.
    pub fn seat(&self, world: &World) -> (f32, f32) {
        let pose = self.pose(world);
        let underside = pose.transform_point(Vector::new(0.0, 0.0, -TOP_THICKNESS_M / 2.0));
        let off = Vector::new(underside.x - self.neck.x, underside.y - self.neck.y, 0.0).length();
        (underside.z - self.neck.z, off)
    }
}

impl Scene for LidClosing {
    fn placements(&self) -> &[FingerPlacement] {
        &self.placements
    }

    /// The lid's pose: centre of its top (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6] {
        pose_vector(self.pose(world))
    }

    fn observe_step(&mut self, _world: &World) {}

    /// Whether the lid sits down on the neck, centred and level.
    fn success(&self, world: &World) -> bool {
        let (gap, off) = self.seat(world);
        gap.abs() < MAX_SEAT_GAP_M && off < CLEARANCE_M + 0.001 && tilt_rad(self.pose(world).rotation) < MAX_TILT_RAD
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

    /// The scene with its lid released at `offset` from the neck's axis, its rim 2 mm
    /// above the neck, after 0.5 s of falling freely (an
    /// unheld lid off the axis catches on the rim and tips).
    fn drop_lid(offset: f32) -> (World, LidClosing) {
        let mut world = World::new();
        let object = *seen_object(Task::LidClosing).unwrap();
        let scene =
            LidClosing::build(&mut world, object, &Hand::of(Embodiment::Robot), &mut ChaCha8Rng::seed_from_u64(0));
        let z = scene.neck.z + 0.002 + SKIRT_HEIGHT_M + TOP_THICKNESS_M / 2.0;
        world.release(scene.lid, Vector::new(scene.neck.x + offset, scene.neck.y, z), 0.5);
        (world, scene)
    }

    #[test]
    fn a_centred_lid_drops_over_the_neck_and_seats() {
        let (world, scene) = drop_lid(0.0);
        let (gap, off) = scene.seat(&world);
        assert!(gap.abs() < 0.001 && off < CLEARANCE_M + 1e-4, "gap {gap} off {off}");
        assert!(scene.success(&world));
    }

    #[test]
    fn an_offset_lid_lands_on_the_rim_and_does_not_seat() {
        let (world, scene) = drop_lid(CLEARANCE_M + 0.001);
        assert!(!scene.success(&world), "{:?}", scene.seat(&world));
    }
}
