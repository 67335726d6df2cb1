//! The pairing stage: two alignment recordings in, pseudo-pairs out (or, for
//! the ceiling, the oracle coupling by ground-truth force: [`oracle_recordings`]).
//!
//! The pairs file is safetensors with `int64 (P)` tensors `human_episode`,
//! `human_frame`, `human_fingertip`, `robot_episode`, `robot_frame`,
//! `robot_fingertip` and `float64 (P)` `similarity`; its metadata holds the
//! config, the filter counts and the pose parts left out of `S` as JSON
//! (`config`, `counts`, `skipped_terms`).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use tactalign_data::lerobot::read_dataset;
use tactalign_data::pairs::{ForceSample, Pair, PairConfig, Pairs, force_pairs, group_transitions, pseudo_pairs};
use tactalign_data::preprocess::{
    PoseNorm, ProcessedEpisode, SignalConfig, WindowIndex, fit_task_norms, process_episode,
};
use tactalign_data::recording::{Dataset, Embodiment};

use crate::error::{ModelError, Result};
use crate::fs::write_atomic;

fn read(path: &Path, want: Embodiment) -> Result<Dataset> {
    let dataset = read_dataset(path)?;
    if dataset.spec().embodiment != want {
        return Err(ModelError::Input {
            reason: format!("meta/info.json: tactalign.embodiment is {}, expected {want}", dataset.spec().embodiment),
            path: path.into(),
        });
    }
    Ok(dataset)
}

/// `dataset` with its post-processed episodes.
fn processed(dataset: Dataset) -> (Dataset, Vec<ProcessedEpisode>) {
    let signal = SignalConfig::default();
    let episodes = dataset.episodes().iter().map(|e| process_episode(dataset.spec(), e, &signal)).collect();
    (dataset, episodes)
}

/// Both alignment recordings read and post-processed, with the per-task pose
/// norms fitted on the robot side (SPEC 1.4): what every pairing config shares.
pub struct AlignmentRecordings {
    human: (Dataset, Vec<ProcessedEpisode>),
    robot: (Dataset, Vec<ProcessedEpisode>),
    norms: BTreeMap<String, PoseNorm>,
}

impl AlignmentRecordings {
    /// Reads the human and robot alignment recordings at `human` and `robot`.
    pub fn read(human: &Path, robot: &Path) -> Result<Self> {
        let human = processed(read(human, Embodiment::Human)?);
        let robot = processed(read(robot, Embodiment::Robot)?);
        let norms = fit_task_norms(robot.0.episodes().iter().zip(&robot.1).map(|(e, p)| (e.meta().task.as_str(), p)))?;
        Ok(Self { human, robot, norms })
    }

    /// The pseudo-pairs under `cfg`; none at all is an error that names the
    /// filter that removed everything.
    pub fn pairs(&self, cfg: &PairConfig) -> Result<Pairs> {
        let groups = |(dataset, processed): &(Dataset, Vec<ProcessedEpisode>)| {
            group_transitions(dataset, processed, &self.norms, cfg.lambda)
        };
        let ((human, human_unknown), (robot, robot_unknown)) = (groups(&self.human), groups(&self.robot));
        let mut pairs = pseudo_pairs(&human, &robot, cfg)?;
        pairs.counts.human_unknown_pose = human_unknown;
        pairs.counts.robot_unknown_pose = robot_unknown;
        if let Some(why) = pairs.counts.why_empty() {
            let value = format!("lambda {}, delta {}, {} nearest", cfg.lambda, cfg.delta, cfg.n_nearest);
            return Err(ModelError::config("pairs", value, format!("no pseudo-pairs: {why}")));
        }
        pairs.skipped_terms = self
            .norms
            .iter()
            .flat_map(|(task, norm)| norm.skipped().into_iter().map(move |field| format!("{task}: {field}")))
            .collect();
        Ok(pairs)
    }
}

/// Pseudo-pairs between the human and robot alignment recordings at `human` and
/// `robot` (SPEC 1.4): pose norms per task from the robot side, then the search.
pub fn pair_recordings(human: &Path, robot: &Path, cfg: &PairConfig) -> Result<Pairs> {
    AlignmentRecordings::read(human, robot)?.pairs(cfg)
}

/// Every fingertip at every frame of `dataset` with a known ground-truth force.
fn force_samples(dataset: &Dataset) -> Vec<ForceSample> {
    let fingers = dataset.spec().sensor.fingers.len();
    let mut out = Vec::new();
    for (e, episode) in dataset.episodes().iter().enumerate() {
        let force = &episode.columns().force;
        for t in 0..episode.len() {
            let Some(row) = force.row(t) else { continue };
            for k in 0..fingers {
                let f = &row[3 * k..3 * k + 3];
                if f.iter().all(|v| v.is_finite()) {
                    let at = WindowIndex { episode: e as u32, frame: t as u32, finger: k as u8 };
                    out.push(ForceSample { at, force: [0, 1, 2].map(|a| f64::from(f[a])) });
                }
            }
        }
    }
    out
}

/// The oracle coupling between the human and robot alignment recordings: each
/// glove sample with the `cfg.n_nearest` robot samples of the same fingertip
/// nearest in ground-truth force ([`force_pairs`]; `lambda` and `delta` are
/// unused). Not the method: a ceiling for it, where ground truth exists.
pub fn oracle_recordings(human: &Path, robot: &Path, cfg: &PairConfig, seed: u64) -> Result<Pairs> {
    let h = force_samples(&read(human, Embodiment::Human)?);
    let r = force_samples(&read(robot, Embodiment::Robot)?);
    for (samples, path) in [(&h, human), (&r, robot)] {
        if samples.is_empty() {
            let reason = "observation.force: no frame has a known force, so there is nothing to couple".into();
            return Err(ModelError::Input { reason, path: path.into() });
        }
    }
    Ok(force_pairs(&h, &r, cfg.n_nearest, seed)?)
}

const COLUMNS: [&str; 6] =
    ["human_episode", "human_frame", "human_fingertip", "robot_episode", "robot_frame", "robot_fingertip"];

/// Writes the pairs file (see the module docs) atomically.
pub fn save_pairs(pairs: &Pairs, cfg: &PairConfig, path: &Path) -> Result<()> {
    let n = pairs.pairs.len();
    let ints =
        |f: fn(&Pair) -> u32| pairs.pairs.iter().flat_map(|p| i64::from(f(p)).to_le_bytes()).collect::<Vec<u8>>();
    let columns = [
        ints(|p| p.human.episode),
        ints(|p| p.human.frame),
        ints(|p| u32::from(p.human.finger)),
        ints(|p| p.robot.episode),
        ints(|p| p.robot.frame),
        ints(|p| u32::from(p.robot.finger)),
    ];
    let similarity: Vec<u8> = pairs.pairs.iter().flat_map(|p| p.similarity.to_le_bytes()).collect();
    let err = |e: safetensors::SafeTensorError| ModelError::Record { reason: e.to_string(), path: path.into() };
    let mut views = Vec::new();
    for (name, bytes) in COLUMNS.iter().zip(&columns) {
        views.push((*name, TensorView::new(Dtype::I64, vec![n], bytes).map_err(err)?));
    }
    views.push(("similarity", TensorView::new(Dtype::F64, vec![n], &similarity).map_err(err)?));
    let metadata = HashMap::from([
        ("config".to_string(), serde_json::to_string(cfg).unwrap_or_default()),
        ("counts".to_string(), serde_json::to_string(&pairs.counts).unwrap_or_default()),
        ("skipped_terms".to_string(), serde_json::to_string(&pairs.skipped_terms).unwrap_or_default()),
    ]);
    let bytes = safetensors::serialize(views, Some(metadata)).map_err(err)?;
    write_atomic(path, &bytes)
}

/// The pairing config a pairs file was written with (its `config` metadata).
pub fn pairs_config(path: &Path) -> Result<PairConfig> {
    let bytes = crate::fs::read_file(path, crate::fs::MAX_TENSOR_FILE_BYTES)?;
    let bad = |reason: String| ModelError::Input { reason, path: path.into() };
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let config = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("config"))
        .ok_or_else(|| bad("metadata.config missing".into()))?;
    serde_json::from_str(config).map_err(|e| bad(format!("metadata.config: {e}")))
}

/// Reads a pairs file written by [`save_pairs`].
pub fn load_pairs(path: &Path) -> Result<Pairs> {
    let bytes = crate::fs::read_file(path, crate::fs::MAX_TENSOR_FILE_BYTES)?;
    let bad = |reason: String| ModelError::Input { reason, path: path.into() };
    let file = SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(e.to_string()))?;
    let column = |name: &str, dtype: Dtype| -> Result<Vec<u8>> {
        let t = file.tensor(name).map_err(|_| bad(format!("tensor {name:?} missing")))?;
        if t.dtype() != dtype || t.shape().len() != 1 {
            return Err(bad(format!(
                "tensor {name:?} is {:?} {:?}, expected {dtype:?} of rank 1",
                t.dtype(),
                t.shape()
            )));
        }
        Ok(t.data().to_vec())
    };
    let mut ints = Vec::new();
    for name in COLUMNS {
        let raw = column(name, Dtype::I64)?;
        let values: Vec<i64> =
            raw.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().unwrap_or([0; 8]))).collect();
        ints.push(values);
    }
    let similarity: Vec<f64> = column("similarity", Dtype::F64)?
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
        .collect();
    let n = similarity.len();
    if ints.iter().any(|c| c.len() != n) {
        return Err(bad("pair columns differ in length".into()));
    }
    let index = |c: usize, i: usize| -> Result<WindowIndex> {
        let out_of_range = || bad(format!("pair {i}: {} out of range", COLUMNS[c]));
        Ok(WindowIndex {
            episode: ints[c][i].try_into().map_err(|_| out_of_range())?,
            frame: ints[c + 1][i].try_into().map_err(|_| out_of_range())?,
            finger: ints[c + 2][i].try_into().map_err(|_| out_of_range())?,
        })
    };
    let pairs = (0..n)
        .map(|i| Ok(Pair { human: index(0, i)?, robot: index(3, i)?, similarity: similarity[i] }))
        .collect::<Result<Vec<_>>>()?;
    let meta = |key: &str| header.metadata().as_ref().and_then(|m| m.get(key)).map(String::as_str);
    let counts = meta("counts").and_then(|c| serde_json::from_str(c).ok()).unwrap_or_default();
    let skipped_terms = meta("skipped_terms").and_then(|c| serde_json::from_str(c).ok()).unwrap_or_default();
    Ok(Pairs { pairs, counts, skipped_terms })
}
