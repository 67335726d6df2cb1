//! Named run sizes.

use serde::{Deserialize, Serialize};

/// Named sizes of a run, shared by the benchmark and every model: `tiny` runs in
/// seconds for tests, `default` is the demo (minutes on a laptop CPU), `paper` has
/// the paper's counts and model sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// Seconds, for tests.
    Tiny,
    /// The demo: minutes on a laptop.
    Default,
    /// The paper's counts.
    Paper,
}

impl std::str::FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "tiny" => Ok(Preset::Tiny),
            "default" => Ok(Preset::Default),
            "paper" => Ok(Preset::Paper),
            other => Err(format!("unknown preset {other:?}, expected tiny, default or paper")),
        }
    }
}
