//! Rerun recordings (an `.rrd` file, or a running viewer) of what tactalign works
//! on: a recorded episode or a closed-loop rollout, frame by frame, with the
//! actions commanded and the chunks a policy predicts.
//!
//! Entities, on the timelines `frame` (the recording's frame index) and `time`
//! (seconds since the episode's start):
//!
//! | entity | what |
//! |---|---|
//! | `world/fingertips` | the fingertip positions (m, the robot's base frame), one colour per finger |
//! | `world/paths` | each fingertip's whole trajectory (static, written by [`Recording::finish`]) |
//! | `world/wrist`, `world/object` | their poses, as axes; the object's cleared where its pose is unknown |
//! | `world/action` | the positions an action commands (its `<part>.pos.{x,y,z}` columns) |
//! | `world/chunk` | the positions of the chunk a policy predicts, one strip per part |
//! | `touch/<finger>` | per-taxel touch on each pad: a point per taxel at its position on the fingertip (mm), the pads side by side, coloured and sized by magnitude |
//! | `touch_norm/<finger>`, `contact/<finger>` | the fingertip's touch magnitude and its contact flag (magnitude at least the sensor's threshold) |
//! | `action/<name>` | each action dimension |

use std::path::{Path, PathBuf};

use rerun::{
    Arrows3D, Clear, Color, LineStrips3D, Points2D, Points3D, Quaternion, RecordingStream, RecordingStreamBuilder,
    Scalars, Transform3D,
};
use tactalign_data::preprocess::touch_norm;
use tactalign_data::recording::{Episode, Frame, FrameArray, SensorLayout};

/// Everything that can go wrong writing a recording.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// Rerun refused to open the sink or to write to it.
    #[error("rerun: {reason} ({sink})")]
    Rerun {
        /// What Rerun reported.
        reason: String,
        /// The file or viewer address.
        sink: String,
    },

    /// Values that do not fit the recording's sensor or actions.
    #[error("{field}: {reason}")]
    Shape {
        /// The field (`touch`, `fingertip_pos`, `action`, `chunk`).
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Result with [`ViewError`].
pub type Result<T, E = ViewError> = std::result::Result<T, E>;

/// Where a recording goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sink<'a> {
    /// An `.rrd` file, opened later with `rerun FILE`. It is written beside as a
    /// hidden file and renamed into place by [`Recording::finish`], so that a
    /// recording that fails leaves an earlier file of that name as it was.
    File(&'a Path),
    /// A running viewer, at a gRPC address (`rerun+http://HOST:PORT/proxy`), by
    /// default the local one Rerun starts with `rerun`.
    Viewer(Option<&'a str>),
}

impl std::fmt::Display for Sink<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sink::File(path) => write!(f, "{}", path.display()),
            Sink::Viewer(Some(url)) => f.write_str(url),
            Sink::Viewer(None) => f.write_str("the local viewer"),
        }
    }
}

/// One colour per fingertip slot (thumb, index, middle, ring).
const FINGER_COLORS: [[u8; 3]; 4] = [[228, 26, 28], [55, 126, 184], [77, 175, 74], [152, 78, 163]];

/// Length of a pose's drawn axes (m).
const AXIS_M: f32 = 0.02;

/// An open recording of one episode or rollout.
pub struct Recording {
    rec: RecordingStream,
    sink: String,
    /// For a file sink: the hidden file written, and where it goes when finished.
    file: Option<(PathBuf, PathBuf)>,
    layout: SensorLayout,
    action_names: Vec<String>,
    /// Frames per second of the recording's frames.
    fps: f64,
    /// Each action part with a position (`index` of `index.pos.x`) and the column
    /// of its `x`, followed by `y` and `z`.
    positions: Vec<(String, usize)>,
    /// Each fingertip's positions so far.
    paths: Vec<Vec<[f32; 3]>>,
    /// Where each finger's pad is drawn in `touch` (mm): the taxel positions,
    /// shifted so that the pads sit side by side.
    pads: Vec<Vec<[f32; 2]>>,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").field("sink", &self.sink).field("fps", &self.fps).finish_non_exhaustive()
    }
}

impl Recording {
    /// Opens a recording named `name` (Rerun's application id is `tactalign`) of
    /// frames at `fps` from a hand with `layout`, whose actions are named
    /// `action_names`.
    pub fn open(sink: Sink<'_>, name: &str, layout: &SensorLayout, action_names: &[String], fps: u32) -> Result<Self> {
        let shown = sink.to_string();
        let failed = |e: rerun::RecordingStreamError| ViewError::Rerun { reason: e.to_string(), sink: shown.clone() };
        let builder = RecordingStreamBuilder::new("tactalign").recording_name(name);
        let file = match sink {
            Sink::File(path) => {
                let name =
                    path.file_name().map_or_else(|| "recording.rrd".into(), |n| n.to_string_lossy().into_owned());
                Some((path.with_file_name(format!(".{name}.partial")), path.to_path_buf()))
            }
            Sink::Viewer(_) => None,
        };
        let rec = match (&file, sink) {
            (Some((partial, _)), _) => builder.save(partial),
            (None, Sink::Viewer(Some(url))) => builder.connect_grpc_opts(url),
            (None, _) => builder.connect_grpc(),
        }
        .map_err(failed)?;
        let positions = action_names
            .iter()
            .enumerate()
            .filter_map(|(i, name)| {
                let part = name.strip_suffix(".pos.x")?;
                let follows = |j: usize, axis: &str| {
                    action_names.get(i + j).map(String::as_str) == Some(&format!("{part}.pos.{axis}"))
                };
                (follows(1, "y") && follows(2, "z")).then(|| (part.to_string(), i))
            })
            .collect();
        Ok(Self {
            rec,
            sink: shown,
            file,
            layout: layout.clone(),
            action_names: action_names.to_vec(),
            fps: f64::from(fps.max(1)),
            positions,
            paths: vec![Vec::new(); layout.num_fingers()],
            pads: pads(layout),
        })
    }

    fn at(&self, t: usize) {
        self.rec.set_time_sequence("frame", t as i64);
        self.rec.set_duration_secs("time", t as f64 / self.fps);
    }

    fn log(&self, entity: &str, what: &impl rerun::AsComponents) -> Result<()> {
        self.rec.log(entity, what).map_err(|e| ViewError::Rerun { reason: e.to_string(), sink: self.sink.clone() })
    }

    /// Frame `t`: the fingertips, wrist and object from `frame`, and the touch
    /// `touch` `[K * n * 3]` (post-processed values: baseline removed, clamped).
    pub fn frame(&mut self, t: usize, frame: &Frame, touch: &[f32]) -> Result<()> {
        let fingers = self.layout.num_fingers();
        let per_finger = self.layout.values_per_finger();
        check("fingertip_pos", frame.fingertip_pos.len(), fingers * 3)?;
        check("touch", touch.len(), fingers * per_finger)?;
        self.at(t);
        let tips: Vec<[f32; 3]> = frame.fingertip_pos.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect();
        for (path, tip) in self.paths.iter_mut().zip(&tips) {
            path.push(*tip);
        }
        let labels = self.layout.fingers.iter().map(|f| f.name());
        self.log(
            "world/fingertips",
            &Points3D::new(tips).with_colors(finger_colors(fingers)).with_labels(labels).with_radii([0.003]),
        )?;
        self.pose("world/wrist", &frame.wrist_pose)?;
        self.pose("world/object", &frame.object_pose)?;
        for (k, finger) in self.layout.fingers.iter().enumerate() {
            let values = &touch[k * per_finger..(k + 1) * per_finger];
            let magnitudes: Vec<f32> =
                values.chunks_exact(3).map(|v| v.iter().map(|x| x * x).sum::<f32>().sqrt()).collect();
            let shade: Vec<f32> = magnitudes.iter().map(|&m| m / (m + self.layout.contact_threshold)).collect();
            let pad = Points2D::new(self.pads[k].iter().copied())
                .with_colors(shade.iter().map(|&s| heat(s)))
                .with_radii(shade.iter().map(|&s| 0.4 + 1.2 * s));
            self.log(&format!("touch/{finger}"), &pad)?;
            let norm = touch_norm(values);
            self.log(&format!("touch_norm/{finger}"), &Scalars::new([f64::from(norm)]))?;
            let contact = norm >= self.layout.contact_threshold;
            self.log(&format!("contact/{finger}"), &Scalars::new([if contact { 1.0 } else { 0.0 }]))?;
        }
        Ok(())
    }

    /// A pose `[x, y, z, rx, ry, rz]` (m, rotation vector) as axes; cleared where unknown (NaN).
    fn pose(&self, entity: &str, pose: &[f32; 6]) -> Result<()> {
        if pose.iter().any(|v| !v.is_finite()) {
            return self.log(entity, &Clear::flat());
        }
        self.log(entity, &Transform3D::from_translation_rotation([pose[0], pose[1], pose[2]], rotation(&pose[3..])))?;
        let axes = Arrows3D::from_vectors([[AXIS_M, 0.0, 0.0], [0.0, AXIS_M, 0.0], [0.0, 0.0, AXIS_M]]).with_colors([
            Color::from_rgb(230, 60, 60),
            Color::from_rgb(60, 200, 60),
            Color::from_rgb(60, 60, 230),
        ]);
        self.log(entity, &axes)
    }

    /// The action `[A]` commanded at frame `t`.
    pub fn action(&self, t: usize, action: &[f32]) -> Result<()> {
        check("action", action.len(), self.action_names.len())?;
        self.at(t);
        for (name, value) in self.action_names.iter().zip(action) {
            self.log(&format!("action/{name}"), &Scalars::new([f64::from(*value)]))?;
        }
        if !self.positions.is_empty() {
            let points = self.positions.iter().map(|(_, i)| [action[*i], action[i + 1], action[i + 2]]);
            let labels = self.positions.iter().map(|(part, _)| part.as_str());
            self.log("world/action", &Points3D::new(points).with_labels(labels).with_radii([0.002]))?;
        }
        Ok(())
    }

    /// The chunk `(C, A)` row-major a policy predicts at frame `t`: each
    /// position part's `C` commanded positions as a strip.
    pub fn chunk(&self, t: usize, chunk: &[f32]) -> Result<()> {
        let a = self.action_names.len();
        if a == 0 || chunk.is_empty() || !chunk.len().is_multiple_of(a) {
            return Err(ViewError::Shape {
                field: "chunk",
                reason: format!("{} values are not whole actions of {a}", chunk.len()),
            });
        }
        self.at(t);
        let strips: Vec<Vec<[f32; 3]>> = self
            .positions
            .iter()
            .map(|(_, i)| chunk.chunks_exact(a).map(|row| [row[*i], row[i + 1], row[i + 2]]).collect())
            .collect();
        self.log("world/chunk", &LineStrips3D::new(strips).with_radii([0.0008]))
    }

    /// Writes each fingertip's whole trajectory, flushes everything to the sink
    /// and, for a file, renames it into place.
    pub fn finish(mut self) -> Result<()> {
        let fingers = self.paths.len();
        let paths = LineStrips3D::new(self.paths.iter().cloned())
            .with_colors(finger_colors(fingers))
            .with_labels(self.layout.fingers.iter().map(|f| f.name()))
            .with_radii([0.0006]);
        let failed = |reason: String| ViewError::Rerun { reason, sink: self.sink.clone() };
        self.rec.log_static("world/paths", &paths).map_err(|e| failed(e.to_string()))?;
        self.rec.flush_blocking().map_err(|e| failed(e.to_string()))?;
        if let Some((partial, path)) = self.file.take() {
            std::fs::rename(&partial, &path)
                .map_err(|e| failed(format!("cannot rename {} into place: {e}", partial.display())))?;
        }
        Ok(())
    }
}

impl Drop for Recording {
    /// A recording dropped unfinished removes its hidden file.
    fn drop(&mut self) {
        if let Some((partial, _)) = self.file.take() {
            let _ = self.rec.flush_blocking();
            let _ = std::fs::remove_file(partial);
        }
    }
}

/// Every frame of a recorded `episode` with its recorded action, `touch` holding
/// its post-processed tactile values `(T, K * n * 3)`
/// (`tactalign_data::preprocess::process_episode`). Call [`Recording::finish`]
/// after.
pub fn episode(rec: &mut Recording, episode: &Episode, touch: &FrameArray) -> Result<()> {
    check("touch frames", touch.len(), episode.len())?;
    for (t, values) in touch.rows().enumerate() {
        let Some(frame) = episode.frame(t) else { break };
        rec.frame(t, &frame, values)?;
        if let Some(action) = episode.columns().action.row(t) {
            rec.action(t, action)?;
        }
    }
    Ok(())
}

fn check(field: &'static str, got: usize, want: usize) -> Result<()> {
    if got == want {
        Ok(())
    } else {
        Err(ViewError::Shape { field, reason: format!("{got} values, the sensor and actions need {want}") })
    }
}

fn finger_colors(fingers: usize) -> Vec<Color> {
    (0..fingers).map(|k| FINGER_COLORS[k % FINGER_COLORS.len()]).map(|[r, g, b]| Color::from_rgb(r, g, b)).collect()
}

/// A rotation vector (rad) as a quaternion.
fn rotation(v: &[f32]) -> Quaternion {
    let angle = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if angle < 1e-9 {
        return Quaternion::from_xyzw([0.0, 0.0, 0.0, 1.0]);
    }
    let s = (angle / 2.0).sin() / angle;
    Quaternion::from_xyzw([v[0] * s, v[1] * s, v[2] * s, (angle / 2.0).cos()])
}

/// Dark blue at no touch to yellow as `s` reaches 1 (half-way at the contact threshold).
fn heat(s: f32) -> Color {
    let s = s.clamp(0.0, 1.0);
    let mix = |a: f32, b: f32| (a + (b - a) * s).round() as u8;
    Color::from_rgb(mix(30.0, 250.0), mix(30.0, 220.0), mix(90.0, 40.0))
}

/// The taxel positions of each finger's pad in mm (x, y on the fingertip), the
/// pads side by side along x with a gap of a pad's width.
fn pads(layout: &SensorLayout) -> Vec<Vec<[f32; 2]>> {
    let taxels: Vec<[f32; 2]> = layout.taxel_pos_in_fingertip_m.iter().map(|p| [p[0] * 1e3, p[1] * 1e3]).collect();
    let (lo, hi) = taxels.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(p[0]), hi.max(p[0])));
    let width = if hi > lo { hi - lo } else { 4.0 };
    (0..layout.num_fingers())
        .map(|k| {
            let shift = k as f32 * 2.0 * width - lo;
            taxels.iter().map(|p| [p[0] + shift, p[1]]).collect()
        })
        .collect()
}
