//! A dataset at a glance: what `tactalign info` prints.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::lerobot::feature_schema;
use crate::preprocess::{SignalConfig, fingertip_norms, process_episode};
use crate::recording::{Dataset, Embodiment, ObjectCategory};

/// One feature of the schema.
#[derive(Debug, Clone, Serialize)]
pub struct FeatureSummary {
    /// Feature key.
    pub name: String,
    /// dtype.
    pub dtype: String,
    /// Shape.
    pub shape: Vec<usize>,
}

/// Episodes and frames of one task or object.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Count {
    /// Number of episodes.
    pub episodes: usize,
    /// Number of frames.
    pub frames: usize,
}

/// A share of frames for one fingertip.
#[derive(Debug, Clone, Serialize)]
pub struct FingerFraction {
    /// Fingertip name.
    pub finger: String,
    /// Share of frames, 0 to 1.
    pub fraction: f64,
}

/// A range of values.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Range {
    /// Smallest value.
    pub min: f32,
    /// Median.
    pub median: f32,
    /// Largest value.
    pub max: f32,
}

/// Everything `tactalign info` reports.
#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    /// Who recorded it.
    pub embodiment: Embodiment,
    /// Tactile sensor model.
    pub sensor: String,
    /// Frames per second.
    pub fps: u32,
    /// Number of episodes.
    pub episodes: usize,
    /// Number of frames.
    pub frames: usize,
    /// Total duration, seconds.
    pub duration_s: f64,
    /// The feature schema.
    pub features: Vec<FeatureSummary>,
    /// Counts per task.
    pub tasks: BTreeMap<String, Count>,
    /// Counts per object, per category.
    pub objects: BTreeMap<ObjectCategory, BTreeMap<String, Count>>,
    /// Contact threshold on the post-processed norm.
    pub contact_threshold: f32,
    /// Fraction of frames in contact, per fingertip, in sensor order.
    pub contact_fraction: Vec<FingerFraction>,
    /// Per-fingertip norm of the raw counts.
    pub raw_norm: Range,
    /// Per-fingertip norm after post-processing (what the threshold applies to).
    pub processed_norm: Range,
    /// Fraction of frames whose object pose is known.
    pub object_pose_known: f64,
}

fn range(mut values: Vec<f32>) -> Range {
    if values.is_empty() {
        return Range { min: 0.0, median: 0.0, max: 0.0 };
    }
    values.sort_by(f32::total_cmp);
    Range { min: values[0], median: values[values.len() / 2], max: values[values.len() - 1] }
}

/// Summarises `dataset`, post-processing it with `cfg` for the contact figures.
pub fn summarize(dataset: &Dataset, cfg: &SignalConfig) -> DatasetSummary {
    let spec = dataset.spec();
    let sensor = &spec.sensor;
    let mut tasks: BTreeMap<String, Count> = BTreeMap::new();
    let mut objects: BTreeMap<ObjectCategory, BTreeMap<String, Count>> = BTreeMap::new();
    let fingers = sensor.num_fingers();
    let mut contact = vec![0usize; fingers];
    let (mut raw, mut processed) = (Vec::new(), Vec::new());
    let mut pose_known = 0usize;
    for episode in dataset.episodes() {
        let meta = episode.meta();
        let count = tasks.entry(meta.task.clone()).or_default();
        count.episodes += 1;
        count.frames += episode.len();
        let count = objects.entry(meta.category).or_default().entry(meta.object.clone()).or_default();
        count.episodes += 1;
        count.frames += episode.len();

        let p = process_episode(spec, episode, cfg);
        for (i, &c) in p.contact.iter().enumerate() {
            contact[i % fingers] += usize::from(c);
        }
        processed.extend_from_slice(p.tactile_norm.as_slice());
        let raw_norm = fingertip_norms(&episode.columns().tactile, sensor.values_per_finger());
        raw.extend_from_slice(raw_norm.as_slice());
        pose_known += episode.columns().object_pose.rows().filter(|r| r.iter().all(|v| v.is_finite())).count();
    }
    let frames = dataset.num_frames();
    let contact_fraction = sensor
        .fingers
        .iter()
        .zip(&contact)
        .map(|(f, &c)| FingerFraction { finger: f.name().into(), fraction: c as f64 / frames.max(1) as f64 })
        .collect();
    let features = feature_schema(dataset)
        .into_iter()
        .map(|(name, f)| FeatureSummary { name, dtype: f.dtype, shape: f.shape })
        .collect();
    DatasetSummary {
        embodiment: spec.embodiment,
        sensor: sensor.model.clone(),
        fps: spec.fps,
        episodes: dataset.episodes().len(),
        frames,
        duration_s: frames as f64 / f64::from(spec.fps),
        features,
        tasks,
        objects,
        contact_threshold: sensor.contact_threshold,
        contact_fraction,
        raw_norm: range(raw),
        processed_norm: range(processed),
        object_pose_known: pose_known as f64 / frames.max(1) as f64,
    }
}

/// `text` read from a dataset, its control characters escaped (`\u{1b}`), so that
/// printing it cannot move the cursor, clear the terminal or hide a line.
pub fn printable(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.chars().any(char::is_control) {
        return text.into();
    }
    text.chars().map(|c| if c.is_control() { c.escape_unicode().to_string() } else { c.to_string() }).collect()
}

impl std::fmt::Display for DatasetSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = printable;
        writeln!(f, "embodiment   {} ({}, {} fps)", self.embodiment, p(&self.sensor), self.fps)?;
        writeln!(f, "episodes     {}", self.episodes)?;
        writeln!(f, "frames       {} ({:.1} s)", self.frames, self.duration_s)?;
        writeln!(f, "features")?;
        for feat in &self.features {
            writeln!(f, "  {:<28} {:<8} {:?}", p(&feat.name), p(&feat.dtype), feat.shape)?;
        }
        writeln!(f, "tasks")?;
        for (task, c) in &self.tasks {
            writeln!(f, "  {:<28} {:>5} episodes {:>9} frames", p(task), c.episodes, c.frames)?;
        }
        writeln!(f, "objects")?;
        for (category, objects) in &self.objects {
            writeln!(f, "  {category}")?;
            for (object, c) in objects {
                writeln!(f, "    {:<26} {:>5} episodes {:>9} frames", p(object), c.episodes, c.frames)?;
            }
        }
        writeln!(f, "contact (post-processed norm >= {})", self.contact_threshold)?;
        for c in &self.contact_fraction {
            writeln!(f, "  {:<28} {:>5.1} % of frames", c.finger, 100.0 * c.fraction)?;
        }
        let r = |r: &Range| format!("min {:.1}  median {:.1}  max {:.1}", r.min, r.median, r.max);
        writeln!(f, "raw tactile norm per fingertip        {}", r(&self.raw_norm))?;
        writeln!(f, "processed tactile norm per fingertip  {}", r(&self.processed_norm))?;
        write!(f, "object pose known on {:.1} % of frames", 100.0 * self.object_pose_known)
    }
}

#[cfg(test)]
mod tests {
    use super::printable;

    #[test]
    fn control_characters_from_a_dataset_are_escaped() {
        assert_eq!(printable("mug ün"), "mug ün");
        assert_eq!(printable("box\u{1b}[2J\r\n"), "box\\u{1b}[2J\\u{d}\\u{a}");
    }
}
