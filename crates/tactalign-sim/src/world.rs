//! The physics world: a Rapier scene with compliant fingertips.
//!
//! Each fingertip is a dynamic capsule (rotation held to its commanded frame) pulled
//! towards its commanded position by a spring-damper, the finger's own compliance:
//! `F_spring = k (x_cmd - x) - c v`. Contact forces are therefore finite and smooth,
//! and they are read back exactly by momentum balance over each step,
//! `F_contact = m (v_after - v_before) / dt - F_spring` (the fingertip has no gravity:
//! the arm holds it), which includes friction as the solver applied it. The contact
//! location is the impulse-weighted mean of the solver's contact points on the
//! fingertip, in the fingertip's sensor frame.
//!
//! Units: metres, kilograms, seconds, newtons. World frame = robot base frame, z up.

use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::prelude::*;

/// Physics step, seconds: 300 Hz, a multiple of both recording rates' periods'
/// divisors (glove 30 fps = every 10 steps, robot 100 fps = every 3 steps).
pub const PHYSICS_DT_S: f32 = 1.0 / 300.0;

/// A fingertip's mechanical parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingertipParams {
    /// Capsule radius, metres.
    pub radius_m: f32,
    /// Half length of the capsule's straight section, metres.
    pub half_length_m: f32,
    /// Moving mass, kilograms.
    pub mass_kg: f32,
    /// Spring stiffness towards the commanded position, N/m.
    pub stiffness_n_per_m: f32,
    /// Damping, N·s/m.
    pub damping_n_s_per_m: f32,
    /// Friction coefficient of the fingertip's surface.
    pub friction: f32,
}

/// What one fingertip felt during the last step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FingertipContact {
    /// Contact force on the fingertip, newtons, world frame.
    pub force_world_n: Vector,
    /// Contact force on the fingertip, newtons, sensor frame.
    pub force_sensor_n: Vector,
    /// Impulse-weighted contact point, metres, sensor frame (zero without contact).
    pub point_sensor_m: Vector,
    /// Whether the solver applied any contact impulse.
    pub touching: bool,
}

/// One fingertip in the world.
#[derive(Debug, Clone)]
pub struct Fingertip {
    /// Mechanical parameters.
    pub params: FingertipParams,
    body: RigidBodyHandle,
    collider: ColliderHandle,
    target: Vector,
    frame: Rotation,
    spring_force: Vector,
    velocity_before: Vector,
    contact: FingertipContact,
}

impl Fingertip {
    /// Actual position, metres, world frame.
    pub fn position(&self, world: &World) -> Vector {
        world.physics.bodies.get(self.body).map_or(Vector::ZERO, |b| b.translation())
    }

    /// Sensor frame orientation (world from sensor).
    pub fn frame(&self) -> Rotation {
        self.frame
    }

    /// Last step's contact.
    pub fn contact(&self) -> FingertipContact {
        self.contact
    }

    /// The commanded position, metres, world frame.
    pub fn target(&self) -> Vector {
        self.target
    }
}

/// A Rapier world with K fingertips and whatever objects a task adds.
pub struct World {
    /// The Rapier world; tasks add their static and dynamic bodies to it.
    pub physics: PhysicsWorld,
    /// The fingertips, in sensor order.
    pub fingertips: Vec<Fingertip>,
    /// Simulated time, seconds.
    pub time_s: f64,
}

impl World {
    /// An empty world with gravity and a friction model that reports per-contact
    /// friction, at [`PHYSICS_DT_S`].
    pub fn new() -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = PHYSICS_DT_S;
        physics.integration_parameters.friction_model = FrictionModel::Coulomb;
        physics.integration_parameters.length_unit = 0.1;
        Self { physics, fingertips: Vec::new(), time_s: 0.0 }
    }

    /// Adds a fingertip at `position` with sensor frame `frame` (world from sensor).
    pub fn add_fingertip(&mut self, params: FingertipParams, position: Vector, frame: Rotation) -> usize {
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(position, frame))
            .gravity_scale(0.0)
            .lock_rotations()
            .can_sleep(false)
            .ccd_enabled(true)
            .build();
        let body = self.physics.insert_body(body);
        let collider = ColliderBuilder::capsule_x(params.half_length_m, params.radius_m)
            .mass(params.mass_kg)
            .friction(params.friction)
            .build();
        let collider = self.physics.insert_collider(collider, Some(body));
        self.fingertips.push(Fingertip {
            params,
            body,
            collider,
            target: position,
            frame,
            spring_force: Vector::ZERO,
            velocity_before: Vector::ZERO,
            contact: FingertipContact::default(),
        });
        self.fingertips.len() - 1
    }

    /// Commands fingertip `k` to `target` with sensor frame `frame`.
    pub fn command(&mut self, k: usize, target: Vector, frame: Rotation) {
        if let Some(tip) = self.fingertips.get_mut(k) {
            tip.target = target;
            tip.frame = frame;
        }
    }

    /// Advances one physics step and reads every fingertip's contact.
    pub fn step(&mut self) {
        let dt = self.physics.integration_parameters.dt;
        for tip in &mut self.fingertips {
            let Some(body) = self.physics.bodies.get_mut(tip.body) else { continue };
            let x = body.translation();
            let v = body.linvel();
            let force = (tip.target - x) * tip.params.stiffness_n_per_m - v * tip.params.damping_n_s_per_m;
            body.reset_forces(false);
            body.add_force(force, true);
            body.set_rotation(tip.frame, true);
            tip.spring_force = force;
            tip.velocity_before = v;
        }
        self.physics.step();
        self.time_s += f64::from(dt);
        for k in 0..self.fingertips.len() {
            let contact = self.read_contact(k, dt);
            self.fingertips[k].contact = contact;
        }
    }

    fn read_contact(&self, k: usize, dt: f32) -> FingertipContact {
        let tip = &self.fingertips[k];
        let Some(body) = self.physics.bodies.get(tip.body) else { return FingertipContact::default() };
        let dv = body.linvel() - tip.velocity_before;
        let mut touching = false;
        let (mut weighted, mut total) = (Vector::ZERO, 0.0_f32);
        for pair in self.physics.contact_pairs_with(tip.collider) {
            let first = pair.collider1 == tip.collider;
            for manifold in pair.solver_manifolds() {
                for point in &manifold.points {
                    let impulse = point.data.impulse;
                    if impulse > 0.0 {
                        touching = true;
                        let p = if first { point.local_p1 } else { point.local_p2 };
                        weighted += p * impulse;
                        total += impulse;
                    }
                }
            }
        }
        if !touching {
            return FingertipContact::default();
        }
        let force_world = dv * (tip.params.mass_kg / dt) - tip.spring_force;
        FingertipContact {
            force_world_n: force_world,
            force_sensor_n: tip.frame.inverse() * force_world,
            point_sensor_m: weighted / total.max(f32::EPSILON),
            touching,
        }
    }
}

impl World {
    /// The pose of `body` (identity once it is gone).
    pub fn body_pose(&self, body: RigidBodyHandle) -> Pose {
        self.physics.bodies.get(body).map_or(Pose::IDENTITY, |b| *b.position())
    }

    /// Puts `body` at rest at `position` (its rotation kept) and steps for `seconds`
    /// (for testing a scene's geometry and success test).
    pub fn release(&mut self, body: RigidBodyHandle, position: Vector, seconds: f32) {
        if let Some(b) = self.physics.bodies.get_mut(body) {
            b.set_translation(position, true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
        for _ in 0..(seconds / PHYSICS_DT_S).round() as usize {
            self.step();
        }
    }
}

/// A pose as position (m) and rotation vector (rad): the datasets' object pose.
pub fn pose_vector(pose: Pose) -> [f32; 6] {
    let (p, r) = (pose.translation, pose.rotation.to_scaled_axis());
    [p.x, p.y, p.z, r.x, r.y, r.z]
}

impl Default for World {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tip() -> FingertipParams {
        FingertipParams {
            radius_m: 0.01,
            half_length_m: 0.01,
            mass_kg: 0.02,
            stiffness_n_per_m: 300.0,
            damping_n_s_per_m: 3.0,
            friction: 0.9,
        }
    }

    fn with_table() -> World {
        let mut world = World::new();
        let table = ColliderBuilder::cuboid(0.5, 0.5, 0.05).translation(Vector::new(0.0, 0.0, -0.05)).build();
        world.physics.insert_collider(table, None);
        world
    }

    #[test]
    fn pressing_on_a_table_reads_the_spring_force() {
        let mut world = with_table();
        // Pad facing down: sensor z = world -z (rotate pi about x).
        let frame = Rotation::from_rotation_x(std::f32::consts::PI);
        world.add_fingertip(tip(), Vector::new(0.0, 0.0, 0.02), frame);
        // Command 5 mm into the table: static force 300 N/m * 5 mm = 1.5 N up.
        world.command(0, Vector::new(0.0, 0.0, 0.01 - 0.005), frame);
        for _ in 0..600 {
            world.step();
        }
        let c = world.fingertips[0].contact();
        assert!(c.touching);
        assert!((c.force_world_n.z - 1.5).abs() < 0.1, "{:?}", c.force_world_n);
        // On the pad: the sensor frame's -z pushes into the pad.
        assert!((c.force_sensor_n.z + 1.5).abs() < 0.1, "{:?}", c.force_sensor_n);
        assert!(c.point_sensor_m.z > 0.009, "contact on the pad side: {:?}", c.point_sensor_m);
    }

    #[test]
    fn no_contact_reads_zero() {
        let mut world = with_table();
        world.add_fingertip(tip(), Vector::new(0.0, 0.0, 0.1), Rotation::IDENTITY);
        for _ in 0..30 {
            world.step();
        }
        assert_eq!(world.fingertips[0].contact(), FingertipContact::default());
    }

    #[test]
    fn sliding_reads_friction_against_the_motion() {
        let mut world = with_table();
        let frame = Rotation::from_rotation_x(std::f32::consts::PI);
        world.add_fingertip(tip(), Vector::new(0.0, 0.0, 0.006), frame);
        let mut x = 0.0;
        let mut shear = Vec::new();
        for i in 0..900 {
            if i > 300 {
                x += 0.05 * PHYSICS_DT_S; // 5 cm/s along +x
            }
            world.command(0, Vector::new(x, 0.0, 0.004), frame);
            world.step();
            if i > 600 {
                shear.push(world.fingertips[0].contact().force_world_n);
            }
        }
        let mean = shear.iter().copied().sum::<Vector>() / shear.len() as f32;
        // Kinetic friction opposes +x motion and is about mu times the normal force.
        assert!(mean.x < 0.0, "{mean:?}");
        assert!((mean.x.abs() / mean.z - 0.9).abs() < 0.25, "mu = {}", mean.x.abs() / mean.z);
    }
}
