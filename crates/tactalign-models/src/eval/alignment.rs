//! How far the flow carries glove latents towards the robot's (SPEC 1.7, the
//! latent-space part of `report/alignment.json`).
//!
//! In the latent space standardised by the robot latents' statistics, on
//! equal-size seeded subsamples (averaged over seeds):
//! `emd_before = EMD(H, R)`, `emd_after = EMD(g(H), R)`, the floor
//! `EMD(R_a, R_b)` between two disjoint robot subsamples,
//! `emd_reduction = 1 - after / before` and
//! `emd_gap_closed = (before - after) / (before - floor)`. Pair coverage is the
//! share of each side's latents that appear in at least one pseudo-pair.
//!
//! The same EMD on the 2-D embedding of the latent plots
//! ([`crate::eval::embedding`], UMAP by default: each subsample's H, g(H), R_a
//! and R_b embedded together), and, given force-labelled recordings of both
//! embodiments, the force probe across embodiments ([`force_transfer`]).

use std::collections::HashSet;
use std::path::Path;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tactalign_data::pairs::Pairs;
use tactalign_data::preprocess::WindowIndex;
use tactalign_data::recording::Dataset;

use crate::align::LatentMap;
use crate::align::baseline::{AffineMap, Baseline, BaselineMaps};
use crate::align::flow::Flow;
use crate::encoder::Encoder;
use crate::error::{ModelError, Result};
use crate::eval::embedding::{Method, embed};
use crate::eval::emd::emd;
use crate::eval::encoder::{self, EncoderEvalConfig};
use crate::eval::{MeanStd, mean_std_3};
use crate::latents::Latents;
use crate::norm::Standardizer;
use crate::probe::{ProbeLoss, fit_probe, predict};

/// Share of each side's latents used by at least one pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairCoverage {
    /// Human latents in a pair / all human latents.
    pub human: f64,
    /// Robot latents in a pair / all robot latents.
    pub robot: f64,
}

/// EMD on the 2-D embedding (unit-box coordinates), mean over the subsamples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Emd2d {
    /// How the sets were embedded (each subsample's H, g(H), R_a and R_b together).
    #[serde(default)]
    pub embedding: Method,
    /// `EMD(H, R)`.
    pub before: f64,
    /// `EMD(g(H), R)`.
    pub after: f64,
    /// `EMD(R_a, R_b)`.
    pub floor: f64,
    /// `1 - after / before`.
    pub reduction: f64,
    /// `1 - after / before` of each seeded subsample on its own, in seed order:
    /// how much the figure moves with the subsample and its layout.
    #[serde(default)]
    pub subsample_reductions: Vec<f64>,
}

impl Emd2d {
    /// The figures of `[before, after, floor]` means, with their reduction.
    pub fn new(embedding: Method, [before, after, floor]: [f64; 3], subsample_reductions: Vec<f64>) -> Self {
        Self { embedding, before, after, floor, reduction: 1.0 - after / before, subsample_reductions }
    }

    /// The smallest and largest of [`Emd2d::subsample_reductions`], if any.
    pub fn subsample_span(&self) -> Option<(f64, f64)> {
        let r = &self.subsample_reductions;
        (!r.is_empty()).then(|| r.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x))))
    }
}

/// The force probe across embodiments: L1 error per axis (Fx, Fy, Fz, newtons),
/// mean and std over seeded probe runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceL1 {
    /// Probe on held-out robot latents.
    pub r2r: MeanStd<[f64; 3]>,
    /// The same probe on raw glove latents, `D(h)`.
    pub h2r_raw: MeanStd<[f64; 3]>,
    /// The same probe on aligned glove latents, `D(g(h))`.
    pub h2r_aligned: MeanStd<[f64; 3]>,
    /// `1 - h2r_aligned / h2r_raw` per axis, on the means.
    pub h2r_reduction: [f64; 3],
    /// Robot samples training the probe.
    pub n_robot_train: usize,
    /// Held-out robot samples.
    pub n_robot_test: usize,
    /// Glove samples (none trains the probe).
    pub n_human: usize,
}

/// The latent-space alignment figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignmentReport {
    /// `EMD(H, R)`.
    pub emd_before: f64,
    /// `EMD(g(H), R)`.
    pub emd_after: f64,
    /// `EMD(R_a, R_b)`.
    pub emd_floor: f64,
    /// `1 - emd_after / emd_before`.
    pub emd_reduction: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
    /// Points per side in each subsample.
    pub n_samples: usize,
    /// Seeded subsamples averaged.
    pub n_seeds: usize,
    /// Pseudo-pairs after filtering.
    pub n_pairs: usize,
    /// Which share of each side the pairs use.
    pub pair_coverage: PairCoverage,
    /// The same EMD on the 2-D embedding.
    pub emd_2d: Emd2d,
    /// The force probe across embodiments, where force-labelled recordings were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_l1: Option<ForceL1>,
    /// The same figures for a flow trained on the oracle coupling, where given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle: Option<Oracle>,
    /// The latent-space EMD with fewer Euler steps, where measured.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub euler_steps: Vec<StepsRow>,
    /// The same figures for the maps that use no pairs, where measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baselines: Option<Baselines>,
}

/// A baseline "matches" the flow on a figure when it is within this share of the
/// flow's figure or better (the reports list every such figure).
pub const TIE_MARGIN: f64 = 0.05;

/// The no-pair baselines' figures (SPEC 1.7), on the flow's subsamples and probes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Baselines {
    /// Per-dimension moment matching.
    pub moment_matching: BaselineFigures,
    /// The optimal-transport map between the two Gaussians.
    pub gaussian_ot: BaselineFigures,
}

impl Baselines {
    /// Both with their kind, in [`Baseline::ALL`]'s order.
    pub fn all(&self) -> [(Baseline, &BaselineFigures); 2] {
        [(Baseline::MomentMatching, &self.moment_matching), (Baseline::GaussianOt, &self.gaussian_ot)]
    }

    /// Both, mutably, in [`Baseline::ALL`]'s order.
    pub fn all_mut(&mut self) -> [&mut BaselineFigures; 2] {
        [&mut self.moment_matching, &mut self.gaussian_ot]
    }
}

/// One baseline's alignment figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineFigures {
    /// `EMD(b(H), R)` in latent space (the report's `emd_before` and floor hold).
    pub emd_after: f64,
    /// `1 - emd_after / emd_before`.
    pub emd_reduction: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
    /// The 2-D EMD: each subsample's H, b(H), R_a and R_b embedded together, as the
    /// flow's.
    pub emd_2d: Emd2d,
    /// The force probe on glove latents carried by the baseline, `D(b(h))`, newtons
    /// per axis, where force-labelled recordings were given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_l1: Option<MeanStd<[f64; 3]>>,
    /// The figures on which the baseline matches or beats the flow (within
    /// [`TIE_MARGIN`]): `emd`, `emd_2d`, `force_fx`, `force_fy`, `force_fz`.
    #[serde(default)]
    pub matches_flow: Vec<String>,
}

impl AlignmentReport {
    /// Fills each baseline's [`BaselineFigures::matches_flow`] from the figures
    /// measured so far (call it after the force probe).
    pub fn mark_ties(&mut self) {
        let (emd, red_2d) = (self.emd_after, self.emd_2d.reduction);
        let force = self.force_l1.as_ref().map(|f| f.h2r_aligned.mean);
        let Some(baselines) = self.baselines.as_mut() else { return };
        for b in baselines.all_mut() {
            let mut ties = Vec::new();
            if b.emd_after <= emd * (1.0 + TIE_MARGIN) {
                ties.push("emd".to_string());
            }
            if b.emd_2d.reduction >= red_2d - TIE_MARGIN * red_2d.abs() {
                ties.push("emd_2d".to_string());
            }
            if let (Some(flow), Some(ours)) = (force, b.force_l1.as_ref()) {
                for (axis, name) in ["force_fx", "force_fy", "force_fz"].iter().enumerate() {
                    if ours.mean[axis] <= flow[axis] * (1.0 + TIE_MARGIN) {
                        ties.push((*name).to_string());
                    }
                }
            }
            b.matches_flow = ties;
        }
    }
}

/// The ceiling: a flow trained on the oracle coupling (glove and robot samples
/// paired by ground-truth force), on the same subsamples and force probes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Oracle {
    /// Pairs the oracle flow was trained on.
    pub n_pairs: usize,
    /// `EMD(g_oracle(H), R)`.
    pub emd_after: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
    /// The force probe on glove latents carried by the oracle flow.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force_l1: Option<OracleForce>,
}

/// The force probe's error through the oracle flow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OracleForce {
    /// `D(g_oracle(h))`, newtons per axis.
    pub h2r_aligned: MeanStd<[f64; 3]>,
}

/// The latent plots' points: the first subsample, standardised by the robot
/// latents, `(n, d)` each, and how the plots embed them in 2-D.
#[derive(Debug, Clone)]
pub struct Embedded {
    /// The robot latents' standardisation, applied before embedding.
    pub standardizer: Standardizer,
    /// How the sets are embedded in 2-D.
    pub method: Method,
    /// Glove latents.
    pub human: Vec<f32>,
    /// Robot latents.
    pub robot: Vec<f32>,
    /// Aligned glove latents.
    pub aligned: Vec<f32>,
    /// Rows of the glove latents in the subsample (for the flow's path).
    pub human_rows: Vec<usize>,
    /// Glove latents carried by each baseline, where measured.
    pub baselines: Vec<(Baseline, Vec<f32>)>,
}

impl Embedded {
    /// Unit-box coordinates `(n_i, 2)` of the standardised sets `(n_i, d)`
    /// embedded together.
    pub fn embed(&self, sets: &[&[f32]]) -> Vec<Vec<f32>> {
        embed(sets, self.standardizer.mean.len(), self.method)
    }
}

/// How the EMD figures are sampled: `seeds` subsamples of `samples` latents per
/// side, embedded in 2-D with `embedding`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Subsamples {
    /// Latents per side in each subsample (at most the glove set and half the robot set).
    pub samples: usize,
    /// Seeded subsamples averaged.
    pub seeds: usize,
    /// How each subsample is embedded in 2-D.
    pub embedding: Method,
}

/// Alignment figures for human latents `human` carried by `flow` (its own step
/// count) and robot latents `robot`, with the latent plots' points, and the same
/// figures for `baselines` on the same subsamples. Only the subsampled glove
/// latents are aligned. `force_l1` is left empty (see [`force_transfer`]).
pub fn evaluate_alignment(
    human: &Latents,
    robot: &Latents,
    pairs: &Pairs,
    flow: &Flow,
    baselines: Option<&BaselineMaps>,
    protocol: Subsamples,
) -> Result<(AlignmentReport, Embedded)> {
    let Subsamples { samples, seeds, embedding: method } = protocol;
    let d = robot.dim;
    if human.dim != d || flow.spec.latent_dim != d {
        let dims = format!("glove {}, robot {d}, flow {}", human.dim, flow.spec.latent_dim);
        return Err(ModelError::config("latent_dim", dims, "must agree"));
    }
    let n = samples.min(human.len()).min(robot.len() / 2);
    if n == 0 || seeds == 0 {
        return Err(ModelError::config("samples", n, "needs at least one sample per side and one seed"));
    }
    let std = Standardizer::fit(&robot.values, d, 1e-6);
    let (h, r) = (std.apply(&human.values), std.apply(&robot.values));
    let maps: Vec<&AffineMap> = baselines.map(|b| b.all().to_vec()).unwrap_or_default();
    let pick = |values: &[f32], rows: &[usize]| pick_rows(values, d, rows);
    let align = |rows: &[usize]| std.apply(&flow.align_values(&pick(&human.values, rows), flow.spec.flow.euler_steps));
    // One subsample per seed, on every core.
    let measured: Vec<Subsample> = (0..seeds)
        .into_par_iter()
        .map(|seed| {
            let (h_rows, r_rows) = subsample(seed, human.len(), robot.len(), n);
            let sets = [pick(&h, &h_rows), align(&h_rows), pick(&r, &r_rows[..n]), pick(&r, &r_rows[n..2 * n])];
            let flat = embed(&sets.each_ref().map(Vec::as_slice), d, method);
            let mut emds = [[0.0; 3]; 2];
            let spaces = [(sets.each_ref().map(Vec::as_slice), d), ([0, 1, 2, 3].map(|i| flat[i].as_slice()), 2)];
            for (e, ([hs, gs, ra, rb], dim)) in emds.iter_mut().zip(spaces) {
                *e = [emd(hs, ra, dim)?, emd(gs, ra, dim)?, emd(rb, ra, dim)?];
            }
            // Each baseline on the same rows, embedded with H, R_a and R_b as the flow's g(H).
            let carried = maps
                .iter()
                .map(|m| {
                    let bs = std.apply(&m.apply(&pick(&human.values, &h_rows)));
                    let flat = embed(&[&sets[0], &bs, &sets[2], &sets[3]], d, method);
                    let [h2, b2, ra2, rb2] = [0, 1, 2, 3].map(|i| flat[i].as_slice());
                    let emds = [emd(&bs, &sets[2], d)?, emd(h2, ra2, 2)?, emd(b2, ra2, 2)?, emd(rb2, ra2, 2)?];
                    Ok((bs, emds))
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(Subsample { sets, human_rows: h_rows, emds, baselines: carried })
        })
        .collect::<Result<_>>()?;
    // Summed in seed order, so the figures do not depend on the core count.
    let mut sums = [[0.0; 3]; 2];
    for m in &measured {
        sums.iter_mut().flatten().zip(m.emds.iter().flatten()).for_each(|(sum, v)| *sum += v);
    }
    let subsample_reductions = measured.iter().map(|m| 1.0 - m.emds[1][1] / m.emds[1][0]).collect();
    let [[before, after, floor], [before_2d, after_2d, floor_2d]] = sums.map(|s| s.map(|v| v / seeds as f64));
    let coverage = |latents: &Latents, used: HashSet<WindowIndex>| {
        latents.index.iter().filter(|w| used.contains(w)).count() as f64 / latents.len().max(1) as f64
    };
    let report = AlignmentReport {
        emd_before: before,
        emd_after: after,
        emd_floor: floor,
        emd_reduction: 1.0 - after / before,
        emd_gap_closed: (before - after) / (before - floor),
        n_samples: n,
        n_seeds: seeds,
        n_pairs: pairs.pairs.len(),
        pair_coverage: PairCoverage {
            human: coverage(human, pairs.pairs.iter().map(|p| p.human).collect()),
            robot: coverage(robot, pairs.pairs.iter().map(|p| p.robot).collect()),
        },
        emd_2d: Emd2d::new(method, [before_2d, after_2d, floor_2d], subsample_reductions),
        force_l1: None,
        oracle: None,
        euler_steps: Vec::new(),
        baselines: baselines.map(|_| {
            let [moment_matching, gaussian_ot] =
                [0, 1].map(|i| baseline_figures(&measured, i, [before, floor], method));
            Baselines { moment_matching, gaussian_ot }
        }),
    };
    let Some(Subsample { sets: [hs, gs, ra, _], human_rows, baselines: carried, .. }) = measured.into_iter().next()
    else {
        return Err(ModelError::config("seeds", seeds, "must be at least 1"));
    };
    let baselines = Baseline::ALL.into_iter().zip(carried.into_iter().map(|(set, _)| set)).collect();
    let embedded = Embedded { standardizer: std, method, human: hs, robot: ra, aligned: gs, human_rows, baselines };
    Ok((report, embedded))
}

/// Baseline `i`'s figures over the subsamples, in seed order, given the flow's
/// latent-space `[before, floor]`.
fn baseline_figures(measured: &[Subsample], i: usize, [before, floor]: [f64; 2], method: Method) -> BaselineFigures {
    let n = measured.len().max(1) as f64;
    let mut sums = [0.0; 4];
    for m in measured {
        sums.iter_mut().zip(m.baselines[i].1).for_each(|(sum, v)| *sum += v);
    }
    let [after, before_2d, after_2d, floor_2d] = sums.map(|v| v / n);
    let subsample_reductions = measured.iter().map(|m| 1.0 - m.baselines[i].1[2] / m.baselines[i].1[1]).collect();
    BaselineFigures {
        emd_after: after,
        emd_reduction: 1.0 - after / before,
        emd_gap_closed: (before - after) / (before - floor),
        emd_2d: Emd2d::new(method, [before_2d, after_2d, floor_2d], subsample_reductions),
        force_l1: None,
        matches_flow: Vec::new(),
    }
}

/// One seeded subsample of [`evaluate_alignment`].
struct Subsample {
    /// `(n, d)` each, standardised: H, g(H), R_a, R_b.
    sets: [Vec<f32>; 4],
    /// Rows of the glove latents in it.
    human_rows: Vec<usize>,
    /// EMD(H, R_a), EMD(g(H), R_a), EMD(R_b, R_a): in latent space, then on
    /// the 2-D embedding.
    emds: [[f64; 3]; 2],
    /// Per baseline: b(H) `(n, d)` standardised, and EMD(b(H), R_a) in latent
    /// space, then EMD(H, R_a), EMD(b(H), R_a) and EMD(R_b, R_a) on its own 2-D
    /// embedding.
    baselines: Vec<(Vec<f32>, [f64; 4])>,
}

/// The `rows` of `(N, d)` row-major `values`, in order.
fn pick_rows(values: &[f32], d: usize, rows: &[usize]) -> Vec<f32> {
    rows.iter().flat_map(|&i| values[i * d..(i + 1) * d].iter().copied()).collect()
}

/// Subsample `seed`: `n` glove rows, and `2 n` robot rows (the first `n` are
/// `R_a`, the compared set, the rest `R_b`, the floor's second set).
fn subsample(seed: usize, humans: usize, robots: usize, n: usize) -> (Vec<usize>, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed as u64);
    let mut h_rows: Vec<usize> = (0..humans).collect();
    h_rows.shuffle(&mut rng);
    h_rows.truncate(n);
    let mut r_rows: Vec<usize> = (0..robots).collect();
    r_rows.shuffle(&mut rng);
    r_rows.truncate(2 * n);
    (h_rows, r_rows)
}

/// The latent-space EMD after alignment with `steps` Euler steps (the real-time
/// fast path trades steps for accuracy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepsRow {
    /// Euler steps.
    pub steps: usize,
    /// `EMD(g(H), R)`.
    pub emd_after: f64,
    /// `1 - emd_after / emd_before`.
    pub emd_reduction: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
}

/// [`AlignmentReport`]'s latent-space EMD with each step count of `steps`, on the
/// same subsamples as `report` (which gives the before and floor figures, and the
/// after figure at the flow's own step count).
pub fn euler_steps_sweep(
    flow: &Flow,
    human: &Latents,
    robot: &Latents,
    report: &AlignmentReport,
    steps: &[usize],
) -> Result<Vec<StepsRow>> {
    let (d, n) = (robot.dim, report.n_samples);
    let std = Standardizer::fit(&robot.values, d, 1e-6);
    let pick = |values: &[f32], rows: &[usize]| pick_rows(values, d, rows);
    // Per seed, on every core: the EMD after each step count but the flow's own.
    let per_seed: Vec<Vec<f64>> = (0..report.n_seeds)
        .into_par_iter()
        .map(|seed| {
            let (h_rows, r_rows) = subsample(seed, human.len(), robot.len(), n);
            let (hs, ra) = (pick(&human.values, &h_rows), std.apply(&pick(&robot.values, &r_rows[..n])));
            let own = flow.spec.flow.euler_steps;
            let emds = steps
                .iter()
                .map(|&k| if k == own { Ok(0.0) } else { emd(&std.apply(&flow.align_values(&hs, k)), &ra, d) });
            emds.collect()
        })
        .collect::<Result<_>>()?;
    // Summed in seed order.
    let mut after = vec![0.0; steps.len()];
    for emds in &per_seed {
        after.iter_mut().zip(emds).for_each(|(sum, v)| *sum += v / report.n_seeds as f64);
    }
    let (before, floor) = (report.emd_before, report.emd_floor);
    Ok(steps
        .iter()
        .zip(after)
        .map(|(&steps, a)| (steps, if steps == flow.spec.flow.euler_steps { report.emd_after } else { a }))
        .map(|(steps, a)| StepsRow {
            steps,
            emd_after: a,
            emd_reduction: 1.0 - a / before,
            emd_gap_closed: (before - a) / (before - floor),
        })
        .collect())
}

/// A force-labelled recording with the encoder of its embodiment.
pub struct ForceSet<'a> {
    /// The embodiment's encoder.
    pub encoder: &'a Encoder,
    /// The recording (the benchmark's force-plate set).
    pub dataset: &'a Dataset,
    /// Where it was read from (for errors).
    pub path: &'a Path,
}

/// The force-probe latents, for the force-coloured latent plot: `(N, d)` values
/// with `(N,)` ground-truth force magnitudes, newtons.
#[derive(Debug, Clone)]
pub struct ForceLatents {
    /// Robot latents of the robot recording.
    pub robot: Vec<f32>,
    /// `|F|` per robot row.
    pub robot_force: Vec<f32>,
    /// Glove latents of the glove recording.
    pub human: Vec<f32>,
    /// Their aligned copy.
    pub aligned: Vec<f32>,
    /// `|F|` per glove row.
    pub human_force: Vec<f32>,
}

/// What [`force_transfer`] measured.
#[derive(Debug, Clone)]
pub struct ForceTransfer {
    /// The report's `force_l1`.
    pub l1: ForceL1,
    /// H->R aligned through each of the further flows, in order.
    pub also: Vec<MeanStd<[f64; 3]>>,
    /// The latents the probes saw, for the plots.
    pub latents: ForceLatents,
}

/// The force probe across embodiments (SPEC 1.7; paper App. "Force Decoder"): an
/// MLP trained on frozen robot latents of the robot's force-labelled recording
/// (all but the last `test_share` of each episode's frames) to regress the
/// fingertip force, evaluated on the held-out robot latents (R->R), on raw glove
/// latents of the glove's recording (H->R raw) and on those latents carried by the
/// flow (H->R aligned). One run per seed; probes are trained under `work`
/// (replaced if present).
///
/// `also` are further maps (the oracle's flow, the baselines) measured with the
/// same probes: their H->R aligned errors come back in order.
pub fn force_transfer(
    robot: &ForceSet<'_>,
    human: &ForceSet<'_>,
    flow: &Flow,
    also: &[&dyn LatentMap],
    cfg: &EncoderEvalConfig,
    work: &Path,
) -> Result<ForceTransfer> {
    let device = robot.encoder.device();
    let r = encoder::samples(robot.encoder, robot.dataset, robot.path, cfg.test_share)?;
    let h = encoder::samples(human.encoder, human.dataset, human.path, cfg.test_share)?;
    let d = robot.encoder.latent_dim();
    if human.encoder.latent_dim() != d || flow.dim() != d || also.iter().any(|m| m.dim() != d) {
        let dims = format!("robot {d}, glove {}, flow {}", human.encoder.latent_dim(), flow.spec.latent_dim);
        return Err(ModelError::config("latent_dim", dims, "must agree"));
    }
    let r_latents = robot.encoder.encode_windows(&r.windows);
    let h_latents = human.encoder.encode_windows(&h.windows);
    // The glove latents through each map, the maps side by side.
    let maps: Vec<&dyn LatentMap> = std::iter::once(flow as &dyn LatentMap).chain(also.iter().copied()).collect();
    let mut carried: Vec<Vec<f32>> = maps.par_iter().map(|m| m.map_latents(&h_latents)).collect();
    let aligned = carried.remove(0);
    let (x_train, x_test) = (encoder::rows(&r_latents, d, &r.test, false), encoder::rows(&r_latents, d, &r.test, true));
    let (y_train, y_test) = (encoder::rows(&r.force, 3, &r.test, false), encoder::rows(&r.force, 3, &r.test, true));
    let standardizer = Standardizer::fit(&x_train, d, 1e-6);
    let mut inputs = vec![standardizer.apply(&x_test), standardizer.apply(&h_latents), standardizer.apply(&aligned)];
    let mut targets = vec![&y_test, &h.force, &h.force];
    for other in &carried {
        inputs.push(standardizer.apply(other));
        targets.push(&h.force);
    }
    if work.exists() {
        std::fs::remove_dir_all(work).map_err(ModelError::io("removing", work))?;
    }
    let mut runs: Vec<Vec<[f64; 3]>> = vec![Vec::new(); inputs.len()];
    for seed in 0..cfg.seeds {
        let data = [standardizer.apply(&x_train), y_train.clone()];
        let run = work.join(format!("force_seed{seed}"));
        let probe = fit_probe(&cfg.probe, d, 3, ProbeLoss::L2, data, seed as u64, &run, device)?;
        for ((x, target), out) in inputs.iter().zip(&targets).zip(&mut runs) {
            out.push(encoder::l1_per_axis(&predict(&probe, x, d, device), target));
        }
    }
    let mut scores = runs.iter().map(|r| mean_std_3(r));
    let mut next = || scores.next().ok_or_else(|| ModelError::config("seeds", cfg.seeds, "must be at least 1"));
    let (r2r, h2r_raw, h2r_aligned) = (next()?, next()?, next()?);
    let others: Vec<MeanStd<[f64; 3]>> = scores.collect();
    let h2r_reduction = [0, 1, 2].map(|a| 1.0 - h2r_aligned.mean[a] / h2r_raw.mean[a].max(1e-12));
    let magnitude = |f: &[f32]| f.chunks_exact(3).map(|v| v.iter().map(|x| x * x).sum::<f32>().sqrt()).collect();
    let report = ForceL1 {
        r2r,
        h2r_raw,
        h2r_aligned,
        h2r_reduction,
        n_robot_train: y_train.len() / 3,
        n_robot_test: y_test.len() / 3,
        n_human: h.force.len() / 3,
    };
    let latents = ForceLatents {
        robot: r_latents,
        robot_force: magnitude(&r.force),
        human: h_latents,
        aligned,
        human_force: magnitude(&h.force),
    };
    Ok(ForceTransfer { l1: report, also: others, latents })
}

/// The force probe across embodiments of [`measure_alignment`]: both force-labelled
/// recordings with their encoders, the probe's config, and where its probes train.
pub struct ForceProbe<'a> {
    /// The robot's recording and encoder (the probe trains on it).
    pub robot: ForceSet<'a>,
    /// The glove's recording and encoder (H->R is measured on it).
    pub human: ForceSet<'a>,
    /// Probe size, seeds and the robot's held-out share.
    pub config: EncoderEvalConfig,
    /// Where the probes train (replaced if present).
    pub work: &'a Path,
}

/// What `eval-alignment` reports and plots.
#[derive(Debug, Clone)]
pub struct AlignmentMeasured {
    /// The report (`report/alignment.json`).
    pub report: AlignmentReport,
    /// The first subsample's 2-D embedding.
    pub embedded: Embedded,
    /// The force probe's latents, where it ran.
    pub force: Option<ForceLatents>,
    /// The first subsample's glove latents along the flow at t = 0, 1/4, .., 1:
    /// `(t, (n, d) values)`.
    pub path: Vec<(f32, Vec<f32>)>,
}

/// Everything `eval-alignment` measures of `flow` on the alignment latents: the
/// figures of [`evaluate_alignment`] with the no-pair baselines fitted on the same
/// latents, the latent EMD against Euler steps (1, 2, 4, 8, 16 and the flow's own),
/// the `oracle` flow's latent figures beside it (on the cheap, repeatable PCA
/// embedding), the force probe through the flow, the oracle and the baselines, the
/// ties marked ([`AlignmentReport::mark_ties`]), and the glove latents along the flow.
pub fn measure_alignment(
    human: &Latents,
    robot: &Latents,
    pairs: &Pairs,
    flow: &Flow,
    oracle: Option<&Flow>,
    protocol: Subsamples,
    force: Option<&ForceProbe<'_>>,
) -> Result<AlignmentMeasured> {
    let steps = flow.spec.flow.euler_steps;
    let mut sweep: Vec<usize> = [1, 2, 4, 8, 16].into_iter().filter(|&k| k < steps).collect();
    sweep.push(steps);
    let baselines = BaselineMaps::fit(&human.values, &robot.values, human.dim)?;
    // Our flow and the oracle's side by side (each on every core as well).
    let (ours, oracle_figures) = rayon::join(
        || -> Result<_> {
            let (mut report, embedded) = evaluate_alignment(human, robot, pairs, flow, Some(&baselines), protocol)?;
            report.euler_steps = euler_steps_sweep(flow, human, robot, &report, &sweep)?;
            Ok((report, embedded))
        },
        || {
            let protocol = Subsamples { embedding: Method::Pca, ..protocol };
            oracle.map(|o| evaluate_alignment(human, robot, &Pairs::default(), o, None, protocol))
        },
    );
    let (mut report, embedded) = ours?;
    if let (Some(o), Some(figures)) = (oracle, oracle_figures) {
        let (figures, _) = figures?;
        report.oracle = Some(Oracle {
            n_pairs: o.spec.n_pairs,
            emd_after: figures.emd_after,
            emd_gap_closed: figures.emd_gap_closed,
            force_l1: None,
        });
    }
    let force = match force {
        Some(probe) => {
            // The oracle's flow (if any), then the baselines, through the same probes.
            let mut also: Vec<&dyn LatentMap> = oracle.iter().map(|&o| o as &dyn LatentMap).collect();
            also.extend(baselines.all().map(|b| b as &dyn LatentMap));
            let measured = force_transfer(&probe.robot, &probe.human, flow, &also, &probe.config, probe.work)?;
            report.force_l1 = Some(measured.l1);
            let mut errors = measured.also.into_iter();
            if let Some(o) = report.oracle.as_mut() {
                o.force_l1 = errors.next().map(|h2r_aligned| OracleForce { h2r_aligned });
            }
            if let Some(b) = report.baselines.as_mut() {
                b.all_mut().into_iter().zip(errors).for_each(|(figures, error)| figures.force_l1 = Some(error));
            }
            Some(measured.latents)
        }
        None => None,
    };
    report.mark_ties();
    let at: Vec<usize> = (0..=4).map(|k| k * steps / 4).collect();
    let subsample: Vec<f32> =
        embedded.human_rows.iter().flat_map(|&i| human.row(i).unwrap_or_default().iter().copied()).collect();
    let path = at.iter().map(|&k| k as f32 / steps as f32).zip(flow.align_path(&subsample, steps, &at)).collect();
    Ok(AlignmentMeasured { report, embedded, force, path })
}

/// One pairing config of the sensitivity tables (paper App., "Balancing Term"
/// and "Further Clarification of Pseudo-Pair Construction"): the pairs it gives
/// and the alignment of a flow trained on them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensitivityRow {
    /// `lambda`, the weight of the motion terms of `S`.
    pub lambda: f64,
    /// `delta`, the largest similarity kept.
    pub delta: f64,
    /// Pseudo-pairs after filtering.
    pub n_pairs: usize,
    /// `EMD(g(H), R)` in latent space.
    pub emd_after: f64,
    /// `1 - emd_after / emd_before` in latent space.
    pub emd_reduction: f64,
    /// `(emd_before - emd_after) / (emd_before - emd_floor)`.
    pub emd_gap_closed: f64,
    /// The reduction on the 2-D embedding (fitted per config).
    pub emd_2d_reduction: f64,
}

impl SensitivityRow {
    /// The row of the pairing config `(lambda, delta)` from its flow's report.
    pub fn new(lambda: f64, delta: f64, report: &AlignmentReport) -> Self {
        Self {
            lambda,
            delta,
            n_pairs: report.n_pairs,
            emd_after: report.emd_after,
            emd_reduction: report.emd_reduction,
            emd_gap_closed: report.emd_gap_closed,
            emd_2d_reduction: report.emd_2d.reduction,
        }
    }
}

/// `report/sensitivity.json`: the EMD reduction as `lambda` and `delta` move
/// one at a time around the paper's values, every flow trained alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// Optimizer steps of every flow.
    pub flow_steps: usize,
    /// Points per side in each EMD subsample.
    pub n_samples: usize,
    /// Seeded subsamples averaged.
    pub n_seeds: usize,
    /// `EMD(H, R)` (the same for every config).
    pub emd_before: f64,
    /// `EMD(R_a, R_b)`.
    pub emd_floor: f64,
    /// The `lambda` values swept (at the base `delta`).
    pub lambda: Vec<f64>,
    /// The `delta` values swept (at the base `lambda`).
    pub delta: Vec<f64>,
    /// The `lambda` the `delta` sweep holds.
    pub base_lambda: f64,
    /// The `delta` the `lambda` sweep holds.
    pub base_delta: f64,
    /// One row per distinct config.
    pub rows: Vec<SensitivityRow>,
}

impl Sensitivity {
    /// The row of `(lambda, delta)`, if measured.
    pub fn row(&self, lambda: f64, delta: f64) -> Option<&SensitivityRow> {
        self.rows.iter().find(|r| r.lambda == lambda && r.delta == delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures(emd_after: f64, reduction_2d: f64, force: [f64; 3]) -> BaselineFigures {
        BaselineFigures {
            emd_after,
            emd_reduction: 0.0,
            emd_gap_closed: 0.0,
            emd_2d: Emd2d::new(Method::Pca, [1.0, 1.0 - reduction_2d, 0.0], Vec::new()),
            force_l1: Some(MeanStd { mean: force, std: [0.0; 3] }),
            matches_flow: Vec::new(),
        }
    }

    #[test]
    fn a_baseline_within_the_margin_of_the_flow_is_named_as_a_tie() {
        let flow = serde_json::json!({
            "emd_before": 10.0, "emd_after": 2.0, "emd_floor": 1.0, "emd_reduction": 0.8, "emd_gap_closed": 0.89,
            "n_samples": 10, "n_seeds": 1, "n_pairs": 5, "pair_coverage": {"human": 1.0, "robot": 1.0},
            "emd_2d": {"before": 1.0, "after": 0.2, "floor": 0.0, "reduction": 0.8},
            "force_l1": {
                "r2r": {"mean": [0.1, 0.1, 0.1], "std": [0.0, 0.0, 0.0]},
                "h2r_raw": {"mean": [1.0, 1.0, 1.0], "std": [0.0, 0.0, 0.0]},
                "h2r_aligned": {"mean": [0.2, 0.2, 0.2], "std": [0.0, 0.0, 0.0]},
                "h2r_reduction": [0.8, 0.8, 0.8], "n_robot_train": 1, "n_robot_test": 1, "n_human": 1
            }
        });
        let mut report: AlignmentReport = serde_json::from_value(flow).unwrap();
        report.baselines = Some(Baselines {
            // Just within 5 % on the EMD and Fz, better on Fx; clearly worse elsewhere.
            moment_matching: figures(2.09, 0.5, [0.1, 0.5, 0.209]),
            gaussian_ot: figures(3.0, 0.7, [0.5, 0.5, 0.5]),
        });
        report.mark_ties();
        let b = report.baselines.unwrap();
        assert_eq!(b.moment_matching.matches_flow, ["emd", "force_fx", "force_fz"]);
        assert!(b.gaussian_ot.matches_flow.is_empty(), "{:?}", b.gaussian_ot.matches_flow);
    }
}
