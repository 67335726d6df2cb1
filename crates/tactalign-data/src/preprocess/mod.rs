//! Preprocessing: from raw recordings to processed signals, contact flags, tactile
//! windows and pose normalisation (SPEC 1.1, 1.2, 1.4).

mod pose_norm;
mod savgol;
mod signal;
mod windows;

pub use pose_norm::{AxisNorm, PoseNorm, TaskPoseNorms, fit_task_norms};
pub use savgol::SavgolConfig;
pub use signal::{
    ProcessedEpisode, SignalConfig, baseline, contact_flags, fingertip_norms, glove_baseline, process_episode,
    process_frame_in_place, touch_norm,
};
pub use windows::{WINDOW_SECS, WindowIndex, Windows, push_window, window_frames};
