//! `report/policy.{json,md}` and rollout plots: what `tactalign eval-policy`
//! measured (see [`tactalign_models::eval::policy`]).
//!
//! `policy.json` (SPEC 3): `tasks.<task>.<variant>.<object>` with `category`,
//! `rollouts`, `successes`, `success_rate`; `averages.<variant>` with the mean
//! success rate over the co-training tasks' objects (Tables 1-2; the light bulb,
//! learned from human data alone, is Table 3 and not averaged in), overall and per
//! category. Evaluations of other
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
    /// Per category, over the objects of that category.
    pub by_category: BTreeMap<ObjectCategory, f64>,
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
            let mean = |rs: &[&ObjectResult]| rs.iter().map(|r| r.success_rate).sum::<f64>() / rs.len().max(1) as f64;
            let by_category = ObjectCategory::ALL
                .into_iter()
                .filter_map(|c| {
                    let rs: Vec<_> = results.iter().copied().filter(|r| r.category == c).collect();
                    (!rs.is_empty()).then(|| (c, mean(&rs)))
                })
                .collect();
            let rollouts = results.iter().map(|r| r.rollouts).sum();
            let per_policy = (self.policies.iter())
                .filter(|(task, _)| !is_human_only(task))
                .filter_map(|(_, t)| t.get(&variant))
                .flatten()
                .copied()
                .collect();
            self.averages
                .insert(variant, VariantAverage { success_rate: mean(&results), by_category, rollouts, per_policy });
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

/// A mean success rate, with the spread of the per-policy averages when several
/// policies were trained.
fn average_cell(rate: f64, per_policy: &[f64]) -> String {
    let n = per_policy.len();
    if n < 2 {
        return pct(rate);
    }
    let mean = per_policy.iter().sum::<f64>() / n as f64;
    let std = (per_policy.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    format!("{} (± {:.0} over {n} policies)", pct(rate), 100.0 * std)
}

/// The mean success rate over `objects`.
fn object_mean(objects: Option<&BTreeMap<String, ObjectResult>>) -> f64 {
    let rs: Vec<f64> = objects.map(|o| o.values().map(|r| r.success_rate).collect()).unwrap_or_default();
    rs.iter().sum::<f64>() / rs.len().max(1) as f64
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
        let rs: Vec<f64> = objects
            .map(|o| o.values().filter(|r| r.category == category).map(|r| r.success_rate).collect())
            .unwrap_or_default();
        if rs.is_empty() { "–".into() } else { pct(rs.iter().sum::<f64>() / rs.len() as f64) }
    };
    let mut s = String::from("# Policies: closed-loop success in the benchmark\n\n");
    let cotrain: Vec<_> = report.cotrain_tasks().collect();
    if !cotrain.is_empty() {
        let _ = writeln!(
            s,
            "Success rate over rollouts per object (robot hand, skin sensor model, the task's control rate and \
             actions per chunk), averaged over the objects of each category (layout of the paper's Tables 1-2).\n"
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
            cells.push(pct(object_mean(report.reference.get(task))));
        }
        let _ = writeln!(s, "| **{task} / average over objects** | {} |", cells.join(" | "));
    }
    if cotrain.len() > 1 {
        let mut cells: Vec<String> =
            variants.iter().map(|v| report.averages.get(v).map_or("–".into(), |a| pct(a.success_rate))).collect();
        if with_reference {
            let rs: Vec<f64> = (report.reference.iter())
                .filter(|(task, _)| !is_human_only(task))
                .flat_map(|(_, o)| o.values())
                .map(|r| r.success_rate)
                .collect();
            cells.push(pct(rs.iter().sum::<f64>() / rs.len().max(1) as f64));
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
             Success rate over the rollouts (robot hand, skin sensor model, 30 Hz, 12 actions per chunk).\n\n\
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
            let _ =
                writeln!(s, "\nScripted robot demonstrator in the same loop: {}.", pct(object_mean(Some(reference))));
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
        report.insert(&[eval(Variant::Full, [0, 0])]);
        assert_eq!(report.tasks["pivoting"][&Variant::Full]["cheezit"].rollouts, 10);
        assert_eq!(report.averages[&Variant::RobotOnly].rollouts, 20);
        let text = serde_json::to_string(&report).unwrap();
        assert_eq!(serde_json::from_str::<PolicyReport>(&text).unwrap(), report);
    }
}
