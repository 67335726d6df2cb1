//! `report/policy.{json,md}` and rollout plots: what `tactalign eval-policy`
//! measured (see [`tactalign_models::eval::policy`]).
//!
//! `policy.json` (SPEC 3): `tasks.<task>.<variant>.<object>` with `category`,
//! `rollouts`, `successes`, `success_rate`; `averages.<variant>` with the mean
//! success rate over the co-training tasks' objects (Tables 1-2; the light bulb,
//! learned from human data alone, is Table 3 and not averaged in), overall and per
//! category, each with its 95 % interval ([`wilson_95`]). Evaluations of other
//! (task, variant) pairs already in the file are kept, so variants can be
//! evaluated one at a time.
//!
//! `open_loop.{json,md}`: what `tactalign eval-policy --open-loop` measured, one
//! entry per policy (keyed by its run directory's name): the action error per
//! chunk step against holding still, overall and in contact.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use serde::{Deserialize, Serialize};
use tactalign_data::recording::ObjectCategory;
use tactalign_data::task::Task;
use tactalign_models::eval::policy::{ObjectResult, OpenLoop, PolicyEvaluation, Rollout, StepErrors};
use tactalign_models::policy::Variant;

use crate::ReportError;
use crate::plot::{HUMAN, ROBOT, THIRD, TimePanel, timeseries};

/// Mean success rates of one variant over objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VariantAverage {
    /// Over every evaluated object of every co-training task.
    pub success_rate: f64,
    /// Its 95 % interval, `[low, high]` ([`wilson_95`] over [`Self::rollouts`]).
    #[serde(default)]
    pub ci95: [f64; 2],
    /// Per category, over the objects of that category.
    pub by_category: BTreeMap<ObjectCategory, f64>,
    /// Per category, the 95 % interval of its rate.
    #[serde(default)]
    pub by_category_ci95: BTreeMap<ObjectCategory, [f64; 2]>,
    /// Rollouts behind these figures.
    pub rollouts: usize,
    /// Each trained policy's mean success rate over objects (one entry per
    /// training seed and task).
    pub per_policy: Vec<f64>,
}

/// The contents of `policy.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyReport {
    /// `task -> variant -> object -> result`.
    pub tasks: BTreeMap<String, BTreeMap<Variant, BTreeMap<String, ObjectResult>>>,
    /// `variant -> averages`.
    pub averages: BTreeMap<Variant, VariantAverage>,
    /// `task -> object -> result` of the scripted robot demonstrator in the same
    /// closed loop (`eval-policy --expert`): the reference, not a variant.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub reference: BTreeMap<String, BTreeMap<String, ObjectResult>>,
    /// `task -> variant -> [rate]`: each evaluated policy's mean success over
    /// objects (one entry per training seed).
    #[serde(default)]
    pub policies: BTreeMap<String, BTreeMap<Variant, Vec<f64>>>,
}

impl PolicyReport {
    /// Adds `evals`, replacing earlier results of the same (task, variant).
    /// Several evaluations of one (task, variant), policies trained with different
    /// seeds, are pooled: their rollouts and successes add up per object.
    pub fn insert(&mut self, evals: &[PolicyEvaluation]) {
        let mut fresh: BTreeMap<(String, Variant), Vec<&PolicyEvaluation>> = BTreeMap::new();
        for eval in evals {
            fresh.entry((eval.task.name().into(), eval.variant)).or_default().push(eval);
        }
        for ((task, variant), group) in fresh {
            let mut objects: BTreeMap<String, ObjectResult> = BTreeMap::new();
            for o in group.iter().flat_map(|e| &e.objects) {
                let entry =
                    objects.entry(o.object.clone()).or_insert(ObjectResult { rollouts: 0, successes: 0, ..o.clone() });
                entry.rollouts += o.rollouts;
                entry.successes += o.successes;
                entry.success_rate = entry.successes as f64 / entry.rollouts.max(1) as f64;
            }
            let per_policy = group
                .iter()
                .map(|e| e.objects.iter().map(|o| o.success_rate).sum::<f64>() / e.objects.len().max(1) as f64)
                .collect();
            self.policies.entry(task.clone()).or_default().insert(variant, per_policy);
            self.tasks.entry(task).or_default().insert(variant, objects);
        }
        self.averages.clear();
        for variant in Variant::ALL {
            let results: Vec<&ObjectResult> =
                self.cotrain_tasks().filter_map(|(_, t)| t.get(&variant)).flat_map(|o| o.values()).collect();
            if results.is_empty() {
                continue;
            }
            let categories: BTreeMap<ObjectCategory, (f64, usize)> = ObjectCategory::ALL
                .into_iter()
                .filter_map(|c| {
                    let rs: Vec<&ObjectResult> = results.iter().copied().filter(|r| r.category == c).collect();
                    (!rs.is_empty()).then(|| (c, mean_rate(rs)))
                })
                .collect();
            let by_category = categories.iter().map(|(&c, &(rate, _))| (c, rate)).collect();
            let by_category_ci95 = categories.iter().map(|(&c, &(rate, n))| (c, wilson_95(rate, n))).collect();
            let (success_rate, rollouts) = mean_rate(results.iter().copied());
            let per_policy = (self.policies.iter())
                .filter(|(task, _)| !is_human_only(task))
                .filter_map(|(_, t)| t.get(&variant))
                .flatten()
                .copied()
                .collect();
            let ci95 = wilson_95(success_rate, rollouts);
            let average = VariantAverage { success_rate, ci95, by_category, by_category_ci95, rollouts, per_policy };
            self.averages.insert(variant, average);
        }
    }

    /// The co-training tasks (Tables 1-2): every task but the human-only ones.
    fn cotrain_tasks(&self) -> impl Iterator<Item = (&String, &BTreeMap<Variant, BTreeMap<String, ObjectResult>>)> {
        self.tasks.iter().filter(|(task, _)| !is_human_only(task))
    }
}

/// Whether `task` is learned from human data alone (paper Table 3).
fn is_human_only(task: &str) -> bool {
    Task::from_name(task).is_some_and(Task::human_only)
}

/// The paper's Table 3 (light-bulb screwing, success over 10 rollouts).
const PAPER_LIGHT_BULB: [(Variant, f64); 3] =
    [(Variant::NoTactile, 0.0), (Variant::NoAlignment, 0.0), (Variant::Full, 1.0)];

fn pct(rate: f64) -> String {
    format!("{:.0} %", 100.0 * rate)
}

/// The 95 % Wilson score interval `[low, high]` of a success rate `rate` measured
/// over `n` rollouts (`[0, 1]` for none). It treats the rollouts as independent;
/// the spread between training seeds is reported beside it.
pub fn wilson_95(rate: f64, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    const Z: f64 = 1.959_963_984_540_054;
    let (n, z2) = (n as f64, Z * Z);
    let centre = (rate + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z * (rate * (1.0 - rate) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    // At a rate of 0 or 1 the near bound is exactly that rate.
    let low = if rate <= 0.0 { 0.0 } else { (centre - half).max(0.0) };
    let high = if rate >= 1.0 { 1.0 } else { (centre + half).min(1.0) };
    [low, high]
}

/// The mean success rate over `results` (objects) and the rollouts behind it.
fn mean_rate<'a>(results: impl IntoIterator<Item = &'a ObjectResult>) -> (f64, usize) {
    let (sum, objects, rollouts) =
        results.into_iter().fold((0.0, 0usize, 0), |(sum, k, n), r| (sum + r.success_rate, k + 1, n + r.rollouts));
    (sum / objects.max(1) as f64, rollouts)
}

/// A rate with its 95 % interval: `40 % (17-69)`.
fn rate_cell((rate, n): (f64, usize)) -> String {
    let [low, high] = wilson_95(rate, n);
    format!("{} ({:.0}-{:.0})", pct(rate), 100.0 * low, 100.0 * high)
}

/// A mean success rate with its interval, and the spread of the per-policy
/// averages when several policies were trained.
fn average_cell(rate: (f64, usize), per_policy: &[f64]) -> String {
    let n = per_policy.len();
    if n < 2 {
        return rate_cell(rate);
    }
    let mean = per_policy.iter().sum::<f64>() / n as f64;
    let std = (per_policy.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    format!("{}, ± {:.0} over {n} policies", rate_cell(rate), 100.0 * std)
}

/// The mean success rate over `objects` and its rollouts.
fn object_mean(objects: Option<&BTreeMap<String, ObjectResult>>) -> (f64, usize) {
    mean_rate(objects.into_iter().flat_map(|o| o.values()))
}

fn markdown(report: &PolicyReport, plots: &[PathBuf]) -> String {
    let variants: Vec<Variant> =
        Variant::ALL.into_iter().filter(|v| report.tasks.values().any(|t| t.contains_key(v))).collect();
    let with_reference = !report.reference.is_empty();
    let header = |first: &str| {
        let mut names: Vec<&str> = variants.iter().map(|v| v.label()).collect();
        if with_reference {
            names.push("scripted (ref.)");
        }
        format!("| {first} | {} |\n|---|{}\n", names.join(" | "), "---:|".repeat(names.len()))
    };
    let category_rate = |objects: Option<&BTreeMap<String, ObjectResult>>, category| {
        let rs: Vec<&ObjectResult> =
            objects.map(|o| o.values().filter(|r| r.category == category).collect()).unwrap_or_default();
        if rs.is_empty() { "–".into() } else { rate_cell(mean_rate(rs)) }
    };
    let mut s = String::from("# Policies: closed-loop success in the benchmark\n\n");
    let cotrain: Vec<_> = report.cotrain_tasks().collect();
    if !cotrain.is_empty() {
        let _ = writeln!(
            s,
            "Success rate over rollouts per object (robot hand, skin sensor model, the task's control rate and \
             actions per chunk), averaged over the objects of each category (layout of the paper's Tables 1-2), \
             with its 95 % Wilson interval over the rollouts of every training seed pooled (which treats rollouts \
             as independent); ± is the spread of the per-policy averages over training seeds.\n"
        );
        s.push_str(&header("task / objects"));
    }
    for &(task, by_variant) in &cotrain {
        for category in ObjectCategory::ALL {
            let mut cells: Vec<String> = variants.iter().map(|v| category_rate(by_variant.get(v), category)).collect();
            if with_reference {
                cells.push(category_rate(report.reference.get(task), category));
            }
            let _ = writeln!(s, "| {task} / {category} | {} |", cells.join(" | "));
        }
        let policies = report.policies.get(task);
        let mut cells: Vec<String> = variants
            .iter()
            .map(|v| {
                let per_policy = policies.and_then(|p| p.get(v)).map_or(&[][..], Vec::as_slice);
                average_cell(object_mean(by_variant.get(v)), per_policy)
            })
            .collect();
        if with_reference {
            cells.push(rate_cell(object_mean(report.reference.get(task))));
        }
        let _ = writeln!(s, "| **{task} / average over objects** | {} |", cells.join(" | "));
    }
    if cotrain.len() > 1 {
        let mut cells: Vec<String> = (variants.iter())
            .map(|v| report.averages.get(v).map_or("–".into(), |a| rate_cell((a.success_rate, a.rollouts))))
            .collect();
        if with_reference {
            let rs = (report.reference.iter()).filter(|(task, _)| !is_human_only(task)).flat_map(|(_, o)| o.values());
            cells.push(rate_cell(mean_rate(rs)));
        }
        let _ = writeln!(s, "| **all tasks, average over objects** | {} |", cells.join(" | "));
    }
    s.push('\n');
    light_bulb_table(&mut s, report);

    let _ = writeln!(s, "## Per object (successes / rollouts)\n");
    s.push_str(&header("task / object (category)"));
    for (task, by_variant) in &report.tasks {
        let mut objects: Vec<&ObjectResult> = by_variant.values().flat_map(|o| o.values()).collect();
        objects.sort_by_key(|o| (o.category, o.object.clone()));
        objects.dedup_by_key(|o| o.object.clone());
        for object in objects {
            let count = |o: Option<&BTreeMap<String, ObjectResult>>| {
                o.and_then(|o| o.get(&object.object))
                    .map_or("–".into(), |r| format!("{}/{}", r.successes, r.rollouts))
            };
            let mut cells: Vec<String> = variants.iter().map(|v| count(by_variant.get(v))).collect();
            if with_reference {
                cells.push(count(report.reference.get(task)));
            }
            let _ = writeln!(s, "| {task} / {} ({}) | {} |", object.object, object.category, cells.join(" | "));
        }
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Rollouts\n");
        for p in plots {
            if let Some(name) = p.file_name().and_then(|n| n.to_str()) {
                let _ = writeln!(s, "![{name}]({name})");
            }
        }
    }
    s
}

/// The paper's Table 3 beside ours: the human-only tasks, zero robot data.
fn light_bulb_table(s: &mut String, report: &PolicyReport) {
    for (task, by_variant) in report.tasks.iter().filter(|(task, _)| is_human_only(task)) {
        let _ = writeln!(
            s,
            "## {task}: human demonstrations only, zero robot data (paper Table 3)\n\n\
             Success rate over the rollouts (robot hand, skin sensor model, 30 Hz, 12 actions per chunk), \
             with its 95 % Wilson interval.\n\n\
             | | {} |\n|---|{}",
            PAPER_LIGHT_BULB.map(|(v, _)| v.label()).join(" | "),
            "---:|".repeat(PAPER_LIGHT_BULB.len())
        );
        let policies = report.policies.get(task);
        let ours: Vec<String> = PAPER_LIGHT_BULB
            .iter()
            .map(|(v, _)| {
                let per_policy = policies.and_then(|p| p.get(v)).map_or(&[][..], Vec::as_slice);
                by_variant.get(v).map_or("–".into(), |o| average_cell(object_mean(Some(o)), per_policy))
            })
            .collect();
        let paper: Vec<String> = PAPER_LIGHT_BULB.iter().map(|&(_, r)| pct(r)).collect();
        let _ = writeln!(s, "| success rate (ours) | {} |", ours.join(" | "));
        let _ = writeln!(s, "| success rate (paper) | {} |", paper.join(" | "));
        if let Some(reference) = report.reference.get(task) {
            let _ = writeln!(
                s,
                "\nScripted robot demonstrator in the same loop: {}.",
                rate_cell(object_mean(Some(reference)))
            );
        }
        s.push('\n');
    }
}

/// The object over time: height and rotation angle, or the task's own progress
/// against its goal where the rollout counts one (the light bulb's turns).
fn object_panel(r: &Rollout, title: String) -> TimePanel {
    let poses = &r.trace.object_pose;
    let (lines, y_label) = if let Some(p) = &r.trace.progress {
        let goal = vec![p.goal; p.values.len()];
        (vec![("goal".into(), goal, THIRD), (p.label.clone(), p.values.clone(), ROBOT)], p.label.as_str())
    } else {
        let angle = |p: &[f32; 6]| (p[3] * p[3] + p[4] * p[4] + p[5] * p[5]).sqrt();
        let lines = vec![
            ("height z [m]".into(), poses.iter().map(|p| p[2]).collect(), ROBOT),
            ("rotation angle [rad]".into(), poses.iter().map(angle).collect(), HUMAN),
        ];
        (lines, "z [m] / tilt [rad]")
    };
    TimePanel {
        title,
        x_label: "time [s]".into(),
        y_label: y_label.into(),
        t: r.trace.t_s.clone(),
        lines,
        shaded: Vec::new(),
    }
}

fn rollout_plot(path: &Path, eval: &PolicyEvaluation, r: &Rollout) -> Result<(), ReportError> {
    let t = &r.trace.t_s;
    let col = |f: &dyn Fn(usize) -> f32| (0..t.len()).map(f).collect::<Vec<f32>>();
    let outcome = if r.success { "success" } else { "failure" };
    let title =
        |what: &str| format!("{} {} on {} (seed {}, {outcome}): {what}", eval.task, eval.variant, r.object, r.seed);
    let colors = [ROBOT, HUMAN, THIRD, RGBColor(44, 160, 44)];
    let names = ["thumb", "index", "middle", "ring"];
    let panels = [
        TimePanel {
            title: title("index fingertip"),
            x_label: "time [s]".into(),
            y_label: "position [m]".into(),
            t: t.clone(),
            lines: (0..3)
                .map(|a| (["x", "y", "z"][a].to_string(), col(&|i| r.trace.index_pos[i][a]), colors[a]))
                .collect(),
            shaded: Vec::new(),
        },
        object_panel(r, title("object")),
        TimePanel {
            title: title("skin (baseline removed)"),
            x_label: "time [s]".into(),
            y_label: "norm [counts]".into(),
            t: t.clone(),
            lines: (0..r.trace.tactile_norm.first().map_or(0, Vec::len))
                .map(|k| {
                    (names.get(k).unwrap_or(&"?").to_string(), col(&|i| r.trace.tactile_norm[i][k]), colors[k % 4])
                })
                .collect(),
            shaded: Vec::new(),
        },
    ];
    timeseries(path, &panels)?;
    Ok(())
}

/// The report already at `path` (evaluations accumulate), or an empty one.
fn read_or_default<T: Default + serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReportError> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text).map_err(|source| ReportError::Json { source, path: path.into() }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(T::default()),
        Err(source) => Err(ReportError::Io { source, path: path.into() }),
    }
}

/// Merges `evals` (and the scripted demonstrator's `reference` results per task)
/// into `dir/policy.json`, rewrites `policy.md` and draws one plot per example
/// rollout; returns the Markdown path.
pub fn policy_report(
    dir: &Path,
    evals: &[PolicyEvaluation],
    reference: &[(Task, Vec<ObjectResult>)],
) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let json_path = dir.join("policy.json");
    let mut report: PolicyReport = read_or_default(&json_path)?;
    report.insert(evals);
    for eval in evals {
        for r in &eval.examples {
            let outcome = if r.success { "success" } else { "failure" };
            rollout_plot(&dir.join(format!("rollout_{}_{}_{outcome}.png", eval.task, eval.variant)), eval, r)?;
        }
    }
    for (task, results) in reference {
        report.reference.insert(task.name().into(), results.iter().map(|r| (r.object.clone(), r.clone())).collect());
    }
    let mut plots: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| ReportError::Io { source, path: dir.into() })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("rollout_")))
        .collect();
    plots.sort();
    let md = dir.join("policy.md");
    std::fs::write(&md, markdown(&report, &plots)).map_err(|source| ReportError::Io { source, path: md.clone() })?;
    // Last, and atomic: the file accumulates evaluations that took long to run.
    super::write_json(&json_path, &report)?;
    Ok(md)
}

/// Chunk steps shown in `open_loop.md`: the first, the last executed, and a few
/// further ones up to the chunk's end.
fn shown_steps(executed: usize, chunk: usize) -> Vec<usize> {
    let mut steps: Vec<usize> =
        [0, executed.saturating_sub(1), 7, 15, chunk.saturating_sub(1)].into_iter().filter(|&j| j < chunk).collect();
    steps.sort_unstable();
    steps.dedup();
    steps
}

fn step_cells(errors: &StepErrors, steps: &[usize]) -> String {
    steps
        .iter()
        .map(|&j| {
            let p = errors.position_mm.get(j).copied().unwrap_or(f64::NAN);
            match (errors.distance.get(j), errors.rotation_rad.get(j)) {
                (Some(d), _) => format!("{d:.4}"),
                (None, Some(r)) => format!("{p:.2} mm / {r:.3} rad"),
                (None, None) => format!("{p:.2} mm"),
            }
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

/// Merges `results` (policy name, open-loop errors) into `dir/open_loop.json`
/// and rewrites `open_loop.md`; returns the Markdown path.
pub fn open_loop_report(dir: &Path, results: &[(String, OpenLoop)]) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { source, path: dir.into() })?;
    let json_path = dir.join("open_loop.json");
    let mut all: BTreeMap<String, OpenLoop> = read_or_default(&json_path)?;
    all.extend(results.iter().cloned());
    let mut s = String::from(
        "# Open-loop action error\n\nRecorded robot demonstrations replayed through each policy: at every \
         control period, the predicted chunk against the actions the demonstrator took next, per chunk step \
         (position of the commanded fingertip in mm, wrist rotation in rad; for actions that are not \
         positions, the distance between the action vectors in their own units), beside holding still (the \
         demonstrator's own motion over those steps). In contact: control periods where some fingertip \
         touches.\n",
    );
    for (name, r) in &all {
        let steps = shown_steps(r.executed, r.policy.count.len());
        let header: Vec<String> = steps.iter().map(|j| format!("step {}", j + 1)).collect();
        let _ = write!(
            s,
            "\n## {name} ({} {}, {} episodes, {} executed per chunk)\n\n| | {} |\n|---|{}\n",
            r.task,
            r.variant,
            r.episodes,
            r.executed,
            header.join(" | "),
            "---:|".repeat(steps.len())
        );
        for (label, errors) in [
            ("policy", &r.policy),
            ("holding still", &r.hold),
            ("policy, in contact", &r.policy_contact),
            ("holding still, in contact", &r.hold_contact),
        ] {
            let _ = writeln!(s, "| {label} | {} |", step_cells(errors, &steps));
        }
    }
    let md = dir.join("open_loop.md");
    std::fs::write(&md, s).map_err(|source| ReportError::Io { source, path: md.clone() })?;
    super::write_json(&json_path, &all)?;
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(variant: Variant, successes: [usize; 2]) -> PolicyEvaluation {
        let objects = [("cheezit", ObjectCategory::SeenByBoth), ("tape", ObjectCategory::UnseenByBoth)]
            .iter()
            .zip(successes)
            .map(|(&(object, category), successes)| ObjectResult {
                object: object.into(),
                category,
                rollouts: 10,
                successes,
                success_rate: successes as f64 / 10.0,
            })
            .collect();
        PolicyEvaluation { task: Task::Pivoting, variant, objects, examples: Vec::new() }
    }

    #[test]
    fn policies_of_one_variant_pool_and_a_later_evaluation_replaces_them() {
        let mut report = PolicyReport::default();
        report.insert(&[eval(Variant::Full, [10, 0]), eval(Variant::Full, [8, 2]), eval(Variant::RobotOnly, [10, 0])]);
        let full = &report.tasks["pivoting"][&Variant::Full];
        assert_eq!((full["cheezit"].successes, full["cheezit"].rollouts), (18, 20));
        let avg = &report.averages[&Variant::Full];
        assert!((avg.success_rate - 0.5).abs() < 1e-12 && avg.per_policy == vec![0.5, 0.5]);
        assert_eq!(avg.by_category[&ObjectCategory::UnseenByBoth], 0.1);
        // 2 of 20 unseen rollouts; 20 of 40 overall.
        let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 5e-4 && (a[1] - b[1]).abs() < 5e-4;
        assert!(close(avg.by_category_ci95[&ObjectCategory::UnseenByBoth], [0.027866, 0.301034]), "{avg:?}");
        assert!(close(avg.ci95, [0.3520, 0.6480]), "{avg:?}");
        report.insert(&[eval(Variant::Full, [0, 0])]);
        assert_eq!(report.tasks["pivoting"][&Variant::Full]["cheezit"].rollouts, 10);
        assert_eq!(report.averages[&Variant::RobotOnly].rollouts, 20);
        let text = serde_json::to_string(&report).unwrap();
        assert_eq!(serde_json::from_str::<PolicyReport>(&text).unwrap(), report);
    }

    #[test]
    fn wilson_intervals_match_the_textbook_values() {
        let close = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).abs() < 5e-4 && (a[1] - b[1]).abs() < 5e-4;
        // 0, 5 and 10 successes of 10; 27 of 30.
        assert!(close(wilson_95(0.0, 10), [0.0, 0.2775]));
        assert!(close(wilson_95(0.5, 10), [0.2366, 0.7634]));
        assert!(close(wilson_95(1.0, 10), [0.7225, 1.0]));
        assert!(close(wilson_95(0.9, 30), [0.7438, 0.9654]));
        assert_eq!(wilson_95(0.3, 0), [0.0, 1.0]);
        let mut report = PolicyReport::default();
        report.insert(&[eval(Variant::Full, [10, 0])]);
        let md = markdown(&report, &[]);
        assert!(md.contains("| **pivoting / average over objects** | 50 % (30-70) |"), "{md}");
    }
}
