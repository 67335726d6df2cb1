//! Interrupted and concurrent runs, as a user would meet them: `synth` and
//! `pipeline` killed with SIGKILL at seeded random moments leave their output
//! either as it was or whole, and the same command run again finishes; a second
//! writer of one output is refused while the first runs.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use tactalign_data::manifest::{MANIFEST, Manifest};

fn spawn(args: &[&str], cwd: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_tactalign"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tactalign")).args(args).current_dir(cwd).output().unwrap()
}

fn ok(args: &[&str], cwd: &Path) {
    let out = tactalign(args, cwd);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "tactalign {args:?}: {text}");
}

/// Waits until `ready` holds (or `child` ends), then kills `child` after `delay`.
fn kill_after(mut child: Child, ready: impl Fn() -> bool, delay: Duration) {
    let started = Instant::now();
    while !ready() && child.try_wait().unwrap().is_none() {
        assert!(started.elapsed() < Duration::from_secs(300), "the run never got going");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(delay);
    let _ = child.kill(); // SIGKILL; the run may have ended already
    child.wait().unwrap();
}

/// The benchmark in `dir` is whole: its manifest reads (which checks every
/// dataset's counts against it); returns its seed.
fn whole(dir: &Path) -> u64 {
    Manifest::read(dir).unwrap_or_else(|e| panic!("not a whole benchmark: {e}")).seed.unwrap_or_default()
}

#[test]
fn a_killed_synth_leaves_the_old_benchmark_or_the_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    // How long a whole run takes here, to spread the kills over it.
    let started = Instant::now();
    ok(&["synth", "--preset", "tiny", "--seed", "0", "--out", "bench"], cwd);
    let run_s = started.elapsed().as_secs_f64();
    let bench = cwd.join("bench");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut outcomes = Vec::new();
    for _ in 0..4 {
        let args = ["synth", "--preset", "tiny", "--seed", "1", "--out", "bench", "--overwrite"];
        let delay = Duration::from_secs_f64(rng.random_range(0.0..1.1) * run_s);
        kill_after(spawn(&args, cwd), || true, delay);
        let seed = match Manifest::read(&bench) {
            Ok(m) => m.seed.unwrap_or_default(),
            // Killed while the new benchmark moved into place: the same command finishes it.
            Err(e) => {
                assert!(e.to_string().contains("run it again to finish"), "{e}");
                ok(&args, cwd);
                whole(&bench)
            }
        };
        outcomes.push(seed);
        // Back to seed 0, whole, for the next kill.
        if seed == 1 {
            ok(&["synth", "--preset", "tiny", "--seed", "0", "--out", "bench", "--overwrite"], cwd);
        }
        assert_eq!(whole(&bench), 0);
    }
    // What a kill before the commit left (the staging directory) the next write removes.
    ok(&["synth", "--preset", "tiny", "--seed", "0", "--out", "bench", "--overwrite"], cwd);
    let hidden: Vec<_> = std::fs::read_dir(&bench)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "leftovers in the benchmark: {hidden:?}");
    eprintln!("seeds after each kill: {outcomes:?}");

    // A fresh synth killed part-way is rerun by the same command, without --overwrite.
    let args = ["synth", "--preset", "tiny", "--out", "fresh"];
    kill_after(spawn(&args, cwd), || cwd.join("fresh/.synth.staging").exists(), Duration::from_millis(50));
    if !cwd.join("fresh").join(MANIFEST).exists() || Manifest::read(&cwd.join("fresh")).is_err() {
        ok(&args, cwd);
    }
    assert_eq!(whole(&cwd.join("fresh")), 0);
}

#[test]
fn a_second_writer_of_one_output_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let mut first = spawn(&["synth", "--preset", "tiny", "--out", "bench"], cwd);
    let started = Instant::now();
    while !cwd.join("bench/.synth.staging").exists() {
        assert!(started.elapsed() < Duration::from_secs(120), "the first writer never started");
        std::thread::sleep(Duration::from_millis(5));
    }
    let second = tactalign(&["synth", "--preset", "tiny", "--seed", "3", "--out", "bench", "--overwrite"], cwd);
    let err = String::from_utf8_lossy(&second.stderr).into_owned();
    let pid = first.id().to_string();
    assert!(!second.status.success(), "{err}");
    assert!(err.contains(&format!("another tactalign process (pid {pid}) is writing")), "{err}");
    assert!(first.wait().unwrap().success());
    assert_eq!(whole(&cwd.join("bench")), 0, "the first writer's benchmark, whole");
}

#[test]
fn a_pipeline_killed_while_generating_its_benchmark_is_rerun_by_the_same_command() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let args = ["pipeline", "--preset", "tiny", "--out", "run", "--jobs", "1"];
    let staging = cwd.join("run/.synth.staging");
    kill_after(spawn(&args, cwd), || staging.exists(), Duration::from_millis(100));
    // The same command gets past the benchmark (it is stopped once the manifest is whole).
    let manifest_ok = || Manifest::read(&cwd.join("run")).is_ok();
    let mut again = Command::new(env!("CARGO_BIN_EXE_tactalign"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !manifest_ok() {
        if let Some(status) = again.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(again.stderr.as_mut().unwrap(), &mut err).unwrap();
            panic!("the rerun ended ({status}) before its benchmark was whole: {err}");
        }
        assert!(started.elapsed() < Duration::from_secs(300), "the rerun never wrote its benchmark");
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = again.kill();
    again.wait().unwrap();
    assert_eq!(whole(&cwd.join("run")), 0);
}
