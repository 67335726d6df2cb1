//! The benchmark end to end on the tiny preset: demonstrators, success tests,
//! determinism and the datasets' contract.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tactalign_data::lerobot::read_dataset;
use tactalign_data::manifest::{MANIFEST, Manifest, Role};
use tactalign_data::recording::{Embodiment, SensorLayout};
use tactalign_data::task::Task;
use tactalign_sim::hand::Hand;
use tactalign_sim::hardware::HardwareVariant;
use tactalign_sim::objects::{objects_of, seen_object};
use tactalign_sim::record::{RecordOptions, Sensor, record};
use tactalign_sim::sensors::glove::{Glove, GloveParams};
use tactalign_sim::sensors::skin::{Skin, SkinParams};
use tactalign_sim::synth::{Preset, SynthConfig, synth};
use tactalign_sim::tasks::pivoting::Pivoting;
use tactalign_sim::tasks::{Scene, build_scene};
use tactalign_sim::world::World;

fn demo(embodiment: Embodiment, task: Task, object: &str, seed: u64) -> (bool, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hand = Hand::of(embodiment);
    let spec = *objects_of(task).find(|o| o.name == object).unwrap();
    let mut world = World::new();
    let mut scene = build_scene(task, &mut world, &spec, &hand, &mut rng);
    let opts =
        RecordOptions { fps: embodiment.default_fps(), object_pose_known: true, object_pose_noise: (0.002, 0.02) };
    let rec = match embodiment {
        Embodiment::Human => {
            let glove = Glove::new(SensorLayout::glove(), GloveParams::default(), &mut rng);
            let mut session = glove.start_session(&mut rng);
            record(&mut world, scene.as_mut(), &hand, Sensor::Glove(&glove, &mut session), &opts, &mut rng)
        }
        Embodiment::Robot => {
            let skin = Skin::new(SensorLayout::skin(), SkinParams::default(), &mut rng);
            let mut session = skin.start_session(&mut rng);
            record(&mut world, scene.as_mut(), &hand, Sensor::Skin(&skin, &mut session), &opts, &mut rng)
        }
    };
    (rec.success, rec.columns.tactile.len())
}

#[test]
fn demonstrators_succeed_on_every_object_most_of_the_time() {
    for task in Task::ALL {
        let (mut wins, mut tries) = (0, 0);
        for object in objects_of(task) {
            for embodiment in Embodiment::ALL {
                let won = (0..4).filter(|&seed| demo(embodiment, task, object.name, seed).0).count();
                assert!(won >= 1, "{embodiment} {task} on {}: {won}/4", object.name);
                (wins, tries) = (wins + won, tries + 4);
            }
        }
        assert!(2 * wins > tries, "{task}: {wins}/{tries}");
    }
}

#[test]
fn pivoting_fails_when_nobody_pushes() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let hand = Hand::of(Embodiment::Robot);
    let mut world = World::new();
    let mut scene = Pivoting::build(&mut world, *seen_object(Task::Pivoting).unwrap(), &hand, &mut rng);
    for _ in 0..600 {
        world.step();
        scene.observe_step(&world);
    }
    assert!(!scene.success(&world), "an untouched box is not pivoted: {:?}", scene.outcome(&world));
    assert!(scene.tilt(&world).abs() < 0.01);
}

#[test]
fn recording_rates_follow_the_embodiment() {
    let (_, human_frames) = demo(Embodiment::Human, Task::Pivoting, "cheezit", 1);
    let (_, robot_frames) = demo(Embodiment::Robot, Task::Pivoting, "cheezit", 1);
    // Robot demos are slower and recorded at 100 vs 30 fps: many more frames.
    assert!(robot_frames > 3 * human_frames, "{robot_frames} vs {human_frames}");
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn tiny_benchmark_is_deterministic_and_loads() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = SynthConfig::preset(Preset::Tiny);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    synth(&cfg, "tiny", 7, &a, false, &mut |_, _, _| {}).unwrap();
    synth(&cfg, "tiny", 7, &b, false, &mut |_, _, _| {}).unwrap();
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.len(), fb.len());
    for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        assert!(ba == bb, "{na} differs between two runs with the same seed");
    }
    let manifest: Manifest = serde_json::from_slice(&std::fs::read(a.join(MANIFEST)).unwrap()).unwrap();
    let roles: Vec<Role> = manifest.datasets.iter().map(|d| d.role).collect();
    for role in [Role::Play, Role::Alignment, Role::Cotrain, Role::Force] {
        assert!(roles.contains(&role), "{role} missing from {roles:?}");
    }
    for entry in &manifest.datasets {
        let ds = read_dataset(&a.join(&entry.path)).unwrap();
        assert_eq!(ds.spec().embodiment, entry.embodiment);
        assert_eq!(Some(ds.num_frames()), entry.frames);
        assert_eq!(ds.spec().fps, entry.embodiment.default_fps());
        if entry.role == Role::Alignment {
            assert!(ds.episodes().iter().all(|e| e.object_pose_known()));
        }
        // Object poses are estimated only for the alignment demonstrations.
        for e in ds.episodes() {
            if e.meta().category != tactalign_data::recording::ObjectCategory::SeenByBoth {
                assert!(!e.object_pose_known(), "{}: {} has an object pose", entry.path, e.meta().object);
            }
        }
        if entry.embodiment == Embodiment::Robot {
            assert!(ds.episodes().iter().all(|e| e.meta().session_baseline.is_some()));
        }
    }
    // A different seed gives different data.
    let c = tmp.path().join("c");
    synth(&cfg, "tiny", 8, &c, false, &mut |_, _, _| {}).unwrap();
    assert_ne!(files(&a), files(&c));
}

#[test]
fn synth_refuses_an_existing_directory() {
    // An empty directory is a fresh output; one holding anything is not replaced
    // without --overwrite.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("notes.txt"), "mine").unwrap();
    let err = synth(&SynthConfig::preset(Preset::Tiny), "tiny", 0, tmp.path(), false, &mut |_, _, _| {}).unwrap_err();
    assert!(err.to_string().contains("--overwrite"), "{err}");
    assert_eq!(std::fs::read_to_string(tmp.path().join("notes.txt")).unwrap(), "mine");
}

#[test]
fn hardware_variants_record_their_sensors_and_physics() {
    let tmp = tempfile::tempdir().unwrap();
    let small = SynthConfig {
        tasks: vec![Task::Pivoting],
        alignment_tasks: vec![Task::Pivoting],
        human_seen: 1,
        human_per_other_object: 0,
        robot_seen: 1,
        human_light_bulb: 0,
        play_s: 2.0,
        force_frames: 30,
        ..SynthConfig::preset(Preset::Tiny)
    };
    let standard = tmp.path().join("standard");
    synth(&small, "custom", 3, &standard, false, &mut |_, _, _| {}).unwrap();
    let manifest = Manifest::read(&standard).unwrap();
    assert!(SynthConfig::of(&manifest, &standard).unwrap().unwrap().hardware.is_standard());
    // The standard hardware is left out of the manifest, as before variants existed.
    assert!(!std::fs::read_to_string(standard.join(MANIFEST)).unwrap().contains("hardware"));
    for hardware in HardwareVariant::ALL.into_iter().filter(|h| !h.is_standard()) {
        let out = tmp.path().join(hardware.name());
        let cfg = SynthConfig { hardware, ..small.clone() };
        synth(&cfg, "custom", 3, &out, false, &mut |_, _, _| {}).unwrap();
        let manifest = Manifest::read(&out).unwrap();
        assert_eq!(SynthConfig::of(&manifest, &out).unwrap().unwrap().hardware, hardware);
        for entry in &manifest.datasets {
            let ds = read_dataset(&out.join(&entry.path)).unwrap();
            let layout = match entry.embodiment {
                Embodiment::Human => hardware.glove().0,
                Embodiment::Robot => hardware.skin().0,
            };
            assert_eq!(ds.spec().sensor, layout, "{hardware}: {}", entry.path);
            // A variant changes what it names and nothing else.
            let changed = matches!(
                (hardware, entry.embodiment),
                (HardwareVariant::GloveResponse, Embodiment::Human)
                    | (HardwareVariant::Skin4x4, Embodiment::Robot)
                    | (HardwareVariant::FirmTips, _)
            );
            let same = read_dataset(&standard.join(&entry.path)).unwrap();
            // (Object poses are NaN where unknown, so they are left out.)
            let (x, y) = (ds.episodes()[0].columns(), same.episodes()[0].columns());
            let equal = (&x.tactile, &x.fingertip_pos, &x.force) == (&y.tactile, &y.fingertip_pos, &y.force);
            assert!(equal != changed, "{hardware}: {} changed: {}", entry.path, !equal);
        }
    }
}
