//! Writing a [`Dataset`] as a LeRobot v3.0 directory, atomically.
//!
//! Everything is written into a hidden sibling directory first and renamed into
//! place at the end, so an interrupted write leaves no half dataset, and an
//! existing dataset is only replaced (when asked) by a complete new one.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Builder, Int64Array, Int64Builder, LargeStringArray,
    ListBuilder, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use crate::error::{DataError, Result, io_err};
use crate::lerobot::schema::{
    CHUNKS_SIZE, CODEBASE_VERSION, DATA_FILES_SIZE_IN_MB, DATA_PATH_TEMPLATE, EPISODES_DIR, FeatureInfo, INFO_PATH,
    InfoJson, STATS_PATH, TACTALIGN_FORMAT, TASKS_PATH, TactalignInfo, chunk_file_path, keys,
};
use crate::lerobot::stats::{FeatureStats, StatsAccumulator};
use crate::recording::{AXES, Dataset, Episode, POSE_DIM};

/// How to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteOptions {
    /// Replace an existing dataset at the destination (only once the new one is
    /// complete).
    pub overwrite: bool,
    /// Start a new data file once the current one holds about this many MB
    /// (uncompressed). LeRobot's default is 100.
    pub data_file_size_mb: usize,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self { overwrite: false, data_file_size_mb: DATA_FILES_SIZE_IN_MB }
    }
}

/// The float features of a frame, in column order: key, width, accessor.
type FloatFeature = (&'static str, usize, fn(&Episode) -> &[f32]);

fn float_features(dataset: &Dataset) -> [FloatFeature; 6] {
    let spec = dataset.spec();
    [
        (keys::TACTILE, spec.sensor.tactile_dim(), |e| e.columns().tactile.as_slice()),
        (keys::FINGERTIP_POS, spec.fingertip_dim(), |e| e.columns().fingertip_pos.as_slice()),
        (keys::WRIST_POSE, POSE_DIM, |e| e.columns().wrist_pose.as_slice()),
        (keys::OBJECT_POSE, POSE_DIM, |e| e.columns().object_pose.as_slice()),
        (keys::FORCE, spec.fingertip_dim(), |e| e.columns().force.as_slice()),
        (keys::ACTION, spec.action_dim(), |e| e.columns().action.as_slice()),
    ]
}

/// The `info.json` feature schema of `dataset`.
pub fn feature_schema(dataset: &Dataset) -> BTreeMap<String, FeatureInfo> {
    let spec = dataset.spec();
    let xyz = |prefix: &str| AXES.iter().map(|a| format!("{prefix}.{a}")).collect::<Vec<_>>();
    let per_finger = |what: &str| -> Vec<String> {
        spec.sensor.fingers.iter().flat_map(|f| AXES.iter().map(move |a| format!("{f}.{what}.{a}"))).collect()
    };
    let pose = |prefix: &str| [xyz(&format!("{prefix}.pos")), xyz(&format!("{prefix}.rotvec"))].concat();
    let float = |width: usize, names: Vec<String>| FeatureInfo {
        dtype: "float32".into(),
        shape: vec![width],
        names: Some(names),
    };
    let scalar = |dtype: &str| FeatureInfo { dtype: dtype.into(), shape: vec![1], names: None };
    let mut features = BTreeMap::new();
    features.insert(keys::TACTILE.into(), float(spec.sensor.tactile_dim(), spec.sensor.tactile_names()));
    features.insert(keys::FINGERTIP_POS.into(), float(spec.fingertip_dim(), per_finger("pos")));
    features.insert(keys::WRIST_POSE.into(), float(POSE_DIM, pose("wrist")));
    features.insert(keys::OBJECT_POSE.into(), float(POSE_DIM, pose("object")));
    features.insert(keys::FORCE.into(), float(spec.fingertip_dim(), per_finger("force")));
    features.insert(keys::ACTION.into(), float(spec.action_dim(), spec.action_names.clone()));
    features.insert(keys::TIMESTAMP.into(), scalar("float32"));
    for key in [keys::FRAME_INDEX, keys::EPISODE_INDEX, keys::INDEX, keys::TASK_INDEX] {
        features.insert(key.into(), scalar("int64"));
    }
    features
}

/// Writes `dataset` to `dir` as a LeRobot v3.0 dataset (see the module docs).
pub fn write_dataset(dataset: &Dataset, dir: &Path, opts: &WriteOptions) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(DataError::Invalid {
            field: "output".into(),
            reason: "a file is there; a dataset is a directory (nothing was moved or replaced)".into(),
            at: crate::error::Location::default(),
            path: dir.to_path_buf(),
        });
    }
    if dir.exists() && !opts.overwrite {
        return Err(DataError::AlreadyExists { path: dir.to_path_buf() });
    }
    crate::lock::remove_leftovers(dir)?;
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(io_err("creating directory", parent))?;
    let staging = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    if staging.exists() {
        fs::remove_dir_all(&staging).map_err(io_err("removing stale staging directory", &staging))?;
    }
    let written = write_into(dataset, &staging, opts);
    if let Err(err) = written {
        let _ = fs::remove_dir_all(&staging);
        return Err(err);
    }
    if dir.exists() {
        let old = parent.join(format!(".{name}.old-{}", std::process::id()));
        fs::rename(dir, &old).map_err(io_err("moving the old dataset aside", dir))?;
        fs::rename(&staging, dir).map_err(io_err("renaming the new dataset into place", dir))?;
        fs::remove_dir_all(&old).map_err(io_err("removing the old dataset", &old))?;
    } else {
        fs::rename(&staging, dir).map_err(io_err("renaming the new dataset into place", dir))?;
    }
    Ok(())
}

/// Where each episode's rows went.
struct EpisodeLocation {
    chunk: usize,
    file: usize,
    from: usize,
    to: usize,
}

fn write_into(dataset: &Dataset, root: &Path, opts: &WriteOptions) -> Result<()> {
    let features = float_features(dataset);
    let tasks = dataset.tasks();
    let task_index = |task: &str| tasks.iter().position(|t| *t == task).unwrap_or(0) as i64;

    // Plan data files: start a new one at an episode boundary past the size limit.
    let row_bytes: usize = features.iter().map(|(_, w, _)| 4 * w).sum::<usize>() + 4 + 4 * 8;
    let limit = opts.data_file_size_mb.max(1) * 1024 * 1024;
    let mut files: Vec<Vec<usize>> = vec![Vec::new()];
    let mut bytes = 0;
    for (e, episode) in dataset.episodes().iter().enumerate() {
        let size = episode.len() * row_bytes;
        if bytes > 0 && bytes + size > limit {
            files.push(Vec::new());
            bytes = 0;
        }
        bytes += size;
        if let Some(f) = files.last_mut() {
            f.push(e);
        }
    }

    // Where every episode goes, then the files themselves, a few at a time in parallel.
    let mut locations = Vec::with_capacity(dataset.episodes().len());
    let mut global = 0usize;
    for (n, episodes) in files.iter().enumerate() {
        let (chunk, file) = (n / CHUNKS_SIZE, n % CHUNKS_SIZE);
        for &e in episodes {
            let len = dataset.episodes()[e].len();
            locations.push(EpisodeLocation { chunk, file, from: global, to: global + len });
            global += len;
        }
    }
    let schema = Arc::new(data_schema(&features));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(4);
    let mut episode_acc: Vec<Vec<StatsAccumulator>> = Vec::with_capacity(dataset.episodes().len());
    let numbered: Vec<(usize, &Vec<usize>)> = files.iter().enumerate().filter(|(_, e)| !e.is_empty()).collect();
    for group in numbered.chunks(threads) {
        let results: Vec<Result<Vec<Vec<StatsAccumulator>>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = group
                .iter()
                .map(|&(n, episodes)| {
                    let ctx = FileJob { dataset, root, features: &features, schema: &schema, locations: &locations };
                    scope.spawn(move || ctx.write(n, episodes, &task_index))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(DataError::Parquet { reason: "the writer thread panicked".into(), path: root.into() })
                    })
                })
                .collect()
        });
        for result in results {
            episode_acc.extend(result?);
        }
    }

    // Per-episode statistics, merged into the dataset's.
    let mut global_acc: Vec<StatsAccumulator> = features.iter().map(|(_, w, _)| StatsAccumulator::new(*w)).collect();
    let mut episode_stats: Vec<Vec<FeatureStats>> = Vec::with_capacity(dataset.episodes().len());
    for accs in &episode_acc {
        for (global, acc) in global_acc.iter_mut().zip(accs) {
            global.merge(acc);
        }
        episode_stats.push(accs.iter().map(StatsAccumulator::finish).collect());
    }

    write_episodes(dataset, root, &locations, &episode_stats, &features)?;
    write_tasks(root, &tasks)?;

    let mut stats: BTreeMap<String, FeatureStats> = BTreeMap::new();
    for ((key, _, _), acc) in features.iter().zip(&global_acc) {
        stats.insert((*key).into(), acc.finish());
    }
    for (key, values) in index_columns(dataset) {
        let mut acc = StatsAccumulator::new(1);
        values.into_iter().for_each(|v| acc.push_scalar(v));
        stats.insert(key.into(), acc.finish());
    }
    write_json(&root.join(STATS_PATH), &stats)?;

    let spec = dataset.spec();
    let episodes = dataset.episodes().len();
    let info = InfoJson {
        codebase_version: CODEBASE_VERSION.into(),
        robot_type: None,
        total_episodes: episodes,
        total_frames: dataset.num_frames(),
        total_tasks: tasks.len(),
        chunks_size: CHUNKS_SIZE,
        data_files_size_in_mb: opts.data_file_size_mb,
        video_files_size_in_mb: 200,
        fps: spec.fps,
        splits: BTreeMap::from([("train".into(), format!("0:{episodes}"))]),
        data_path: DATA_PATH_TEMPLATE.into(),
        video_path: None,
        features: feature_schema(dataset),
        tactalign: Some(TactalignInfo {
            format_version: TACTALIGN_FORMAT,
            embodiment: spec.embodiment,
            sensor: spec.sensor.clone(),
        }),
        extra: BTreeMap::new(),
    };
    write_json(&root.join(INFO_PATH), &info)
}

/// What one data-file writer needs.
#[derive(Clone, Copy)]
struct FileJob<'a> {
    dataset: &'a Dataset,
    root: &'a Path,
    features: &'a [FloatFeature],
    schema: &'a Arc<Schema>,
    locations: &'a [EpisodeLocation],
}

impl FileJob<'_> {
    /// Writes data file number `n` holding `episodes`; returns their statistics.
    fn write(
        &self,
        n: usize,
        episodes: &[usize],
        task_index: &dyn Fn(&str) -> i64,
    ) -> Result<Vec<Vec<StatsAccumulator>>> {
        let (chunk, file) = (n / CHUNKS_SIZE, n % CHUNKS_SIZE);
        let path = self.root.join(chunk_file_path("data", chunk, file));
        let all = self.dataset.episodes();
        let mut columns: Vec<ArrayRef> = Vec::with_capacity(11);
        for (_, width, get) in self.features {
            let mut values = Vec::with_capacity(episodes.iter().map(|&e| all[e].len() * width).sum());
            for &e in episodes {
                values.extend_from_slice(get(&all[e]));
            }
            columns.push(fixed_list(values, *width));
        }
        let (mut ts, mut frame, mut ep, mut index, mut task) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut stats = Vec::with_capacity(episodes.len());
        for &e in episodes {
            let episode = &all[e];
            let ti = task_index(&episode.meta().task);
            let from = self.locations[e].from;
            for t in 0..episode.len() {
                ts.push(timestamp(t, self.dataset.spec().fps));
                frame.push(t as i64);
                ep.push(e as i64);
                index.push((from + t) as i64);
                task.push(ti);
            }
            stats.push(
                self.features
                    .iter()
                    .map(|(_, width, get)| {
                        let mut acc = StatsAccumulator::new(*width);
                        acc.push_rows(get(episode));
                        acc
                    })
                    .collect(),
            );
        }
        columns.push(Arc::new(Float32Array::from(ts)));
        for v in [frame, ep, index, task] {
            columns.push(Arc::new(Int64Array::from(v)));
        }
        let batch = RecordBatch::try_new(self.schema.clone(), columns).map_err(|e| parquet_err(&e, &path))?;
        write_parquet(&path, &batch)?;
        Ok(stats)
    }
}

/// `frame / fps` as LeRobot stores it: computed in f64, stored as f32.
pub(crate) fn timestamp(frame: usize, fps: u32) -> f32 {
    (frame as f64 / f64::from(fps)) as f32
}

/// The scalar columns' values, for their statistics.
fn index_columns(dataset: &Dataset) -> Vec<(&'static str, Vec<f64>)> {
    let tasks = dataset.tasks();
    let (mut ts, mut frame, mut ep, mut index, mut task) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut global = 0.0;
    for (e, episode) in dataset.episodes().iter().enumerate() {
        let ti = tasks.iter().position(|t| *t == episode.meta().task).unwrap_or(0) as f64;
        for t in 0..episode.len() {
            ts.push(f64::from(timestamp(t, dataset.spec().fps)));
            frame.push(t as f64);
            ep.push(e as f64);
            index.push(global);
            task.push(ti);
            global += 1.0;
        }
    }
    vec![
        (keys::TIMESTAMP, ts),
        (keys::FRAME_INDEX, frame),
        (keys::EPISODE_INDEX, ep),
        (keys::INDEX, index),
        (keys::TASK_INDEX, task),
    ]
}

fn element_field() -> Arc<Field> {
    Arc::new(Field::new("element", DataType::Float32, false))
}

fn data_schema(features: &[FloatFeature]) -> Schema {
    let mut fields: Vec<Field> = features
        .iter()
        .map(|(key, width, _)| Field::new(*key, DataType::FixedSizeList(element_field(), *width as i32), true))
        .collect();
    fields.push(Field::new(keys::TIMESTAMP, DataType::Float32, true));
    for key in [keys::FRAME_INDEX, keys::EPISODE_INDEX, keys::INDEX, keys::TASK_INDEX] {
        fields.push(Field::new(key, DataType::Int64, true));
    }
    // The Hugging Face `datasets` feature description LeRobot writes beside its data.
    let mut hf = serde_json::Map::new();
    for (key, width, _) in features {
        hf.insert(
            (*key).into(),
            serde_json::json!({"feature": {"dtype": "float32", "_type": "Value"}, "length": width, "_type": "List"}),
        );
    }
    hf.insert(keys::TIMESTAMP.into(), serde_json::json!({"dtype": "float32", "_type": "Value"}));
    for key in [keys::FRAME_INDEX, keys::EPISODE_INDEX, keys::INDEX, keys::TASK_INDEX] {
        hf.insert(key.into(), serde_json::json!({"dtype": "int64", "_type": "Value"}));
    }
    let metadata = serde_json::json!({"info": {"features": hf}}).to_string();
    Schema::new(fields).with_metadata(std::collections::HashMap::from([("huggingface".to_string(), metadata)]))
}

fn fixed_list(values: Vec<f32>, width: usize) -> ArrayRef {
    let values = Arc::new(Float32Array::from(values));
    Arc::new(FixedSizeListArray::new(element_field(), width as i32, values, None))
}

fn write_episodes(
    dataset: &Dataset,
    root: &Path,
    locations: &[EpisodeLocation],
    episode_stats: &[Vec<FeatureStats>],
    features: &[FloatFeature],
) -> Result<()> {
    let path = root.join(chunk_file_path(EPISODES_DIR, 0, 0));
    let episodes = dataset.episodes();
    let int =
        |f: &dyn Fn(usize) -> i64| -> ArrayRef { Arc::new(Int64Array::from_iter_values((0..episodes.len()).map(f))) };
    let strings = |f: &dyn Fn(&Episode) -> String| -> ArrayRef {
        let mut b = StringBuilder::new();
        episodes.iter().for_each(|e| b.append_value(f(e)));
        Arc::new(b.finish())
    };
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    let mut push = |name: &str, array: ArrayRef| {
        fields.push(Field::new(name, array.data_type().clone(), true));
        columns.push(array);
    };
    push(keys::EPISODE_INDEX, int(&|e| e as i64));
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for e in episodes {
        tasks.values().append_value(&e.meta().task);
        tasks.append(true);
    }
    push("tasks", Arc::new(tasks.finish()));
    push("length", int(&|e| episodes[e].len() as i64));
    push("data/chunk_index", int(&|e| locations[e].chunk as i64));
    push("data/file_index", int(&|e| locations[e].file as i64));
    push("dataset_from_index", int(&|e| locations[e].from as i64));
    push("dataset_to_index", int(&|e| locations[e].to as i64));
    for (f, (key, _, _)) in features.iter().enumerate() {
        let stat = |get: fn(&FeatureStats) -> &Vec<f64>| -> ArrayRef {
            let mut b = ListBuilder::new(Float64Builder::new());
            for row in episode_stats {
                b.values().append_slice(get(&row[f]));
                b.append(true);
            }
            Arc::new(b.finish())
        };
        push(&format!("stats/{key}/min"), stat(|s| &s.min));
        push(&format!("stats/{key}/max"), stat(|s| &s.max));
        push(&format!("stats/{key}/mean"), stat(|s| &s.mean));
        push(&format!("stats/{key}/std"), stat(|s| &s.std));
        let mut count = ListBuilder::new(Int64Builder::new());
        for row in episode_stats {
            count.values().append_slice(&row[f].count.iter().map(|&c| c as i64).collect::<Vec<_>>());
            count.append(true);
        }
        push(&format!("stats/{key}/count"), Arc::new(count.finish()));
    }
    push("meta/episodes/chunk_index", int(&|_| 0));
    push("meta/episodes/file_index", int(&|_| 0));
    push("tactalign/object", strings(&|e| e.meta().object.clone()));
    push("tactalign/category", strings(&|e| e.meta().category.name().to_string()));
    push("tactalign/session_id", strings(&|e| e.meta().session_id.clone()));
    push("tactalign/reset_id", int(&|e| i64::from(episodes[e].meta().reset_id)));
    push("tactalign/goal_id", int(&|e| i64::from(episodes[e].meta().goal_id)));
    let mut baseline = ListBuilder::new(arrow::array::Float32Builder::new());
    for e in episodes {
        match &e.meta().session_baseline {
            Some(b) => {
                baseline.values().append_slice(b);
                baseline.append(true);
            }
            None => baseline.append(false),
        }
    }
    push("tactalign/session_baseline", Arc::new(baseline.finish()));
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).map_err(|e| parquet_err(&e, &path))?;
    write_parquet(&path, &batch)
}

fn write_tasks(root: &Path, tasks: &[&str]) -> Result<()> {
    let path = root.join(TASKS_PATH);
    // pandas stores a DataFrame's index as a column named `__index_level_0__` and
    // says so in the `pandas` schema metadata; LeRobot's tasks DataFrame is indexed
    // by the task string.
    let pandas = serde_json::json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "tactalign", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("__index_level_0__", DataType::LargeUtf8, true),
    ])
    .with_metadata(std::collections::HashMap::from([("pandas".to_string(), pandas.to_string())]));
    let batch = RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
            Arc::new(LargeStringArray::from_iter_values(tasks.iter())),
        ],
    )
    .map_err(|e| parquet_err(&e, &path))?;
    write_parquet(&path, &batch)
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(io_err("creating directory", dir))?;
    }
    let file = File::create(path).map_err(io_err("creating", path))?;
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut writer = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(|e| parquet_err(&e, path))?;
    writer.write(batch).map_err(|e| parquet_err(&e, path))?;
    let file = writer.into_inner().map_err(|e| parquet_err(&e, path))?;
    file.sync_all().map_err(io_err("syncing", path))
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(io_err("creating directory", dir))?;
    }
    crate::files::write_json(path, value)
}

pub(crate) fn parquet_err(err: &dyn std::fmt::Display, path: &Path) -> DataError {
    DataError::Parquet { reason: err.to_string(), path: PathBuf::from(path) }
}
