//! `manifest.json`: the datasets of a data directory by role, the contract between
//! a directory of recordings and every stage that reads it (SPEC 3, "Manifest of a
//! data directory"). A lab's manifest lists `role`, `embodiment`, `task` (for
//! `cotrain`), `path`, `episodes` and `frames`; what the benchmark generator records
//! about itself is optional.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::recording::Embodiment;
use crate::task::{ActionSpace, DEFAULT_ACTIONS_PER_CHUNK, DEFAULT_CONTROL_HZ, Task, TaskSpec};

/// Present in a data directory while a writer replaces its datasets and manifest (the
/// benchmark generator's commit marker); [`Manifest::read`] refuses the directory
/// until the writer, run again, has finished.
pub const REPLACING: &str = ".synth.commit";

/// What a dataset is for, as the stages read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Unstructured contact, for the encoders.
    Play,
    /// Demonstrations with object poses, for the encoders and the pseudo-pairs.
    Alignment,
    /// Task demonstrations for the policies (`task` names the task).
    Cotrain,
    /// Force-labelled samples, for the force probe.
    Force,
}

impl Role {
    /// Every role.
    pub const ALL: [Role; 4] = [Role::Play, Role::Alignment, Role::Cotrain, Role::Force];

    /// The name in `manifest.json` and in the benchmark's directory names.
    pub fn name(self) -> &'static str {
        match self {
            Role::Play => "play",
            Role::Alignment => "alignment",
            Role::Cotrain => "cotrain",
            Role::Force => "force",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One dataset of the benchmark, as listed in `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// What it is for.
    pub role: Role,
    /// Who recorded it.
    pub embodiment: Embodiment,
    /// The task, for `cotrain`; null or left out otherwise.
    #[serde(default)]
    pub task: Option<String>,
    /// Dataset directory, relative to the manifest.
    pub path: String,
    /// Episodes, if given (checked against the dataset's `meta/info.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episodes: Option<usize>,
    /// Frames, if given (checked likewise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    /// For `cotrain`: the task's policy control rate, Hz, if given [default: the
    /// benchmark task's, or [`DEFAULT_CONTROL_HZ`]]; the same in every dataset of the task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_hz: Option<u32>,
    /// For `cotrain`: actions executed from each predicted chunk, if given [default:
    /// the benchmark task's, or [`DEFAULT_ACTIONS_PER_CHUNK`]]; likewise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actions_per_chunk: Option<usize>,
}

/// How often a demonstrator succeeded on one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoSuccess {
    /// Task.
    pub task: String,
    /// Object.
    pub object: String,
    /// Embodiment.
    pub embodiment: Embodiment,
    /// Attempts.
    pub attempts: usize,
    /// Successful (kept) demonstrations.
    pub successes: usize,
}

/// `manifest.json`: the datasets by role, and what the benchmark generator records
/// about how it made them (`preset`, `seed`, `config`, `demonstrator_success`:
/// optional, a lab's own manifest leaves them out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Manifest format version ([`MANIFEST_FORMAT`]).
    pub format_version: u32,
    /// The generator's preset name, or `custom`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The generator's seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The generator's settings (`tactalign_sim::synth::SynthConfig`, which reads
    /// them back), opaque here.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<serde_json::Value>,
    /// Every dataset.
    pub datasets: Vec<ManifestEntry>,
    /// Demonstrator success per task, object and embodiment (failed ones are dropped).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub demonstrator_success: Vec<DemoSuccess>,
}

/// The manifest's file name inside the output directory.
pub const MANIFEST: &str = "manifest.json";

/// Where a manifest's datasets may lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DatasetPaths {
    /// Inside the manifest's directory, named by relative paths without `..` (the
    /// default: a manifest cannot make a stage read elsewhere).
    #[default]
    Inside,
    /// Anywhere: absolute paths, `..` and links out of the directory are followed.
    Anywhere,
}

/// How a user lets a manifest name datasets elsewhere.
const OUTSIDE_HINT: &str = "to use datasets elsewhere, pass --allow-outside-datasets";

/// The manifest format this build reads and writes.
pub const MANIFEST_FORMAT: u64 = 1;

impl Manifest {
    /// Reads and checks `dir/manifest.json` before any stage uses it: that no writer
    /// is part-way through replacing the directory's datasets ([`REPLACING`]); the
    /// format version; known roles (a `cotrain` dataset with its task, one of its
    /// episodes' tasks, and its timing [`ManifestEntry::control_hz`]); every dataset path
    /// relative and inside `dir` (no `..`, no absolute path, no link out of it), the
    /// dataset there, and its episode and frame counts those its `meta/info.json`
    /// declares.
    pub fn read(dir: &Path) -> Result<Self> {
        Self::read_with(dir, DatasetPaths::Inside)
    }

    /// [`Manifest::read`], with the datasets allowed where `paths` says.
    pub fn read_with(dir: &Path, paths: DatasetPaths) -> Result<Self> {
        let path = dir.join(MANIFEST);
        let bad = |reason: String| DataError::Manifest { reason, path: path.clone() };
        if dir.join(REPLACING).exists() {
            return Err(bad(
                "a synth into this directory was killed while replacing the benchmark; run it again to finish".into(),
            ));
        }
        let bytes = crate::files::read_regular(&path, 16 << 20)?;
        let raw: serde_json::Value = serde_json::from_slice(&bytes).map_err(|e| bad(format!("invalid JSON: {e}")))?;
        let version = raw.get("format_version").and_then(serde_json::Value::as_u64);
        if version != Some(MANIFEST_FORMAT) {
            return Err(bad(format!("format_version {version:?} is not supported, expected {MANIFEST_FORMAT}")));
        }
        let manifest: Manifest = serde_json::from_value(raw).map_err(|e| bad(e.to_string()))?;
        let root = dir.canonicalize().map_err(|e| bad(format!("cannot resolve its directory: {e}")))?;
        for (i, d) in manifest.datasets.iter().enumerate() {
            let field = format!("datasets[{i}]");
            let rel = Path::new(&d.path);
            let inside = paths == DatasetPaths::Inside;
            if rel.as_os_str().is_empty()
                || (inside && rel.components().any(|c| !matches!(c, std::path::Component::Normal(_))))
            {
                return Err(bad(format!(
                    "{field}.path {:?}: a dataset must lie inside the manifest's directory, named by a relative \
                     path without `..` ({OUTSIDE_HINT})",
                    d.path
                )));
            }
            let full = dir.join(rel).canonicalize().map_err(|e| bad(format!("{field}.path {:?}: {e}", d.path)))?;
            if inside && !full.starts_with(&root) {
                return Err(bad(format!(
                    "{field}.path {:?} leads out of the manifest's directory, to {} ({OUTSIDE_HINT})",
                    d.path,
                    full.display()
                )));
            }
            if d.role == Role::Cotrain && d.task.is_none() {
                return Err(bad(format!("{field}.task: a cotrain dataset needs its task")));
            }
            check_timing(&manifest.datasets, i).map_err(|reason| bad(format!("{field}.{reason}")))?;
            let info = crate::lerobot::read_info(&full)?;
            if let (Role::Cotrain, Some(task)) = (d.role, &d.task) {
                let tasks = crate::lerobot::read_task_names(&full)?;
                if !tasks.contains(task) {
                    return Err(bad(format!(
                        "{field}.task {task:?}: {} has no episode of it, only of {tasks:?}",
                        d.path
                    )));
                }
            }
            for (what, listed, declared) in
                [("episodes", d.episodes, info.total_episodes), ("frames", d.frames, info.total_frames)]
            {
                if let Some(listed) = listed.filter(|&n| n != declared) {
                    return Err(bad(format!(
                        "{field}.{what} ({}) lists {listed} {what}; its meta/info.json declares {declared}",
                        d.path
                    )));
                }
            }
        }
        Ok(manifest)
    }

    /// The spec of `task`, whose actions are named `action_names` (its datasets'
    /// `action` names): the benchmark task's if it is one, otherwise the control rate
    /// and chunk execution its `cotrain` datasets set, with the defaults for what they
    /// leave out, and the action space the names describe.
    pub fn task_spec(&self, task: &str, action_names: &[String]) -> TaskSpec {
        let benchmark = Task::from_name(task);
        if let Some(t) = benchmark.filter(|t| t.action_names() == action_names) {
            return t.spec();
        }
        let entries = self.datasets.iter().filter(|d| d.role == Role::Cotrain && d.task.as_deref() == Some(task));
        let (hz, execute) =
            entries.fold((None, None), |(hz, execute), d| (hz.or(d.control_hz), execute.or(d.actions_per_chunk)));
        TaskSpec {
            name: task.to_string(),
            control_hz: hz.or(benchmark.map(Task::control_hz)).unwrap_or(DEFAULT_CONTROL_HZ),
            actions_per_chunk: execute.or(benchmark.map(Task::actions_per_chunk)).unwrap_or(DEFAULT_ACTIONS_PER_CHUNK),
            action: ActionSpace::of(action_names),
        }
    }
}

/// Checks dataset `i`'s `control_hz` and `actions_per_chunk`: given only for a
/// `cotrain` dataset, positive, a benchmark task's own (its simulator runs at them),
/// and the same as in the task's other datasets. The error names the field.
fn check_timing(datasets: &[ManifestEntry], i: usize) -> std::result::Result<(), String> {
    // Each timing field: its name, its value in an entry, the benchmark task's.
    type Field = (&'static str, fn(&ManifestEntry) -> Option<usize>, fn(Task) -> usize);
    const TIMING: [Field; 2] = [
        ("control_hz", |e| e.control_hz.map(|v| v as usize), |t| t.control_hz() as usize),
        ("actions_per_chunk", |e| e.actions_per_chunk, Task::actions_per_chunk),
    ];
    let d = &datasets[i];
    for (field, of, benchmark) in TIMING {
        let Some(value) = of(d) else { continue };
        if d.role != Role::Cotrain {
            return Err(format!("{field}: only a cotrain dataset's task has one"));
        }
        if value == 0 {
            return Err(format!("{field}: must be at least 1"));
        }
        if let Some(own) = d.task.as_deref().and_then(Task::from_name).map(benchmark).filter(|&own| own != value) {
            return Err(format!(
                "{field} {value}: {} is a benchmark task, whose {field} is {own}; give your task another name",
                d.task.as_deref().unwrap_or_default()
            ));
        }
        let same_task = datasets[..i].iter().enumerate().filter(|(_, e)| e.role == Role::Cotrain && e.task == d.task);
        for (j, e) in same_task {
            if let Some(theirs) = of(e).filter(|&theirs| theirs != value) {
                return Err(format!("{field} {value}: datasets[{j}], of the same task, gives {theirs}"));
            }
        }
    }
    Ok(())
}

/// What [`discover`] found in a directory: a manifest of the datasets whose role it
/// could tell, and every other dataset with why it was left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Discovered {
    /// The manifest to write.
    pub manifest: Manifest,
    /// Datasets left out: directory name and why.
    pub left_out: Vec<(String, String)>,
}

/// A manifest for the LeRobot datasets directly inside `dir` (`tactalign init`): each
/// subdirectory with a `meta/info.json` that carries tactalign's block, its role told
/// by its name as the benchmark names them (`play_*`, `alignment_*`, `force_*`,
/// `cotrain_*`; a `cotrain` dataset's task is its one task string), its embodiment by
/// its metadata, its counts by `meta/info.json`. A dataset whose role or task cannot be
/// told, or that is not a tactalign dataset, is left out with the reason.
pub fn discover(dir: &Path) -> Result<Discovered> {
    let io = |source| DataError::Io { action: "listing", source, path: dir.to_path_buf() };
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|entry| entry.ok())
        .filter(|entry| entry.path().join(crate::lerobot::schema::INFO_PATH).is_file())
        .filter_map(|entry| entry.file_name().into_string().ok())
        .collect();
    names.sort();
    let (mut datasets, mut left_out) = (Vec::new(), Vec::new());
    for name in names {
        let path = dir.join(&name);
        let info = match crate::lerobot::read_info(&path) {
            Ok(info) => info,
            Err(e) => {
                left_out.push((name, e.to_string()));
                continue;
            }
        };
        let Some(block) = &info.tactalign else {
            left_out.push((name, "not a tactalign dataset (no `tactalign` block in meta/info.json)".into()));
            continue;
        };
        let role = Role::ALL.into_iter().find(|r| name.starts_with(&format!("{}_", r.name())) || name == r.name());
        let Some(role) = role else {
            left_out.push((name, "its role cannot be told from its name; add it by hand".into()));
            continue;
        };
        let task = if role == Role::Cotrain {
            match crate::lerobot::read_task_names(&path)?.as_slice() {
                [one] => Some(one.clone()),
                tasks => {
                    left_out.push((name, format!("a cotrain dataset holds one task; this one has {}", tasks.len())));
                    continue;
                }
            }
        } else {
            None
        };
        datasets.push(ManifestEntry {
            role,
            embodiment: block.embodiment,
            task,
            path: name,
            episodes: Some(info.total_episodes),
            frames: Some(info.total_frames),
            control_hz: None,
            actions_per_chunk: None,
        });
    }
    let manifest = Manifest {
        format_version: MANIFEST_FORMAT as u32,
        preset: None,
        seed: None,
        config: None,
        datasets,
        demonstrator_success: Vec::new(),
    };
    Ok(Discovered { manifest, left_out })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `docs/manifest.schema.json` names the roles, embodiments and entry fields this
    /// module reads (CI validates the benchmark's and `init`'s manifests against it).
    #[test]
    fn the_schema_file_matches_the_types() {
        let schema: serde_json::Value =
            serde_json::from_str(include_str!("../../../docs/manifest.schema.json")).unwrap_or_default();
        let dataset = &schema["$defs"]["dataset"];
        let roles: Vec<&str> = Role::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(dataset["properties"]["role"]["enum"], serde_json::json!(roles));
        let embodiments: Vec<String> = Embodiment::ALL.iter().map(ToString::to_string).collect();
        assert_eq!(schema["$defs"]["embodiment"]["enum"], serde_json::json!(embodiments));
        let entry = ManifestEntry {
            role: Role::Cotrain,
            embodiment: Embodiment::Robot,
            task: Some("pour".into()),
            path: "cotrain_pour_robot".into(),
            episodes: Some(1),
            frames: Some(2),
            control_hz: Some(30),
            actions_per_chunk: Some(5),
        };
        let written = serde_json::to_value(&entry).unwrap_or_default();
        let mut fields: Vec<&String> = written.as_object().map(|o| o.keys().collect()).unwrap_or_default();
        let mut described: Vec<&String> =
            dataset["properties"].as_object().map(|o| o.keys().collect()).unwrap_or_default();
        fields.sort();
        described.sort();
        assert_eq!(fields, described);
        assert_eq!(schema["properties"]["format_version"]["const"], serde_json::json!(MANIFEST_FORMAT));
    }

    fn cotrain(task: &str, control_hz: Option<u32>, actions_per_chunk: Option<usize>) -> ManifestEntry {
        ManifestEntry {
            role: Role::Cotrain,
            embodiment: Embodiment::Robot,
            task: Some(task.into()),
            path: format!("cotrain_{task}_robot"),
            episodes: None,
            frames: None,
            control_hz,
            actions_per_chunk,
        }
    }

    #[test]
    fn a_task_takes_its_timing_from_the_manifest_and_a_benchmark_task_keeps_its_own() {
        let joints: Vec<String> = (0..7).map(|j| format!("joint.{j}")).collect();
        let manifest = Manifest {
            format_version: 1,
            preset: None,
            seed: None,
            config: None,
            datasets: vec![cotrain("pour", Some(15), None), cotrain("pour", None, None), cotrain("wipe", None, None)],
            demonstrator_success: Vec::new(),
        };
        let pour = manifest.task_spec("pour", &joints);
        assert_eq!(
            (pour.control_hz, pour.actions_per_chunk, &pour.action),
            (15, DEFAULT_ACTIONS_PER_CHUNK, &ActionSpace::Other)
        );
        assert_eq!(manifest.task_spec("wipe", &joints).control_hz, DEFAULT_CONTROL_HZ);
        let insertion = Task::Insertion;
        assert_eq!(manifest.task_spec("insertion", &insertion.action_names()), insertion.spec());
        // Another action space under a benchmark name is not the benchmark task.
        assert_eq!(manifest.task_spec("insertion", &joints).benchmark(), None);

        let fails = |datasets: &[ManifestEntry], says: &str| {
            let err = check_timing(datasets, datasets.len() - 1).err().unwrap_or_default();
            assert!(err.contains(says), "{err}");
        };
        fails(
            &[cotrain("pour", Some(15), None), cotrain("pour", Some(30), None)],
            "datasets[0], of the same task, gives 15",
        );
        fails(&[cotrain("pour", None, Some(0))], "actions_per_chunk: must be at least 1");
        fails(&[cotrain("insertion", Some(30), None)], "insertion is a benchmark task, whose control_hz is 10");
        let play = ManifestEntry { role: Role::Play, task: None, ..cotrain("pour", Some(10), None) };
        fails(&[play], "control_hz: only a cotrain dataset's task has one");
        assert_eq!(check_timing(&[cotrain("insertion", Some(10), Some(2)), cotrain("pour", None, None)], 1), Ok(()));
    }
}
