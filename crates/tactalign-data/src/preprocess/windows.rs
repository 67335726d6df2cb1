//! 0.1 s tactile windows, one per fingertip per time step (SPEC 1.2).
//!
//! The window of fingertip k at frame t holds frames `t - W + 1 ..= t` of that
//! fingertip, shape `(W, n, 3)` flattened frame-major: glove `3 x 1 x 3` at 30 fps,
//! robot `10 x 30 x 3` at 100 fps. Windows are causal, so the same window can be
//! built online during a rollout. The first `W - 1` frames of an episode have no
//! full history: their missing frames repeat frame 0 (edge padding).

use crate::recording::FrameArray;

/// Window length, seconds (paper Sec. "Tactile Self-supervised Learning").
pub const WINDOW_SECS: f64 = 0.1;

/// `W`, frames in a 0.1 s window at `fps` (3 at 30 fps, 10 at 100 fps).
pub fn window_frames(fps: u32) -> usize {
    ((WINDOW_SECS * f64::from(fps)).round() as usize).max(1)
}

/// Appends the `(W, per_finger)` window of fingertip slot `k` ending at frame `t`
/// to `out`. `tactile` is `(T, K * per_finger)`; `t` past the end is clamped to the
/// last frame.
pub fn push_window(tactile: &FrameArray, per_finger: usize, k: usize, t: usize, w: usize, out: &mut Vec<f32>) {
    let last = tactile.len().saturating_sub(1);
    let t = t.min(last);
    for i in 0..w {
        // Frame t - (w - 1) + i, clamped at 0.
        let frame = (t + i + 1).saturating_sub(w);
        if let Some(row) = tactile.row(frame) {
            out.extend_from_slice(&row[k * per_finger..(k + 1) * per_finger]);
        }
    }
}

/// Which episode, frame and fingertip slot a window came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
pub struct WindowIndex {
    /// Episode index in its dataset.
    pub episode: u32,
    /// Frame index within the episode (the window's last frame).
    pub frame: u32,
    /// Fingertip slot (position in the sensor's `fingers`).
    pub finger: u8,
}

/// A batch of windows: `values` is `(N, W, per_finger)` row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Windows {
    /// Frames per window.
    pub frames: usize,
    /// Values per frame of one fingertip (`n * 3`).
    pub per_finger: usize,
    /// `(N, W, per_finger)` values.
    pub values: Vec<f32>,
    /// `N` origins, in the same order.
    pub index: Vec<WindowIndex>,
}

impl Windows {
    /// An empty batch of `(W, per_finger)` windows.
    pub fn new(frames: usize, per_finger: usize) -> Self {
        Self { frames, per_finger, values: Vec::new(), index: Vec::new() }
    }

    /// `N`, the number of windows.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Values of one window, `(W, per_finger)`.
    pub fn window(&self, i: usize) -> Option<&[f32]> {
        let size = self.frames * self.per_finger;
        self.values.get(i * size..(i + 1) * size)
    }

    /// Appends the windows of every fingertip at every `stride`-th frame of one
    /// episode's processed tactile array.
    pub fn push_episode(&mut self, episode: u32, tactile: &FrameArray, stride: usize) {
        let fingers = tactile.width() / self.per_finger.max(1);
        for t in (0..tactile.len()).step_by(stride.max(1)) {
            for k in 0..fingers {
                push_window(tactile, self.per_finger, k, t, self.frames, &mut self.values);
                self.index.push(WindowIndex { episode, frame: t as u32, finger: k as u8 });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_lengths_follow_the_frame_rate() {
        assert_eq!(window_frames(30), 3);
        assert_eq!(window_frames(100), 10);
        assert_eq!(window_frames(5), 1);
    }

    #[test]
    fn first_frames_repeat_frame_zero() {
        // Two fingertips, one value each; frame t holds (t, 10 t).
        let tactile = FrameArray::new(2, (0..5).flat_map(|t| [t as f32, 10.0 * t as f32]).collect()).unwrap();
        let mut out = Vec::new();
        push_window(&tactile, 1, 1, 1, 3, &mut out);
        assert_eq!(out, vec![0.0, 0.0, 10.0]);
        out.clear();
        push_window(&tactile, 1, 0, 4, 3, &mut out);
        assert_eq!(out, vec![2.0, 3.0, 4.0]);
    }

    #[test]
    fn episode_windows_are_indexed_frame_then_finger() {
        let tactile = FrameArray::new(2, (0..4).flat_map(|t| [t as f32, -(t as f32)]).collect()).unwrap();
        let mut w = Windows::new(2, 1);
        w.push_episode(7, &tactile, 2);
        assert_eq!(w.len(), 4);
        assert_eq!(w.index[1], WindowIndex { episode: 7, frame: 0, finger: 1 });
        assert_eq!(w.index[2], WindowIndex { episode: 7, frame: 2, finger: 0 });
        assert_eq!(w.window(2).unwrap(), &[1.0, 2.0]);
        assert_eq!(w.window(3).unwrap(), &[-1.0, -2.0]);
    }
}
