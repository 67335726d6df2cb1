//! What insertion and lid closing share: a part held in a pinch grip is searched,
//! aligned and pushed onto a fixed counterpart (an adapter's plug into an outlet, a
//! lid's skirt over a bottle's neck).
//!
//! **The grip.** The part starts on a holder beside the counterpart with the fingers
//! open around it; the grip closes on a fixed schedule ([`grip_schedule`]) and the part
//! then hangs in the fingers by friction: each gripping fingertip is commanded past the
//! surface it touches ([`FingerPlacement::press_m`]), so it squeezes with its own
//! compliance and the part can slip, tilt or be pushed back in the grip when it meets the
//! world. Where the fingers hold the part is drawn per episode (the randomised grasp), so
//! the part's position relative to the fingertips varies. Demonstrations open the grip
//! again at the end: both ends of an episode are free of contact, as the glove's
//! baseline needs (SPEC 1.1).
//!
//! **The demonstrator** works from what its fingers feel. Its *load* is the weight the
//! fingertips carry, `-Σ F_z` of their contact forces (N); *support* is the load before
//! contact minus the load now, the force the counterpart pushes back with. It lifts the
//! part off its holder, carries its mating point over where it believes the counterpart
//! is (a few millimetres off), lowers it until support appears (contact), searches along
//! a spiral with a light press until support vanishes (the part dropped into place),
//! pushes down until support rises again (seated), holds, lets go and draws back. A jam
//! before the seating depth (a cocked part) makes it lift clear and come down again where
//! it was.

use rapier3d::math::{Rotation, Vector};
use rapier3d::prelude::*;

use crate::hand::{FingerPlacement, Hand};
use crate::tasks::scene::WristCommand;
use crate::world::{FingertipContact, World};

/// Where one fingertip holds the part, at the start, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripPoint {
    /// The point of the part's surface the pad touches, metres (for a free fingertip,
    /// where its pad would be).
    pub point: Vector,
    /// Unit normal from the fingertip into the part (the pad faces along it).
    pub inward: Vector,
    /// Squeeze, newtons (zero for a fingertip that does not grip).
    pub force_n: f32,
}

/// Placements for fingertips pointing down (sensor x = world -z) with their pads on
/// `points`, relative to the index fingertip's target (wrist = world frame at the
/// canonical rotation). Returns the placements and the index target, world frame.
pub fn grip_placements(points: &[GripPoint], index_slot: usize, hand: &Hand) -> (Vec<FingerPlacement>, Vector) {
    let r = hand.tip.radius_m;
    let targets: Vec<(Vector, f32)> = points
        .iter()
        .map(|g| {
            let press = g.force_n / hand.tip.stiffness_n_per_m;
            (g.point - g.inward * r + g.inward * press, press)
        })
        .collect();
    let index_target = targets.get(index_slot).map_or(Vector::ZERO, |t| t.0);
    let placements = points
        .iter()
        .zip(&targets)
        .map(|(g, &(target, press))| {
            let axis = -Vector::Z;
            let frame = Rotation::from_mat3(&Mat3::from_cols(axis, g.inward.cross(axis), g.inward));
            FingerPlacement { pos_in_wrist_m: target - index_target, frame_in_wrist: frame, press_m: press }
        })
        .collect();
    (placements, index_target)
}

/// Adds a static box spanning `min..max` (metres, world frame).
pub fn static_box(world: &mut World, min: Vector, max: Vector, friction: f32) {
    let half = (max - min) / 2.0;
    let collider = ColliderBuilder::cuboid(half.x, half.y, half.z).translation(min + half).friction(friction);
    world.physics.insert_collider(collider.build(), None);
}

/// Tilt of a body's z axis from the vertical, radians.
pub fn tilt_rad(rotation: Rotation) -> f32 {
    (rotation * Vector::Z).z.clamp(-1.0, 1.0).acos()
}

/// The demonstrator's plan for one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatePlan {
    /// From the index fingertip's command to the part's mating point, metres (the
    /// demonstrator sees where the part sits in its grip).
    pub mate_offset: Vector,
    /// The mating point at the start (the part on its holder), metres, world frame.
    pub start: Vector,
    /// How high the part is lifted off its holder before it is carried, metres.
    pub lift_m: f32,
    /// Where the demonstrator believes the counterpart is: its axis (x, y) and the
    /// height of its face (z), metres.
    pub aim: Vector,
    /// Lateral approach speed, m/s; the descent runs at half of it.
    pub speed: f32,
    /// Press held while searching, newtons.
    pub press_n: f32,
    /// Vertical stiffness of the grip (gripping fingertips x fingertip stiffness), N/m.
    pub grip_stiffness: f32,
    /// Spiral pitch, metres per turn.
    pub pitch_m: f32,
    /// Speed along the spiral, m/s.
    pub search_speed: f32,
    /// Largest spiral radius before it starts over, metres.
    pub search_radius_m: f32,
    /// How far past first contact the part seats, metres.
    pub seat_depth_m: f32,
    /// Hold after seating, seconds.
    pub hold_s: f32,
}

/// The grip opens fully until this time, seconds.
pub const GRIP_OPEN_UNTIL_S: f64 = 0.25;
/// The grip is closed from this time on, seconds.
pub const GRIP_CLOSED_FROM_S: f64 = 0.5;
/// Letting go and drawing back, seconds each.
const RELEASE_S: f64 = 0.3;
const RETREAT_S: f64 = 0.5;

/// How closed the grip is at `t_s` while the part is held (0 open, 1 closed): open,
/// closing linearly, closed (the same in demonstrations and rollouts).
pub fn grip_schedule(t_s: f64) -> f32 {
    ((t_s - GRIP_OPEN_UNTIL_S) / (GRIP_CLOSED_FROM_S - GRIP_OPEN_UNTIL_S)).clamp(0.0, 1.0) as f32
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// The grip closes around the part on its holder.
    Grasp,
    /// Lifting the part off the holder.
    Lift,
    /// Carrying the part over the counterpart and lowering it until contact.
    Approach,
    Search,
    Insert,
    /// Seated, pressing; since when.
    Hold(f64),
    /// Opening the grip; since when.
    Release(f64),
    /// Drawing the open hand back; since when.
    Retreat(f64),
    Done,
}

/// The search-align-insert demonstrator (see the module docs).
#[derive(Debug, Clone)]
pub struct MateExpert {
    plan: MatePlan,
    phase: Phase,
    /// The commanded mating point, metres.
    mate: Vector,
    /// Where the approach heads (x, y), metres.
    aim: Vector,
    last_t: f64,
    /// Load before contact: running sum and count.
    load_before: (f32, u32),
    contact_z: f32,
    spiral_centre: Vector,
    theta: f32,
    /// Approaching: the part hung free (no support) since the approach began.
    free: bool,
    /// Whether the face was touched (`contact_z` holds its height).
    touched: bool,
    /// Searching: the press is established, so losing support means a drop.
    armed: bool,
    low_since: Option<f64>,
}

/// Contact is felt once support exceeds this, newtons.
const CONTACT_N: f32 = 0.25;
/// Support above the press by this much means the part seated or jammed, newtons.
const SEAT_N: f32 = 0.8;
/// Lift after a jam, metres.
const LIFT_M: f32 = 0.004;

impl MateExpert {
    /// A demonstrator following `plan`.
    pub fn new(plan: MatePlan) -> Self {
        Self {
            plan,
            phase: Phase::Grasp,
            mate: plan.start,
            aim: plan.aim,
            last_t: 0.0,
            load_before: (0.0, 0),
            contact_z: plan.start.z,
            spiral_centre: plan.aim,
            theta: 0.0,
            free: false,
            touched: false,
            armed: false,
            low_since: None,
        }
    }

    /// The weight the fingertips carry now, newtons.
    fn load(contacts: &[FingertipContact]) -> f32 {
        -contacts.iter().map(|c| c.force_world_n.z).sum::<f32>()
    }

    /// Whether the part is gripped and lifted off its holder (the approach has begun).
    pub fn in_hand(&self) -> bool {
        !matches!(self.phase, Phase::Grasp | Phase::Lift)
    }

    /// How closed the grip is at `t_s`: [`grip_schedule`] until the demonstrator lets go.
    pub fn grip(&self, t_s: f64) -> f32 {
        match self.phase {
            Phase::Release(since) => 1.0 - ((t_s - since) / RELEASE_S).clamp(0.0, 1.0) as f32,
            Phase::Retreat(_) | Phase::Done => 0.0,
            _ => grip_schedule(t_s),
        }
    }

    /// The next command at `t_s` from the fingertips' contacts; `None` once done.
    pub fn command(&mut self, contacts: &[FingertipContact], t_s: f64) -> Option<WristCommand> {
        let p = self.plan;
        let dt = (t_s - self.last_t).max(0.0) as f32;
        self.last_t = t_s;
        let load = Self::load(contacts);
        let (sum, n) = self.load_before;
        let support = if n > 0 { sum / n as f32 - load } else { 0.0 };
        let search_z = |contact_z: f32| contact_z - p.press_n / p.grip_stiffness;
        match self.phase {
            Phase::Grasp => {
                if t_s >= GRIP_CLOSED_FROM_S + 0.1 {
                    self.phase = Phase::Lift;
                }
            }
            Phase::Lift => {
                self.mate.z += 0.5 * p.speed * dt;
                if self.mate.z >= p.start.z + p.lift_m {
                    self.phase = Phase::Approach;
                }
            }
            Phase::Approach => {
                // Contact counts once the part hung free since the approach began.
                self.free |= support < 0.5 * CONTACT_N;
                let to_aim = Vector::new(self.aim.x - self.mate.x, self.aim.y - self.mate.y, 0.0);
                if n >= 2 && self.free && support > CONTACT_N {
                    // The face's height is the first contact's; a retry keeps it.
                    if !self.touched {
                        self.contact_z = self.mate.z;
                        self.touched = true;
                    }
                    self.spiral_centre = Vector::new(self.mate.x, self.mate.y, 0.0);
                    // Contact far below the face: the part went straight in and seated.
                    let seated = self.mate.z < p.aim.z - 0.5 * p.seat_depth_m;
                    self.phase = if seated { Phase::Hold(t_s) } else { Phase::Search };
                } else if to_aim.length() > 1e-4 {
                    // Carry the part across first (the load it carries is felt on the way).
                    if !self.touched {
                        self.load_before = (sum + load, n + 1);
                    }
                    self.mate += to_aim.normalize_or_zero() * (p.speed * dt).min(to_aim.length());
                } else {
                    if !self.touched && n < 2 {
                        self.load_before = (sum + load, n + 1);
                    }
                    self.mate.z -= 0.5 * p.speed * dt;
                }
            }
            Phase::Search => {
                self.armed |= support > 0.7 * p.press_n;
                if self.armed && support < 0.35 * p.press_n {
                    let since = *self.low_since.get_or_insert(t_s);
                    if t_s - since >= 0.01 {
                        self.low_since = None;
                        self.phase = Phase::Insert;
                    }
                } else {
                    self.low_since = None;
                }
                if self.phase == Phase::Search {
                    let r = p.pitch_m * self.theta / std::f32::consts::TAU;
                    self.theta += p.search_speed * dt / r.max(0.001);
                    if r > p.search_radius_m {
                        self.theta = 0.0;
                    }
                    let r = p.pitch_m * self.theta / std::f32::consts::TAU;
                    let c = self.spiral_centre;
                    self.mate =
                        Vector::new(c.x + r * self.theta.cos(), c.y + r * self.theta.sin(), search_z(self.contact_z));
                }
            }
            Phase::Insert => {
                let depth = self.contact_z - self.mate.z;
                if support > p.press_n + SEAT_N {
                    if depth >= 0.9 * p.seat_depth_m {
                        self.phase = Phase::Hold(t_s);
                    } else {
                        // Jammed part-way (cocked): lift clear and come down again
                        // here, searching anew.
                        self.mate.z = self.contact_z + LIFT_M;
                        self.aim = self.mate;
                        self.theta = 0.0;
                        self.armed = false;
                        self.free = false;
                        self.phase = Phase::Approach;
                    }
                } else if depth < p.seat_depth_m + 0.006 {
                    self.mate.z -= 0.5 * p.speed * dt;
                }
            }
            Phase::Hold(since) => {
                if t_s - since >= f64::from(p.hold_s) {
                    self.phase = Phase::Release(t_s);
                }
            }
            Phase::Release(since) => {
                if t_s - since >= RELEASE_S {
                    self.phase = Phase::Retreat(t_s);
                }
            }
            Phase::Retreat(since) => {
                self.mate.z += 0.5 * p.speed * dt;
                if t_s - since >= RETREAT_S {
                    self.phase = Phase::Done;
                }
            }
            Phase::Done => {}
        }
        (self.phase != Phase::Done)
            .then(|| WristCommand { index_pos: self.mate - p.mate_offset, rotation: Rotation::IDENTITY })
    }
}
