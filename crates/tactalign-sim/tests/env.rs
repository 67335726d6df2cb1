//! The closed-loop environment: stepping, observations and success.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use tactalign_data::task::Task;
use tactalign_sim::env::{Env, EnvError};
use tactalign_sim::objects::{object, seen_object};

#[test]
fn expert_at_the_control_rate_succeeds_in_the_environment() {
    for task in Task::ALL {
        expert_succeeds(task);
    }
}

fn expert_succeeds(task: Task) {
    let object = seen_object(task).unwrap();
    let mut wins = 0;
    for seed in 0..3 {
        let mut env = Env::reset(task, object, seed).unwrap();
        while let Some(action) = env.expert_action() {
            let frames = env.step(&action).unwrap();
            // 100 fps observations over one control period (10 or 30 Hz).
            let per_period = 100 / task.control_hz() as usize;
            assert!(frames.len() == per_period || frames.len() == per_period + 1, "{}", frames.len());
            assert_eq!(frames[0].tactile.len(), 4 * 30 * 3);
            assert_eq!(frames[0].fingertip_pos.len(), 12);
            if env.time_s() > env.time_limit_s() {
                break;
            }
        }
        wins += usize::from(env.success());
    }
    assert!(wins >= 2, "{task}: {wins}/3");
}

#[test]
fn holding_still_does_not_succeed_and_baseline_matches_the_rest() {
    let cheezit = seen_object(Task::Pivoting).unwrap();
    let mut env = Env::reset(Task::Pivoting, cheezit, 0).unwrap();
    let start = env.expert_action().unwrap();
    let mut last = Vec::new();
    for _ in 0..20 {
        last = env.step(&start).unwrap();
    }
    assert!(!env.success());
    // Untouched skin reads its baseline plus drift and noise: well under 30 counts.
    let residual: f32 =
        last[0].tactile.iter().zip(env.baseline()).map(|(a, b)| (a - b).powi(2)).sum::<f32>().sqrt() / 2.0;
    assert!(residual < 30.0, "{residual}");
}

#[test]
fn bad_actions_and_objects_are_refused() {
    let cheezit = seen_object(Task::Pivoting).unwrap();
    let mut env = Env::reset(Task::Pivoting, cheezit, 0).unwrap();
    assert!(matches!(env.step(&[0.0; 5]), Err(EnvError::BadAction { expected: 6, .. })));
    assert!(matches!(env.step(&[f32::NAN; 6]), Err(EnvError::BadAction { .. })));
    let adapter = object("rvp_plus").unwrap();
    assert!(matches!(Env::reset(Task::Pivoting, adapter, 0), Err(EnvError::WrongObject { .. })));
    let mut bulb = Env::reset(Task::LightBulb, object("bulb").unwrap(), 0).unwrap();
    assert!(matches!(bulb.step(&[0.0; 6]), Err(EnvError::BadAction { expected: 12, .. })));
}
