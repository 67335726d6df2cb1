//! Tasks: a [`TaskSpec`] is what a policy needs to know of any task (its name on disk,
//! control rate, chunk execution and action space); [`Task`] names the four benchmark
//! tasks, the ones the simulator can roll out, with their specs:
//!
//! | task | action (robot base frame) | control | executed per chunk |
//! |---|---|---|---|
//! | pivoting | index fingertip position + wrist rotation vector (6) | 10 Hz | 4 |
//! | insertion | same (6) | 10 Hz | 2 |
//! | lid closing | same (6) | 10 Hz | 8 |
//! | light bulb | four fingertip positions (12) | 30 Hz | 12 |

use serde::{Deserialize, Serialize};

use crate::recording::Finger;

/// A benchmark task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Push a box against a low wall until it pivots up, without dropping it.
    Pivoting,
    /// Search for and insert a grasped adapter into an outlet.
    Insertion,
    /// Search, align and close a grasped lid on a bottle.
    LidClosing,
    /// Turn a bulb with four fingertips until it is seated.
    LightBulb,
}

impl Task {
    /// All tasks.
    pub const ALL: [Task; 4] = [Task::Pivoting, Task::Insertion, Task::LidClosing, Task::LightBulb];

    /// The name used on disk (the LeRobot task string).
    pub fn name(self) -> &'static str {
        match self {
            Task::Pivoting => "pivoting",
            Task::Insertion => "insertion",
            Task::LidClosing => "lid_closing",
            Task::LightBulb => "light_bulb",
        }
    }

    /// The task named `name`.
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Policy control rate, Hz (paper App. "Policy Rollouts").
    pub fn control_hz(self) -> u32 {
        match self {
            Task::LightBulb => 30,
            _ => 10,
        }
    }

    /// Actions executed from each predicted chunk of 32.
    pub fn actions_per_chunk(self) -> usize {
        match self {
            Task::Pivoting => 4,
            Task::Insertion => 2,
            Task::LidClosing => 8,
            Task::LightBulb => 12,
        }
    }

    /// Whether the task is learned from human demonstrations alone, with zero robot
    /// data (the light bulb, paper Table 3).
    pub fn human_only(self) -> bool {
        self == Task::LightBulb
    }

    /// Whether the action and the policy's proprioception carry the wrist (the
    /// light bulb's wrist stays still; paper App. "H2R Policy -- Lightbulb Screwing").
    pub fn has_wrist(self) -> bool {
        self.action_space().has_wrist()
    }

    /// Its [`TaskSpec`].
    pub fn spec(self) -> TaskSpec {
        TaskSpec {
            name: self.name().to_string(),
            control_hz: self.control_hz(),
            actions_per_chunk: self.actions_per_chunk(),
            action: self.action_space(),
        }
    }

    /// What its actions command: the four fingertips for the light bulb, the index
    /// fingertip and the wrist otherwise.
    pub fn action_space(self) -> ActionSpace {
        match self {
            Task::LightBulb => ActionSpace::Fingertips(Finger::ALL.to_vec()),
            _ => ActionSpace::IndexAndWrist,
        }
    }

    /// Names of the action dimensions.
    pub fn action_names(self) -> Vec<String> {
        self.action_space().names()
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Control rate of a task that is not the benchmark's, unless its manifest says
/// (the paper's, for pivoting, insertion and lid closing), Hz.
pub const DEFAULT_CONTROL_HZ: u32 = 10;

/// Actions executed per predicted chunk for a task that is not the benchmark's,
/// unless its manifest says (a quarter of the chunk of 32, as lid closing).
pub const DEFAULT_ACTIONS_PER_CHUNK: usize = 8;

/// What any task is to a policy: its name (the episodes' `task`), its control rate,
/// how many actions of each predicted chunk are executed, and what its actions
/// command. The benchmark's come from [`Task::spec`]; a lab's from its manifest and
/// its datasets' action names (`Manifest::task_spec`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The name on disk, the LeRobot task string.
    pub name: String,
    /// Policy control rate, Hz.
    pub control_hz: u32,
    /// Actions executed from each predicted chunk.
    pub actions_per_chunk: usize,
    /// What the actions command.
    pub action: ActionSpace,
}

impl TaskSpec {
    /// The benchmark task this is, if it is one (by name and spec): the tasks
    /// closed-loop rollouts exist for.
    pub fn benchmark(&self) -> Option<Task> {
        Task::from_name(&self.name).filter(|t| t.spec() == *self)
    }

    /// Whether the action and the policy's proprioception carry the wrist.
    pub fn has_wrist(&self) -> bool {
        self.action.has_wrist()
    }
}

impl std::fmt::Display for TaskSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name)
    }
}

/// What a task's actions command (robot base frame), as their names say (SPEC 1.6).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionSpace {
    /// The index fingertip's position (m) and the wrist's rotation vector (rad), `[6]`:
    /// `index.pos.{x,y,z}`, `wrist.rotvec.{x,y,z}` (pivoting, insertion, lid closing).
    IndexAndWrist,
    /// These fingertips' positions (m) in order, `[F * 3]`: `<finger>.pos.{x,y,z}`
    /// (the light bulb's four).
    Fingertips(Vec<Finger>),
    /// Anything else (joint targets, a gripper...): learned and commanded as recorded,
    /// as absolute targets only.
    Other,
}

impl ActionSpace {
    /// The space that action dimensions named `names` span.
    pub fn of(names: &[String]) -> ActionSpace {
        if *names == ActionSpace::IndexAndWrist.names() {
            return ActionSpace::IndexAndWrist;
        }
        let fingers: Vec<Finger> =
            names.chunks(3).map_while(|axes| Finger::ALL.into_iter().find(|&f| *axes == position_names(f))).collect();
        let distinct = fingers.iter().enumerate().all(|(i, f)| !fingers[..i].contains(f));
        if !names.is_empty() && fingers.len() * 3 == names.len() && distinct {
            ActionSpace::Fingertips(fingers)
        } else {
            ActionSpace::Other
        }
    }

    /// The names of the action dimensions it spans, in order (none for
    /// [`ActionSpace::Other`], whose names are the recording's).
    pub fn names(&self) -> Vec<String> {
        let wrist = self.has_wrist().then(|| ["x", "y", "z"].map(|a| format!("wrist.rotvec.{a}")));
        self.fingers().iter().flat_map(|&f| position_names(f)).chain(wrist.into_iter().flatten()).collect()
    }

    /// Whether the actions carry the wrist rotation.
    pub fn has_wrist(&self) -> bool {
        *self == ActionSpace::IndexAndWrist
    }

    /// The fingertips whose positions the actions command, in action order (none
    /// for [`ActionSpace::Other`]).
    pub fn fingers(&self) -> &[Finger] {
        match self {
            ActionSpace::IndexAndWrist => &[Finger::Index],
            ActionSpace::Fingertips(fingers) => fingers,
            ActionSpace::Other => &[],
        }
    }

    /// Whether actions can be predicted relative to where the hand is (positions and
    /// the wrist, not [`ActionSpace::Other`]).
    pub fn allows_relative(&self) -> bool {
        *self != ActionSpace::Other
    }
}

/// A fingertip's position action names, `<finger>.pos.{x,y,z}`.
fn position_names(finger: Finger) -> [String; 3] {
    ["x", "y", "z"].map(|a| format!("{finger}.pos.{a}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_spaces_are_read_from_the_names() {
        assert_eq!(Task::Pivoting.spec().action, ActionSpace::IndexAndWrist);
        assert_eq!(Task::LightBulb.spec().action, ActionSpace::Fingertips(Finger::ALL.to_vec()));
        let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            ActionSpace::of(&names(&["middle.pos.x", "middle.pos.y", "middle.pos.z"])),
            ActionSpace::Fingertips(vec![Finger::Middle])
        );
        for other in [
            &["joint.0", "joint.1"][..],
            &["index.pos.x", "index.pos.y"],
            &["index.pos.x", "index.pos.y", "index.pos.z", "index.pos.x", "index.pos.y", "index.pos.z"],
            &["index.pos.x", "index.pos.y", "index.pos.z", "gripper"],
            &[],
        ] {
            assert_eq!(ActionSpace::of(&names(other)), ActionSpace::Other, "{other:?}");
        }
        assert!(!ActionSpace::Other.allows_relative() && ActionSpace::Other.fingers().is_empty());
        // The names on disk (SPEC 1.6), and back.
        let wrist_tasks =
            ["index.pos.x", "index.pos.y", "index.pos.z", "wrist.rotvec.x", "wrist.rotvec.y", "wrist.rotvec.z"];
        assert_eq!(Task::Insertion.action_names(), names(&wrist_tasks));
        let bulb = Task::LightBulb.action_names();
        assert_eq!((bulb.len(), &bulb[0][..], &bulb[11][..]), (12, "thumb.pos.x", "ring.pos.z"));
        for task in Task::ALL {
            assert_eq!(ActionSpace::of(&task.action_names()), task.action_space(), "{task}");
        }
        assert!(ActionSpace::Other.names().is_empty());
    }

    #[test]
    fn only_a_benchmark_task_with_its_own_spec_is_the_benchmark_task() {
        for task in Task::ALL {
            assert_eq!(task.spec().benchmark(), Some(task));
        }
        let faster = TaskSpec { control_hz: 20, ..Task::Insertion.spec() };
        let pour = TaskSpec { name: "pour".into(), ..Task::Insertion.spec() };
        assert_eq!((faster.benchmark(), pour.benchmark()), (None, None));
    }

    #[test]
    fn names_parse_back_and_match_the_serde_names() {
        for task in Task::ALL {
            assert_eq!(Task::from_name(task.name()), Some(task));
            assert_eq!(serde_json::to_string(&task).unwrap(), format!("\"{}\"", task.name()));
        }
        assert_eq!(Task::from_name("juggling"), None);
    }
}
