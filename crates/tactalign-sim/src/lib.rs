//! The synthetic tactile benchmark: a physically grounded stand-in for the lab.
//!
//! ```text
//! world (Rapier, compliant fingertips) ─► sensors (glove / skin raw counts)
//!        ▲                                      │
//! tasks (scenes, success tests, demonstrators) ─► record (LeRobot episodes)
//! ```

pub mod env;
pub mod hand;
pub mod hardware;
pub mod objects;
pub mod record;
pub mod sensors;
pub mod synth;
pub mod tasks;
pub mod world;
