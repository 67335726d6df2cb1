//! `tactalign synth`: every data set the method needs, generated in the benchmark.
//!
//! | role | embodiment | what | paper |
//! |---|---|---|---|
//! | `play` | both | free touching of a plate and an edge | ~10 min each |
//! | `alignment` | both | seen-object demos of the alignment tasks, object pose known | 200 human / 100 robot |
//! | `cotrain` | both, per task | human: seen object + each human-only object; robot: seen object | 100 + 20 per object / 50 |
//! | `cotrain` (light bulb) | human | the bulb, human only: no robot demonstrations | 20 |
//! | `force` | both | index fingertip on a force plate, force labels | ~1,500 samples each |
//!
//! Alignment demonstrations are the co-training seen-object demonstrations of the
//! alignment tasks (paper App. "Policy Dataset"): the same episodes, written twice.
//! Only they carry object poses; every other demonstration's is NaN (unknown).
//!
//! Everything derives from one seed: the same seed writes the same bytes.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tactalign_data::lerobot::{WriteOptions, write_dataset};
use tactalign_data::lock::OutputLock;
use tactalign_data::manifest::{DemoSuccess, MANIFEST, MANIFEST_FORMAT, Manifest, ManifestEntry, REPLACING, Role};
use tactalign_data::recording::{Dataset, DatasetSpec, Embodiment, EpisodeMeta, ObjectCategory};
use tactalign_data::task::Task;

use crate::hardware::HardwareVariant;
use crate::objects::{ObjectSpec, objects_of};
use crate::record::{RecordOptions, Recording, Sensor, record};
use crate::sensors::glove::{Glove, GloveSession};
use crate::sensors::skin::{Skin, SkinSession};
use crate::tasks::touch::{Touch, TouchMode};
use crate::tasks::{Scene, build_scene};
use crate::world::World;

/// Errors of the benchmark generator.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// Writing a dataset or the manifest failed.
    #[error(transparent)]
    Data(#[from] tactalign_data::DataError),
    /// The output directory exists.
    #[error("refusing to write into an existing directory; pass --overwrite ({})", .0.display())]
    Exists(PathBuf),
    /// A demonstrator failed too often to reach the requested count.
    #[error("the {embodiment} demonstrator succeeded only {got} of {tried} times on {task}/{object}")]
    TooManyFailures {
        /// Embodiment.
        embodiment: Embodiment,
        /// Task.
        task: Task,
        /// Object.
        object: String,
        /// Successful demonstrations.
        got: usize,
        /// Attempts.
        tried: usize,
    },
    /// A manifest (or output directory) that cannot be used, naming the field.
    #[error("{reason} ({})", path.display())]
    Manifest {
        /// What is wrong.
        reason: String,
        /// The manifest.
        path: PathBuf,
    },
    /// I/O in the output directory (staging, moving datasets into place).
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The error.
        source: std::io::Error,
        /// The file.
        path: PathBuf,
    },
}

pub use tactalign_data::Preset;

/// How many of everything to generate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Tasks whose demonstrations are generated (those implemented so far).
    pub tasks: Vec<Task>,
    /// Tasks whose seen-object demonstrations form the alignment set.
    pub alignment_tasks: Vec<Task>,
    /// Human demonstrations on the seen-by-both object, per task.
    pub human_seen: usize,
    /// Human demonstrations per human-only object.
    pub human_per_other_object: usize,
    /// Robot demonstrations on the seen-by-both object, per task.
    pub robot_seen: usize,
    /// Human light-bulb demonstrations (the task has no robot demonstrations).
    #[serde(default)]
    pub human_light_bulb: usize,
    /// Play data per embodiment, seconds.
    pub play_s: f64,
    /// Force-plate frames per embodiment (paper: 1,527 glove and 1,472 robot samples).
    pub force_frames: usize,
    /// Episodes per collection session (the skin's baseline is recorded per session).
    pub episodes_per_session: usize,
    /// Record the object pose in every task demonstration, not only in the
    /// alignment set's (false, every preset's, as the paper: poses are estimated for
    /// the alignment demonstrations alone). For privileged diagnosis policies.
    #[serde(default)]
    pub object_pose_everywhere: bool,
    /// The glove, skin and fingertips recorded with ([`HardwareVariant`]; the
    /// standard one is left out of the manifest).
    #[serde(default, skip_serializing_if = "HardwareVariant::is_standard")]
    pub hardware: HardwareVariant,
}

impl SynthConfig {
    /// The sizes of a preset. Ratios follow the paper (SPEC 2): human 2 : robot 1 on
    /// the seen object, human-only objects a fifth of the seen count.
    pub fn preset(preset: Preset) -> Self {
        let (human_seen, other, robot_seen, light_bulb, play_s, force_frames) = match preset {
            Preset::Tiny => (4, 1, 2, 2, 8.0, 150),
            Preset::Default => (40, 8, 20, 8, 120.0, 1500),
            Preset::Paper => (100, 20, 50, 20, 600.0, 1500),
        };
        Self {
            tasks: vec![Task::Pivoting, Task::Insertion, Task::LidClosing, Task::LightBulb],
            // The paper aligns on pivoting and insertion; lid closing stays unseen
            // by the flow.
            alignment_tasks: vec![Task::Pivoting, Task::Insertion],
            human_seen,
            human_per_other_object: other,
            robot_seen,
            human_light_bulb: light_bulb,
            play_s,
            force_frames,
            episodes_per_session: 10,
            object_pose_everywhere: false,
            hardware: HardwareVariant::Standard,
        }
    }

    /// The settings the benchmark in `dir` was generated with, as its manifest records
    /// them; `None` for a manifest without them (a lab's own data).
    pub fn of(manifest: &Manifest, dir: &Path) -> Result<Option<Self>, SynthError> {
        let Some(config) = &manifest.config else { return Ok(None) };
        serde_json::from_value(config.clone())
            .map(Some)
            .map_err(|e| SynthError::Manifest { reason: format!("config: {e}"), path: dir.join(MANIFEST) })
    }
}

/// The benchmark's hardware: one glove and one robot hand's skin, made from the
/// seed, and the variant's fingertips.
struct Rig {
    variant: HardwareVariant,
    glove: Glove,
    skin: Skin,
}

/// An embodiment's sensor sessions, a new one every `per_session` episodes.
struct Sessions {
    embodiment: Embodiment,
    per_session: usize,
    count: usize,
    glove: Option<GloveSession>,
    skin: Option<SkinSession>,
}

impl Sessions {
    fn new(embodiment: Embodiment, per_session: usize) -> Self {
        Self { embodiment, per_session: per_session.max(1), count: 0, glove: None, skin: None }
    }

    /// Starts a new session when due; returns its id.
    fn next(&mut self, hw: &Rig, rng: &mut impl Rng) -> String {
        if self.count.is_multiple_of(self.per_session) {
            match self.embodiment {
                Embodiment::Human => self.glove = Some(hw.glove.start_session(rng)),
                Embodiment::Robot => self.skin = Some(hw.skin.start_session(rng)),
            }
        }
        self.count += 1;
        format!("{}-s{:03}", self.embodiment, (self.count - 1) / self.per_session)
    }
}

/// One recorded episode with its facts.
struct Demo {
    meta: EpisodeMeta,
    recording: Recording,
}

/// Records one episode of `task` on `object` (or a touch script), in a fresh world.
fn run_episode(
    hw: &Rig,
    sessions: &mut Sessions,
    scene: SceneChoice<'_>,
    object_pose_known: bool,
    rng: &mut ChaCha8Rng,
) -> Result<Demo, SynthError> {
    let embodiment = sessions.embodiment;
    let hand = hw.variant.hand(embodiment);
    let session_id = sessions.next(hw, rng);
    let mut world = World::new();
    let opts = RecordOptions { fps: embodiment.default_fps(), object_pose_known, object_pose_noise: (0.002, 0.02) };
    let (task, object, category, mut scene): (String, String, ObjectCategory, Box<dyn Scene>) = match scene {
        SceneChoice::Task(task, object) => {
            let scene = build_scene(task, &mut world, object, &hand, rng);
            (task.name().into(), object.name.into(), object.category, scene)
        }
        SceneChoice::Touch(mode, seconds) => {
            let name = match mode {
                TouchMode::ForcePlate => "force_plate",
                TouchMode::Play => "play",
            };
            let scene = Box::new(Touch::build(&mut world, mode, &hand, seconds, rng));
            (name.into(), name.into(), ObjectCategory::SeenByBoth, scene)
        }
    };
    let (recording, baseline) = match embodiment {
        Embodiment::Human => {
            let session = sessions.glove.get_or_insert_with(|| hw.glove.start_session(rng));
            (record(&mut world, scene.as_mut(), &hand, Sensor::Glove(&hw.glove, session), &opts, rng), None)
        }
        Embodiment::Robot => {
            let session = sessions.skin.get_or_insert_with(|| hw.skin.start_session(rng));
            let baseline = session.recorded_baseline.clone();
            (record(&mut world, scene.as_mut(), &hand, Sensor::Skin(&hw.skin, session), &opts, rng), Some(baseline))
        }
    };
    let meta = EpisodeMeta { task, object, category, session_id, reset_id: 0, goal_id: 0, session_baseline: baseline };
    Ok(Demo { meta, recording })
}

/// What to record.
#[derive(Clone, Copy)]
enum SceneChoice<'a> {
    Task(Task, &'a ObjectSpec),
    Touch(TouchMode, f64),
}

fn spec(hw: &Rig, embodiment: Embodiment, action_names: Vec<String>) -> DatasetSpec {
    let sensor = match embodiment {
        Embodiment::Human => hw.glove.layout(),
        Embodiment::Robot => hw.skin.layout(),
    };
    DatasetSpec { embodiment, fps: embodiment.default_fps(), sensor: sensor.clone(), action_names }
}

fn push_all(dataset: &mut Dataset, demos: &[Demo]) -> Result<(), SynthError> {
    for d in demos {
        dataset.push(d.meta.clone(), d.recording.columns.clone())?;
    }
    Ok(())
}

/// Progress callback: (what is being made, done, total).
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize);

/// Where `synth` stages a new benchmark inside its output directory.
const STAGING: &str = ".synth.staging";
/// Where the datasets it replaces wait while a new benchmark moves into place.
const REPLACED: &str = ".synth.replaced";
/// Present from the moment the staged benchmark is complete until it is in place.
const COMMIT: &str = REPLACING;

/// Generates the benchmark into `out` and returns its manifest.
///
/// All or nothing: the datasets and the manifest are generated into a hidden
/// staging directory inside `out`, then a commit marker is written and they are
/// moved into place. A run killed before the marker leaves `out` as it was; one
/// killed after it is finished by the next `synth` into `out` (or by
/// [`finish_interrupted`]), and until then [`Manifest::read`] refuses the
/// directory. One `synth` at a time writes `out` ([`OutputLock`]).
pub fn synth(
    cfg: &SynthConfig,
    preset: &str,
    seed: u64,
    out: &Path,
    overwrite: bool,
    progress: Progress<'_>,
) -> Result<Manifest, SynthError> {
    if out.exists() && !out.is_dir() {
        return Err(SynthError::Manifest {
            reason: "the output must be a directory; a file is there".into(),
            path: out.to_path_buf(),
        });
    }
    let _lock = OutputLock::acquire(out)?;
    recover(out)?;
    let empty = !out.exists() || std::fs::read_dir(out).map_err(io(out))?.next().is_none();
    if !empty && !overwrite {
        return Err(SynthError::Exists(out.to_path_buf()));
    }
    let staging = out.join(STAGING);
    std::fs::create_dir_all(&staging).map_err(io(&staging))?;
    match generate(cfg, preset, seed, &staging, progress) {
        Ok(manifest) => {
            std::fs::File::create(out.join(COMMIT)).and_then(|f| f.sync_all()).map_err(io(&out.join(COMMIT)))?;
            move_into_place(out)?;
            Ok(manifest)
        }
        Err(err) => {
            let _ = std::fs::remove_dir_all(&staging);
            Err(err)
        }
    }
}

/// Finishes a `synth` into `out` that was killed while moving its new benchmark
/// into place, and removes what one killed earlier left; returns whether there was
/// anything to finish.
pub fn finish_interrupted(out: &Path) -> Result<bool, SynthError> {
    if !out.is_dir() {
        return Ok(false);
    }
    let _lock = OutputLock::acquire(out)?;
    recover(out)
}

/// An I/O error on `path`, for `map_err`.
fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError {
    let path = path.to_path_buf();
    move |source| SynthError::Io { source, path }
}

fn recover(out: &Path) -> Result<bool, SynthError> {
    if out.join(COMMIT).exists() {
        move_into_place(out)?;
        return Ok(true);
    }
    for leftover in [STAGING, REPLACED] {
        let path = out.join(leftover);
        if path.exists() {
            std::fs::remove_dir_all(&path).map_err(io(&path))?;
        }
    }
    Ok(false)
}

/// Moves every entry of the (complete) staging directory into `out`, the manifest
/// last, setting aside what it replaces; safe to run again after a kill at any
/// point, as long as the commit marker is there.
fn move_into_place(out: &Path) -> Result<(), SynthError> {
    let (staging, replaced) = (out.join(STAGING), out.join(REPLACED));
    std::fs::create_dir_all(&replaced).map_err(io(&replaced))?;
    let mut names: Vec<std::ffi::OsString> = std::fs::read_dir(&staging)
        .map_err(io(&staging))?
        .map(|entry| entry.map(|e| e.file_name()))
        .collect::<Result<_, _>>()
        .map_err(io(&staging))?;
    names.sort_by_key(|name| (name == MANIFEST, name.clone()));
    for name in names {
        let (new, current, aside) = (staging.join(&name), out.join(&name), replaced.join(&name));
        if current.exists() {
            if aside.exists() {
                std::fs::remove_dir_all(&aside).or_else(|_| std::fs::remove_file(&aside)).map_err(io(&aside))?;
            }
            std::fs::rename(&current, &aside).map_err(io(&current))?;
        }
        std::fs::rename(&new, &current).map_err(io(&current))?;
    }
    std::fs::remove_file(out.join(COMMIT)).map_err(io(&out.join(COMMIT)))?;
    for dir in [staging, replaced] {
        std::fs::remove_dir_all(&dir).map_err(io(&dir))?;
    }
    Ok(())
}

/// Generates every dataset and the manifest into the directory `out` (the staging
/// directory).
fn generate(
    cfg: &SynthConfig,
    preset: &str,
    seed: u64,
    out: &Path,
    progress: Progress<'_>,
) -> Result<Manifest, SynthError> {
    let mut master = ChaCha8Rng::seed_from_u64(seed);
    let variant = cfg.hardware;
    let ((glove_layout, glove), (skin_layout, skin)) = (variant.glove(), variant.skin());
    let hw = Rig {
        variant,
        glove: Glove::new(glove_layout, glove, &mut master),
        skin: Skin::new(skin_layout, skin, &mut master),
    };
    let mut datasets = Vec::new();
    let mut success = Vec::new();
    let opts = WriteOptions { overwrite: true, ..WriteOptions::default() };
    let mut write =
        |role: Role, embodiment: Embodiment, task: Option<Task>, dataset: &Dataset| -> Result<(), SynthError> {
            let name = match task {
                Some(t) => format!("{role}_{t}_{embodiment}"),
                None => format!("{role}_{embodiment}"),
            };
            write_dataset(dataset, &out.join(&name), &opts)?;
            datasets.push(ManifestEntry {
                role,
                embodiment,
                task: task.map(|t| t.name().into()),
                path: name,
                episodes: Some(dataset.episodes().len()),
                frames: Some(dataset.num_frames()),
                control_hz: None,
                actions_per_chunk: None,
            });
            Ok(())
        };

    for (stream, embodiment) in Embodiment::ALL.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(100 + stream as u64);
        let mut sessions = Sessions::new(embodiment, cfg.episodes_per_session);

        // Play data: one long episode per minute.
        let minutes = (cfg.play_s / 60.0).ceil().max(1.0) as usize;
        let mut play = Dataset::new(spec(&hw, embodiment, Task::Pivoting.action_names()))?;
        for m in 0..minutes {
            progress(&format!("play ({embodiment})"), m, minutes);
            let seconds = (cfg.play_s / minutes as f64).max(1.0);
            let demo = run_episode(&hw, &mut sessions, SceneChoice::Touch(TouchMode::Play, seconds), false, &mut rng)?;
            push_all(&mut play, std::slice::from_ref(&demo))?;
        }
        write(Role::Play, embodiment, None, &play)?;

        // Force-plate set: episodes of at most 10 s.
        let force_s = cfg.force_frames as f64 / f64::from(embodiment.default_fps());
        let episodes = (force_s / 10.0).ceil().max(1.0) as usize;
        let mut force = Dataset::new(spec(&hw, embodiment, Task::Pivoting.action_names()))?;
        for e in 0..episodes {
            progress(&format!("force plate ({embodiment})"), e, episodes);
            let seconds = (force_s / episodes as f64).max(1.0);
            let demo =
                run_episode(&hw, &mut sessions, SceneChoice::Touch(TouchMode::ForcePlate, seconds), false, &mut rng)?;
            push_all(&mut force, std::slice::from_ref(&demo))?;
        }
        write(Role::Force, embodiment, None, &force)?;

        // Task demonstrations.
        let mut alignment = Dataset::new(spec(&hw, embodiment, Task::Pivoting.action_names()))?;
        for &task in &cfg.tasks {
            let mut cotrain = Dataset::new(spec(&hw, embodiment, task.action_names()))?;
            for object in objects_of(task) {
                let wanted = match (embodiment, object.category) {
                    _ if task == Task::LightBulb => match embodiment {
                        Embodiment::Human => cfg.human_light_bulb,
                        Embodiment::Robot => 0,
                    },
                    (_, ObjectCategory::UnseenByBoth) => 0,
                    (Embodiment::Human, ObjectCategory::SeenByBoth) => cfg.human_seen,
                    (Embodiment::Human, ObjectCategory::HumanOnly) => cfg.human_per_other_object,
                    (Embodiment::Robot, ObjectCategory::SeenByBoth) => cfg.robot_seen,
                    (Embodiment::Robot, ObjectCategory::HumanOnly) => 0,
                };
                if wanted == 0 {
                    continue;
                }
                let mut kept = Vec::new();
                let mut attempts = 0;
                while kept.len() < wanted && attempts < 4 * wanted + 4 {
                    attempts += 1;
                    progress(&format!("{task} demos ({embodiment}, {})", object.name), kept.len(), wanted);
                    // Object poses are estimated only for the alignment demonstrations
                    // (paper Sec. "Problem Statement"); elsewhere they are unknown (NaN).
                    let pose_known = cfg.object_pose_everywhere
                        || (object.category == ObjectCategory::SeenByBoth && cfg.alignment_tasks.contains(&task));
                    let choice = SceneChoice::Task(task, object);
                    let demo = run_episode(&hw, &mut sessions, choice, pose_known, &mut rng)?;
                    if demo.recording.success && !demo.recording.columns.tactile.is_empty() {
                        kept.push(demo);
                    }
                }
                success.push(DemoSuccess {
                    task: task.name().into(),
                    object: object.name.into(),
                    embodiment,
                    attempts,
                    successes: kept.len(),
                });
                if kept.len() < wanted {
                    return Err(SynthError::TooManyFailures {
                        embodiment,
                        task,
                        object: object.name.into(),
                        got: kept.len(),
                        tried: attempts,
                    });
                }
                push_all(&mut cotrain, &kept)?;
                if object.category == ObjectCategory::SeenByBoth && cfg.alignment_tasks.contains(&task) {
                    push_all(&mut alignment, &kept)?;
                }
            }
            if !cotrain.episodes().is_empty() {
                write(Role::Cotrain, embodiment, Some(task), &cotrain)?;
            }
        }
        write(Role::Alignment, embodiment, None, &alignment)?;
    }

    let manifest = Manifest {
        format_version: MANIFEST_FORMAT as u32,
        preset: Some(preset.into()),
        seed: Some(seed),
        config: Some(
            serde_json::to_value(cfg)
                .map_err(|e| SynthError::Manifest { reason: format!("config: {e}"), path: out.join(MANIFEST) })?,
        ),
        datasets,
        demonstrator_success: success,
    };
    tactalign_data::files::write_json(&out.join(MANIFEST), &manifest)?;
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(path: &Path, text: &str) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, text).unwrap();
    }

    fn read(path: &Path) -> String {
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn a_replacement_killed_part_way_through_its_moves_is_finished() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("bench");
        // Killed after the marker: `a` already moved in (its old copy set aside),
        // `b` and the manifest still staged; `c` is the old benchmark's alone.
        write(&out.join("a/data"), "new a");
        write(&out.join(REPLACED).join("a/data"), "old a");
        write(&out.join("b/data"), "old b");
        write(&out.join(STAGING).join("b/data"), "new b");
        write(&out.join(MANIFEST), "old manifest");
        write(&out.join(STAGING).join(MANIFEST), "new manifest");
        write(&out.join("c/data"), "old c");
        write(&out.join(COMMIT), "");
        let refused = Manifest::read(&out).unwrap_err().to_string();
        assert!(refused.contains("run it again to finish"), "{refused}");
        assert!(finish_interrupted(&out).unwrap());
        for (file, text) in [("a/data", "new a"), ("b/data", "new b"), (MANIFEST, "new manifest"), ("c/data", "old c")]
        {
            assert_eq!(read(&out.join(file)), text, "{file}");
        }
        for leftover in [STAGING, REPLACED, COMMIT] {
            assert!(!out.join(leftover).exists(), "{leftover}");
        }
        // Nothing to finish now; a staging directory without the marker is removed.
        write(&out.join(STAGING).join("d/data"), "half");
        assert!(!finish_interrupted(&out).unwrap());
        assert!(!out.join(STAGING).exists() && !out.join("d").exists());
    }
}
