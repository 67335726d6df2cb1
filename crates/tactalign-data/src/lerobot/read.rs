//! Reading a LeRobot v3.0 directory into a [`Dataset`], refusing bad input with an
//! error that names the file, the episode and the field.

use std::fs;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray, FixedSizeListArray, Float32Array, GenericListArray, OffsetSizeTrait, RecordBatch};
use arrow::datatypes::{DataType, Float32Type, Float64Type, Int32Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::error::{DataError, Location, Result, io_err};
use crate::files::{open_regular, read_regular};
use crate::lerobot::schema::{
    CODEBASE_VERSION, EPISODES_DIR, INFO_PATH, InfoJson, TACTALIGN_FORMAT, TASKS_PATH, chunk_file_path, keys,
};
use crate::lerobot::write::{parquet_err, timestamp};
use crate::recording::{Dataset, DatasetSpec, EpisodeColumns, EpisodeMeta, FrameArray, ObjectCategory, POSE_DIM};

/// LeRobot's timestamp tolerance, seconds (`tolerance_s` in `LeRobotDataset`).
pub const TIMESTAMP_TOLERANCE_S: f64 = 1e-4;

/// The highest frame rate read, frames per second (no tactile sensor streams faster).
pub const MAX_FPS: u32 = 10_000;

/// Reads and checks `meta/info.json`.
pub fn read_info(dir: &Path) -> Result<InfoJson> {
    let path = dir.join(INFO_PATH);
    // A metadata file of more than 16 MB is not one LeRobot writes.
    let bytes = read_regular(&path, 16 << 20)?;
    // Check the version before the full schema, so an old dataset gets the right error.
    let raw: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|source| DataError::Json { source, path: path.clone() })?;
    let version = raw.get("codebase_version").and_then(|v| v.as_str()).unwrap_or("");
    if version != CODEBASE_VERSION {
        return Err(DataError::UnknownVersion { found: version.into(), path });
    }
    let info: InfoJson =
        serde_json::from_value(raw).map_err(|source| DataError::Json { source, path: path.clone() })?;
    if info.fps == 0 || info.fps > MAX_FPS {
        return Err(DataError::Invalid {
            field: "fps".into(),
            reason: format!("{} is not a frame rate: it must lie in 1..={MAX_FPS}", info.fps),
            at: Location::default(),
            path,
        });
    }
    Ok(info)
}

/// Reads and checks the spec of the dataset at `dir` (embodiment, frame rate,
/// sensor, action names) from `meta/info.json` alone, without its frames.
pub fn read_spec(dir: &Path) -> Result<DatasetSpec> {
    read_info_and_spec(dir).map(|(_, spec)| spec)
}

/// `meta/info.json` and the spec it declares, each feature's width checked.
fn read_info_and_spec(dir: &Path) -> Result<(InfoJson, DatasetSpec)> {
    let info = read_info(dir)?;
    let info_path = dir.join(INFO_PATH);
    let Some(ours) = info.tactalign.clone() else {
        return Err(DataError::MissingField { field: "tactalign".into(), at: Location::default(), path: info_path });
    };
    if ours.format_version != TACTALIGN_FORMAT {
        return Err(DataError::Invalid {
            field: "tactalign.format_version".into(),
            reason: format!("{} is not supported, expected {TACTALIGN_FORMAT}", ours.format_version),
            at: Location::default(),
            path: info_path,
        });
    }
    ours.sensor.validate().map_err(|err| invalid_info(dir, err))?;
    let action = feature(&info, keys::ACTION, None, &info_path)?;
    let action_dim = action.shape.first().copied().unwrap_or(0);
    let action_names = action.names.clone().unwrap_or_else(|| (0..action_dim).map(|i| format!("action_{i}")).collect());
    let spec = DatasetSpec { embodiment: ours.embodiment, fps: info.fps, sensor: ours.sensor, action_names };
    spec.validate().map_err(|err| invalid_info(dir, err))?;
    for (key, width) in widths(&spec) {
        feature(&info, key, Some(width), &info_path)?;
    }
    Ok((info, spec))
}

/// A spec's shape error as an error of `meta/info.json`'s `tactalign` block.
fn invalid_info(dir: &Path, err: DataError) -> DataError {
    match err {
        DataError::Shape { field, reason } => DataError::Invalid {
            field: format!("tactalign.{field}"),
            reason,
            at: Location::default(),
            path: dir.join(INFO_PATH),
        },
        other => other,
    }
}

/// The frame features and their widths (floats per frame) that `spec` declares.
fn widths(spec: &DatasetSpec) -> [(&'static str, usize); 6] {
    [
        (keys::TACTILE, spec.sensor.tactile_dim()),
        (keys::FINGERTIP_POS, spec.fingertip_dim()),
        (keys::WRIST_POSE, POSE_DIM),
        (keys::OBJECT_POSE, POSE_DIM),
        (keys::FORCE, spec.fingertip_dim()),
        (keys::ACTION, spec.action_dim()),
    ]
}

/// Reads the dataset at `dir`.
pub fn read_dataset(dir: &Path) -> Result<Dataset> {
    let (info, spec) = read_info_and_spec(dir)?;
    let info_path = dir.join(INFO_PATH);
    let widths = widths(&spec);
    let tasks = read_tasks(dir, info.total_tasks)?;
    let episodes = read_episodes(dir, &tasks, info.total_episodes)?;
    if episodes.len() != info.total_episodes {
        return Err(DataError::WrongShape {
            field: "total_episodes".into(),
            expected: format!("{} (episodes in {EPISODES_DIR})", episodes.len()),
            found: info.total_episodes.to_string(),
            at: Location::default(),
            path: info_path,
        });
    }

    let mut dataset = Dataset::new(spec.clone()).map_err(|err| invalid_info(dir, err))?;
    // Data files are decoded a few at a time in parallel, in the order episodes use them.
    let mut keys: Vec<(usize, usize)> = episodes.iter().map(|r| (r.chunk, r.file)).collect();
    keys.dedup();
    check_decoded_size(dir, &keys, &widths, info.total_frames)?;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(4);
    let mut loaded: Vec<((usize, usize), DataFile)> = Vec::new();
    let mut expected_global = 0usize;
    for row in episodes {
        let key = (row.chunk, row.file);
        if !loaded.iter().any(|(k, _)| *k == key) {
            let next = keys.iter().position(|k| *k == key).unwrap_or(0);
            let group = &keys[next..(next + threads).min(keys.len())];
            loaded = read_data_files(dir, group, &widths, info.total_frames)?;
        }
        let Some((_, data)) = loaded.iter().find(|(k, _)| *k == key) else {
            continue;
        };
        let columns = data.episode(&row, expected_global, &spec)?;
        expected_global += row.length;
        let index = row.index;
        // An episode's metadata is refused naming its `meta/episodes` file; its
        // frames, naming the data file.
        let (episodes_file, data_file) = (row.source, data.path.clone());
        dataset.push(row.meta, columns).map_err(|err| match err {
            DataError::Shape { field, reason } => {
                let path = if field == "session_baseline" { episodes_file } else { data_file };
                let field = if field == "session_baseline" { "tactalign/session_baseline".into() } else { field };
                DataError::Invalid { field, reason, at: Location::episode(index), path }
            }
            other => other,
        })?;
    }
    if dataset.num_frames() != info.total_frames {
        return Err(DataError::WrongShape {
            field: "total_frames".into(),
            expected: format!("{} (frames in the data files)", dataset.num_frames()),
            found: info.total_frames.to_string(),
            at: Location::default(),
            path: dir.join(INFO_PATH),
        });
    }
    Ok(dataset)
}

/// How many times smaller than its decoded rows a data file may be: far past what
/// any recording compresses to (float sensor data, 2-4 times; constant columns, some
/// hundreds).
const MAX_COMPRESSION: u64 = 1_000;

/// Refuses `frames` rows of `widths` floats that would decode to far more than the
/// data files `keys` hold on disk allow ([`MAX_COMPRESSION`]), before decoding any:
/// a small file declaring hundreds of millions of frames would exhaust memory.
fn check_decoded_size(dir: &Path, keys: &[(usize, usize)], widths: &[(&str, usize)], frames: usize) -> Result<()> {
    let on_disk: u64 = keys
        .iter()
        .map(|&(chunk, file)| fs::metadata(dir.join(chunk_file_path("data", chunk, file))).map_or(0, |m| m.len()))
        .sum();
    // Four bytes per float, and the five int64 index columns and the timestamp.
    let row_bytes = 4 * widths.iter().map(|(_, w)| *w as u64).sum::<u64>() + 48;
    let decoded = (frames as u64).saturating_mul(row_bytes);
    if decoded > MAX_COMPRESSION.saturating_mul(on_disk).saturating_add(64 << 20) {
        return Err(DataError::Invalid {
            field: "total_frames".into(),
            reason: format!(
                "{frames} frames would decode to {:.1} GB from {:.1} MB of data files; no recording compresses that far",
                decoded as f64 / 1e9,
                on_disk as f64 / 1e6
            ),
            at: Location::default(),
            path: dir.join(INFO_PATH),
        });
    }
    Ok(())
}

/// Reads the data files `keys` (chunk, file) of `dir`, one thread each.
fn read_data_files(
    dir: &Path,
    keys: &[(usize, usize)],
    widths: &[(&str, usize)],
    max_rows: usize,
) -> Result<Vec<((usize, usize), DataFile)>> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = keys
            .iter()
            .map(|&(chunk, file)| {
                let path = dir.join(chunk_file_path("data", chunk, file));
                scope.spawn(move || DataFile::read(&path, widths, max_rows))
            })
            .collect();
        keys.iter()
            .zip(handles)
            .map(|(&key, handle)| match handle.join() {
                Ok(data) => data.map(|d| (key, d)),
                Err(_) => Err(DataError::Parquet {
                    reason: "the reader thread panicked".into(),
                    path: dir.join(chunk_file_path("data", key.0, key.1)),
                }),
            })
            .collect()
    })
}

fn feature<'a>(
    info: &'a InfoJson,
    key: &str,
    width: Option<usize>,
    path: &Path,
) -> Result<&'a crate::lerobot::schema::FeatureInfo> {
    let Some(f) = info.features.get(key) else {
        return Err(DataError::MissingField {
            field: format!("features.{key}"),
            at: Location::default(),
            path: path.into(),
        });
    };
    let wrong = |expected: String, found: String| DataError::WrongShape {
        field: format!("features.{key}"),
        expected,
        found,
        at: Location::default(),
        path: path.into(),
    };
    if f.dtype != "float32" {
        return Err(wrong("dtype float32".into(), format!("dtype {}", f.dtype)));
    }
    match (width, f.shape.as_slice()) {
        (Some(w), [s]) if *s == w => {}
        (None, [s]) if *s > 0 => {}
        (w, shape) => {
            let expected = w.map_or("shape [A] with A > 0".to_string(), |w| format!("shape [{w}]"));
            return Err(wrong(expected, format!("shape {shape:?}")));
        }
    }
    if let Some(names) = &f.names
        && names.len() != f.shape[0]
    {
        return Err(wrong(format!("{} names", f.shape[0]), format!("{} names", names.len())));
    }
    Ok(f)
}

/// The batches of a Parquet file of at most `max_rows` rows (what `meta/info.json`
/// declares), refused from its footer before any row is decoded.
pub(crate) fn read_batches(path: &Path, max_rows: usize, declared: &str) -> Result<Vec<RecordBatch>> {
    let file = open_regular(path)?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| parquet_err(&e, path))?;
    let rows = builder.metadata().file_metadata().num_rows();
    if usize::try_from(rows).map_or(true, |rows| rows > max_rows) {
        return Err(DataError::Invalid {
            field: "rows".into(),
            reason: format!("{rows} rows, more than the {max_rows} that meta/info.json's {declared} declares"),
            at: Location::default(),
            path: path.into(),
        });
    }
    let reader = builder.with_batch_size(64 * 1024).build().map_err(|e| parquet_err(&e, path))?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|e| parquet_err(&e, path))
}

pub(crate) fn column<'a>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a dyn Array> {
    batch.column_by_name(name).map(|c| c.as_ref()).ok_or_else(|| DataError::MissingField {
        field: name.into(),
        at: Location::default(),
        path: path.into(),
    })
}

pub(crate) fn int64s(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<i64>> {
    let col = column(batch, name, path)?;
    let wrong = |found: String| DataError::WrongShape {
        field: name.into(),
        expected: "int64 without nulls".into(),
        found,
        at: Location::default(),
        path: path.into(),
    };
    if col.null_count() > 0 {
        return Err(wrong(format!("{} nulls", col.null_count())));
    }
    match col.data_type() {
        DataType::Int64 => Ok(col.as_primitive::<Int64Type>().values().to_vec()),
        DataType::Int32 => Ok(col.as_primitive::<Int32Type>().values().iter().map(|&v| i64::from(v)).collect()),
        other => Err(wrong(format!("type {other}"))),
    }
}

pub(crate) fn strings(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<String>> {
    let col = column(batch, name, path)?;
    let out: Option<Vec<String>> = match col.data_type() {
        DataType::Utf8 => col.as_string::<i32>().iter().map(|s| s.map(str::to_string)).collect(),
        DataType::LargeUtf8 => col.as_string::<i64>().iter().map(|s| s.map(str::to_string)).collect(),
        DataType::Utf8View => col.as_string_view().iter().map(|s| s.map(str::to_string)).collect(),
        _ => None,
    };
    out.ok_or_else(|| DataError::WrongShape {
        field: name.into(),
        expected: "strings without nulls".into(),
        found: format!("type {}", col.data_type()),
        at: Location::default(),
        path: path.into(),
    })
}

/// The task strings of the dataset in `dir` (`meta/tasks.parquet`, checked against
/// `meta/info.json`'s `total_tasks`), by `task_index`.
pub fn read_task_names(dir: &Path) -> Result<Vec<String>> {
    read_tasks(dir, read_info(dir)?.total_tasks)
}

/// Reads `meta/tasks.parquet`: task strings by `task_index`. The task string is the
/// `task` column or, as pandas writes a DataFrame indexed by task, `__index_level_0__`.
fn read_tasks(dir: &Path, max_rows: usize) -> Result<Vec<String>> {
    let path = dir.join(TASKS_PATH);
    let mut tasks: Vec<(i64, String)> = Vec::new();
    for batch in read_batches(&path, max_rows, "total_tasks")? {
        let name = if batch.column_by_name("task").is_some() { "task" } else { "__index_level_0__" };
        let index = int64s(&batch, "task_index", &path)?;
        let names = strings(&batch, name, &path)?;
        tasks.extend(index.into_iter().zip(names));
    }
    tasks.sort();
    for (expected, (found, _)) in tasks.iter().enumerate() {
        if *found != expected as i64 {
            return Err(DataError::IndexGap {
                field: "task_index".into(),
                expected: expected as i64,
                found: *found,
                at: Location::default(),
                path,
            });
        }
    }
    Ok(tasks.into_iter().map(|(_, t)| t).collect())
}

/// One row of `meta/episodes/*.parquet`.
struct EpisodeRow {
    index: usize,
    length: usize,
    chunk: usize,
    file: usize,
    from: usize,
    meta: EpisodeMeta,
    /// The `meta/episodes` file the row came from.
    source: PathBuf,
}

pub(crate) fn episode_files(dir: &Path) -> Result<Vec<PathBuf>> {
    chunk_files(dir, EPISODES_DIR)
}

/// The Parquet files `DIR/under/chunk-*/file-*.parquet` (`under` is `data` or
/// `meta/episodes`), in order; none is an error naming the first one expected.
pub(crate) fn chunk_files(dir: &Path, under: &str) -> Result<Vec<PathBuf>> {
    let root = dir.join(under);
    let mut files = Vec::new();
    let chunks = fs::read_dir(&root).map_err(io_err("listing", &root))?;
    for chunk in chunks {
        let chunk = chunk.map_err(io_err("listing", &root))?.path();
        if !chunk.is_dir() {
            continue;
        }
        for file in fs::read_dir(&chunk).map_err(io_err("listing", &chunk))? {
            let file = file.map_err(io_err("listing", &chunk))?.path();
            if file.extension().is_some_and(|e| e == "parquet") {
                files.push(file);
            }
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(DataError::MissingField {
            field: chunk_file_path(under, 0, 0),
            at: Location::default(),
            path: dir.into(),
        });
    }
    Ok(files)
}

fn read_episodes(dir: &Path, tasks: &[String], max_rows: usize) -> Result<Vec<EpisodeRow>> {
    let mut rows = Vec::new();
    for path in episode_files(dir)? {
        for batch in read_batches(&path, max_rows, "total_episodes")? {
            let int = |name: &str| int64s(&batch, name, &path);
            let (index, length, chunk, file, from, to) = (
                int(keys::EPISODE_INDEX)?,
                int("length")?,
                int("data/chunk_index")?,
                int("data/file_index")?,
                int("dataset_from_index")?,
                int("dataset_to_index")?,
            );
            let episode_tasks = list_strings(&batch, "tasks", &path)?;
            let object = strings(&batch, "tactalign/object", &path)?;
            let category = strings(&batch, "tactalign/category", &path)?;
            let session = strings(&batch, "tactalign/session_id", &path)?;
            let reset = int("tactalign/reset_id")?;
            let goal = int("tactalign/goal_id")?;
            let baselines = list_f32(&batch, "tactalign/session_baseline", &path)?;
            for r in 0..batch.num_rows() {
                let e = index[r];
                let at = Location::episode(e.max(0) as usize);
                let invalid = |field: &str, reason: String| DataError::Invalid {
                    field: field.into(),
                    reason,
                    at,
                    path: path.clone(),
                };
                if e != rows.len() as i64 {
                    return Err(DataError::IndexGap {
                        field: keys::EPISODE_INDEX.into(),
                        expected: rows.len() as i64,
                        found: e,
                        at: Location::default(),
                        path: path.clone(),
                    });
                }
                if length[r] <= 0 || to[r] - from[r] != length[r] || from[r] < 0 {
                    return Err(invalid(
                        "length",
                        format!(
                            "{} does not match dataset_from_index {} .. dataset_to_index {}",
                            length[r], from[r], to[r]
                        ),
                    ));
                }
                let task = match episode_tasks[r].as_slice() {
                    [task] => task.clone(),
                    other => {
                        return Err(invalid("tasks", format!("{other:?}: expected exactly one task per episode")));
                    }
                };
                if !tasks.contains(&task) {
                    return Err(invalid("tasks", format!("{task:?} is not in {TASKS_PATH}")));
                }
                let category = match category[r].as_str() {
                    "seen_by_both" => ObjectCategory::SeenByBoth,
                    "human_only" => ObjectCategory::HumanOnly,
                    "unseen_by_both" => ObjectCategory::UnseenByBoth,
                    other => {
                        return Err(invalid(
                            "tactalign/category",
                            format!("{other:?}, expected seen_by_both, human_only or unseen_by_both"),
                        ));
                    }
                };
                let id =
                    |v: i64, field: &str| u32::try_from(v).map_err(|_| invalid(field, format!("{v} is not a u32")));
                rows.push(EpisodeRow {
                    index: e as usize,
                    length: length[r] as usize,
                    chunk: usize::try_from(chunk[r]).map_err(|_| invalid("data/chunk_index", chunk[r].to_string()))?,
                    file: usize::try_from(file[r]).map_err(|_| invalid("data/file_index", file[r].to_string()))?,
                    from: from[r] as usize,
                    meta: EpisodeMeta {
                        task,
                        object: object[r].clone(),
                        category,
                        session_id: session[r].clone(),
                        reset_id: id(reset[r], "tactalign/reset_id")?,
                        goal_id: id(goal[r], "tactalign/goal_id")?,
                        session_baseline: baselines[r].clone(),
                    },
                    source: path.clone(),
                });
            }
        }
    }
    Ok(rows)
}

fn list_strings(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<Vec<String>>> {
    let col = column(batch, name, path)?;
    let wrong = || DataError::WrongShape {
        field: name.into(),
        expected: "list of strings".into(),
        found: format!("type {}", col.data_type()),
        at: Location::default(),
        path: path.into(),
    };
    let lists = col.as_list_opt::<i32>().ok_or_else(wrong)?;
    let mut out = Vec::with_capacity(lists.len());
    for i in 0..lists.len() {
        let values = lists.value(i);
        let s: Option<Vec<String>> = match values.data_type() {
            DataType::Utf8 => values.as_string::<i32>().iter().map(|s| s.map(str::to_string)).collect(),
            DataType::LargeUtf8 => values.as_string::<i64>().iter().map(|s| s.map(str::to_string)).collect(),
            _ => None,
        };
        out.push(s.ok_or_else(wrong)?);
    }
    Ok(out)
}

fn list_f32(batch: &RecordBatch, name: &str, path: &Path) -> Result<Vec<Option<Vec<f32>>>> {
    let col = column(batch, name, path)?;
    let Some(lists) = col.as_list_opt::<i32>() else {
        return Err(DataError::WrongShape {
            field: name.into(),
            expected: "list of float32".into(),
            found: format!("type {}", col.data_type()),
            at: Location::default(),
            path: path.into(),
        });
    };
    let mut out = Vec::with_capacity(lists.len());
    for i in 0..lists.len() {
        if lists.is_null(i) {
            out.push(None);
            continue;
        }
        let values = lists.value(i);
        let v: Vec<f32> = match values.data_type() {
            DataType::Float32 => values.as_primitive::<Float32Type>().iter().map(|v| v.unwrap_or(f32::NAN)).collect(),
            DataType::Float64 => {
                values.as_primitive::<Float64Type>().iter().map(|v| v.map_or(f32::NAN, |v| v as f32)).collect()
            }
            other => {
                return Err(DataError::WrongShape {
                    field: name.into(),
                    expected: "list of float32".into(),
                    found: format!("list of {other}"),
                    at: Location::episode(i),
                    path: path.into(),
                });
            }
        };
        out.push(Some(v));
    }
    Ok(out)
}

/// The columns of one data file, concatenated over its record batches.
struct DataFile {
    path: PathBuf,
    first_index: i64,
    floats: Vec<Vec<f32>>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
}

impl DataFile {
    fn read(path: &Path, widths: &[(&str, usize)], max_rows: usize) -> Result<Self> {
        if !path.exists() {
            return Err(DataError::MissingField {
                field: "data file".into(),
                at: Location::default(),
                path: path.into(),
            });
        }
        let batches = read_batches(path, max_rows, "total_frames")?;
        let mut out = DataFile {
            path: path.into(),
            first_index: 0,
            floats: vec![Vec::new(); widths.len()],
            timestamp: Vec::new(),
            frame_index: Vec::new(),
            episode_index: Vec::new(),
            index: Vec::new(),
        };
        for batch in &batches {
            out.frame_index.extend(int64s(batch, keys::FRAME_INDEX, path)?);
            out.episode_index.extend(int64s(batch, keys::EPISODE_INDEX, path)?);
            out.index.extend(int64s(batch, keys::INDEX, path)?);
            int64s(batch, keys::TASK_INDEX, path)?;
            let ts = column(batch, keys::TIMESTAMP, path)?;
            match ts.data_type() {
                DataType::Float32 => out.timestamp.extend(ts.as_primitive::<Float32Type>().values().iter()),
                DataType::Float64 => {
                    out.timestamp.extend(ts.as_primitive::<Float64Type>().values().iter().map(|&v| v as f32))
                }
                other => {
                    return Err(DataError::WrongShape {
                        field: keys::TIMESTAMP.into(),
                        expected: "float32".into(),
                        found: format!("type {other}"),
                        at: Location::default(),
                        path: path.into(),
                    });
                }
            }
            for (i, (key, width)) in widths.iter().enumerate() {
                let first_row = out.floats[i].len() / width;
                append_floats(batch, key, *width, path, &mut out.floats[i]).map_err(|e| out.locate(e, first_row))?;
            }
        }
        out.first_index = out.index.first().copied().unwrap_or(0);
        Ok(out)
    }

    /// Fills in the episode and frame of a row-level error.
    fn locate(&self, err: DataError, first_row: usize) -> DataError {
        match err {
            DataError::WrongShape { field, expected, found, at, path } if at.frame.is_some() => {
                let row = first_row + at.frame.unwrap_or(0);
                DataError::WrongShape { field, expected, found, at: self.location(row), path }
            }
            other => other,
        }
    }

    fn location(&self, row: usize) -> Location {
        match (self.episode_index.get(row), self.frame_index.get(row)) {
            (Some(&e), Some(&t)) => Location::frame(e.max(0) as usize, t.max(0) as usize),
            _ => Location::default(),
        }
    }

    /// Cuts out and checks the rows of one episode.
    fn episode(&self, row: &EpisodeRow, expected_global: usize, spec: &DatasetSpec) -> Result<EpisodeColumns> {
        let path = &self.path;
        if row.from != expected_global {
            return Err(DataError::IndexGap {
                field: "dataset_from_index".into(),
                expected: expected_global as i64,
                found: row.from as i64,
                at: Location::episode(row.index),
                path: path.clone(),
            });
        }
        let start = (row.from as i64 - self.first_index).max(0) as usize;
        let end = start + row.length;
        if self.index.len() < end || self.index.get(start).copied() != Some(row.from as i64) {
            return Err(DataError::WrongShape {
                field: keys::INDEX.into(),
                expected: format!("rows {} .. {} of episode {}", row.from, row.from + row.length, row.index),
                found: format!("{} rows starting at index {:?}", self.index.len(), self.index.first()),
                at: Location::episode(row.index),
                path: path.clone(),
            });
        }
        for r in start..end {
            let t = r - start;
            let at = Location::frame(row.index, t);
            let gap = |field: &str, expected: i64, found: i64| DataError::IndexGap {
                field: field.into(),
                expected,
                found,
                at,
                path: path.clone(),
            };
            if self.episode_index[r] != row.index as i64 {
                return Err(gap(keys::EPISODE_INDEX, row.index as i64, self.episode_index[r]));
            }
            if self.frame_index[r] != t as i64 {
                return Err(gap(keys::FRAME_INDEX, t as i64, self.frame_index[r]));
            }
            if self.index[r] != (row.from + t) as i64 {
                return Err(gap(keys::INDEX, (row.from + t) as i64, self.index[r]));
            }
            let expected = f64::from(timestamp(t, spec.fps));
            let found = f64::from(self.timestamp[r]);
            if (found - expected).abs().is_nan() || (found - expected).abs() > TIMESTAMP_TOLERANCE_S {
                return Err(DataError::OffGrid { found, expected, fps: spec.fps, at, path: path.clone() });
            }
        }
        let cut = |i: usize, width: usize| -> Result<FrameArray> {
            let values = self.floats[i][start * width..end * width].to_vec();
            FrameArray::new(width, values)
        };
        let w = [
            spec.sensor.tactile_dim(),
            spec.fingertip_dim(),
            POSE_DIM,
            POSE_DIM,
            spec.fingertip_dim(),
            spec.action_dim(),
        ];
        let columns = EpisodeColumns {
            tactile: cut(0, w[0])?,
            fingertip_pos: cut(1, w[1])?,
            wrist_pose: cut(2, w[2])?,
            object_pose: cut(3, w[3])?,
            force: cut(4, w[4])?,
            action: cut(5, w[5])?,
        };
        for (field, array) in [
            (keys::TACTILE, &columns.tactile),
            (keys::FINGERTIP_POS, &columns.fingertip_pos),
            (keys::WRIST_POSE, &columns.wrist_pose),
            (keys::ACTION, &columns.action),
        ] {
            if let Some((t, value)) =
                array.rows().enumerate().find_map(|(t, r)| r.iter().find(|v| !v.is_finite()).map(|v| (t, *v)))
            {
                return Err(DataError::NonFinite {
                    field: field.into(),
                    value,
                    at: Location::frame(row.index, t),
                    path: path.clone(),
                });
            }
        }
        Ok(columns)
    }
}

/// Appends a `[width]` float feature's values; fixed-size or variable lists of
/// float32 are accepted, nulls read as NaN.
fn append_floats(batch: &RecordBatch, key: &str, width: usize, path: &Path, out: &mut Vec<f32>) -> Result<()> {
    let col = column(batch, key, path)?;
    let wrong = |found: String, row: Option<usize>| DataError::WrongShape {
        field: key.into(),
        expected: format!("list of {width} float32"),
        found,
        at: Location { episode: None, frame: row },
        path: path.into(),
    };
    if let Some(list) = col.as_any().downcast_ref::<FixedSizeListArray>() {
        if list.value_length() as usize != width {
            return Err(wrong(format!("fixed-size list of {}", list.value_length()), None));
        }
        let values = list.values().slice(list.offset() * width, list.len() * width);
        return push_f32(values.as_ref(), out).map_err(|t| wrong(t, None));
    }
    match col.data_type() {
        DataType::List(_) => append_list(col.as_list::<i32>(), width, out).map_err(|(f, r)| wrong(f, r)),
        DataType::LargeList(_) => append_list(col.as_list::<i64>(), width, out).map_err(|(f, r)| wrong(f, r)),
        other => Err(wrong(format!("type {other}"), None)),
    }
}

fn append_list<O: OffsetSizeTrait>(
    list: &GenericListArray<O>,
    width: usize,
    out: &mut Vec<f32>,
) -> std::result::Result<(), (String, Option<usize>)> {
    for r in 0..list.len() {
        if list.is_null(r) {
            out.extend(std::iter::repeat_n(f32::NAN, width));
            continue;
        }
        let value = list.value(r);
        if value.len() != width {
            return Err((format!("a list of {} values", value.len()), Some(r)));
        }
        push_f32(value.as_ref(), out).map_err(|t| (t, Some(r)))?;
    }
    Ok(())
}

fn push_f32(values: &dyn Array, out: &mut Vec<f32>) -> std::result::Result<(), String> {
    match values.as_any().downcast_ref::<Float32Array>() {
        Some(v) if v.null_count() == 0 => {
            out.extend_from_slice(v.values());
            Ok(())
        }
        Some(v) => {
            out.extend(v.iter().map(|x| x.unwrap_or(f32::NAN)));
            Ok(())
        }
        None => Err(format!("list of {}", values.data_type())),
    }
}
