//! Latency of the real-time step on one core, default preset sizes:
//!
//! - robot path: one raw skin frame -> post-process, encode the 4 fingertip
//!   windows (10 x 30 x 3), run the ACT policy -> next action ([`PolicyRunner`],
//!   measured on the steps that run the networks, i.e. with an empty chunk queue);
//! - human path: 4 glove windows (3 x 1 x 3) -> glove encoder -> flow with 100
//!   Euler steps (and with the 4-step fast path) -> policy.
//!
//! Weights are freshly initialised: latency depends on the shapes only. Goal:
//! under 5 ms at p99. Run with `cargo bench -p tactalign-models --bench policy_step`.

use std::time::Instant;

use burn::tensor::Device;
use tactalign_data::Preset;
use tactalign_data::preprocess::Windows;
use tactalign_data::recording::Frame;
use tactalign_data::recording::{DatasetSpec, Embodiment, Finger, SensorLayout};
use tactalign_data::task::Task;
use tactalign_models::align::flow::{Flow, FlowConfig, FlowSpec, Scaling};
use tactalign_models::encoder::{Encoder, EncoderConfig, EncoderSpec};
use tactalign_models::norm::Standardizer;
use tactalign_models::policy::runner::PolicyRunner;
use tactalign_models::policy::{Policy, PolicyConfig, PolicyNorm, PolicySpec, Variant};

/// The allocator of the `tactalign` binary.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

const ITERS: usize = 2000;

fn identity(width: usize) -> Standardizer {
    Standardizer { mean: vec![0.0; width], std: vec![1.0; width] }
}

fn encoder(embodiment: Embodiment, sensor: SensorLayout, device: &Device) -> Encoder {
    let data = DatasetSpec { embodiment, fps: embodiment.default_fps(), sensor, action_names: Vec::new() };
    let spec = EncoderSpec::untrained(&data, EncoderConfig::preset(Preset::Default));
    let channels = spec.layout.taxels * 3;
    Encoder::init(spec, identity(channels), device)
}

fn percentiles(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (ms[ms.len() / 2], ms[(ms.len() * 99) / 100])
}

fn main() {
    let device = Device::flex();
    let task = Task::Pivoting;
    let skin = SensorLayout::skin();
    let robot_encoder = encoder(Embodiment::Robot, skin.clone(), &device);
    let glove_encoder = encoder(Embodiment::Human, SensorLayout::glove(), &device);
    let d = robot_encoder.latent_dim();
    let action = task.action_names();
    let spec = PolicySpec {
        task: task.spec(),
        variant: Variant::Full,
        action_names: action.clone(),
        // Four fingertips (lid closing's inputs; pivoting reads the index alone).
        fingers: Finger::ALL.to_vec(),
        latent_dim: d,
        proprio_dim: 15,
        wrist_shift: [0.0, 0.0, 0.0, 1.0],
        human_pace: 1.0,
        robot_encoder: None,
        robot_sensor: Some(skin),
        robot_fps: Embodiment::Robot.default_fps(),
        inputs: Vec::new(),
        samples: Default::default(),
        policy: PolicyConfig::preset(Preset::Default),
    };
    let norm = PolicyNorm { proprio: identity(15), tactile: Some(identity(d)), action: identity(action.len()) };
    let policy = Policy::init(spec, norm, &device);
    let flow_cfg = FlowConfig::preset(Preset::Default);
    let steps = flow_cfg.euler_steps;
    let flow_spec = FlowSpec { latent_dim: d, inputs: Default::default(), n_pairs: 0, reflow_of: None, flow: flow_cfg };
    let flow = Flow::init(flow_spec, Scaling::same(identity(d)), &device);

    // Robot path: a fresh queue every time, so every call runs encoder and policy.
    let baseline = vec![100.0; 4 * 30 * 3];
    let mut runner = match PolicyRunner::new(&policy, Some(&robot_encoder), &baseline) {
        Ok(r) => r,
        Err(e) => return eprintln!("{e}"),
    };
    let frame = Frame {
        tactile: (0..360).map(|i| 100.0 + (i % 17) as f32).collect(),
        fingertip_pos: vec![0.05; 12],
        wrist_pose: [0.0, 0.0, 0.2, 0.0, 0.1, 0.0],
        object_pose: [f32::NAN; 6],
        force: vec![f32::NAN; 12],
    };
    let mut robot_ms = Vec::with_capacity(ITERS);
    for i in 0..ITERS + 50 {
        runner.reset(&baseline);
        let start = Instant::now();
        if let Err(e) = runner.step(&frame) {
            return eprintln!("{e}");
        }
        if i >= 50 {
            robot_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }

    let (p50, p99) = percentiles(robot_ms);
    println!(
        "policy_step robot (skin frame -> 4 windows -> encoder -> ACT): p50 {p50:.2} ms, p99 {p99:.2} ms ({ITERS} steps)"
    );

    // Human path: glove windows -> encoder -> flow -> policy, with the flow's own
    // step count and with the 4-step fast path.
    let mut windows = Windows::new(3, 3);
    windows.values = (0..4 * 9).map(|i| 500.0 + 40.0 * i as f32).collect();
    let proprio = vec![0.05; 15];
    // Where the hand is in action space: the index fingertip and the wrist rotation.
    let current = [&proprio[3..6], &proprio[12..15]].concat();
    for steps in [steps, 4] {
        let mut human_ms = Vec::with_capacity(ITERS / 4);
        for i in 0..ITERS / 4 + 10 {
            let start = Instant::now();
            let latents = glove_encoder.encode_windows(&windows);
            let aligned = flow.align_values(&latents, steps);
            let chunk = policy.act(&proprio, Some(&aligned), &current);
            if i >= 10 {
                human_ms.push(start.elapsed().as_secs_f64() * 1e3);
            }
            std::hint::black_box(chunk);
        }
        let (p50, p99) = percentiles(human_ms);
        println!(
            "policy_step human (4 glove windows -> encoder -> flow, {steps} Euler steps -> ACT): p50 {p50:.2} ms, p99 {p99:.2} ms ({} steps)",
            ITERS / 4
        );
    }
}
