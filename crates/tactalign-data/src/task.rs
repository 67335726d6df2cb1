//! The four benchmark tasks: their names on disk, control rates, chunk execution and
//! action spaces, the vocabulary every stage shares.
//!
//! | task | action (robot base frame) | control | executed per chunk |
//! |---|---|---|---|
//! | pivoting | index fingertip position + wrist rotation vector (6) | 10 Hz | 4 |
//! | insertion | same (6) | 10 Hz | 2 |
//! | lid closing | same (6) | 10 Hz | 8 |
//! | light bulb | four fingertip positions (12) | 30 Hz | 12 |

use serde::{Deserialize, Serialize};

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
        self != Task::LightBulb
    }

    /// Names of the action dimensions.
    pub fn action_names(self) -> Vec<String> {
        match self {
            Task::LightBulb => ["thumb", "index", "middle", "ring"]
                .iter()
                .flat_map(|f| ["x", "y", "z"].map(|a| format!("{f}.pos.{a}")))
                .collect(),
            _ => ["index.pos.x", "index.pos.y", "index.pos.z", "wrist.rotvec.x", "wrist.rotvec.y", "wrist.rotvec.z"]
                .map(String::from)
                .to_vec(),
        }
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_match_the_serde_names() {
        for task in Task::ALL {
            assert_eq!(Task::from_name(task.name()), Some(task));
            assert_eq!(serde_json::to_string(&task).unwrap(), format!("\"{}\"", task.name()));
        }
        assert_eq!(Task::from_name("juggling"), None);
    }
}
