//! `tactalign import` through the real CLI, with the shipped example mappings: the
//! tiny benchmark is written out as a lab's LeRobot recorder would write it (other
//! feature names, millimetres, quaternions, one skin feature per fingertip, the
//! fingertips inside `observation.state`, `{"motors": [...]}` names, a video
//! feature, the per-episode facts in a CSV), imported back, checked against the
//! original, summarised with `info`, and run through the pipeline.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

use arrow::array::{ArrayRef, FixedSizeListArray, Float32Array, Int64Array, ListBuilder, StringArray, StringBuilder};
use arrow::datatypes::{DataType, Field};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use serde_json::json;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::recording::{Dataset, Embodiment, Episode};

fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tactalign")).args(args).current_dir(cwd).output().unwrap()
}

fn ok(args: &[&str], cwd: &Path) -> String {
    let out = tactalign(args, cwd);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "tactalign {args:?}: {text}");
    text
}

fn refused(args: &[&str], cwd: &Path, expect: &[&str]) {
    let out = tactalign(args, cwd);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "tactalign {args:?} should fail");
    assert!(!text.contains("panicked"), "{text}");
    for e in expect {
        assert!(text.contains(e), "tactalign {args:?}: expected {e:?} in: {text}");
    }
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/import")
}

const FINGERS: [&str; 4] = ["thumb", "index", "middle", "ring"];

/// A rotation vector as a quaternion `(w, x, y, z)`.
fn quat(r: &[f32]) -> [f32; 4] {
    let angle = r.iter().map(|v| v * v).sum::<f32>().sqrt();
    if angle < 1e-12 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let s = (angle / 2.0).sin() / angle;
    [(angle / 2.0).cos(), r[0] * s, r[1] * s, r[2] * s]
}

/// One source feature: key, names, and the function giving its row at a frame.
type Layout = Vec<(String, Vec<String>, Box<dyn Fn(&Episode, usize) -> Vec<f32>>)>;

fn row(e: &Episode, t: usize, f: fn(&Episode) -> &[f32], width: usize) -> Vec<f32> {
    f(e)[t * width..(t + 1) * width].to_vec()
}

/// The features of examples/import/osmo_glove.toml.
fn glove_layout(action: &[String]) -> Layout {
    let per_finger = |what: &str, axes: &str| -> Vec<String> {
        FINGERS.iter().flat_map(|f| axes.chars().map(move |a| format!("{f}.{what}{a}"))).collect()
    };
    let mut layout: Layout = Vec::new();
    layout.push((
        "observation.glove.mag".into(),
        per_finger("b", "zxy"),
        Box::new(|e, t| {
            let v = row(e, t, |e| e.columns().tactile.as_slice(), 12);
            v.chunks(3).flat_map(|xyz| [xyz[2], xyz[0], xyz[1]]).collect()
        }),
    ));
    layout.push((
        "observation.hand.fingertips".into(),
        per_finger("", "xyz"),
        Box::new(|e, t| row(e, t, |e| e.columns().fingertip_pos.as_slice(), 12).iter().map(|v| v * 1000.0).collect()),
    ));
    layout.push((
        "observation.hand.wrist".into(),
        ["x", "y", "z", "qx", "qy", "qz", "qw"].map(String::from).to_vec(),
        Box::new(|e, t| {
            let p = row(e, t, |e| e.columns().wrist_pose.as_slice(), 6);
            let q = quat(&p[3..]);
            vec![p[0] * 1000.0, p[1] * 1000.0, p[2] * 1000.0, q[1], q[2], q[3], q[0]]
        }),
    ));
    layout.push((
        "observation.object.pose".into(),
        ["x", "y", "z", "qw", "qx", "qy", "qz"].map(String::from).to_vec(),
        Box::new(|e, t| {
            let p = row(e, t, |e| e.columns().object_pose.as_slice(), 6);
            [&p[..3], &quat(&p[3..])[..]].concat()
        }),
    ));
    layout.push((
        "observation.glove.force".into(),
        per_finger("f", "xyz"),
        Box::new(|e, t| row(e, t, |e| e.columns().force.as_slice(), 12)),
    ));
    let a = action.len();
    layout.push((
        "action".into(),
        action.to_vec(),
        Box::new(move |e, t| row(e, t, |e| e.columns().action.as_slice(), a)),
    ));
    layout
}

/// The features of examples/import/allegro_xela.toml.
fn robot_layout(action: &[String]) -> Layout {
    let mut layout: Layout = Vec::new();
    for (k, f) in FINGERS.iter().enumerate() {
        layout.push((
            format!("observation.xela.{f}"),
            (0..30).flat_map(|i| ["x", "y", "z"].map(move |a| format!("t{i}.{a}"))).collect(),
            Box::new(move |e, t| row(e, t, |e| e.columns().tactile.as_slice(), 360)[k * 90..(k + 1) * 90].to_vec()),
        ));
    }
    let joints = (0..16).map(|j| format!("joint_{j}"));
    let tips = FINGERS.iter().flat_map(|f| ["x", "y", "z"].map(move |a| format!("{f}_tip.{a}")));
    layout.push((
        "observation.state".into(),
        joints.chain(tips).collect(),
        Box::new(|e, t| {
            let mut state: Vec<f32> = (0..16).map(|j| 0.1 * j as f32).collect();
            state.extend(row(e, t, |e| e.columns().fingertip_pos.as_slice(), 12));
            state
        }),
    ));
    layout.push((
        "observation.ee_pose".into(),
        ["x", "y", "z", "qx", "qy", "qz", "qw"].map(String::from).to_vec(),
        Box::new(|e, t| {
            let p = row(e, t, |e| e.columns().wrist_pose.as_slice(), 6);
            let q = quat(&p[3..]);
            vec![p[0], p[1], p[2], q[1], q[2], q[3], q[0]]
        }),
    ));
    layout.push((
        "observation.object.pose".into(),
        ["x", "y", "z", "rx", "ry", "rz"].map(String::from).to_vec(),
        Box::new(|e, t| row(e, t, |e| e.columns().object_pose.as_slice(), 6)),
    ));
    layout.push((
        "observation.fingertip_force".into(),
        FINGERS.iter().flat_map(|f| ["x", "y", "z"].map(move |a| format!("{f}.f{a}"))).collect(),
        Box::new(|e, t| row(e, t, |e| e.columns().force.as_slice(), 12)),
    ));
    let a = action.len();
    layout.push((
        "action".into(),
        action.to_vec(),
        Box::new(move |e, t| row(e, t, |e| e.columns().action.as_slice(), a)),
    ));
    layout
}

fn fixed(values: Vec<f32>, width: usize) -> ArrayRef {
    let field = Arc::new(Field::new_list_field(DataType::Float32, true));
    Arc::new(FixedSizeListArray::new(field, width as i32, Arc::new(Float32Array::from(values)), None))
}

fn int64(values: impl IntoIterator<Item = usize>) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(values.into_iter().map(|v| v as i64)))
}

fn write_parquet(path: &Path, columns: Vec<(&str, ArrayRef)>) {
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    let batch = RecordBatch::try_from_iter(columns).unwrap();
    let mut writer = ArrowWriter::try_new(fs::File::create(path).unwrap(), batch.schema(), None).unwrap();
    writer.write(&batch).unwrap();
    writer.close().unwrap();
}

/// Writes `ds` as LeRobot v3.0 in the example mapping's layout, with no tactalign
/// block, and its per-episode facts as `DIR.csv`.
fn write_as_a_lab_would(ds: &Dataset, dir: &Path) {
    let spec = ds.spec();
    let layout = match spec.embodiment {
        Embodiment::Human => glove_layout(&spec.action_names),
        Embodiment::Robot => robot_layout(&spec.action_names),
    };
    let tasks = ds.tasks();
    let mut features = serde_json::Map::new();
    let mut columns: Vec<(String, ArrayRef)> = Vec::new();
    for (key, names, value) in &layout {
        let mut values = Vec::new();
        for e in ds.episodes() {
            (0..e.len()).for_each(|t| values.extend(value(e, t)));
        }
        // LeRobot's older datasets name the state's components in a keyed list.
        let names = if key == "observation.state" { json!({ "motors": names }) } else { json!(names) };
        features.insert(
            key.clone(),
            json!({ "dtype": "float32", "shape": [values.len() / ds.num_frames()], "names": names }),
        );
        let width = values.len() / ds.num_frames();
        columns.push((key.clone(), fixed(values, width)));
    }
    features.insert(
        "observation.images.wrist".into(),
        json!({ "dtype": "video", "shape": [48, 64, 3], "names": ["height", "width", "channels"],
                "info": { "video.fps": spec.fps, "video.codec": "av1", "video.pix_fmt": "yuv420p" } }),
    );
    for key in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(key.into(), json!({ "dtype": "int64", "shape": [1], "names": null }));
    }
    features.insert("timestamp".into(), json!({ "dtype": "float32", "shape": [1], "names": null }));
    let lengths: Vec<usize> = ds.episodes().iter().map(Episode::len).collect();
    let frames = || ds.episodes().iter().enumerate().flat_map(|(e, ep)| (0..ep.len()).map(move |t| (e, t)));
    let timestamps: Vec<f32> = frames().map(|(_, t)| (t as f64 / f64::from(spec.fps)) as f32).collect();
    let task_of = |e: usize| tasks.iter().position(|t| *t == ds.episodes()[e].meta().task).unwrap();
    let mut data: Vec<(&str, ArrayRef)> = columns.iter().map(|(k, a)| (k.as_str(), a.clone())).collect();
    data.push(("timestamp", Arc::new(Float32Array::from(timestamps))));
    data.push(("frame_index", int64(frames().map(|(_, t)| t))));
    data.push(("episode_index", int64(frames().map(|(e, _)| e))));
    data.push(("index", int64(0..ds.num_frames())));
    data.push(("task_index", int64(frames().map(|(e, _)| task_of(e)))));
    write_parquet(&dir.join("data/chunk-000/file-000.parquet"), data);

    let starts: Vec<usize> = lengths.iter().scan(0, |s, l| Some(std::mem::replace(s, *s + l))).collect();
    let n = lengths.len();
    let mut task_lists = ListBuilder::new(StringBuilder::new());
    for e in 0..n {
        task_lists.values().append_value(tasks[task_of(e)]);
        task_lists.append(true);
    }
    write_parquet(
        &dir.join("meta/episodes/chunk-000/file-000.parquet"),
        vec![
            ("episode_index", int64(0..n)),
            ("tasks", Arc::new(task_lists.finish())),
            ("length", int64(lengths.iter().copied())),
            ("data/chunk_index", int64(vec![0; n])),
            ("data/file_index", int64(vec![0; n])),
            ("dataset_from_index", int64(starts.iter().copied())),
            ("dataset_to_index", int64(starts.iter().zip(&lengths).map(|(s, l)| s + l))),
            ("meta/episodes/chunk_index", int64(vec![0; n])),
            ("meta/episodes/file_index", int64(vec![0; n])),
        ],
    );
    write_parquet(
        &dir.join("meta/tasks.parquet"),
        vec![
            ("task_index", int64(0..tasks.len())),
            ("__index_level_0__", Arc::new(StringArray::from(tasks.clone())) as ArrayRef),
        ],
    );
    let info = json!({
        "codebase_version": "v3.0", "robot_type": "allegro_hand", "total_episodes": n,
        "total_frames": ds.num_frames(), "total_tasks": tasks.len(), "chunks_size": 1000,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": spec.fps,
        "splits": { "train": format!("0:{n}") },
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    });
    fs::write(dir.join("meta/info.json"), serde_json::to_string_pretty(&info).unwrap()).unwrap();
    let mut csv = String::from("episode_index,object,category,session\n");
    for (e, ep) in ds.episodes().iter().enumerate() {
        let m = ep.meta();
        csv += &format!("{e},{},{},{}\n", m.object, m.category, m.session_id);
    }
    fs::write(dir.with_extension("csv"), csv).unwrap();
}

fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x.is_nan() && y.is_nan()) || (x - y).abs() <= tol)
}

/// The same rotation, as rotation vectors can differ by a full turn only at pi.
fn same_poses(a: &[f32], b: &[f32]) -> bool {
    a.chunks(6).zip(b.chunks(6)).all(|(p, q)| close(&p[..3], &q[..3], 1e-6) && close(&p[3..], &q[3..], 2e-5))
}

#[test]
fn the_tiny_benchmark_recorded_by_a_lab_imports_and_runs_through_the_pipeline() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    ok(&["synth", "--preset", "tiny", "--out", "bench"], cwd);
    fs::create_dir_all(cwd.join("raw")).unwrap();
    fs::create_dir_all(cwd.join("lab")).unwrap();
    let names: Vec<String> = fs::read_dir(cwd.join("bench"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| cwd.join("bench").join(n).join("meta/info.json").is_file())
        .collect();
    assert!(names.len() >= 6, "{names:?}");
    for name in &names {
        let original = read_dataset(&cwd.join("bench").join(name)).unwrap();
        let raw = cwd.join("raw").join(name);
        write_as_a_lab_would(&original, &raw);
        let mapping = match original.spec().embodiment {
            Embodiment::Human => examples().join("osmo_glove.toml"),
            Embodiment::Robot => examples().join("allegro_xela.toml"),
        };
        let (raw, mapping, csv) = (raw.to_str().unwrap(), mapping.to_str().unwrap(), format!("raw/{name}.csv"));
        let out = format!("lab/{name}");
        let printed = ok(&["import", raw, "--mapping", mapping, "--episodes", &csv, "--out", &out], cwd);
        assert!(printed.contains("left out: observation.images.wrist (video)"), "{printed}");
        if original.spec().embodiment == Embodiment::Robot {
            assert!(
                printed.contains("observation.state (selected 12)") && printed.contains("session baselines"),
                "{printed}"
            );
        }

        let imported = read_dataset(&cwd.join(&out)).unwrap();
        assert_eq!(imported.spec().fps, original.spec().fps);
        assert_eq!(imported.spec().action_names, original.spec().action_names);
        assert_eq!(imported.episodes().len(), original.episodes().len());
        for (a, b) in imported.episodes().iter().zip(original.episodes()) {
            let (ma, mb) = (a.meta(), b.meta());
            assert_eq!(
                (&ma.task, &ma.object, ma.category, &ma.session_id),
                (&mb.task, &mb.object, mb.category, &mb.session_id)
            );
            let (ca, cb) = (a.columns(), b.columns());
            assert_eq!(ca.tactile, cb.tactile, "{name}: tactile values in their nesting");
            assert!(close(ca.fingertip_pos.as_slice(), cb.fingertip_pos.as_slice(), 1e-6), "{name}");
            assert!(same_poses(ca.wrist_pose.as_slice(), cb.wrist_pose.as_slice()), "{name}: wrist");
            assert!(same_poses(ca.object_pose.as_slice(), cb.object_pose.as_slice()), "{name}: object");
            assert!(close(ca.force.as_slice(), cb.force.as_slice(), 0.0), "{name}: force");
            assert_eq!(ca.action, cb.action);
        }
        // A robot session's baseline is the per-channel median of the first 10
        // frames of its first episode.
        if let Some(first) = imported.episodes().first().filter(|_| imported.spec().embodiment == Embodiment::Robot) {
            let base = first.meta().session_baseline.as_ref().unwrap();
            let tactile = &first.columns().tactile;
            for c in [0, 17, 359] {
                let mut column: Vec<f32> = (0..10).map(|t| tactile.row(t).unwrap()[c]).collect();
                column.sort_by(f32::total_cmp);
                assert_eq!(base[c], 0.5 * (column[4] + column[5]), "{name}: channel {c}");
            }
        }
    }
    // A lab's own task: the robot's pivoting demonstrations renamed `pour`, with their
    // actions named as joint targets, an action space the benchmark does not know.
    let robot = read_dataset(&cwd.join("bench/cotrain_pivoting_robot")).unwrap();
    let mut spec = robot.spec().clone();
    spec.action_names = (0..spec.action_names.len()).map(|j| format!("arm.joint{j}")).collect();
    let mut pour = Dataset::new(spec).unwrap();
    for e in robot.episodes() {
        let meta = tactalign_data::recording::EpisodeMeta { task: "pour".into(), ..e.meta().clone() };
        pour.push(meta, e.columns().clone()).unwrap();
    }
    write_as_a_lab_would(&pour, &cwd.join("raw/cotrain_pour_robot"));
    let mapping = examples().join("allegro_xela.toml");
    let import = ["import", "raw/cotrain_pour_robot", "--mapping", mapping.to_str().unwrap()];
    ok(&[&import[..], &["--episodes", "raw/cotrain_pour_robot.csv", "--out", "lab/cotrain_pour_robot"]].concat(), cwd);
    ok(&["init", "lab"], cwd);
    // Its control rate and actions per chunk come from the manifest.
    let manifest_path = cwd.join("lab/manifest.json");
    let mut manifest: serde_json::Value = serde_json::from_str(&fs::read_to_string(&manifest_path).unwrap()).unwrap();
    let entry = manifest["datasets"].as_array_mut().unwrap().iter_mut().find(|d| d["task"] == "pour").unwrap();
    entry["control_hz"] = 20.into();
    entry["actions_per_chunk"] = 5.into();
    fs::write(&manifest_path, manifest.to_string()).unwrap();
    let info = ok(&["info", "lab/alignment_robot"], cwd);
    assert!(info.contains("episodes"), "{info}");
    ok(&["pipeline", "--data", "lab", "--preset", "tiny", "--out", "run", "--jobs", "1"], cwd);
    let report: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(cwd.join("run/report/alignment.json")).unwrap()).unwrap();
    assert!(report["force_l1"]["h2r_aligned"]["mean"].is_array(), "{report}");
    for file in ["encoder_human.json", "encoder_robot.json", "latents_2d.png"] {
        assert!(cwd.join("run/report").join(file).is_file(), "{file}");
    }

    // The lab's task trains, replays at its own rate and is measured open loop.
    let train = ["train-policy", "--data", "lab", "--task", "pour", "--variant", "robot_only", "--proprio-only"];
    ok(&[&train[..], &["--preset", "tiny", "--out", "pour"]].concat(), cwd);
    let config = fs::read_to_string(cwd.join("pour/checkpoints/last/pretrained_model/config.json")).unwrap();
    let config: serde_json::Value = serde_json::from_str(&config).unwrap();
    let task = json!({ "name": "pour", "control_hz": 20, "actions_per_chunk": 5, "action": "other" });
    assert_eq!(config["task"], task);
    refused(
        &[&train[..], &["--relative-actions", "--preset", "tiny", "--out", "pour_rel"]].concat(),
        cwd,
        &["policy.relative_actions", "no relative form"],
    );
    let replay = ["replay", "--policy", "pour", "--dataset", "lab/cotrain_pour_robot", "--out", "pour.json"];
    ok(&replay, cwd);
    let replayed: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(cwd.join("pour.json")).unwrap()).unwrap();
    assert_eq!((&replayed["control_hz"], &replayed["frames_per_step"]), (&json!(20), &json!(5)));
    refused(
        &["eval-policy", "--policy", "pour", "--report", "rollouts"],
        cwd,
        &["task = pour", "closed-loop rollouts exist for the benchmark's tasks only", "--open-loop --data"],
    );
    let said = ok(&["eval-policy", "--policy", "pour", "--data", "lab", "--report", "open"], cwd);
    assert!(said.contains("open-loop action error on lab instead"), "{said}");
    let open: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(cwd.join("open/open_loop.json")).unwrap()).unwrap();
    let errors = &open["pour"]["policy"];
    assert_eq!((open["pour"]["task"].as_str(), open["pour"]["executed"].as_u64()), (Some("pour"), Some(5)));
    assert!(errors["position_mm"].as_array().unwrap().is_empty(), "{errors}");
    assert!(errors["distance"].as_array().unwrap().iter().all(|d| d.as_f64().is_some_and(f64::is_finite)), "{errors}");
}

#[test]
fn a_bad_mapping_or_source_is_refused_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    ok(&["sample", "--embodiment", "human", "--episodes", "2", "--frames", "30", "--out", "ours"], cwd);
    let ours = read_dataset(&cwd.join("ours")).unwrap();
    write_as_a_lab_would(&ours, &cwd.join("raw"));
    let glove = fs::read_to_string(examples().join("osmo_glove.toml")).unwrap();
    let import = |mapping: &str| {
        fs::write(cwd.join("m.toml"), mapping).unwrap();
        ["import", "raw", "--mapping", "m.toml", "--episodes", "raw.csv", "--out", "lab"]
    };
    ok(&import(&glove), cwd);
    let cases = [
        (
            glove.replace("\"observation.glove.mag\"", "\"observation.glove.magnet\""),
            vec!["tactile.feature", "observation.glove.magnet", "m.toml"],
        ),
        (
            glove.replace("\"observation.hand.fingertips\"", "\"observation.images.wrist\""),
            vec!["fingertip_pos.feature", "video", "m.toml"],
        ),
        (glove.replace("rotation = \"quat_xyzw\"", ""), vec!["wrist_pose.feature", "7 values per frame, expected 6"]),
        (glove.replace("object = { csv = \"object\" }", "object = { csv = \"thing\" }"), vec!["thing", "raw.csv"]),
        (
            glove.replace("category = { csv = \"category\" }", "category = \"sometimes\""),
            vec!["episodes.category", "sometimes"],
        ),
        (glove.replace("[tactile]", "[tactile]\nbaseline = \"zeros\""), vec!["tactile.baseline", "m.toml"]),
        (glove.replace("embodiment = \"human\"", "embodiment = \"human\"\nspeed = 2"), vec!["speed", "m.toml"]),
    ];
    for (mapping, expect) in cases {
        refused(&import(&mapping), cwd, &expect);
    }
    // A NaN in the source's tactile feature names the data file, the episode, the
    // frame and the source feature.
    let data = cwd.join("raw/data/chunk-000/file-000.parquet");
    let batch = {
        let file = fs::File::open(&data).unwrap();
        let reader =
            parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap();
        reader.into_iter().next().unwrap().unwrap()
    };
    let mut columns: Vec<(String, ArrayRef)> =
        batch.schema().fields().iter().map(|f| f.name().clone()).zip(batch.columns().iter().cloned()).collect();
    let mut mag: Vec<f32> = columns[0]
        .1
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .unwrap()
        .values()
        .as_any()
        .downcast_ref::<Float32Array>()
        .unwrap()
        .values()
        .to_vec();
    assert_eq!(columns[0].0, "observation.glove.mag");
    mag[12 * 33 + 4] = f32::NAN;
    columns[0].1 = fixed(mag, 12);
    write_parquet(&data, columns.iter().map(|(k, a)| (k.as_str(), a.clone())).collect());
    refused(&import(&glove), cwd, &["episode 1, frame 3", "observation.glove.mag", "file-000.parquet"]);
    refused(&["import", "raw", "--mapping", "m.toml", "--out", "lab2"], cwd, &["episodes.object", "no --episodes CSV"]);
}
