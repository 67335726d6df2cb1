//! Light-bulb screwing: a bulb sits loosely in a fixed lamp socket; four fingertips
//! grip it round its equator, twist it, let go, turn back and grip again until it is
//! seated (paper Sec. "Dexterous policy learning with human-only"). The wrist stays
//! still; every fingertip is commanded on its own (SPEC 1.6: the action is the four
//! fingertip positions).
//!
//! The thread is a revolute joint about the socket's vertical axis (Rapier's
//! solver) whose motor holds the bulb with a bounded torque: thread friction, which
//! grows as the bulb nears its seat and becomes far more than the fingers can turn
//! once it is seated. The socket carries the bulb down by the thread's pitch as it
//! turns. A grip turns the bulb only while `4 mu N R` exceeds the thread's torque
//! (mu friction, N each fingertip's press, R the bulb's radius): too light a grip
//! slips, and a fingertip that misses the glass turns nothing.
//!
//! The lamp stands a few millimetres off where the hand expects it, differently in
//! every episode (the paper randomises the wrist pose per demonstration). The
//! demonstrator sees it, closes each fingertip until it feels the glass, presses to
//! its grip force, and twists. Threads turn in clockwise seen from above
//! (about -z); [`LightBulb::turned_rad`] counts turns in as positive.
//!
//! Frames: world z up; the hand's expected bulb centre is [`BULB_CENTRE`]. Each
//! fingertip points down (sensor x = -z) with its pad facing the hand's axis.

use rand::Rng;
use rapier3d::math::{Mat3, Rotation, Vector};
use rapier3d::prelude::*;

use crate::hand::{FingerPlacement, Hand};
use crate::objects::ObjectSpec;
use crate::sensors::{normal, uniform};
use crate::tasks::scene::{Command, Scene};
use crate::world::{FingertipContact, World, pose_vector};

/// Where the hand expects the bulb's centre, metres, world frame.
pub const BULB_CENTRE: Vector = Vector::new(0.0, 0.0, 0.15);
/// The still wrist: above the expected bulb, metres, and its canonical rotation.
const WRIST: (Vector, Rotation) = (Vector::new(0.0, 0.0, 0.24), Rotation::IDENTITY);
/// How far the lamp stands off [`BULB_CENTRE`] at most, per axis, metres.
pub const LAMP_OFFSET_M: f32 = 0.006;
/// Turn from the loose start to the seat, radians (one and a half turns).
pub const SEAT_TURN_RAD: f32 = 3.0 * std::f32::consts::PI;
/// Thread pitch: how far the bulb sinks per radian turned in, metres (E26: 3.6 mm
/// per turn).
pub const PITCH_M_PER_RAD: f32 = 0.0036 / (2.0 * std::f32::consts::PI);
/// Thread friction torque on the loose bulb, N·m.
pub const THREAD_TORQUE_NM: f32 = 0.012;
/// Thread friction torque in the last radian before the seat, rising to this, N·m.
pub const TIGHT_TORQUE_NM: f32 = 0.035;
/// Torque holding a seated bulb, N·m: no grip turns it further.
pub const SEATED_TORQUE_NM: f32 = 0.5;
/// Success: turned in to within this of the seat, radians.
pub const SEAT_TOLERANCE_RAD: f32 = 0.05;

/// Fingertip angles about the bulb's axis, radians from +x, in sensor order: the
/// thumb opposite the three fingers.
const FINGER_ANGLES_RAD: [f32; 4] = [std::f32::consts::PI, 0.7, 0.0, -0.7];
/// How far an open fingertip stands off the glass, metres.
const OPEN_GAP_M: f32 = 0.012;

/// The demonstrator's phase within one twist.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Closing on the glass until every fingertip presses with its grip force.
    Close,
    /// Holding the grip for a moment before twisting (since when, seconds).
    Settle(f64),
    /// Turning the grip in (how far so far, radians).
    Twist(f32),
    /// Letting go, backing off along the radius.
    Open,
    /// Turning the open hand back (how far is left, radians).
    Return(f32),
    /// Seated: letting go, then done (since when, seconds).
    Done(f64),
}

/// The scripted demonstrator's plan and state.
#[derive(Debug, Clone)]
struct Expert {
    /// The bulb's centre as the demonstrator sees it (its estimate), metres.
    centre: Vector,
    /// Grip force per fingertip, newtons.
    grip_n: [f32; 4],
    /// Twist per grip, radians.
    twist_rad: f32,
    /// Radial closing speed, m/s.
    close_speed: f32,
    /// Turning speed of the grip, rad/s.
    turn_speed: f32,
    /// Fingertip stiffness, N/m.
    stiffness: f32,
    /// Fingertip radius, metres.
    tip_radius_m: f32,
    /// Commanded fingertip positions, metres, world frame.
    targets: Vec<Vector>,
    /// Where each fingertip's target stops closing, once it felt the glass.
    stop_radius: [Option<f32>; 4],
    phase: Phase,
    last_t: f64,
}

/// The light-bulb scene.
#[derive(Debug, Clone)]
pub struct LightBulb {
    /// The bulb.
    pub object: ObjectSpec,
    bulb: RigidBodyHandle,
    socket: RigidBodyHandle,
    thread: ImpulseJointHandle,
    socket_start: Vector,
    radius_m: f32,
    turned_rad: f32,
    last_yaw: f32,
    placements: Vec<FingerPlacement>,
    expert: Expert,
}

/// The sensor frame of a fingertip at `position`: pointing down, the pad facing the
/// hand's axis through [`BULB_CENTRE`].
pub fn fingertip_frame(position: Vector) -> Rotation {
    let inward = Vector::new(BULB_CENTRE.x - position.x, BULB_CENTRE.y - position.y, 0.0).normalize_or(Vector::X);
    let down = Vector::new(0.0, 0.0, -1.0);
    Rotation::from_mat3(&Mat3::from_cols(down, inward.cross(down), inward))
}

/// Every fingertip at its position, in its [`fingertip_frame`]; the wrist stays put.
fn fingertips_at(positions: impl Iterator<Item = Vector>) -> Command {
    Command::Fingertips { wrist: WRIST, tips: positions.map(|p| (p, fingertip_frame(p))).collect() }
}

/// `p` moved `step` metres along its radius from the vertical through `centre`
/// (negative: inwards).
fn radially(p: Vector, centre: Vector, step: f32) -> Vector {
    p + Vector::new(p.x - centre.x, p.y - centre.y, 0.0).normalize_or(Vector::X) * step
}

fn yaw(rotation: Rotation) -> f32 {
    let x = rotation * Vector::X;
    x.y.atan2(x.x)
}

/// The bulb's rotation about the vertical in an object pose (position, rotation
/// vector; [`Scene::object_pose`]), radians in [-pi, pi).
pub fn yaw_of(pose: &[f32; 6]) -> f32 {
    yaw(Rotation::from_scaled_axis(Vector::new(pose[3], pose[4], pose[5])))
}

/// `angle` wrapped into [-pi, pi).
pub fn wrap(angle: f32) -> f32 {
    let tau = 2.0 * std::f32::consts::PI;
    (angle + std::f32::consts::PI).rem_euclid(tau) - std::f32::consts::PI
}

/// How far the bulb has turned in at each pose of a trace (positions, rotation
/// vectors), counted as the scene counts it: the rotation about -z since the first
/// pose, unwrapped, in turns. The seat lies at [`SEAT_TURN_RAD`] / 2π.
pub fn turned_in(poses: &[[f32; 6]]) -> Vec<f32> {
    let (mut last, mut sum) = (poses.first().map_or(0.0, yaw_of), 0.0);
    poses
        .iter()
        .map(|p| {
            let yaw = yaw_of(p);
            sum -= wrap(yaw - last);
            last = yaw;
            sum / std::f32::consts::TAU
        })
        .collect()
}

impl LightBulb {
    /// Builds the lamp and the bulb in `world` for `object`; the lamp's offset and
    /// the demonstrator's plan are drawn from `rng`, the plan scaled by the hand's
    /// speed and variability.
    pub fn build(world: &mut World, object: ObjectSpec, hand: &Hand, rng: &mut impl Rng) -> Self {
        let radius_m = object.size_m[0] / 2.0;
        let mut off = || uniform(rng, -LAMP_OFFSET_M, LAMP_OFFSET_M);
        let offset = Vector::new(off(), off(), 0.0);
        let centre = BULB_CENTRE + offset;
        // The socket: a kinematic body below the bulb that sinks with the thread.
        let neck = Vector::new(0.0, 0.0, radius_m + 0.01);
        let socket_start = centre - neck;
        let socket = world.physics.insert_body(RigidBodyBuilder::kinematic_position_based().translation(socket_start));
        let bulb = RigidBodyBuilder::dynamic().translation(centre).can_sleep(false);
        let bulb = world.physics.insert_body(bulb);
        let glass = ColliderBuilder::ball(radius_m).mass(object.mass_kg).friction(object.friction);
        world.physics.insert_collider(glass.build(), Some(bulb));
        let thread = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(neck)
            .local_anchor2(Vector::ZERO)
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.0, 50.0)
            .motor_max_force(THREAD_TORQUE_NM)
            .contacts_enabled(false);
        let thread = world.physics.insert_impulse_joint(socket, bulb, thread);

        let tip_radius_m = hand.tip.radius_m;
        let open = radius_m + tip_radius_m + OPEN_GAP_M;
        let v = hand.variability;
        // The demonstrator sees the lamp, to within a few millimetres.
        let seen = centre + Vector::new(normal(rng), normal(rng), 0.0) * (0.0015 * v);
        let start_turn = uniform(rng, -0.1, 0.1) * v;
        let targets: Vec<Vector> = FINGER_ANGLES_RAD
            .iter()
            .map(|a| seen + Vector::new((a + start_turn).cos(), (a + start_turn).sin(), 0.0) * open)
            .collect();
        let placements = targets
            .iter()
            .map(|&p| FingerPlacement { pos_in_wrist_m: p - WRIST.0, frame_in_wrist: fingertip_frame(p), press_m: 0.0 })
            .collect();
        let grip = uniform(rng, 0.7, 1.0 + 0.3 * v);
        let expert = Expert {
            centre: seen,
            // The thumb presses against three fingers.
            grip_n: [1.6 * grip, grip, grip, grip],
            twist_rad: uniform(rng, 0.75 - 0.1 * v, 0.85 + 0.1 * v),
            close_speed: hand.speed * uniform(rng, 0.035, 0.045),
            turn_speed: hand.speed * uniform(rng, 1.0, 1.3),
            stiffness: hand.tip.stiffness_n_per_m,
            tip_radius_m,
            targets,
            stop_radius: [None; 4],
            phase: Phase::Close,
            last_t: 0.0,
        };
        let last_yaw = yaw(world.body_pose(bulb).rotation);
        Self { object, bulb, socket, thread, socket_start, radius_m, turned_rad: 0.0, last_yaw, placements, expert }
    }

    /// How far the bulb has turned in since the start, radians (negative: out).
    pub fn turned_rad(&self) -> f32 {
        self.turned_rad
    }

    /// The thread's friction torque at `turned` radians in, N·m.
    fn thread_torque(turned: f32) -> f32 {
        if turned >= SEAT_TURN_RAD {
            SEATED_TORQUE_NM
        } else {
            let tight = (turned - (SEAT_TURN_RAD - 1.0)).clamp(0.0, 1.0);
            THREAD_TORQUE_NM + (TIGHT_TORQUE_NM - THREAD_TORQUE_NM) * tight
        }
    }

    /// Turns every target by `angle` about the vertical through `centre`.
    fn turn(targets: &mut [Vector], centre: Vector, angle: f32) {
        let r = Rotation::from_rotation_z(angle);
        for p in targets {
            *p = centre + r * (*p - centre);
        }
    }

    fn demonstrate(&mut self, contacts: &[FingertipContact], t_s: f64) -> Option<Command> {
        let seated = self.success_now();
        let open_radius = self.radius_m + self.expert.tip_radius_m + OPEN_GAP_M;
        let e = &mut self.expert;
        let dt = (t_s - e.last_t).max(0.0) as f32;
        e.last_t = t_s;
        let radius = |p: Vector| Vector::new(p.x - e.centre.x, p.y - e.centre.y, 0.0).length();
        match e.phase {
            Phase::Close => {
                let mut all = true;
                for k in 0..e.targets.len() {
                    let touching = contacts.get(k).is_some_and(|c| c.force_world_n.length() > 0.15);
                    let r = radius(e.targets[k]);
                    if e.stop_radius[k].is_none() && touching {
                        // Felt the glass: press on by the grip force's depth.
                        e.stop_radius[k] = Some(r - e.grip_n[k] / e.stiffness);
                    }
                    let stop = e.stop_radius[k].unwrap_or(0.0);
                    let step = (e.close_speed * dt).min((r - stop).max(0.0));
                    e.targets[k] = radially(e.targets[k], e.centre, -step);
                    all &= e.stop_radius[k].is_some() && r - step <= stop + 1e-5;
                }
                if all {
                    e.phase = Phase::Settle(t_s);
                }
            }
            Phase::Settle(since) => {
                if t_s - since > 0.1 {
                    e.phase = Phase::Twist(0.0);
                }
            }
            Phase::Twist(done) => {
                let step = (e.turn_speed * dt).min(e.twist_rad - done);
                Self::turn(&mut e.targets, e.centre, -step);
                e.phase = if seated {
                    Phase::Done(t_s)
                } else if done + step >= e.twist_rad {
                    Phase::Open
                } else {
                    Phase::Twist(done + step)
                };
            }
            Phase::Open => {
                e.targets.iter_mut().for_each(|p| *p = radially(*p, e.centre, e.close_speed * 1.5 * dt));
                if e.targets.iter().all(|&p| radius(p) >= open_radius) {
                    e.phase = Phase::Return(e.twist_rad);
                }
            }
            Phase::Return(left) => {
                let step = (1.5 * e.turn_speed * dt).min(left);
                Self::turn(&mut e.targets, e.centre, step);
                if left - step <= 0.0 {
                    e.stop_radius = [None; 4];
                    e.phase = Phase::Close;
                } else {
                    e.phase = Phase::Return(left - step);
                }
            }
            Phase::Done(since) => {
                if t_s - since > 0.6 {
                    return None;
                }
                if e.targets.iter().any(|&p| radius(p) < open_radius) {
                    e.targets.iter_mut().for_each(|p| *p = radially(*p, e.centre, e.close_speed * 1.5 * dt));
                }
            }
        }
        Some(fingertips_at(self.expert.targets.iter().copied()))
    }

    fn success_now(&self) -> bool {
        self.turned_rad >= SEAT_TURN_RAD - SEAT_TOLERANCE_RAD
    }
}

impl Scene for LightBulb {
    fn placements(&self) -> &[FingerPlacement] {
        &self.placements
    }

    /// The bulb's pose: centre position (m) and rotation vector (rad).
    fn object_pose(&self, world: &World) -> [f32; 6] {
        pose_vector(world.body_pose(self.bulb))
    }

    /// Counts the turn; call once per physics step.
    fn observe_step(&mut self, world: &World) {
        let now = yaw(world.body_pose(self.bulb).rotation);
        // Turning in is clockwise seen from above (about -z).
        self.turned_rad -= wrap(now - self.last_yaw);
        self.last_yaw = now;
    }

    /// Sinks the socket by the thread's pitch and sets the thread's friction.
    fn drive(&mut self, world: &mut World) {
        let depth = PITCH_M_PER_RAD * self.turned_rad.clamp(-SEAT_TURN_RAD, SEAT_TURN_RAD);
        if let Some(socket) = world.physics.bodies.get_mut(self.socket) {
            socket.set_next_kinematic_translation(self.socket_start - Vector::Z * depth);
        }
        if let Some(thread) = world.physics.impulse_joints.get_mut(self.thread, false) {
            thread.data.set_motor_max_force(JointAxis::AngX, Self::thread_torque(self.turned_rad));
        }
    }

    /// Whether the bulb is turned in to its seat.
    fn success(&self, _world: &World) -> bool {
        self.success_now()
    }

    /// Feels each fingertip's contact force, as a person would.
    fn expert(&mut self, _world: &World, contacts: &[FingertipContact], t_s: f64) -> Option<Command> {
        self.demonstrate(contacts, t_s)
    }

    /// Every fingertip's `[x, y, z]`; the frames follow from the positions.
    fn command(&self, action: &[f32]) -> Command {
        fingertips_at(action.chunks_exact(3).map(|p| Vector::new(p[0], p[1], p[2])))
    }

    fn time_limit_s(&self) -> f64 {
        30.0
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

    #[test]
    fn turned_in_unwraps_a_clockwise_turn() {
        // Two turns clockwise seen from above, in steps of 0.5 rad.
        let steps = (2.0 * std::f32::consts::TAU / 0.5).round() as usize;
        let poses: Vec<[f32; 6]> = (0..=steps).map(|k| [0.0, 0.0, 0.1, 0.0, 0.0, wrap(-0.5 * k as f32)]).collect();
        let turns = turned_in(&poses);
        assert_eq!(turns[0], 0.0);
        assert!((turns[steps] - 0.5 * steps as f32 / std::f32::consts::TAU).abs() < 1e-4, "{}", turns[steps]);
        assert!(turns.windows(2).all(|w| w[1] > w[0]));
    }

    /// The scene with no fingertips, the bulb turned `turned` radians in, after
    /// `seconds` of a torque `torque` (N·m) about -z (turning in).
    fn twist(turned: f32, torque: f32, seconds: f32) -> LightBulb {
        let mut world = World::new();
        let object = *seen_object(Task::LightBulb).unwrap();
        let mut scene =
            LightBulb::build(&mut world, object, &Hand::of(Embodiment::Robot), &mut ChaCha8Rng::seed_from_u64(0));
        scene.turned_rad = turned;
        for _ in 0..(seconds / crate::world::PHYSICS_DT_S) as usize {
            if let Some(b) = world.physics.bodies.get_mut(scene.bulb) {
                b.reset_torques(false);
                b.add_torque(Vector::new(0.0, 0.0, -torque), true);
            }
            scene.drive(&mut world);
            world.step();
            scene.observe_step(&world);
        }
        scene
    }

    #[test]
    fn the_thread_holds_below_its_friction_and_turns_above_it() {
        let held = twist(0.0, 0.8 * THREAD_TORQUE_NM, 0.5);
        assert!(held.turned_rad().abs() < 0.01, "{}", held.turned_rad());
        // Above it, the rest accelerates I = 2/5 m R^2: theta = (tau - tau_f) t^2 / 2I.
        let (torque, t) = (1.5 * THREAD_TORQUE_NM, 0.05);
        let inertia = 0.4 * 0.030 * 0.030 * 0.030;
        let expected = (torque - THREAD_TORQUE_NM) * t * t / (2.0 * inertia);
        let turned = twist(0.0, torque, t).turned_rad();
        assert!((turned - expected).abs() < 0.2 * expected, "{turned} vs {expected}");
    }

    #[test]
    fn a_seated_bulb_holds_against_more_than_a_grip_can_give() {
        // A firm four-finger grip: 4 * mu 0.9 * 2 N * 30 mm = 0.22 N m.
        let seated = twist(SEAT_TURN_RAD, 0.22, 0.5);
        assert!((seated.turned_rad() - SEAT_TURN_RAD).abs() < 0.01, "{}", seated.turned_rad());
        assert!(seated.success(&World::new()));
        assert!(!twist(SEAT_TURN_RAD - 0.2, 0.0, 0.1).success(&World::new()));
    }

    #[test]
    fn the_socket_sinks_by_the_pitch() {
        let mut world = World::new();
        let object = *seen_object(Task::LightBulb).unwrap();
        let mut scene =
            LightBulb::build(&mut world, object, &Hand::of(Embodiment::Robot), &mut ChaCha8Rng::seed_from_u64(0));
        let z0 = scene.object_pose(&world)[2];
        scene.turned_rad = 2.0 * std::f32::consts::PI;
        for _ in 0..30 {
            scene.drive(&mut world);
            world.step();
        }
        let sunk = z0 - scene.object_pose(&world)[2];
        assert!((sunk - 0.0036).abs() < 2e-4, "{sunk}");
    }
}
