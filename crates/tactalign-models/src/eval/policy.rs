//! Closed-loop rollouts of a policy in the benchmark (SPEC 1.7, the figures of
//! `report/policy.json`).
//!
//! Each rollout resets the task's environment with an object and a seed (the
//! robot hand at the demonstrations' start pose, a fresh skin session), then runs
//! the policy through [`PolicyRunner`] at the task's control rate for the scene's
//! time limit; success is the scene's test at the end. Seeds depend only on the
//! object and the rollout number, so every variant meets the same initial
//! conditions.
//!
//! [`open_loop`] measures a policy without closing the loop: recorded robot
//! demonstrations are replayed frame by frame through the same [`PolicyRunner`],
//! and at every control period the chunk it predicts is compared with the actions
//! the demonstrator took next, per chunk step, beside the error of holding still
//! (the size of the demonstrator's motion over those steps).

use std::path::Path;

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};
use tactalign_data::preprocess::{process_frame_in_place, touch_norm};
use tactalign_data::recording::{Dataset, Embodiment, FrameArray, ObjectCategory};
use tactalign_data::task::{ActionSpace, Task};
use tactalign_sim::env::{Env, Frame, ROBOT_FPS};
use tactalign_sim::objects::{ObjectSpec, objects_of};
use tactalign_sim::tasks::light_bulb::{SEAT_TURN_RAD, turned_in};

use crate::encoder::Encoder;
use crate::error::{ModelError, Result};
use crate::policy::data::frame_stride;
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
    /// How far the task has come at each step, for a task whose scene counts it other
    /// than by the object's pose (the light bulb: turns).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<Progress>,
}

/// A task's own measure of how far it has come, one value per control step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// What is counted, with its unit (`"turned in [turns]"`).
    pub label: String,
    /// Its value at each step.
    pub values: Vec<f32>,
    /// The value at which the task is done.
    pub goal: f32,
}

impl Progress {
    /// The progress of `task` along `poses` (object position and rotation vector per
    /// step), if its scene counts one.
    fn of(task: Task, poses: &[[f32; 6]]) -> Option<Self> {
        (task == Task::LightBulb).then(|| Progress {
            label: "turned in [turns]".into(),
            values: turned_in(poses),
            goal: SEAT_TURN_RAD / std::f32::consts::TAU,
        })
    }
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

impl Rollout {
    /// The rollout of `task` on `object` that ended as `success`, its trace completed
    /// with the task's progress.
    fn finish(object: &ObjectSpec, seed: u64, success: bool, mut trace: RolloutTrace, task: Task) -> Self {
        trace.progress = Progress::of(task, &trace.object_pose);
        Self { object: object.name.into(), category: object.category, seed, success, trace }
    }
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

/// Runs `policy` once on `object` with environment seed `seed`, with temporal
/// ensembling of weight decay `ensemble` if given
/// ([`PolicyRunner::with_temporal_ensemble`]).
pub fn rollout(
    policy: &Policy,
    encoder: Option<&Encoder>,
    object: &ObjectSpec,
    seed: u64,
    ensemble: Option<f32>,
) -> Result<Rollout> {
    run_rollout(policy, encoder, object, seed, ensemble, None)
}

/// What [`rollout_watched`] shows of a rollout as it runs.
#[derive(Debug, Clone, Copy)]
pub enum Watch<'a> {
    /// Frame `t` (at the robot's 100 fps from the start) as the environment produced
    /// it, the true object pose included, and the skin's session baseline.
    Frame {
        /// Frame index.
        t: usize,
        /// The frame.
        frame: &'a Frame,
        /// The session's skin baseline `[K * n * 3]`.
        baseline: &'a [f32],
    },
    /// The control step at frame `t`: the chunk `(C, A)` row-major the policy
    /// predicts from the frames so far, and the action `[A]` it commands.
    Step {
        /// Frame index.
        t: usize,
        /// The predicted chunk.
        chunk: &'a [f32],
        /// The commanded action.
        action: &'a [f32],
    },
}

/// [`rollout`], showing `watch` every frame and every control step (the chunk
/// costs one more forward pass a step).
pub fn rollout_watched(
    policy: &Policy,
    encoder: Option<&Encoder>,
    object: &ObjectSpec,
    seed: u64,
    ensemble: Option<f32>,
    watch: &mut dyn FnMut(Watch<'_>),
) -> Result<Rollout> {
    run_rollout(policy, encoder, object, seed, ensemble, Some(watch))
}

/// The benchmark task `policy` was trained for, the one its rollouts run in: closed
/// loops exist for the benchmark's four tasks only, at the simulated robot's frame rate.
pub fn benchmark_task(policy: &Policy) -> Result<Task> {
    let spec = &policy.spec;
    let Some(task) = spec.task.benchmark() else {
        let names: Vec<&str> = Task::ALL.iter().map(|t| t.name()).collect();
        return Err(ModelError::config(
            "task",
            &spec.task.name,
            format!(
                "closed-loop rollouts exist for the benchmark's tasks only ({}, with their own action spaces and \
                 control rates); `eval-policy --open-loop --data DIR` measures its action error on recorded \
                 demonstrations",
                names.join(", ")
            ),
        ));
    };
    if spec.robot_fps != ROBOT_FPS {
        return Err(ModelError::config(
            "robot_fps",
            spec.robot_fps,
            format!(
                "the benchmark's robot runs at {ROBOT_FPS} fps; this policy was trained on another robot's recordings"
            ),
        ));
    }
    Ok(task)
}

fn run_rollout(
    policy: &Policy,
    encoder: Option<&Encoder>,
    object: &ObjectSpec,
    seed: u64,
    ensemble: Option<f32>,
    mut watch: Option<&mut dyn FnMut(Watch<'_>)>,
) -> Result<Rollout> {
    let task = benchmark_task(policy)?;
    let mut env = Env::reset(task, object, seed).map_err(|e| env_error(&e))?;
    let baseline = env.baseline().to_vec();
    let mut runner = PolicyRunner::new(policy, encoder, &baseline)?;
    if let Some(m) = ensemble {
        runner = runner.with_temporal_ensemble(m)?;
    }
    let mut trace = RolloutTrace::default();
    let first = env.observe();
    runner.observe(&first)?;
    let fingers = first.fingertip_pos.len() / 3;
    record(&mut trace, &env, &first, &baseline, fingers);
    let mut t = 0;
    if let Some(watch) = watch.as_mut() {
        watch(Watch::Frame { t, frame: &first, baseline: &baseline });
    }
    let steps = (env.time_limit_s() * f64::from(task.control_hz())).round() as usize;
    for _ in 0..steps {
        let chunk = if watch.is_some() { runner.chunk()? } else { Vec::new() };
        let action = runner.next_action()?;
        if let Some(watch) = watch.as_mut() {
            watch(Watch::Step { t, chunk: &chunk, action: &action });
        }
        let frames = env.step(&action).map_err(|e| env_error(&e))?;
        for frame in &frames {
            runner.observe(frame)?;
            t += 1;
            if let Some(watch) = watch.as_mut() {
                watch(Watch::Frame { t, frame, baseline: &baseline });
            }
        }
        if let Some(last) = frames.last() {
            record(&mut trace, &env, last, &baseline, fingers);
        }
    }
    Ok(Rollout::finish(object, seed, env.success(), trace, task))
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
    Ok(Rollout::finish(object, seed, env.success(), trace, task))
}

/// The seed of rollout `i` on the `o`-th object of the task.
pub fn rollout_seed(seed: u64, o: usize, i: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add((o * 1000 + i) as u64)
}

/// Which rollouts to run: `rollouts` per object of the given categories, seeded
/// by `seed` ([`rollout_seed`]).
#[derive(Debug, Clone, Copy)]
pub struct RolloutPlan<'a> {
    /// Rollouts per object.
    pub rollouts: usize,
    /// Seed of the initial conditions.
    pub seed: u64,
    /// Object categories rolled out (all three for the paper's tables).
    pub categories: &'a [ObjectCategory],
    /// Temporal ensembling's weight decay, if on (policies only; the scripted
    /// demonstrator ignores it).
    pub temporal_ensemble: Option<f32>,
}

/// [`RolloutPlan::rollouts`] rollouts of `policy` on every object of its task in
/// the plan's categories; `progress(done, total)` after each.
pub fn evaluate_policy(
    policy: &Policy,
    encoder: Option<&Encoder>,
    plan: RolloutPlan<'_>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<PolicyEvaluation> {
    let task = benchmark_task(policy)?;
    let (objects, examples) = evaluate(task, plan, progress, &mut |object, seed| {
        rollout(policy, encoder, object, seed, plan.temporal_ensemble)
    })?;
    Ok(PolicyEvaluation { task, variant: policy.spec.variant, objects, examples })
}

/// [`rollout_expert`] on the plan's objects of `task`, seeded as [`evaluate_policy`].
pub fn evaluate_expert(
    task: Task,
    plan: RolloutPlan<'_>,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<ObjectResult>> {
    Ok(evaluate(task, plan, progress, &mut |object, seed| rollout_expert(task, object, seed))?.0)
}

type RolloutFn<'a> = dyn FnMut(&ObjectSpec, u64) -> Result<Rollout> + 'a;

fn evaluate(
    task: Task,
    plan: RolloutPlan<'_>,
    progress: &mut dyn FnMut(usize, usize),
    run: &mut RolloutFn<'_>,
) -> Result<(Vec<ObjectResult>, Vec<Rollout>)> {
    let RolloutPlan { rollouts, seed, categories, .. } = plan;
    // Object numbers `o` count every object of the task, so that a category's
    // rollouts have the same seeds whichever categories are run.
    let objects: Vec<(usize, &ObjectSpec)> =
        objects_of(task).enumerate().filter(|(_, o)| categories.contains(&o.category)).collect();
    let total = objects.len() * rollouts;
    let mut results = Vec::new();
    let mut examples: Vec<Rollout> = Vec::new();
    for (n, &(o, object)) in objects.iter().enumerate() {
        let mut successes = 0;
        for i in 0..rollouts {
            let r = run(object, rollout_seed(seed, o, i))?;
            successes += usize::from(r.success);
            if !examples.iter().any(|e| e.success == r.success) {
                examples.push(r);
            }
            progress(n * rollouts + i + 1, total);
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

/// Errors of predicted actions per chunk step, summed with their counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StepErrors {
    /// Per chunk step `j`: mean distance between the predicted and the recorded
    /// position targets, millimetres (wrist tasks: the index fingertip; fingertip
    /// actions: the mean over the fingertips; empty for other actions).
    pub position_mm: Vec<f64>,
    /// Per chunk step: mean angle between the predicted and the recorded wrist
    /// rotations, radians (wrist tasks only).
    pub rotation_rad: Vec<f64>,
    /// Per chunk step, for actions that are neither positions nor the wrist
    /// ([`ActionSpace::Other`]): mean Euclidean distance between the predicted and
    /// the recorded actions, in their own units.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub distance: Vec<f64>,
    /// Per chunk step: predictions compared (steps past an episode's end are not).
    pub count: Vec<usize>,
}

impl StepErrors {
    fn new(chunk: usize, space: &ActionSpace) -> Self {
        let sized = |on: bool| if on { vec![0.0; chunk] } else { Vec::new() };
        let other = *space == ActionSpace::Other;
        Self {
            position_mm: sized(!other),
            rotation_rad: sized(space.has_wrist()),
            distance: sized(other),
            count: vec![0; chunk],
        }
    }

    fn add(&mut self, j: usize, space: &ActionSpace, predicted: &[f32], recorded: &[f32]) {
        let v = |a: &[f32]| Vec3::from_slice(a);
        let positions = 3 * space.fingers().len();
        if let Some(sum) = self.position_mm.get_mut(j) {
            let tips = predicted[..positions].chunks_exact(3).zip(recorded[..positions].chunks_exact(3));
            *sum += 1e3 * tips.map(|(p, r)| f64::from(v(p).distance(v(r)))).sum::<f64>() / (positions / 3) as f64;
        }
        if let Some(sum) = self.rotation_rad.get_mut(j) {
            let q = |a: &[f32]| Quat::from_scaled_axis(v(&a[3..6]));
            *sum += f64::from(q(predicted).angle_between(q(recorded)));
        }
        if let Some(sum) = self.distance.get_mut(j) {
            *sum += predicted.iter().zip(recorded).map(|(p, r)| f64::from(p - r).powi(2)).sum::<f64>().sqrt();
        }
        self.count[j] += 1;
    }

    fn finish(mut self) -> Self {
        for (j, &n) in self.count.iter().enumerate() {
            let n = n.max(1) as f64;
            for sum in [self.position_mm.get_mut(j), self.rotation_rad.get_mut(j), self.distance.get_mut(j)]
                .into_iter()
                .flatten()
            {
                *sum /= n;
            }
        }
        self
    }
}

/// A policy's open-loop action error on recorded demonstrations ([`open_loop`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenLoop {
    /// The task's name.
    pub task: String,
    /// The variant.
    pub variant: Variant,
    /// Episodes replayed.
    pub episodes: usize,
    /// Actions executed per chunk in rollouts (the steps that matter most).
    pub executed: usize,
    /// The policy's errors, every control period.
    pub policy: StepErrors,
    /// Holding still: the action at `t` for the whole chunk (the demonstrator's
    /// motion over `j` periods).
    pub hold: StepErrors,
    /// The policy's errors at control periods in contact (some fingertip's skin norm
    /// at or over the sensor's contact threshold).
    pub policy_contact: StepErrors,
    /// Holding still, in contact: the size of the corrective motions the
    /// demonstrator makes while touching (search, push regulation).
    pub hold_contact: StepErrors,
}

/// Replays the robot demonstrations of the policy's task in `dataset` (read from
/// `path`; held-out episodes, such as a benchmark of another seed) through a
/// [`PolicyRunner`] and compares the chunk it predicts at every control period
/// with the recorded actions (see the module docs).
pub fn open_loop(policy: &Policy, encoder: Option<&Encoder>, dataset: &Dataset, path: &Path) -> Result<OpenLoop> {
    let task = &policy.spec.task;
    let spec = dataset.spec();
    let refuse = |reason: String| Err(ModelError::Input { reason, path: path.into() });
    if spec.embodiment != Embodiment::Robot || spec.fps != policy.spec.robot_fps {
        return refuse(format!(
            "meta/info.json: open-loop replay needs robot recordings at the policy's {} fps, got {} at {} fps",
            policy.spec.robot_fps, spec.embodiment, spec.fps
        ));
    }
    if spec.action_names != policy.spec.action_names {
        return refuse(format!(
            "meta/info.json: action names {:?} are not the policy's {:?}",
            spec.action_names, policy.spec.action_names
        ));
    }
    let (chunk, a, space) = (policy.spec.policy.chunk, spec.action_dim(), &task.action);
    let stride = frame_stride(spec.fps, task.control_hz);
    let threshold = spec.sensor.contact_threshold;
    let per_finger = spec.sensor.values_per_finger();
    let mut out = OpenLoop {
        task: task.name.clone(),
        variant: policy.spec.variant,
        episodes: 0,
        executed: task.actions_per_chunk,
        policy: StepErrors::new(chunk, space),
        hold: StepErrors::new(chunk, space),
        policy_contact: StepErrors::new(chunk, space),
        hold_contact: StepErrors::new(chunk, space),
    };
    for (e, episode) in dataset.episodes().iter().enumerate().filter(|(_, e)| e.meta().task == task.name) {
        let Some(baseline) = episode.meta().session_baseline.as_deref() else {
            return refuse(format!("meta/episodes: episode {e} has no session_baseline"));
        };
        let mut runner = PolicyRunner::new(policy, encoder, baseline)?;
        let c = episode.columns();
        let row = |array: &FrameArray, t: usize| array.row(t).unwrap_or_default().to_vec();
        for (t, frame) in (0..episode.len()).map_while(|t| episode.frame(t).map(|f| (t, f))) {
            runner.observe(&frame).map_err(|err| ModelError::Input {
                reason: format!("episode {e} frame {t}: {err}"),
                path: path.into(),
            })?;
            if !t.is_multiple_of(stride) {
                continue;
            }
            let predicted = runner.chunk()?;
            let mut touch = frame.tactile.clone();
            process_frame_in_place(Embodiment::Robot, spec.sensor.clamp_abs, &mut touch, baseline);
            let contact = touch.chunks_exact(per_finger).any(|v| touch_norm(v) >= threshold);
            let now = row(&c.action, t);
            for j in 0..chunk {
                let Some(recorded) = c.action.row(t + j * stride) else { break };
                let guess = &predicted[j * a..(j + 1) * a];
                out.policy.add(j, space, guess, recorded);
                out.hold.add(j, space, &now, recorded);
                if contact {
                    out.policy_contact.add(j, space, guess, recorded);
                    out.hold_contact.add(j, space, &now, recorded);
                }
            }
        }
        out.episodes += 1;
    }
    if out.episodes == 0 {
        return refuse(format!("meta/episodes: no episode of task {task}"));
    }
    Ok(OpenLoop {
        policy: out.policy.finish(),
        hold: out.hold.finish(),
        policy_contact: out.policy_contact.finish(),
        hold_contact: out.hold_contact.finish(),
        ..out
    })
}
