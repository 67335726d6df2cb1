//! Recordings: embodiments, fingertips, sensor layouts, episodes and datasets.
//!
//! These are the in-memory form of SPEC 3's data contract. The on-disk form is the
//! LeRobot v3.0 dataset of [`crate::lerobot`].

mod embodiment;
mod episode;
mod frame;
mod layout;

pub use embodiment::{Embodiment, Finger, ObjectCategory};
pub use episode::{Dataset, DatasetSpec, Episode, EpisodeColumns, EpisodeMeta, FrameArray, POSE_DIM};
pub use frame::Frame;
pub use layout::{AXES, FingertipShape, GLOVE_TIP, SKIN_TIP, SensorLayout};
