//! Closed-loop rollouts of a policy in the benchmark (SPEC 1.7, the figures of
//! `report/policy.json`).
//!
//! Each rollout resets the task's environment with an object and a seed (the
//! robot hand at the demonstrations' start pose, a fresh skin session), then runs
//! the policy through [`PolicyRunner`] at the task's control rate for the scene's
//! time limit; success is the scene's test at the end. Seeds depend only on the
//! object and the rollout number, so every variant meets the same initial
//! conditions.

use serde::{Deserialize, Serialize};
use tactalign_data::recording::ObjectCategory;
use tactalign_sim::env::{Env, Frame};
use tactalign_sim::objects::{ObjectSpec, objects_of};
use tactalign_sim::tasks::Task;

use crate::encoder::Encoder;
use crate::error::{ModelError, Result};
use crate::policy::runner::PolicyRunner;
use crate::policy::{Policy, Variant};

/// What one rollout did, one entry per control step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RolloutTrace {
    /// Time, seconds.
    pub t_s: Vec<f32>,
    /// Index fingertip position, metres.
    pub index_pos: Vec<[f32; 3]>,
    /// Object position (m) and rotation vector (rad).
    pub object_pose: Vec<[f32; 6]>,
    /// Norm of each fingertip's baseline-removed skin values, counts, `[K]`.
    pub tactile_norm: Vec<Vec<f32>>,
}

/// One rollout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// The object.
    pub object: String,
    /// Its category.
    pub category: ObjectCategory,
    /// The environment's seed.
    pub seed: u64,
    /// Whether the task's success test passed at the end.
    pub success: bool,
    /// What happened.
    pub trace: RolloutTrace,
}

/// Successes on one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectResult {
    /// The object.
    pub object: String,
    /// Its category.
    pub category: ObjectCategory,
    /// Rollouts run.
    pub rollouts: usize,
    /// Rollouts that succeeded.
    pub successes: usize,
    /// `successes / rollouts`.
    pub success_rate: f64,
}

/// A policy's evaluation on every object of its task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyEvaluation {
    /// The task.
    pub task: Task,
    /// The variant.
    pub variant: Variant,
    /// Per object, seen-by-both first.
    pub objects: Vec<ObjectResult>,
    /// The first success and the first failure, for plots.
    pub examples: Vec<Rollout>,
}

fn env_error(e: &tactalign_sim::env::EnvError) -> ModelError {
    ModelError::Observation { field: "action", reason: e.to_string() }
}

fn record(trace: &mut RolloutTrace, env: &Env, frame: &Frame, baseline: &[f32], fingers: usize) {
    trace.t_s.push(env.time_s() as f32);
    let index = &frame.fingertip_pos[3..6];
    trace.index_pos.push([index[0], index[1], index[2]]);
    trace.object_pose.push(env.object_pose());
    let per_finger = baseline.len() / fingers.max(1);
    let norms = (0..fingers)
        .map(|k| {
            let range = k * per_finger..(k + 1) * per_finger;
            frame.tactile[range.clone()].iter().zip(&baseline[range]).map(|(v, b)| (v - b).powi(2)).sum::<f32>().sqrt()
        })
        .collect();
    trace.tactile_norm.push(norms);
}

/// Runs `policy` once on `object` with environment seed `seed`.
pub fn rollout(policy: &Policy, encoder: Option<&Encoder>, object: &ObjectSpec, seed: u64) -> Result<Rollout> {
    let task = policy.spec.task;
    let mut env = Env::reset(task, object, seed).map_err(|e| env_error(&e))?;
    let baseline = env.baseline().to_vec();
    let mut runner = PolicyRunner::new(policy, encoder, &baseline)?;
    let mut trace = RolloutTrace::default();
    let first = env.observe();
    runner.observe(&first)?;
    let fingers = first.fingertip_pos.len() / 3;
    record(&mut trace, &env, &first, &baseline, fingers);
    let steps = (env.time_limit_s() * f64::from(task.control_hz())).round() as usize;
    for _ in 0..steps {
        let action = runner.next_action()?;
        let frames = env.step(&action).map_err(|e| env_error(&e))?;
        for frame in &frames {
            runner.observe(frame)?;
        }
        if let Some(last) = frames.last() {
            record(&mut trace, &env, last, &baseline, fingers);
        }
    }
    Ok(Rollout { object: object.name.into(), category: object.category, seed, success: env.success(), trace })
}

/// The scripted robot demonstrator in the same closed loop (the reference a
/// policy is measured against): it reads the fingertips' contacts, and once done
/// holds its last command until the time limit.
pub fn rollout_expert(task: Task, object: &ObjectSpec, seed: u64) -> Result<Rollout> {
    let mut env = Env::reset(task, object, seed).map_err(|e| env_error(&e))?;
    let baseline = env.baseline().to_vec();
    let mut trace = RolloutTrace::default();
    let first = env.observe();
    let fingers = first.fingertip_pos.len() / 3;
    record(&mut trace, &env, &first, &baseline, fingers);
    let mut last = None;
    let steps = (env.time_limit_s() * f64::from(task.control_hz())).round() as usize;
    for _ in 0..steps {
        let action = match env.expert_action() {
            Some(a) => last.insert(a).clone(),
            None => last.clone().unwrap_or_default(),
        };
        let frames = env.step(&action).map_err(|e| env_error(&e))?;
        if let Some(frame) = frames.last() {
            record(&mut trace, &env, frame, &baseline, fingers);
        }
    }
    Ok(Rollout { object: object.name.into(), category: object.category, seed, success: env.success(), trace })
}

/// The seed of rollout `i` on the `o`-th object of the task.
pub fn rollout_seed(seed: u64, o: usize, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add((o * 1000 + i) as u64)
}

/// `rollouts` rollouts of `policy` on every object of its task; `progress(done,
/// total)` after each.
pub fn evaluate_policy(
    policy: &Policy,
    encoder: Option<&Encoder>,
    rollouts: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<PolicyEvaluation> {
    let (objects, examples) = evaluate(policy.spec.task, rollouts, seed, progress, &mut |object, seed| {
        rollout(policy, encoder, object, seed)
    })?;
    Ok(PolicyEvaluation { task: policy.spec.task, variant: policy.spec.variant, objects, examples })
}

/// [`rollout_expert`] on every object of `task`, seeded as [`evaluate_policy`].
pub fn evaluate_expert(
    task: Task,
    rollouts: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<ObjectResult>> {
    Ok(evaluate(task, rollouts, seed, progress, &mut |object, seed| rollout_expert(task, object, seed))?.0)
}

type RolloutFn<'a> = dyn FnMut(&ObjectSpec, u64) -> Result<Rollout> + 'a;

fn evaluate(
    task: Task,
    rollouts: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
    run: &mut RolloutFn<'_>,
) -> Result<(Vec<ObjectResult>, Vec<Rollout>)> {
    let objects: Vec<&ObjectSpec> = objects_of(task).collect();
    let total = objects.len() * rollouts;
    let mut results = Vec::new();
    let mut examples: Vec<Rollout> = Vec::new();
    for (o, object) in objects.iter().enumerate() {
        let mut successes = 0;
        for i in 0..rollouts {
            let r = run(object, rollout_seed(seed, o, i))?;
            successes += usize::from(r.success);
            if !examples.iter().any(|e| e.success == r.success) {
                examples.push(r);
            }
            progress(o * rollouts + i + 1, total);
        }
        results.push(ObjectResult {
            object: object.name.into(),
            category: object.category,
            rollouts,
            successes,
            success_rate: successes as f64 / rollouts.max(1) as f64,
        });
    }
    Ok((results, examples))
}
