//! Which inputs a policy variant reads, decided before anything is loaded: a
//! missing input is named at once, and one given that the variant does not read
//! is reported rather than silently used.
//!
//! | variant        | robot demos          | human demos | latents          |
//! |----------------|----------------------|-------------|------------------|
//! | `robot_only`   | required             | none        | robot            |
//! | `no_tactile`   | if the task has them | required    | none             |
//! | `no_alignment` | if the task has them | required    | robot, raw glove |
//! | `full`         | if the task has them | required    | robot, aligned   |
//!
//! A tactile policy of a task without robot demonstrations (the light bulb) names
//! its robot encoder itself; otherwise the robot latents name theirs.

use std::path::PathBuf;

use tactalign_data::recording::Embodiment;

use crate::error::{ModelError, Result};
use crate::policy::Variant;

/// What a user gave for one policy.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GivenInputs {
    /// The data's manifest, named in errors.
    pub manifest: PathBuf,
    /// The task's robot co-training recording, if the data has one.
    pub robot_recording: Option<PathBuf>,
    /// The task's human co-training recording, if the data has one.
    pub human_recording: Option<PathBuf>,
    /// Latents of the robot recording (`tactalign encode`).
    pub robot_latents: Option<PathBuf>,
    /// Latents of the human recording: raw (`tactalign encode`) or aligned
    /// (`tactalign align`).
    pub human_latents: Option<PathBuf>,
    /// The robot encoder rollouts encode the skin with.
    pub robot_encoder: Option<PathBuf>,
}

/// One embodiment's demonstrations as the policy reads them.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedSource {
    /// The co-training recording.
    pub recording: PathBuf,
    /// Its latents; `None` for a policy without touch.
    pub latents: Option<PathBuf>,
}

/// The inputs one policy trains on.
#[derive(Debug, Clone, PartialEq)]
pub struct InputPlan {
    /// Robot demonstrations (absent for a task that has none).
    pub robot: Option<PlannedSource>,
    /// Human demonstrations (absent for `robot_only`).
    pub human: Option<PlannedSource>,
    /// The robot encoder, for a tactile policy (the robot latents' own `encoder`
    /// metadata, where they have one, comes first).
    pub robot_encoder: Option<PathBuf>,
    /// Inputs given that this policy does not read.
    pub ignored: Vec<Ignored>,
}

/// An input given that the policy does not read.
#[derive(Debug, Clone, PartialEq)]
pub struct Ignored {
    /// Its [`GivenInputs`] field (`human_latents`).
    pub input: &'static str,
    /// Why (`the robot_only variant uses no human data`).
    pub why: String,
}

impl std::fmt::Display for Ignored {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.input, self.why)
    }
}

/// The inputs the `variant` policy of `task` reads from `given`; `tactile` is
/// false for a tactile variant trained without touch (`policy.tactile`).
pub fn plan_inputs(task: &str, variant: Variant, tactile: bool, given: GivenInputs) -> Result<InputPlan> {
    let tactile = tactile && variant.uses_tactile();
    let missing = |reason: String| ModelError::Input { reason, path: given.manifest.clone() };
    let mut ignored = Vec::new();
    let latents =
        |ignored: &mut Vec<Ignored>, file: Option<PathBuf>, input: &'static str, what: &str| match (file, tactile) {
            (Some(file), true) => Ok(Some(file)),
            (Some(_), false) => {
                ignored.push(Ignored { input, why: format!("this {variant} policy reads no tactile latents") });
                Ok(None)
            }
            (None, true) => Err(missing(format!("the {variant} variant needs {input} ({what})"))),
            (None, false) => Ok(None),
        };
    let no_recording =
        |embodiment: Embodiment| missing(format!("lists no {task} co-training recording of the {embodiment}"));

    let robot = match given.robot_recording {
        Some(recording) => {
            let latents = latents(
                &mut ignored,
                given.robot_latents,
                "robot_latents",
                "`tactalign encode` of the robot co-training recording",
            )?;
            Some(PlannedSource { recording, latents })
        }
        None if variant.uses_human() => {
            if given.robot_latents.is_some() {
                ignored.push(Ignored {
                    input: "robot_latents",
                    why: format!("the data has no robot {task} demonstrations"),
                });
            }
            if tactile && given.robot_encoder.is_none() {
                return Err(missing(format!(
                    "has no robot {task} demonstrations: the {variant} variant needs robot_encoder (the encoder \
                     rollouts encode the skin with)"
                )));
            }
            None
        }
        None => return Err(no_recording(Embodiment::Robot)),
    };
    let human = if variant.uses_human() {
        let recording = given.human_recording.ok_or_else(|| no_recording(Embodiment::Human))?;
        let what = if variant == Variant::Full {
            "the human co-training latents through the flow, `tactalign align`"
        } else {
            "raw latents of the human co-training recording, `tactalign encode`"
        };
        let latents = latents(&mut ignored, given.human_latents, "human_latents", what)?;
        Some(PlannedSource { recording, latents })
    } else {
        if given.human_latents.is_some() {
            ignored.push(Ignored { input: "human_latents", why: format!("the {variant} variant uses no human data") });
        }
        None
    };
    if given.robot_encoder.is_some() && !tactile {
        ignored.push(Ignored { input: "robot_encoder", why: format!("this {variant} policy reads no touch") });
    }
    let robot_encoder = given.robot_encoder.filter(|_| tactile);
    Ok(InputPlan { robot, human, robot_encoder, ignored })
}

#[cfg(test)]
mod tests {
    use tactalign_data::task::Task;

    use super::*;

    fn given(robot: bool, human: bool, latents: [bool; 2], encoder: bool) -> GivenInputs {
        let path = |yes: bool, p: &str| yes.then(|| PathBuf::from(p));
        GivenInputs {
            manifest: "data/manifest.json".into(),
            robot_recording: path(robot, "data/robot"),
            human_recording: path(human, "data/human"),
            robot_latents: path(latents[0], "lat/robot"),
            human_latents: path(latents[1], "lat/human"),
            robot_encoder: path(encoder, "enc"),
        }
    }

    fn source(recording: &str, latents: Option<&str>) -> Option<PlannedSource> {
        Some(PlannedSource { recording: recording.into(), latents: latents.map(PathBuf::from) })
    }

    fn ignored(plan: &InputPlan) -> Vec<String> {
        plan.ignored.iter().map(Ignored::to_string).collect()
    }

    fn error(plan: Result<InputPlan>) -> String {
        plan.expect_err("refused").to_string()
    }

    #[test]
    fn each_variant_reads_what_the_table_says() {
        let all = given(true, true, [true, true], false);
        let plan = |v| plan_inputs(Task::Pivoting.name(), v, true, all.clone()).unwrap();

        let robot_only = plan(Variant::RobotOnly);
        assert_eq!(robot_only.robot, source("data/robot", Some("lat/robot")));
        assert_eq!(robot_only.human, None);
        assert_eq!(ignored(&robot_only), ["human_latents: the robot_only variant uses no human data"]);

        let no_tactile = plan(Variant::NoTactile);
        assert_eq!(no_tactile.robot, source("data/robot", None));
        assert_eq!(no_tactile.human, source("data/human", None));
        assert_eq!(no_tactile.ignored.len(), 2, "{:?}", no_tactile.ignored);

        for v in [Variant::NoAlignment, Variant::Full] {
            let p = plan(v);
            assert_eq!(p.robot, source("data/robot", Some("lat/robot")));
            assert_eq!(p.human, source("data/human", Some("lat/human")));
            assert!(p.ignored.is_empty() && p.robot_encoder.is_none());
        }
        // A tactile variant without touch reads no latents and says so.
        let untouched = plan_inputs(Task::Pivoting.name(), Variant::Full, false, all).unwrap();
        assert_eq!(untouched.human, source("data/human", None));
        assert!(untouched.ignored.iter().all(|i| i.why.contains("reads no tactile latents")));
    }

    #[test]
    fn missing_inputs_are_named_with_the_manifest() {
        let e = error(plan_inputs(Task::Pivoting.name(), Variant::Full, true, given(true, true, [true, false], false)));
        assert!(e.contains("the full variant needs human_latents") && e.contains("tactalign align"), "{e}");
        assert!(e.ends_with("(data/manifest.json)"), "{e}");
        let e = error(plan_inputs(
            Task::Pivoting.name(),
            Variant::RobotOnly,
            true,
            given(true, false, [false, false], false),
        ));
        assert!(e.contains("needs robot_latents"), "{e}");
        let e =
            error(plan_inputs(Task::Insertion.name(), Variant::NoTactile, true, given(true, false, [false; 2], false)));
        assert!(e.contains("lists no insertion co-training recording of the human"), "{e}");
        let e = error(plan_inputs(
            Task::LightBulb.name(),
            Variant::RobotOnly,
            true,
            given(false, true, [false, true], true),
        ));
        assert!(e.contains("lists no light_bulb co-training recording of the robot"), "{e}");
    }

    #[test]
    fn a_task_without_robot_demonstrations_needs_the_encoder_named() {
        let bulb = |encoder| {
            plan_inputs(Task::LightBulb.name(), Variant::Full, true, given(false, true, [true, true], encoder))
        };
        let e = error(bulb(false));
        assert!(e.contains("has no robot light_bulb demonstrations") && e.contains("robot_encoder"), "{e}");
        let plan = bulb(true).unwrap();
        assert_eq!((&plan.robot, &plan.robot_encoder), (&None, &Some(PathBuf::from("enc"))));
        assert_eq!(ignored(&plan), ["robot_latents: the data has no robot light_bulb demonstrations"]);
        // Without touch the encoder is not needed.
        let plan = plan_inputs(Task::LightBulb.name(), Variant::NoTactile, true, given(false, true, [false; 2], false))
            .unwrap();
        assert_eq!((plan.robot, plan.robot_encoder), (None, None));
    }

    #[test]
    fn the_encoder_travels_with_a_tactile_policy_only() {
        let plan = |v| plan_inputs(Task::Pivoting.name(), v, true, given(true, true, [true, true], true)).unwrap();
        assert_eq!(plan(Variant::Full).robot_encoder, Some(PathBuf::from("enc")));
        let no_tactile = plan(Variant::NoTactile);
        assert_eq!(no_tactile.robot_encoder, None);
        assert!(ignored(&no_tactile).contains(&"robot_encoder: this no_tactile policy reads no touch".to_string()));
    }
}
