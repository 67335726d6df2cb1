//! The whole pipeline on the tiny benchmark through the real CLI: encoders,
//! latents of the alignment recordings, pseudo-pairs, the flow, aligned latents,
//! then the four policy variants and their closed-loop rollouts.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::{Command, Output};

fn tactalign(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tactalign")).args(args).current_dir(cwd).output().unwrap()
}

fn ok(args: &[&str], cwd: &Path) -> String {
    let out = tactalign(args, cwd);
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "tactalign {args:?}: {text}");
    text
}

#[test]
fn the_whole_pipeline_runs_on_the_tiny_benchmark() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    ok(&["synth", "--preset", "tiny", "--out", "bench"], cwd);
    for e in ["human", "robot"] {
        ok(
            &["train-encoder", "--embodiment", e, "--data", "bench", "--preset", "tiny", "--out", &format!("enc_{e}")],
            cwd,
        );
        ok(
            &[
                "encode",
                "--encoder",
                &format!("enc_{e}"),
                "--dataset",
                &format!("bench/alignment_{e}"),
                "--out",
                &format!("lat_{e}.safetensors"),
            ],
            cwd,
        );
    }
    let printed = ok(
        &[
            "pairs",
            "--human-dataset",
            "bench/alignment_human",
            "--robot-dataset",
            "bench/alignment_robot",
            "--out",
            "pairs.safetensors",
        ],
        cwd,
    );
    let count = |label: &str| -> usize {
        let line = printed.lines().find(|l| l.trim_start().starts_with(label)).unwrap();
        line.split_whitespace().last().unwrap().parse().unwrap()
    };
    let (within, kept) = (count("pairs:"), count("contact-consistent"));
    assert!(kept > 0 && kept <= within && within <= 3 * count("human transitions"), "{printed}");

    // The optional contact-level filter keeps a subset; a negative tolerance is refused.
    let level = ["pairs", "--human", "bench/alignment_human", "--robot", "bench/alignment_robot", "--out", "lvl.st"];
    let printed = ok(&[&level[..], &["--level-tolerance", "0.2"]].concat(), cwd);
    let line =
        printed.lines().find(|l| l.trim_start().starts_with("level within 0.2")).unwrap_or_else(|| panic!("{printed}"));
    let level_kept: usize = line.split_whitespace().last().unwrap().parse().unwrap();
    assert!(level_kept > 0 && level_kept <= kept, "{printed}");
    let out = tactalign(&[&level[..], &["--level-tolerance=-1"]].concat(), cwd);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("pairs.level_tolerance"), "{text}");

    // A pairs file whose rows are not in the latents is refused with the file named.
    let out = tactalign(
        &[
            "train-flow",
            "--human-latents",
            "lat_human.safetensors",
            "--robot-latents",
            "lat_human.safetensors",
            "--pairs",
            "pairs.safetensors",
            "--preset",
            "tiny",
            "--out",
            "bad_flow",
        ],
        cwd,
    );
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("is not in the latents file (lat_human.safetensors)"), "{text}");

    let printed = ok(
        &[
            "train-flow",
            "--human-latents",
            "lat_human.safetensors",
            "--robot-latents",
            "lat_robot.safetensors",
            "--pairs",
            "pairs.safetensors",
            "--preset",
            "tiny",
            "--out",
            "flow",
        ],
        cwd,
    );
    assert!(printed.contains(&format!("trained the flow on {kept} pseudo-pairs")), "{printed}");
    // Its stderr is not a terminal: the progress comes as plain lines, not a bar.
    let progress = printed.lines().find(|l| l.starts_with("train: ")).unwrap_or_else(|| panic!("{printed}"));
    assert!(progress.contains("steps") && progress.contains("eta") && !progress.contains('['), "{progress}");
    let printed =
        ok(&["align", "--flow", "flow", "--latents", "lat_human.safetensors", "--out", "aligned.safetensors"], cwd);
    assert!(printed.contains("aligned") && cwd.join("aligned.safetensors").is_file(), "{printed}");

    // Reflow: a second flow on the first one's coupling of the glove latents.
    let printed = ok(
        &[
            "reflow",
            "--flow",
            "flow",
            "--human-latents",
            "lat_human.safetensors",
            "--preset",
            "tiny",
            "--out",
            "reflow",
        ],
        cwd,
    );
    assert!(printed.contains("reflowed on") && printed.contains("10 Euler steps of the teacher"), "{printed}");
    let config = std::fs::read_to_string(cwd.join("reflow/checkpoints/last/pretrained_model/config.json")).unwrap();
    // Recorded from the run directory, so the two runs can move together.
    assert!(config.contains("\"reflow_of\": \"../flow\""), "{config}");
    assert!(config.contains("\"../lat_human.safetensors\""), "{config}");
    ok(&["align", "--flow", "reflow", "--latents", "lat_human.safetensors", "--out", "reflowed.safetensors"], cwd);

    // The oracle coupling and its flow, the ceiling beside ours.
    let printed = ok(
        &[
            "pairs",
            "--oracle",
            "--human-dataset",
            "bench/alignment_human",
            "--robot-dataset",
            "bench/alignment_robot",
            "--out",
            "pairs_oracle.safetensors",
        ],
        cwd,
    );
    assert!(printed.contains("oracle: 3 nearest in force"), "{printed}");
    ok(
        &[
            "train-flow",
            "--human-latents",
            "lat_human.safetensors",
            "--robot-latents",
            "lat_robot.safetensors",
            "--pairs",
            "pairs_oracle.safetensors",
            "--preset",
            "tiny",
            "--hidden",
            "24",
            "--lr",
            "0.002",
            "--out",
            "flow_oracle",
        ],
        cwd,
    );
    // The study flags reach the saved config.
    let config =
        std::fs::read_to_string(cwd.join("flow_oracle/checkpoints/last/pretrained_model/config.json")).unwrap();
    assert!(config.contains("\"hidden\": 24") && config.contains("\"lr\": 0.002"), "{config}");
    ok(
        &[
            "eval-alignment",
            "--flow",
            "flow",
            "--oracle-flow",
            "flow_oracle",
            "--human-latents",
            "lat_human.safetensors",
            "--robot-latents",
            "lat_robot.safetensors",
            "--pairs",
            "pairs.safetensors",
            "--report",
            "report",
            "--samples",
            "60",
            "--seeds",
            "2",
            "--robot-force-dataset",
            "bench/force_robot",
            "--human-force-dataset",
            "bench/force_human",
            "--robot-encoder",
            "enc_robot",
            "--human-encoder",
            "enc_human",
            "--probe-preset",
            "tiny",
        ],
        cwd,
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/alignment.json")).unwrap()).unwrap();
    for key in ["emd_before", "emd_after", "emd_floor", "emd_reduction", "emd_gap_closed"] {
        assert!(report[key].as_f64().unwrap().is_finite(), "{key}: {report}");
    }
    for key in ["before", "after", "reduction"] {
        assert!(report["emd_2d"][key].as_f64().unwrap().is_finite(), "emd_2d.{key}: {report}");
    }
    let each = report["emd_2d"]["subsample_reductions"].as_array().unwrap();
    assert_eq!(each.len() as u64, report["n_seeds"].as_u64().unwrap(), "one 2-D reduction per subsample: {report}");
    for key in ["r2r", "h2r_raw", "h2r_aligned"] {
        for stat in ["mean", "std"] {
            let axes = report["force_l1"][key][stat].as_array().unwrap();
            assert!(axes.len() == 3 && axes.iter().all(|v| v.as_f64().unwrap() >= 0.0), "force_l1.{key}: {report}");
        }
    }
    assert!(report["oracle"]["emd_gap_closed"].as_f64().unwrap().is_finite(), "{report}");
    assert_eq!(report["oracle"]["force_l1"]["h2r_aligned"]["mean"].as_array().unwrap().len(), 3, "{report}");
    // The no-pair baselines, on the same subsamples and probes, with their ties to the flow.
    for name in ["moment_matching", "gaussian_ot"] {
        let b = &report["baselines"][name];
        for key in ["emd_after", "emd_reduction", "emd_gap_closed"] {
            assert!(b[key].as_f64().unwrap().is_finite(), "baselines.{name}.{key}: {report}");
        }
        assert!(b["emd_2d"]["reduction"].as_f64().unwrap().is_finite(), "baselines.{name}: {report}");
        assert_eq!(b["emd_2d"]["subsample_reductions"].as_array().unwrap().len(), 2, "{report}");
        let force = b["force_l1"]["mean"].as_array().unwrap();
        assert!(force.len() == 3 && force.iter().all(|v| v.as_f64().unwrap() >= 0.0), "{report}");
        assert!(b["matches_flow"].is_array(), "{report}");
    }
    let md = std::fs::read_to_string(cwd.join("report/alignment.md")).unwrap();
    assert!(md.contains("| moment matching (no pairs) |") && md.contains("| Gaussian OT (no pairs) |"), "{md}");
    // The tiny flow integrates with 10 steps: the sweep ends at the flow's own.
    let steps: Vec<u64> =
        report["euler_steps"].as_array().unwrap().iter().map(|r| r["steps"].as_u64().unwrap()).collect();
    assert_eq!(steps, [1, 2, 4, 8, 10]);
    assert_eq!(report["euler_steps"][4]["emd_after"], report["emd_after"]);
    for png in ["latents_2d.png", "flow_over_t.png"] {
        assert!(std::fs::metadata(cwd.join("report").join(png)).unwrap().len() > 1000, "{png}");
    }
    // The sensitivity tables: one row per distinct (lambda, delta), reused on a rerun.
    let args = [
        "sensitivity",
        "--human-dataset",
        "bench/alignment_human",
        "--robot-dataset",
        "bench/alignment_robot",
        "--human-latents",
        "lat_human.safetensors",
        "--robot-latents",
        "lat_robot.safetensors",
        "--lambda",
        "0.9,1.0",
        "--delta",
        "2.0,2.5",
        "--out",
        "sensitivity",
        "--report",
        "report",
        "--preset",
        "tiny",
        "--steps",
        "20",
        "--samples",
        "60",
        "--seeds",
        "1",
    ];
    let printed = ok(&args, cwd);
    assert!(printed.contains("[3/3] lambda 1, delta 2.5"), "{printed}");
    let sensitivity: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/sensitivity.json")).unwrap()).unwrap();
    let rows = sensitivity["rows"].as_array().unwrap();
    let configs: Vec<(f64, f64)> =
        rows.iter().map(|r| (r["lambda"].as_f64().unwrap(), r["delta"].as_f64().unwrap())).collect();
    assert_eq!(configs, [(0.9, 2.0), (1.0, 2.0), (1.0, 2.5)], "{sensitivity}");
    assert!(rows.iter().all(|r| r["emd_reduction"].as_f64().unwrap().is_finite()), "{sensitivity}");
    assert_eq!(sensitivity["flow_steps"], 20, "{sensitivity}");
    // A wider delta keeps at least the pairs of a narrower one.
    assert!(rows[2]["n_pairs"].as_u64().unwrap() >= rows[1]["n_pairs"].as_u64().unwrap(), "{sensitivity}");
    let md = std::fs::read_to_string(cwd.join("report/sensitivity.md")).unwrap();
    assert!(
        md.contains("| lambda | 0.9 | 1 |") && md.contains("| paper: EMD reduction (UMAP) | 82.5 % | 83.2 % |"),
        "{md}"
    );
    // A rerun reuses the pairs files and the finished flows: the same tables.
    let again = ok(&args, cwd);
    let rerun: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/sensitivity.json")).unwrap()).unwrap();
    assert_eq!(rerun, sensitivity, "{again}");

    // Without all four force arguments, clap refuses with the missing ones named.
    let out = tactalign(
        &[
            "eval-alignment",
            "--flow",
            "flow",
            "--human-latents",
            "lat_human.safetensors",
            "--robot-latents",
            "lat_robot.safetensors",
            "--pairs",
            "pairs.safetensors",
            "--report",
            "report2",
            "--robot-force-dataset",
            "bench/force_robot",
        ],
        cwd,
    );
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("--human-force"), "{text}");
    assert!(!cwd.join("report2").exists());
    assert!(report["emd_before"].as_f64().unwrap() > report["emd_floor"].as_f64().unwrap());
    assert_eq!(report["n_pairs"].as_u64().unwrap() as usize, kept);
    assert!(report["pair_coverage"]["robot"].as_f64().unwrap() > 0.0);

    // The policies: co-training latents, the four variants, rollouts.
    for e in ["human", "robot"] {
        ok(
            &[
                "encode",
                "--encoder",
                &format!("enc_{e}"),
                "--dataset",
                &format!("bench/cotrain_pivoting_{e}"),
                "--out",
                &format!("co_{e}.safetensors"),
            ],
            cwd,
        );
    }
    ok(&["align", "--flow", "flow", "--latents", "co_human.safetensors", "--out", "co_aligned.safetensors"], cwd);
    let train = |variant: &str, latents: &[&str]| {
        let mut args = vec!["train-policy", "--data", "bench", "--task", "pivoting", "--variant", variant];
        args.extend_from_slice(latents);
        let out = format!("policy_{variant}");
        args.extend_from_slice(&["--preset", "tiny", "--out", &out]);
        tactalign(&args, cwd)
    };
    // Raw glove latents are refused for the full method, with the file named.
    let out = train("full", &["--robot-latents", "co_robot.safetensors", "--human-latents", "co_human.safetensors"]);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success() && text.contains("needs aligned glove latents") && text.contains("co_human"),
        "{text}"
    );
    for (variant, latents) in [
        ("robot_only", vec!["--robot-latents", "co_robot.safetensors"]),
        ("no_tactile", vec![]),
        ("no_alignment", vec!["--robot-latents", "co_robot.safetensors", "--human-latents", "co_human.safetensors"]),
        ("full", vec!["--robot-latents", "co_robot.safetensors", "--human-latents", "co_aligned.safetensors"]),
    ] {
        let out = train(variant, &latents);
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success() && text.contains(&format!("pivoting {variant} policy")), "{text}");
    }
    // The paper's pivoting inputs: the index fingertip alone (here with a
    // history of three frames of its position and the wrist rotation, actions
    // relative to the hand with statistics per chunk step, and the human
    // demonstrations retimed to the robot's pace).
    let index_args = [
        "train-policy",
        "--data",
        "bench",
        "--task",
        "pivoting",
        "--variant",
        "full",
        "--fingers",
        "index",
        "--history",
        "3",
        "--relative-actions",
        "--retime-human",
        "--robot-latents",
        "co_robot.safetensors",
        "--human-latents",
        "co_aligned.safetensors",
        "--preset",
        "tiny",
        "--out",
        "policy_index",
    ];
    let out = tactalign(&index_args, cwd);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let config =
        std::fs::read_to_string(cwd.join("policy_index/checkpoints/last/pretrained_model/config.json")).unwrap();
    let config: serde_json::Value = serde_json::from_str(&config).unwrap();
    assert_eq!((config["fingers"].clone(), config["proprio_dim"].clone()), (serde_json::json!(["index"]), 18.into()));
    assert_eq!(config["policy"]["relative_actions"], true);
    // The benchmark's human demonstrator is the faster: fewer of its frames per
    // robot control period.
    let pace = config["human_pace"].as_f64().unwrap();
    assert!(pace > 0.3 && pace < 0.9, "human_pace {pace}");
    let norm =
        std::fs::read_to_string(cwd.join("policy_index/checkpoints/last/pretrained_model/normalization.json")).unwrap();
    let norm: serde_json::Value = serde_json::from_str(&norm).unwrap();
    assert_eq!(norm["action"]["mean"].as_array().map(Vec::len), Some(32 * 6));
    ok(&["eval-policy", "--report", "report_index", "--rollouts", "1", "--policy", "policy_index"], cwd);
    // The robot encoder is recorded from the run directory: moved together, the run still
    // finds it.
    let encoder = config["robot_encoder"].as_str().unwrap();
    assert_eq!(Path::new(encoder).parent(), Some(Path::new("..")), "{encoder}");
    let moved = cwd.join("moved");
    std::fs::create_dir(&moved).unwrap();
    let encoder_dir = Path::new(encoder).file_name().unwrap();
    for dir in [Path::new("policy_index").as_os_str(), encoder_dir] {
        std::fs::rename(cwd.join(dir), moved.join(dir)).unwrap();
    }
    ok(&["eval-policy", "--report", "report_moved", "--rollouts", "1", "--policy", "moved/policy_index"], cwd);
    for dir in [Path::new("policy_index").as_os_str(), encoder_dir] {
        std::fs::rename(moved.join(dir), cwd.join(dir)).unwrap();
    }
    // Its inputs are recorded the same way, so the same command resumes it.
    let mut again: Vec<&str> = index_args.to_vec();
    again.push("--resume");
    ok(&again, cwd);

    // The learnability ladder's rungs: privileged inputs (the object pose and the
    // true contact forces, known on the seen object's pivoting demonstrations) and
    // proprioception alone; rollouts on the seen object only, and the open-loop
    // replay of recorded demonstrations.
    let robot_only = |extra: &[&str], out: &str| {
        let mut args = vec!["train-policy", "--data", "bench", "--task", "pivoting", "--variant", "robot_only"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--preset", "tiny", "--out", out]);
        ok(&args, cwd);
        let path = cwd.join(out).join("checkpoints/last/pretrained_model/config.json");
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(path).unwrap()).unwrap()
    };
    let config = robot_only(&["--robot-latents", "co_robot.safetensors", "--privileged"], "policy_privileged");
    // Four fingertips and the wrist (15), the object pose (6), four forces (12).
    assert_eq!(config["proprio_dim"], 33, "{config}");
    let config = robot_only(&["--proprio-only"], "policy_proprio");
    assert_eq!((config["proprio_dim"].clone(), config["latent_dim"].clone()), (15.into(), 0.into()), "{config}");
    let ladder = ["--policy", "policy_privileged", "--policy", "policy_proprio"];
    let mut args = vec!["eval-policy", "--report", "report_ladder", "--rollouts", "1", "--categories", "seen_by_both"];
    args.extend_from_slice(&ladder);
    ok(&args, cwd);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report_ladder/policy.json")).unwrap()).unwrap();
    let objects = report["tasks"]["pivoting"]["robot_only"].as_object().unwrap();
    assert_eq!(objects.len(), 1, "{report}");
    assert!(objects.values().all(|o| o["category"] == "seen_by_both" && o["rollouts"] == 2), "{report}");
    let mut args = vec!["eval-policy", "--report", "report_ladder", "--open-loop", "--data", "bench"];
    args.extend_from_slice(&ladder);
    let text = ok(&args, cwd);
    assert!(text.contains("holding still"), "{text}");
    let open: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report_ladder/open_loop.json")).unwrap()).unwrap();
    for name in ["policy_privileged", "policy_proprio"] {
        let r = &open[name];
        assert_eq!(r["policy"]["position_mm"].as_array().map(Vec::len), Some(32), "{open}");
        // Holding still is exact at the first step: it is the action taken then.
        assert_eq!(r["hold"]["position_mm"][0], 0.0, "{open}");
        assert!(r["policy"]["count"][0].as_u64().unwrap() > 0 && r["episodes"].as_u64().unwrap() > 0, "{open}");
    }
    // The real-time runner replayed on a recorded episode: one action per control
    // step (10 Hz on 100 fps frames), each of the task's width.
    let printed = ok(
        &[
            "replay",
            "--policy",
            "policy_proprio",
            "--dataset",
            "bench/cotrain_pivoting_robot",
            "--episode",
            "1",
            "--out",
            "replay.json",
        ],
        cwd,
    );
    assert!(printed.contains("at 10 Hz from episode 1"), "{printed}");
    let replay: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("replay.json")).unwrap()).unwrap();
    let frames =
        tactalign_data::lerobot::read_dataset(&cwd.join("bench/cotrain_pivoting_robot")).unwrap().episodes()[1].len();
    assert_eq!(replay["actions"].as_array().unwrap().len(), frames.div_ceil(10), "{replay}");
    assert_eq!(replay["actions"][0].as_array().unwrap().len(), 6, "{replay}");
    let out = tactalign(
        &[
            "replay",
            "--policy",
            "policy_proprio",
            "--dataset",
            "bench/cotrain_pivoting_robot",
            "--episode",
            "999",
            "--out",
            "r.json",
        ],
        cwd,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--episode 999") && !cwd.join("r.json").exists(), "{err}");
    // Rerun recordings of a glove episode, a robot episode with the chunks a policy
    // predicts along it, and a rollout (what they hold: tactalign-view's tests).
    if cfg!(feature = "view") {
        let seen = tactalign_sim::objects::seen_object(tactalign_data::task::Task::Pivoting).unwrap().name;
        let human = ["view", "--dataset", "bench/cotrain_pivoting_human", "--episode", "1", "--out", "human.rrd"];
        let robot =
            ["view", "--dataset", "bench/cotrain_pivoting_robot", "--policy", "policy_proprio", "--out", "robot.rrd"];
        let rollout = ["view", "--policy", "policy_proprio", "--rollout", seen, "--seed", "3", "--out", "rollout.rrd"];
        for (args, says) in
            [(&human[..], "frames of episode 1"), (&robot, "chunks of policy_proprio"), (&rollout, "rollout on")]
        {
            let printed = ok(args, cwd);
            assert!(printed.contains(says) && printed.contains("rerun "), "{printed}");
            let file = cwd.join(args[args.len() - 1]);
            assert!(std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0) > 1000, "{}", file.display());
        }
        let out = tactalign(&["view", "--policy", "policy_proprio", "--rollout", "haweek", "--out", "x.rrd"], cwd);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("not an object of pivoting") && err.contains(seen), "{err}");
    } else {
        let out = tactalign(&["view", "--dataset", "bench/cotrain_pivoting_human", "--out", "x.rrd"], cwd);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains("--features view") && !cwd.join("x.rrd").exists(), "{err}");
    }
    // Object poses are unknown in the lid-closing demonstrations of the default benchmark.
    let out = tactalign(
        &[
            "train-policy",
            "--data",
            "bench",
            "--task",
            "lid_closing",
            "--variant",
            "robot_only",
            "--proprio-only",
            "--privileged",
            "--preset",
            "tiny",
            "--out",
            "policy_no_pose",
        ],
        cwd,
    );
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("--object-pose-everywhere"), "{text}");
    let mut args = vec!["eval-policy", "--report", "report", "--rollouts", "1", "--expert"];
    let dirs: Vec<String> =
        ["robot_only", "no_tactile", "no_alignment", "full"].map(|v| format!("policy_{v}")).to_vec();
    for d in &dirs {
        args.extend_from_slice(&["--policy", d]);
    }
    ok(&args, cwd);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/policy.json")).unwrap()).unwrap();
    for variant in ["robot_only", "no_tactile", "no_alignment", "full"] {
        let objects = report["tasks"]["pivoting"][variant].as_object().unwrap();
        assert_eq!(objects.len(), 7, "{report}");
        for o in objects.values() {
            assert_eq!(o["rollouts"], 1);
            assert!(o["success_rate"].as_f64().unwrap() <= 1.0);
            assert!(o["category"].is_string());
        }
        assert!(report["averages"][variant]["success_rate"].as_f64().is_some(), "{report}");
    }
    assert_eq!(report["reference"]["pivoting"].as_object().unwrap().len(), 7, "{report}");
    let md = std::fs::read_to_string(cwd.join("report/policy.md")).unwrap();
    assert!(md.contains("| pivoting / human_only |") && md.contains("TactAlign"), "{md}");

    // The light bulb: human demonstrations only; tactile policies name the robot
    // encoder, and the robot-only variant has nothing to learn from.
    let dataset = "bench/cotrain_light_bulb_human";
    ok(&["encode", "--encoder", "enc_human", "--dataset", dataset, "--out", "bulb_human.safetensors"], cwd);
    ok(&["align", "--flow", "flow", "--latents", "bulb_human.safetensors", "--out", "bulb_aligned.safetensors"], cwd);
    let bulb = |variant: &str, extra: &[&str]| {
        let mut args = vec!["train-policy", "--data", "bench", "--task", "light_bulb", "--variant", variant];
        args.extend_from_slice(extra);
        let out = format!("bulb_{variant}");
        args.extend_from_slice(&["--preset", "tiny", "--out", &out]);
        tactalign(&args, cwd)
    };
    let out = bulb("full", &["--human-latents", "bulb_aligned.safetensors"]);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("--robot-encoder") && text.contains("manifest.json"), "{text}");
    let out = bulb("robot_only", &[]);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("lists no light_bulb co-training recording of the robot"), "{text}");
    let out = bulb("full", &["--human-latents", "bulb_aligned.safetensors", "--robot-encoder", "enc_robot"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let config = std::fs::read_to_string(cwd.join("bulb_full/checkpoints/last/pretrained_model/config.json")).unwrap();
    let config: serde_json::Value = serde_json::from_str(&config).unwrap();
    // Four fingertip positions, no wrist; twelve actions.
    assert_eq!(config["proprio_dim"], 12, "{config}");
    assert_eq!(config["action_names"].as_array().unwrap().len(), 12, "{config}");
    // No robot demonstrations: the robot's frame rate and sensor are those of the
    // recordings its encoder learnt from.
    let play: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("bench/play_robot/meta/info.json")).unwrap()).unwrap();
    let (ours, theirs) = (&config["robot_sensor"], &play["tactalign"]["sensor"]);
    assert_eq!(config["robot_fps"], play["fps"]);
    for field in ["model", "fingers", "units", "clamp_abs"] {
        assert_eq!(ours[field], theirs[field], "{field}");
    }
    let taxels = |s: &serde_json::Value| s["taxel_pos_in_fingertip_m"].as_array().map(Vec::len);
    assert_eq!(taxels(ours), taxels(theirs));
    let out = bulb("no_alignment", &["--human-latents", "bulb_human.safetensors", "--robot-encoder", "enc_human"]);
    let text = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success() && text.contains("this is the human encoder"), "{text}");
    ok(&["eval-policy", "--report", "report", "--rollouts", "1", "--policy", "bulb_full"], cwd);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("report/policy.json")).unwrap()).unwrap();
    assert_eq!(report["tasks"]["light_bulb"]["full"]["bulb"]["rollouts"], 1, "{report}");
    // Table 3 is not averaged into Tables 1-2.
    assert_eq!(report["averages"]["full"]["rollouts"], 7, "{report}");
    let md = std::fs::read_to_string(cwd.join("report/policy.md")).unwrap();
    assert!(md.contains("paper Table 3") && md.contains("| pivoting / human_only |"), "{md}");
}

#[test]
fn the_pipeline_command_runs_every_alignment_stage_and_skips_finished_ones() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    // Two stages at a time, each its own process with its log under run/logs.
    let printed = ok(&["pipeline", "--preset", "tiny", "--out", "run", "--jobs", "2"], cwd);
    assert!(printed.contains("[benchmark] tactalign synth --preset tiny"), "{printed}");
    assert!(printed.contains("(log: run/logs/01_train-encoder.log)"), "{printed}");
    assert!(printed.contains("[2/11] output:") && cwd.join("run/logs/02_train-encoder.log").is_file(), "{printed}");
    assert!(printed.contains("tactalign pairs") && printed.contains("--oracle"), "{printed}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cwd.join("run/report/alignment.json")).unwrap()).unwrap();
    assert!(report["force_l1"]["h2r_aligned"]["mean"].is_array(), "{report}");
    assert!(report["oracle"]["emd_gap_closed"].is_number(), "{report}");
    for file in ["encoder_human.json", "encoder_robot.json", "latents_2d.png", "flow_over_t.png"] {
        assert!(cwd.join("run/report").join(file).is_file(), "{file}");
    }
    // Your own data: a benchmark-style directory, outputs elsewhere, no oracle by default.
    // One stage at a time, in this process.
    let own = ok(&["pipeline", "--preset", "tiny", "--data", "run", "--out", "own", "--jobs", "1"], cwd);
    assert!(!own.contains("(log: ") && !cwd.join("own/logs").exists(), "{own}");
    assert!(!own.contains("--oracle") && !own.contains("[benchmark]"), "{own}");
    assert!(cwd.join("own/report/alignment.json").is_file(), "{own}");
    // A second run skips what exists and resumes the finished training runs.
    let again = ok(&["pipeline", "--preset", "tiny", "--data", "run", "--out", "own"], cwd);
    assert!(again.contains("skip (exists:") && again.contains("--resume"), "{again}");
    assert!(!again.contains("tactalign encode"), "{again}");
}
