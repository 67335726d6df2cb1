//! `tactalign train-encoder` and `encode` on the tiny benchmark, run as a user
//! would: training, a SIGKILL mid-run and its resume, encoding, bad input.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tactalign")).args(args).current_dir(cwd).output().unwrap()
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn ok(args: &[&str], cwd: &Path) -> String {
    let out = tactalign(args, cwd);
    assert!(out.status.success(), "tactalign {args:?}: {}", text(&out));
    text(&out)
}

/// `metrics.jsonl` without the timing column, which differs between runs.
fn metrics_without_timing(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("steps_per_s");
            v
        })
        .collect()
}

const TRAIN: [&str; 8] = ["train-encoder", "--embodiment", "robot", "--data", "bench", "--preset", "tiny", "--steps"];

#[test]
fn killed_run_resumes_to_the_same_weights_and_encodes() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    ok(&["synth", "--preset", "tiny", "--out", "bench"], cwd);

    // Uninterrupted run.
    let mut args = TRAIN.to_vec();
    args.extend(["40", "--out", "full"]);
    let printed = ok(&args, cwd);
    assert!(printed.contains("trained the robot encoder (40 steps"), "{printed}");
    let weights = "checkpoints/000040/pretrained_model/model.safetensors";
    assert!(cwd.join("full").join(weights).is_file());

    // The same run, killed once its first checkpoint is on disk, then resumed.
    let mut args = TRAIN.to_vec();
    args.extend(["40", "--out", "killed"]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_tactalign"))
        .args(&args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let last = cwd.join("killed/checkpoints/last");
    let started = Instant::now();
    while std::fs::symlink_metadata(&last).is_err() {
        assert!(started.elapsed() < Duration::from_secs(120), "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!cwd.join("killed").join(weights).exists(), "the run finished before it was killed");
    // Without --resume an existing run is refused, not overwritten.
    let mut again = TRAIN.to_vec();
    again.extend(["40", "--out", "killed"]);
    let out = tactalign(&again, cwd);
    assert!(!out.status.success());
    assert!(text(&out).contains("already holds checkpoints"), "{}", text(&out));

    // Resumed after the run and its recordings were moved together (the run records
    // them relative to itself).
    std::fs::create_dir(cwd.join("moved")).unwrap();
    for dir in ["killed", "bench"] {
        std::fs::rename(cwd.join(dir), cwd.join("moved").join(dir)).unwrap();
    }
    ok(&["train-encoder", "--embodiment", "robot", "--out", "moved/killed", "--resume"], cwd);
    std::fs::rename(cwd.join("moved/bench"), cwd.join("bench")).unwrap();
    let a = std::fs::read(cwd.join("full").join(weights)).unwrap();
    let b = std::fs::read(cwd.join("moved/killed").join(weights)).unwrap();
    assert!(a == b, "resumed weights differ from the uninterrupted run's");
    assert_eq!(metrics_without_timing(&cwd.join("full")), metrics_without_timing(&cwd.join("moved/killed")));

    // Encode the held-out force-plate recording: one latent per fingertip per frame.
    let printed =
        ok(&["encode", "--encoder", "full", "--dataset", "bench/force_robot", "--out", "lat.safetensors"], cwd);
    let info = ok(&["info", "bench/force_robot", "--json"], cwd);
    let frames = serde_json::from_str::<serde_json::Value>(&info.lines().collect::<String>()).unwrap()["frames"]
        .as_u64()
        .unwrap();
    assert!(printed.contains(&format!("wrote {} latents (d = 16)", 4 * frames)), "{printed}");

    // Does the latent carry touch: the report lands beside the run.
    ok(
        &[
            "eval-encoder",
            "--encoder",
            "full",
            "--dataset",
            "bench/force_robot",
            "--probe-preset",
            "tiny",
            "--seeds",
            "1",
        ],
        cwd,
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/encoder_robot.json")).unwrap()).unwrap();
    assert_eq!(report["probes"].as_array().unwrap().len(), 2);
    assert_eq!(report["probes"][0]["input"], "latent");
    assert!(report["probes"][1]["force_l1"]["mean"][2].as_f64().unwrap().is_finite());
    assert!(cwd.join("report/encoder_robot_training.png").is_file());
    assert!(std::fs::read_to_string(cwd.join("report/encoder_robot.md")).unwrap().contains("| latent | 16 |"));

    // A glove recording does not fit the robot encoder: the error names the file.
    let out =
        tactalign(&["encode", "--encoder", "full", "--dataset", "bench/force_human", "--out", "x.safetensors"], cwd);
    assert!(!out.status.success());
    let message = text(&out);
    assert!(message.contains("force_human") && message.contains("tactalign.embodiment is human"), "{message}");
    assert!(!cwd.join("x.safetensors").exists());
}

#[test]
fn missing_recordings_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let out = tactalign(
        &["train-encoder", "--embodiment", "human", "--dataset", "nowhere", "--preset", "tiny", "--out", "run"],
        dir.path(),
    );
    assert!(!out.status.success());
    assert!(text(&out).contains("nowhere"), "{}", text(&out));
    let out = tactalign(&["train-encoder", "--embodiment", "human", "--out", "run", "--resume"], dir.path());
    assert!(text(&out).contains("nothing to resume"), "{}", text(&out));
}
