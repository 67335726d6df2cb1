//! Checkpoints on disk (SPEC 3 "Models"), laid out like LeRobot's:
//!
//! ```text
//! <run>/
//!   metrics.jsonl
//!   checkpoints/
//!     000500/
//!       pretrained_model/     what inference needs
//!         config.json         the model's resolved config
//!         model.safetensors   weights, stable tensor names (`context.blocks.layers.0.mha.query.weight`)
//!         ...                 the model's own files (normalisation statistics)
//!       training_state/       what resuming needs
//!         training_step.json  {"step": 500}
//!         model_state.bpk     the weights with burn's parameter ids (optimizer state is keyed by them)
//!         optimizer_state.bpk AdamW moments (burn's burnpack format, no pickle)
//!     last -> 000500
//! ```
//!
//! A checkpoint is written into a hidden sibling directory and renamed into place,
//! and `last` is replaced by renaming a fresh link over it, so a run killed at any
//! moment leaves the previous checkpoint intact.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::{ModuleRecord, ModuleSnapshot, SafetensorsStore};
use safetensors::tensor::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::fs::{MAX_TENSOR_FILE_BYTES, create_dir, read_file, read_json, write_atomic, write_json};

/// `<run>/checkpoints`.
pub const CHECKPOINTS_DIR: &str = "checkpoints";
/// The link to the newest checkpoint.
pub const LAST_LINK: &str = "last";
/// What inference needs.
pub const PRETRAINED_DIR: &str = "pretrained_model";
/// What resuming needs.
pub const TRAINING_STATE_DIR: &str = "training_state";
/// The model's resolved config.
pub const CONFIG_FILE: &str = "config.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Completed optimizer steps.
pub const STEP_FILE: &str = "training_step.json";
/// Weights with parameter ids.
pub const MODEL_STATE_FILE: &str = "model_state.bpk";
/// Optimizer moments.
pub const OPTIMIZER_FILE: &str = "optimizer_state.bpk";
/// Training and validation metrics, one JSON object per line.
pub const METRICS_FILE: &str = "metrics.jsonl";

#[derive(Debug, Serialize, Deserialize)]
struct TrainingStep {
    step: usize,
}

/// `<run>/checkpoints/<step, six digits>`.
pub fn checkpoint_dir(run: &Path, step: usize) -> PathBuf {
    run.join(CHECKPOINTS_DIR).join(format!("{step:06}"))
}

/// The newest checkpoint of a run (`checkpoints/last`) and its step, if any.
pub fn last_checkpoint(run: &Path) -> Result<Option<(usize, PathBuf)>> {
    let link = run.join(CHECKPOINTS_DIR).join(LAST_LINK);
    if std::fs::symlink_metadata(&link).is_err() {
        return Ok(None);
    }
    let target = std::fs::read_link(&link).map_err(ModelError::io("reading link", &link))?;
    // `last` names a sibling checkpoint of this run, never a path out of it.
    let named = target.to_str().and_then(|t| (t.len() == 6).then(|| t.parse::<usize>().ok()).flatten());
    let Some(named) = named else {
        return Err(ModelError::Input {
            reason: format!(
                "points at {:?}; it must name a checkpoint of this run (six digits, for example 000500)",
                target.display()
            ),
            path: link,
        });
    };
    let dir = run.join(CHECKPOINTS_DIR).join(&target);
    if std::fs::symlink_metadata(&dir).map(|m| !m.is_dir()).unwrap_or(true) {
        return Err(ModelError::Input { reason: "not a checkpoint directory of this run".into(), path: dir });
    }
    let step_file = dir.join(TRAINING_STATE_DIR).join(STEP_FILE);
    let step: TrainingStep = read_json(&step_file)?;
    if step.step != named {
        return Err(ModelError::Input {
            reason: format!("step {} in a checkpoint named {}", step.step, target.display()),
            path: step_file,
        });
    }
    Ok(Some((step.step, dir)))
}

/// The `pretrained_model` directory that `path` names: a run directory (its last
/// checkpoint), a checkpoint directory, or the `pretrained_model` directory itself.
pub fn resolve_pretrained(path: &Path) -> Result<PathBuf> {
    if path.join(CONFIG_FILE).is_file() {
        return Ok(path.to_path_buf());
    }
    if path.join(PRETRAINED_DIR).join(CONFIG_FILE).is_file() {
        return Ok(path.join(PRETRAINED_DIR));
    }
    match last_checkpoint(path)? {
        Some((_, dir)) => Ok(dir.join(PRETRAINED_DIR)),
        None => Err(ModelError::Input {
            reason: format!(
                "no model here: expected {CONFIG_FILE}, {PRETRAINED_DIR}/{CONFIG_FILE} or {CHECKPOINTS_DIR}/{LAST_LINK}"
            ),
            path: path.into(),
        }),
    }
}

/// The run directory of a `pretrained_model` directory (`RUN` of
/// `RUN/checkpoints/<step>/pretrained_model`), from which the run records paths.
pub fn run_of(pretrained: &Path) -> PathBuf {
    pretrained.ancestors().nth(3).map_or_else(|| pretrained.to_path_buf(), Path::to_path_buf)
}

/// The weights of `model` as safetensors bytes, tensors named by module path.
/// The header holds one metadata entry, so that the same weights give the same
/// bytes (burn's default entries sit in a hash map of random order).
/// Weights holding NaN or infinity are refused, so that no checkpoint of a diverged
/// run is written.
pub fn weights_bytes<M: Module>(model: &M, path: &Path) -> Result<Vec<u8>> {
    let mut store = SafetensorsStore::from_bytes(None).clear_metadata().metadata("producer", "tactalign");
    model.save_into(&mut store).map_err(|e| record_err(e, path))?;
    let bytes = store.get_bytes().map_err(|e| record_err(e, path))?;
    check_weights(&bytes, path)?;
    Ok(bytes)
}

/// Refuses safetensors `bytes` unless every tensor is float32 and finite, naming
/// the tensor: weights of another dtype would be converted silently or fail inside
/// a matrix product, and non-finite ones would turn every output into NaN.
pub fn check_weights(bytes: &[u8], path: &Path) -> Result<()> {
    let bad = |reason: String| ModelError::Input { reason, path: path.into() };
    let file = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    for (name, tensor) in file.iter() {
        if tensor.dtype() != Dtype::F32 {
            return Err(bad(format!("tensor {name:?} is {:?}, expected F32 weights", tensor.dtype())));
        }
        let values = tensor.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if let Some((i, v)) = values.enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(bad(format!("tensor {name:?} holds {v} at element {i}; weights must be finite")));
        }
    }
    Ok(())
}

/// Writes the weights of `model` to `path` as safetensors, atomically.
pub fn save_weights<M: Module>(model: &M, path: &Path) -> Result<()> {
    write_atomic(path, &weights_bytes(model, path)?)
}

/// Loads safetensors weights from `path` into `model`; every parameter must be
/// present with its shape, every tensor float32 and finite ([`check_weights`]), and
/// the file may hold no tensor the model does not have.
pub fn load_weights<M: Module>(mut model: M, path: &Path) -> Result<M> {
    let bytes = read_file(path, MAX_TENSOR_FILE_BYTES)?;
    check_weights(&bytes, path)?;
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let applied = model.load_from(&mut store).map_err(|e| record_err(e, path))?;
    if let Some(name) = applied.unused.first() {
        return Err(ModelError::Input {
            reason: format!("tensor {name:?} is not a parameter of the model its config.json describes"),
            path: path.into(),
        });
    }
    Ok(model)
}

/// Files of `pretrained_model/` besides the weights: the config and the model's
/// own files (for example normalisation statistics), by file name.
#[derive(Debug, Clone, Default)]
pub struct Artifacts {
    /// `config.json`.
    pub config: serde_json::Value,
    /// Other files, `(file name, bytes)`.
    pub files: Vec<(String, Vec<u8>)>,
}

/// Writes the checkpoint of `step` completed steps and points `last` at it.
pub fn save_checkpoint<M: Module>(
    run: &Path,
    step: usize,
    model: &M,
    optimizer: &ModuleOptimizer,
    artifacts: &Artifacts,
) -> Result<PathBuf> {
    let final_dir = checkpoint_dir(run, step);
    let parent = run.join(CHECKPOINTS_DIR);
    let name = format!("{step:06}");
    let tmp = parent.join(format!(".{name}.partial"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(ModelError::io("removing", &tmp))?;
    }
    let pretrained = tmp.join(PRETRAINED_DIR);
    let state = tmp.join(TRAINING_STATE_DIR);
    create_dir(&pretrained)?;
    create_dir(&state)?;

    write_json(&pretrained.join(CONFIG_FILE), &artifacts.config)?;
    save_weights(model, &pretrained.join(WEIGHTS_FILE))?;
    for (file, bytes) in &artifacts.files {
        write_atomic(&pretrained.join(file), bytes)?;
    }
    let model_state = state.join(MODEL_STATE_FILE);
    let bytes = model.clone().into_record().into_bytes().map_err(|e| record_err(e, &model_state))?;
    write_atomic(&model_state, &bytes)?;
    let optim_state = state.join(OPTIMIZER_FILE);
    let bytes = optimizer.into_bytes().map_err(|e| record_err(e, &optim_state))?;
    write_atomic(&optim_state, &bytes)?;
    write_json(&state.join(STEP_FILE), &TrainingStep { step })?;

    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir).map_err(ModelError::io("removing", &final_dir))?;
    }
    std::fs::rename(&tmp, &final_dir).map_err(ModelError::io("renaming", &final_dir))?;
    point_last_at(&parent, &name)?;
    Ok(final_dir)
}

/// Restores the weights (with their parameter ids) and the optimizer state of a
/// checkpoint written by [`save_checkpoint`].
pub fn load_training_state<M: Module>(
    dir: &Path,
    model: M,
    optimizer: ModuleOptimizer,
) -> Result<(M, ModuleOptimizer)> {
    let state = dir.join(TRAINING_STATE_DIR);
    let path = state.join(MODEL_STATE_FILE);
    let record = ModuleRecord::load(&path).map_err(|e| record_err(e, &path))?;
    let model = model.try_load_record(record).map_err(|e| record_err(e, &path))?;
    let path = state.join(OPTIMIZER_FILE);
    let optimizer = optimizer.load(&path).map_err(|e| record_err(e, &path))?;
    Ok((model, optimizer))
}

#[cfg(unix)]
fn point_last_at(parent: &Path, name: &str) -> Result<()> {
    let tmp = parent.join(format!(".{LAST_LINK}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(name, &tmp).map_err(ModelError::io("creating link", &tmp))?;
    let link = parent.join(LAST_LINK);
    std::fs::rename(&tmp, &link).map_err(ModelError::io("renaming", &link))
}

#[cfg(not(unix))]
fn point_last_at(_parent: &Path, _name: &str) -> Result<()> {
    compile_error!("checkpoint links need a unix file system");
}

/// The `config.json` of `run`'s last checkpoint, to resume from.
pub fn last_config(run: &Path) -> Result<PathBuf> {
    let Some((_, dir)) = last_checkpoint(run)? else {
        return Err(ModelError::Input { reason: "nothing to resume: no checkpoints/last".into(), path: run.into() });
    };
    Ok(dir.join(PRETRAINED_DIR).join(CONFIG_FILE))
}

/// Refuses to resume from a checkpoint whose `config.json` (`saved`, at `config`)
/// differs from the config this run would write (`now`), naming the fields that
/// differ as dotted paths (`policy.steps`, `robot_sensor`).
pub fn check_resumable<T: Serialize + PartialEq>(saved: &T, now: &T, config: &Path) -> Result<()> {
    if saved == now {
        return Ok(());
    }
    let fields = match (serde_json::to_value(saved), serde_json::to_value(now)) {
        (Ok(saved), Ok(now)) => differing_fields(&saved, &now, ""),
        _ => Vec::new(),
    };
    let fields = if fields.is_empty() { "its values".to_string() } else { fields.join(", ") };
    Err(ModelError::Input {
        reason: format!(
            "this run's inputs or config differ from the checkpoint's in {fields}; resume with the same ones, \
             or train into a new --out"
        ),
        path: config.into(),
    })
}

/// The dotted paths at which two JSON values differ, walking down objects.
fn differing_fields(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Vec<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            let field = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
            let (a, b) = (|k: &str| a.get(k).unwrap_or(&Value::Null), |k: &str| b.get(k).unwrap_or(&Value::Null));
            keys.into_iter().flat_map(|k| differing_fields(a(k), b(k), &field(k))).collect()
        }
        _ if a == b => Vec::new(),
        _ => vec![at.to_string()],
    }
}

fn record_err(err: impl std::fmt::Display, path: &Path) -> ModelError {
    ModelError::Record { reason: err.to_string(), path: path.into() }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use safetensors::tensor::TensorView;

    use super::*;

    /// Safetensors bytes of tensors `(name, values)`, float32.
    fn file(tensors: &[(String, Vec<f32>)]) -> Vec<u8> {
        let bytes: Vec<Vec<u8>> =
            tensors.iter().map(|(_, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
        let views = tensors
            .iter()
            .zip(&bytes)
            .map(|((name, v), b)| (name.clone(), TensorView::new(Dtype::F32, vec![v.len()], b).unwrap()));
        safetensors::serialize(views, None).unwrap()
    }

    #[test]
    fn a_resume_with_another_config_names_the_fields_that_differ() {
        let saved = serde_json::json!({"robot_sensor": null, "policy": {"steps": 2000, "lr": 1e-4}, "fps": 100});
        let now =
            serde_json::json!({"robot_sensor": {"fingers": 4}, "policy": {"steps": 6000, "lr": 1e-4}, "fps": 100});
        let config = Path::new("run/checkpoints/002000/pretrained_model/config.json");
        assert!(check_resumable(&saved, &saved, config).is_ok());
        let err = check_resumable(&saved, &now, config).unwrap_err().to_string();
        assert!(err.contains("differ from the checkpoint's in policy.steps, robot_sensor;"), "{err}");
        assert!(err.ends_with("(run/checkpoints/002000/pretrained_model/config.json)"), "{err}");
    }

    proptest! {
        #[test]
        fn any_non_finite_weight_anywhere_is_refused_by_tensor_and_element(
            sizes in prop::collection::vec(1usize..40, 1..6),
            pick in any::<prop::sample::Index>(),
            bad in prop::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY]),
        ) {
            let mut tensors: Vec<(String, Vec<f32>)> =
                sizes.iter().enumerate().map(|(i, &n)| (format!("layer{i}.weight"), vec![0.5; n])).collect();
            let path = Path::new("model.safetensors");
            prop_assert!(check_weights(&file(&tensors), path).is_ok());
            let total: usize = sizes.iter().sum();
            let (mut at, mut t) = (pick.index(total), 0);
            while at >= tensors[t].1.len() {
                at -= tensors[t].1.len();
                t += 1;
            }
            tensors[t].1[at] = bad;
            let err = check_weights(&file(&tensors), path).unwrap_err().to_string();
            let says = format!("tensor \"layer{t}.weight\" holds {bad} at element {at}");
            prop_assert!(err.contains(&says) && err.ends_with("(model.safetensors)"), "{}", err);
        }
    }
}
