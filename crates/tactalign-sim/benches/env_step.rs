//! Simulated seconds per wall-clock second of the closed-loop environment on one
//! core: pivoting with the robot hand and skin (100 fps observations), driven by the
//! scripted demonstrator at the 10 Hz control rate. Goal: at least 20x real time.
//!
//! ```text
//! cargo bench -p tactalign-sim --bench env_step
//! ```

use std::time::Instant;

use tactalign_data::task::Task;
use tactalign_sim::env::Env;
use tactalign_sim::objects::seen_object;

fn main() {
    let Some(cheezit) = seen_object(Task::Pivoting) else { return };
    let mut rates = Vec::new();
    for seed in 0..5 {
        let Ok(mut env) = Env::reset(Task::Pivoting, cheezit, seed) else { return };
        let start = Instant::now();
        let mut frames = 0;
        while env.time_s() < 10.0 {
            let action = env.expert_action().unwrap_or_else(|| vec![0.0, 0.0, 0.3, 0.0, 0.0, 0.0]);
            match env.step(&action) {
                Ok(f) => frames += f.len(),
                Err(e) => return eprintln!("{e}"),
            }
        }
        let wall = start.elapsed().as_secs_f64();
        rates.push(env.time_s() / wall);
        if seed == 0 {
            println!("env_step: pivoting, robot skin, {frames} frames in {:.1} s simulated", env.time_s());
        }
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "  simulated seconds per wall second: median {:.0}x (min {:.0}x, max {:.0}x, 5 runs)",
        rates[2], rates[0], rates[4]
    );
}
