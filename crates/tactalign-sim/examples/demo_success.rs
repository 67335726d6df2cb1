//! How often the scripted demonstrators succeed, per object and embodiment, over N
//! seeded episodes of one task (what `synth` keeps or drops):
//!
//! ```text
//! cargo run --release -p tactalign-sim --example demo_success -- insertion 20
//! ```

use std::process::ExitCode;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tactalign_data::recording::{Embodiment, SensorLayout};
use tactalign_data::task::Task;
use tactalign_sim::hand::Hand;
use tactalign_sim::objects::objects_of;
use tactalign_sim::record::{RecordOptions, Sensor, record};
use tactalign_sim::sensors::glove::{Glove, GloveParams};
use tactalign_sim::sensors::skin::{Skin, SkinParams};
use tactalign_sim::tasks::build_scene;
use tactalign_sim::world::World;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let Some(task) = args.next().as_deref().and_then(Task::from_name) else {
        eprintln!("usage: demo_success TASK [EPISODES]  (TASK: pivoting, insertion, lid_closing)");
        return ExitCode::FAILURE;
    };
    let episodes: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(20);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let glove = Glove::new(SensorLayout::glove(), GloveParams::default(), &mut rng);
    let skin = Skin::new(SensorLayout::skin(), SkinParams::default(), &mut rng);
    println!("| object | category | embodiment | successes | mean length [s] |\n|---|---|---|---:|---:|");
    for embodiment in Embodiment::ALL {
        let hand = Hand::of(embodiment);
        for object in objects_of(task) {
            let (mut wins, mut seconds) = (0, 0.0);
            for seed in 0..episodes {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut world = World::new();
                let mut scene = build_scene(task, &mut world, object, &hand, &mut rng);
                let fps = embodiment.default_fps();
                let opts = RecordOptions { fps, object_pose_known: false, object_pose_noise: (0.0, 0.0) };
                let rec = match embodiment {
                    Embodiment::Human => {
                        let mut session = glove.start_session(&mut rng);
                        record(&mut world, scene.as_mut(), &hand, Sensor::Glove(&glove, &mut session), &opts, &mut rng)
                    }
                    Embodiment::Robot => {
                        let mut session = skin.start_session(&mut rng);
                        record(&mut world, scene.as_mut(), &hand, Sensor::Skin(&skin, &mut session), &opts, &mut rng)
                    }
                };
                wins += usize::from(rec.success);
                seconds += rec.columns.action.len() as f64 / f64::from(fps);
            }
            println!(
                "| {} | {:?} | {embodiment} | {wins}/{episodes} | {:.1} |",
                object.name,
                object.category,
                seconds / episodes as f64
            );
        }
    }
    ExitCode::SUCCESS
}
