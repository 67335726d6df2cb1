//! One frame of observations as a robot streams it: the row of a dataset that the
//! real-time policy runner consumes and the closed-loop environment produces.

/// One robot frame, as a dataset row (SPEC 3's features, unbatched).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Raw skin counts, `[K * n * 3]`.
    pub tactile: Vec<f32>,
    /// Fingertip positions, metres, `[K * 3]`.
    pub fingertip_pos: Vec<f32>,
    /// Wrist position (m) and rotation vector (rad), `[6]`.
    pub wrist_pose: [f32; 6],
    /// Object position (m) and rotation vector (rad), `[6]`; NaN where unknown.
    pub object_pose: [f32; 6],
    /// Contact force per fingertip, newtons, sensor frame, `[K * 3]`; NaN where unknown.
    pub force: Vec<f32>,
}
