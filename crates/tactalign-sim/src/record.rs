//! Recording a demonstration: run a scene's scripted demonstrator with one
//! embodiment's hand and sensor, and write every SPEC 3 feature at the
//! embodiment's frame rate.

use rand::Rng;
use rapier3d::math::Rotation;
use tactalign_data::recording::{EpisodeColumns, FrameArray, POSE_DIM};

use crate::hand::{Hand, add_fingers, command_fingers};
use crate::sensors::glove::{Glove, GloveSession};
use crate::sensors::normal;
use crate::sensors::skin::{Skin, SkinSession};
use crate::tasks::{Command, Scene};
use crate::world::{FingertipContact, PHYSICS_DT_S, World};

/// One embodiment's tactile sensor with its session state.
pub enum Sensor<'a> {
    /// The glove.
    Glove(&'a Glove, &'a mut GloveSession),
    /// The skin.
    Skin(&'a Skin, &'a mut SkinSession),
}

impl Sensor<'_> {
    fn read(
        &mut self,
        contacts: &[FingertipContact],
        frames: &[Rotation],
        dt_s: f32,
        rng: &mut impl Rng,
        out: &mut Vec<f32>,
    ) {
        match self {
            Sensor::Glove(g, s) => g.read(s, contacts, frames, dt_s, rng, out),
            Sensor::Skin(k, s) => k.read(s, contacts, dt_s, rng, out),
        }
    }
}

/// What a recording needs besides the scene.
pub struct RecordOptions {
    /// Frames per second (glove 30, robot 100).
    pub fps: u32,
    /// Whether the object pose is recorded (NaN otherwise).
    pub object_pose_known: bool,
    /// Object pose estimation noise: position (m) and rotation (rad).
    pub object_pose_noise: (f32, f32),
}

/// A recorded demonstration.
pub struct Recording {
    /// The features, `T` rows each.
    pub columns: EpisodeColumns,
    /// Whether the scene's success test passed at the end.
    pub success: bool,
}

fn rotvec(r: Rotation) -> [f32; 3] {
    let v = r.to_scaled_axis();
    [v.x, v.y, v.z]
}

/// Runs `scene`'s demonstrator in `world` and records it.
pub fn record(
    world: &mut World,
    scene: &mut dyn Scene,
    hand: &Hand,
    mut sensor: Sensor<'_>,
    opts: &RecordOptions,
    rng: &mut impl Rng,
) -> Recording {
    let steps_per_frame = ((1.0 / PHYSICS_DT_S) / opts.fps as f32).round() as usize;
    let frame_dt = steps_per_frame as f32 * PHYSICS_DT_S;
    let fingers = scene.placements().len();
    let first = scene.expert(world, &vec![FingertipContact::default(); fingers], 0.0);
    let Some(mut command) = first else {
        return Recording { columns: EpisodeColumns::default(), success: false };
    };
    let grip = scene.grip(0.0);
    add_fingers(world, hand.tip, scene.placements(), &command.targets(scene.placements(), grip), grip);
    let k3 = 3 * fingers;
    let action_dim = command.action(hand.wrist_offset).len();
    let mut cols = [k3, POSE_DIM, POSE_DIM, k3, action_dim].map(FrameArray::with_width);
    let mut tactile_rows: Option<FrameArray> = None;
    let mut frame_buf = Vec::new();
    let mut step = 0usize;
    let limit = (scene.time_limit_s() / f64::from(PHYSICS_DT_S)) as usize;
    loop {
        let contacts: Vec<FingertipContact> = world.fingertips.iter().map(|f| f.contact()).collect();
        if step.is_multiple_of(steps_per_frame) {
            let frames: Vec<Rotation> = world.fingertips.iter().map(|f| f.frame()).collect();
            sensor.read(&contacts, &frames, frame_dt, rng, &mut frame_buf);
            let rows = tactile_rows.get_or_insert_with(|| FrameArray::with_width(frame_buf.len()));
            let _ = rows.push_row(&frame_buf);
            push_frame(world, scene, hand, &command, &contacts, opts, rng, &mut cols);
        }
        let Some(next) = scene.expert(world, &contacts, world.time_s) else { break };
        command = next;
        let grip = scene.grip(world.time_s);
        command_fingers(world, &command.targets(scene.placements(), grip));
        scene.drive(world);
        world.step();
        scene.observe_step(world);
        step += 1;
        if step >= limit {
            break;
        }
    }
    let [fingertip_pos, wrist_pose, object_pose, force, action] = cols;
    let columns = EpisodeColumns {
        tactile: tactile_rows.unwrap_or_default(),
        fingertip_pos,
        wrist_pose,
        object_pose,
        force,
        action,
    };
    Recording { success: scene.success(world), columns }
}

#[allow(clippy::too_many_arguments)]
fn push_frame(
    world: &World,
    scene: &dyn Scene,
    hand: &Hand,
    command: &Command,
    contacts: &[FingertipContact],
    opts: &RecordOptions,
    rng: &mut impl Rng,
    cols: &mut [FrameArray; 5],
) {
    let mut noise = |s: f32| s * normal(rng);
    let mut tips = Vec::with_capacity(12);
    for tip in &world.fingertips {
        let p = tip.position(world);
        tips.extend([p.x, p.y, p.z].map(|v| v + noise(hand.pose_noise_m)));
    }
    let (wrist_pos, rotation) = command.targets(scene.placements(), 1.0).wrist;
    let r = rotvec(rotation * hand.wrist_offset);
    let wrist = [wrist_pos.x, wrist_pos.y, wrist_pos.z].map(|v| v + noise(hand.pose_noise_m));
    let wrist = [wrist[0], wrist[1], wrist[2], r[0], r[1], r[2]];
    let object = if opts.object_pose_known {
        let o = scene.object_pose(world);
        let (sp, sr) = opts.object_pose_noise;
        [0, 1, 2, 3, 4, 5].map(|i| o[i] + noise(if i < 3 { sp } else { sr }))
    } else {
        [f32::NAN; 6]
    };
    let force: Vec<f32> =
        contacts.iter().flat_map(|c| [c.force_sensor_n.x, c.force_sensor_n.y, c.force_sensor_n.z]).collect();
    let action = command.action(hand.wrist_offset);
    let _ = cols[0].push_row(&tips);
    let _ = cols[1].push_row(&wrist);
    let _ = cols[2].push_row(&object);
    let _ = cols[3].push_row(&force);
    let _ = cols[4].push_row(&action);
}
