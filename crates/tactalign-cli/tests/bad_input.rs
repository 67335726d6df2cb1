//! Bad model files, bad sizes, bad manifests and unsafe resumes, run as a user would: each is
//! refused with an error that names the file and the tensor or field, exits
//! non-zero, writes nothing and leaves what was there untouched. Every command runs
//! under a 4 GB address-space limit, so that an unbounded allocation fails the test
//! instead of the machine.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

/// `tactalign args` in `cwd` under `ulimit -v` of 4 GB.
fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 4000000 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_tactalign"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// Runs `args`, which must succeed; returns what it printed.
fn ok(args: &[&str], cwd: &Path) -> String {
    let out = tactalign(args, cwd);
    assert!(out.status.success(), "tactalign {args:?}: {}", text(&out));
    text(&out)
}

/// Runs `args`, which must fail cleanly (no panic, no abort) with an error that
/// contains every one of `says`; returns the error.
fn refused(args: &[&str], cwd: &Path, says: &[&str]) -> String {
    let out = tactalign(args, cwd);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    // A non-zero exit, not a signal (an abort or the address-space limit's kill).
    assert!(out.status.code().is_some_and(|c| c != 0), "{args:?} exited {:?}: {err}", out.status);
    assert!(!err.contains("panicked") && !err.contains("memory allocation"), "{args:?}: {err}");
    for s in says {
        assert!(err.contains(s), "{args:?} should say {s:?}: {err}");
    }
    err
}

/// A tiny benchmark and a robot encoder trained on it for 10 steps, shared by the
/// tests (each copies what it damages).
fn fixture() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let cwd = dir.path();
        ok(&["synth", "--preset", "tiny", "--out", "bench"], cwd);
        ok(
            &[
                "train-encoder",
                "--embodiment",
                "robot",
                "--data",
                "bench",
                "--preset",
                "tiny",
                "--steps",
                "10",
                "--out",
                "enc",
            ],
            cwd,
        );
        dir
    })
    .path()
}

/// A copy of the fixture's encoder (its `pretrained_model`) at `cwd/name`.
fn encoder_copy(cwd: &Path, name: &str) -> PathBuf {
    let from = fixture().join("enc/checkpoints/last/pretrained_model");
    let to = cwd.join(name);
    std::fs::create_dir_all(&to).unwrap();
    for entry in std::fs::read_dir(&from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
    to
}

/// Rewrites the safetensors file at `path` through `edit(name, dtype, shape, bytes)`.
fn rewrite_weights(path: &Path, edit: impl Fn(&str, &mut Dtype, &mut Vec<usize>, &mut Vec<u8>)) {
    let bytes = std::fs::read(path).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let mut tensors: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = file
        .iter()
        .map(|(name, t)| {
            let (mut dtype, mut shape, mut data) = (t.dtype(), t.shape().to_vec(), t.data().to_vec());
            edit(name, &mut dtype, &mut shape, &mut data);
            (name.to_string(), dtype, shape, data)
        })
        .collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .map(|(name, dtype, shape, data)| (name.clone(), TensorView::new(*dtype, shape.clone(), data).unwrap()))
        .collect();
    std::fs::write(path, safetensors::serialize(views, None).unwrap()).unwrap();
}

fn encode_with(encoder: &Path, cwd: &Path, says: &[&str]) {
    let bench = fixture().join("bench/force_robot");
    let args = [
        "encode",
        "--encoder",
        encoder.to_str().unwrap(),
        "--dataset",
        bench.to_str().unwrap(),
        "--out",
        "lat.safetensors",
    ];
    refused(&args, cwd, says);
    assert!(!cwd.join("lat.safetensors").exists(), "a refused encode wrote its output");
}

#[test]
fn weights_that_are_not_finite_float32_are_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let first = |name: &str| name.ends_with("query");

    let nan = encoder_copy(cwd, "nan");
    rewrite_weights(&nan.join("model.safetensors"), |name, _, _, data| {
        if first(name) {
            data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
        }
    });
    encode_with(&nan, cwd, &["holds NaN at element 0", "weights must be finite", "model.safetensors"]);

    // float16: the same tensors at half the bytes.
    let half = encoder_copy(cwd, "half");
    rewrite_weights(&half.join("model.safetensors"), |_, dtype, _, data| {
        *dtype = Dtype::F16;
        data.truncate(data.len() / 2);
    });
    encode_with(&half, cwd, &["is F16, expected F32", "model.safetensors"]);

    let extra = encoder_copy(cwd, "extra");
    let path = extra.join("model.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let file = SafeTensors::deserialize(&bytes).unwrap();
    let mut views: Vec<(String, TensorView<'_>)> = file.iter().map(|(n, t)| (n.to_string(), t)).collect();
    let one = 1.0f32.to_le_bytes();
    views.push(("decoder.stray.weight".into(), TensorView::new(Dtype::F32, vec![1], &one).unwrap()));
    std::fs::write(&path, safetensors::serialize(views, None).unwrap()).unwrap();
    encode_with(&extra, cwd, &["\"decoder.stray.weight\" is not a parameter", "model.safetensors"]);

    let shape = encoder_copy(cwd, "shape");
    rewrite_weights(&shape.join("model.safetensors"), |name, _, shape, data| {
        if first(name) {
            shape.insert(0, 1);
            data.extend_from_slice(&data.clone());
            shape[0] = 2;
        }
    });
    encode_with(&shape, cwd, &["model.safetensors"]);
}

#[test]
fn statistics_and_configs_that_cannot_work_are_refused_by_field() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();

    let zero_std = encoder_copy(cwd, "zero_std");
    let path = zero_std.join("normalization.json");
    let mut norm: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    norm["std"][3] = 0.0.into();
    std::fs::write(&path, norm.to_string()).unwrap();
    encode_with(&zero_std, cwd, &["window normalisation: std[3] is 0", "normalization.json"]);

    // Sizes far past any model are refused before anything is allocated.
    for (field, value) in [("d_model", 1_000_000_000u64), ("n_layers", 1_000_000), ("latent_dim", 1 << 40)] {
        let huge = encoder_copy(cwd, &format!("huge_{field}"));
        let path = huge.join("config.json");
        let mut config: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        config["encoder"][field] = value.into();
        std::fs::write(&path, config.to_string()).unwrap();
        encode_with(&huge, cwd, &[&format!("encoder.{field} = {value}"), "must be at most"]);
    }
}

#[test]
fn sizes_past_any_real_run_are_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    refused(&["sample", "--episodes", "0", "--out", "s"], cwd, &["--episodes", "0"]);
    refused(&["sample", "--frames", "100000", "--episodes", "10000", "--out", "s"], cwd, &["10,000,000 frames"]);
    refused(
        &["pairs", "--human", "h", "--robot", "r", "--out", "p", "--n-nearest", "1000000000"],
        cwd,
        &["--n-nearest"],
    );
    let flow = ["eval-alignment", "--flow", "f", "--human-latents", "h", "--robot-latents", "r", "--pairs", "p"];
    refused(&[&flow[..], &["--report", "x", "--samples", "1000000000"]].concat(), cwd, &["--samples"]);
    refused(&[&flow[..], &["--report", "x", "--seeds", "0"]].concat(), cwd, &["--seeds"]);
    let train = ["train-encoder", "--embodiment", "robot", "--data", "bench", "--steps", "1000000000000"];
    refused(&train, cwd, &["--steps"]);
    assert!(!cwd.join("s").exists());
    std::fs::write(cwd.join("afile"), "mine").unwrap();
    refused(&["synth", "--preset", "tiny", "--out", "afile", "--overwrite"], cwd, &["must be a directory", "afile"]);
    assert_eq!(std::fs::read_to_string(cwd.join("afile")).unwrap(), "mine");

    // A frame rate of 10^9 would make 0.1 s windows of 10^8 frames.
    ok(&["sample", "--episodes", "3", "--frames", "20", "--out", "ds"], cwd);
    let info = cwd.join("ds/meta/info.json");
    let original = std::fs::read_to_string(&info).unwrap();
    let mut edited: serde_json::Value = serde_json::from_str(&original).unwrap();
    edited["fps"] = 1_000_000_000.into();
    std::fs::write(&info, edited.to_string()).unwrap();
    refused(&["info", "ds"], cwd, &["fps", "1000000000 is not a frame rate", "info.json"]);

    // A data file of more rows than the dataset declares is refused from its footer.
    let mut edited: serde_json::Value = serde_json::from_str(&original).unwrap();
    edited["total_frames"] = 10.into();
    std::fs::write(&info, edited.to_string()).unwrap();
    refused(&["info", "ds"], cwd, &["60 rows, more than the 10", "total_frames", "file-000.parquet"]);
    // ... and one declaring far more frames than its data files could hold.
    edited["total_frames"] = 400_000_000.into();
    std::fs::write(&info, edited.to_string()).unwrap();
    refused(&["info", "ds"], cwd, &["total_frames", "400000000 frames would decode to", "info.json"]);

    // Metadata that is not a regular file (a FIFO would block forever).
    std::fs::remove_file(&info).unwrap();
    let fifo = Command::new("mkfifo").arg(&info).status().unwrap();
    assert!(fifo.success());
    refused(&["info", "ds"], cwd, &["not a regular file", "info.json"]);
}

#[test]
fn resume_only_follows_a_checkpoint_of_its_own_run() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let bench = fixture().join("bench");
    let train = |out: &str, steps: &str, resume: bool| {
        let mut args = vec!["train-encoder", "--embodiment", "robot", "--preset", "tiny", "--out", out];
        if resume {
            args.push("--resume");
        } else {
            args.extend(["--data", bench.to_str().unwrap(), "--steps", steps]);
        }
        args.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |args: &[String]| tactalign(&args.iter().map(String::as_str).collect::<Vec<_>>(), cwd);
    assert!(run(&train("ours", "10", false)).status.success());
    assert!(run(&train("theirs", "10", false)).status.success());
    let weights = cwd.join("ours/checkpoints/000010/pretrained_model/model.safetensors");
    let before = std::fs::read(&weights).unwrap();

    // `last` pointing into another run.
    let last = cwd.join("ours/checkpoints/last");
    std::fs::remove_file(&last).unwrap();
    std::os::unix::fs::symlink("../../theirs/checkpoints/000010", &last).unwrap();
    let args: Vec<&str> = ["train-encoder", "--embodiment", "robot", "--out", "ours", "--resume"].to_vec();
    refused(&args, cwd, &["it must name a checkpoint of this run", "last"]);

    // A checkpoint directory that is itself a link out of the run.
    std::fs::remove_file(&last).unwrap();
    std::os::unix::fs::symlink("000020", &last).unwrap();
    std::os::unix::fs::symlink(cwd.join("theirs/checkpoints/000010"), cwd.join("ours/checkpoints/000020")).unwrap();
    refused(&args, cwd, &["not a checkpoint directory of this run", "000020"]);
    assert_eq!(std::fs::read(&weights).unwrap(), before, "the run's own checkpoint was touched");
}

/// Copies the directory `from` to `to`, files only (the benchmark has no links).
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &to.join(entry.file_name()));
        } else {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
}

#[test]
fn a_manifest_is_contained_and_checked_before_any_stage_runs() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    copy_dir(&fixture().join("bench"), &cwd.join("m"));
    let path = cwd.join("m/manifest.json");
    let original: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let train =
        ["train-encoder", "--embodiment", "robot", "--data", "m", "--preset", "tiny", "--steps", "1", "--out", "e"];
    ok(&train, cwd);
    std::fs::remove_dir_all(cwd.join("e")).unwrap();
    let robot_play = original["datasets"].as_array().unwrap().iter().position(|d| d["path"] == "play_robot").unwrap();
    let with = |edit: &dyn Fn(&mut serde_json::Value), says: &[&str]| {
        let mut manifest = original.clone();
        edit(&mut manifest);
        std::fs::write(&path, manifest.to_string()).unwrap();
        let mut all = says.to_vec();
        all.push("manifest.json");
        refused(&train, cwd, &all);
        assert!(!cwd.join("e").exists(), "a stage ran on a refused manifest");
    };
    with(&|m| m["format_version"] = 99.into(), &["format_version Some(99) is not supported"]);
    with(&|m| m["datasets"][0]["role"] = "warmup".into(), &["unknown variant `warmup`"]);
    let entry = format!("datasets[{robot_play}]");
    with(
        &|m| m["datasets"][robot_play]["path"] = "../../etc".into(),
        &[&format!("{entry}.path \"../../etc\""), "without `..`"],
    );
    with(&|m| m["datasets"][robot_play]["path"] = "/etc".into(), &["a relative path"]);
    with(
        &|m| m["datasets"][robot_play]["frames"] = 7.into(),
        &[&entry, "lists", "7 frames", "meta/info.json declares"],
    );
    // A link out of the manifest's directory.
    std::os::unix::fs::symlink(fixture().join("bench/play_robot"), cwd.join("m/linked")).unwrap();
    with(
        &|m| m["datasets"][robot_play]["path"] = "linked".into(),
        &["\"linked\" leads out of the manifest's directory", "--allow-outside-datasets"],
    );
    // A co-training task its dataset has no episode of stops the pipeline before its first stage.
    let cotrain = original["datasets"].as_array().unwrap().iter().position(|d| d["role"] == "cotrain").unwrap();
    let mut manifest = original.clone();
    manifest["datasets"][cotrain]["task"] = "pour".into();
    std::fs::write(&path, manifest.to_string()).unwrap();
    let pipeline = ["pipeline", "--data", "m", "--preset", "tiny", "--policies", "--out", "run"];
    refused(&pipeline, cwd, &[&format!("datasets[{cotrain}].task \"pour\""), "has no episode of it, only of"]);
    assert!(!cwd.join("run/encoder_human").exists(), "a stage ran before the task was refused");
    std::fs::write(&path, original.to_string()).unwrap();
    // What a message quotes from the command line or a file cannot drive the terminal.
    let escape = ["train-encoder", "--embodiment", "robot", "--data", "m\u{1b}[2J", "--out", "e"];
    let said = refused(&escape, cwd, &["m\\u{1b}[2J"]);
    assert!(!said.contains('\u{1b}'), "{said:?}");
    // Asked for, the link and an absolute path out of the directory are followed.
    let allowed: Vec<&str> = train.iter().copied().chain(["--allow-outside-datasets"]).collect();
    ok(&allowed, cwd);
    std::fs::remove_dir_all(cwd.join("e")).unwrap();
    let mut manifest = original.clone();
    manifest["datasets"][robot_play]["path"] = fixture().join("bench/play_robot").to_str().unwrap().into();
    std::fs::write(&path, manifest.to_string()).unwrap();
    ok(&allowed, cwd);
}

#[test]
fn a_pipeline_resumes_only_the_benchmark_it_asks_for() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    copy_dir(&fixture().join("bench"), &cwd.join("g"));
    // The run directory holds the tiny benchmark of seed 0 on the standard hardware.
    let resumed = |extra: &[&str], says: &[&str]| {
        let mut args = vec!["pipeline", "--preset", "tiny", "--out", "g"];
        args.extend_from_slice(extra);
        refused(&args, cwd, says);
        assert!(!cwd.join("g/encoder_human").exists(), "a stage ran on another benchmark");
    };
    resumed(&["--seed", "5"], &["g/manifest.json", "seed 0", "not the \"tiny\", 5 and standard asked for"]);
    resumed(&["--hardware", "skin_4x4"], &["hardware standard", "skin_4x4 asked for"]);
    resumed(&["--hardware", "thick"], &["unknown hardware \"thick\""]);
    // Policies roll out on the standard hardware only.
    let path = cwd.join("g/manifest.json");
    let mut manifest: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    manifest["config"]["hardware"] = "skin_4x4".into();
    std::fs::write(&path, manifest.to_string()).unwrap();
    resumed(&["--hardware", "skin_4x4", "--policies"], &["config.hardware is skin_4x4", "without --policies"]);
    // A lab's own data has no generated hardware to choose.
    refused(&["pipeline", "--data", "g", "--hardware", "firm_tips", "--out", "r"], cwd, &["--hardware", "--data"]);
}

#[test]
fn alignment_recordings_without_object_poses_are_refused_before_any_stage() {
    use tactalign_data::lerobot::{WriteOptions, read_dataset, write_dataset};
    use tactalign_data::recording::{Dataset, FrameArray};
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    copy_dir(&fixture().join("bench"), &cwd.join("np"));
    // The glove's alignment recording as a lab without a pose tracker has it.
    let path = cwd.join("np/alignment_human");
    let recording = read_dataset(&path).unwrap();
    let mut blind = Dataset::new(recording.spec().clone()).unwrap();
    for episode in recording.episodes() {
        let mut columns = episode.columns().clone();
        let unknown = vec![f32::NAN; columns.object_pose.as_slice().len()];
        columns.object_pose = FrameArray::new(6, unknown).unwrap();
        blind.push(episode.meta().clone(), columns).unwrap();
    }
    write_dataset(&blind, &path, &WriteOptions { overwrite: true, ..WriteOptions::default() }).unwrap();
    refused(
        &["pipeline", "--data", "np", "--preset", "tiny", "--out", "run"],
        cwd,
        &["np/alignment_human", "observation.object_pose", "need them"],
    );
    assert!(!cwd.join("run/encoder_human").exists(), "a stage ran before the recording was refused");
}

#[test]
fn init_writes_the_manifest_a_directory_of_datasets_needs() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let bench = fixture().join("bench");
    std::fs::create_dir(cwd.join("lab")).unwrap();
    for name in ["play_human", "play_robot", "alignment_human", "alignment_robot", "cotrain_pivoting_robot"] {
        copy_dir(&bench.join(name), &cwd.join("lab").join(name));
    }
    // A dataset whose role its name does not tell, and a directory that is no dataset.
    copy_dir(&bench.join("force_robot"), &cwd.join("lab/plate"));
    std::fs::create_dir_all(cwd.join("lab/notes/meta")).unwrap();
    std::fs::write(cwd.join("lab/notes/meta/info.json"), "{}").unwrap();
    let printed = ok(&["init", "lab"], cwd);
    assert!(printed.contains("left out plate: its role cannot be told"), "{printed}");
    assert!(printed.contains("left out notes"), "{printed}");
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cwd.join("lab/manifest.json")).unwrap()).unwrap();
    let original: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bench.join("manifest.json")).unwrap()).unwrap();
    let entries = written["datasets"].as_array().unwrap();
    assert_eq!(entries.len(), 5, "{written}");
    for entry in entries {
        let same = original["datasets"].as_array().unwrap().iter().find(|d| d["path"] == entry["path"]).unwrap();
        assert_eq!(entry, same, "the benchmark's own entry");
    }
    // A lab's manifest carries no generator facts.
    assert!(written.get("seed").is_none() && written.get("config").is_none(), "{written}");
    refused(&["init", "lab"], cwd, &["lab/manifest.json", "--overwrite"]);
    ok(&["init", "lab", "--overwrite"], cwd);
    refused(&["init", "lab/notes"], cwd, &["no tactalign dataset", "lab/notes"]);
}
