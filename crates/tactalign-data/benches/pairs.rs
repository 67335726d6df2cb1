//! The pseudo-pair search on 10^6 human x 10^6 robot transitions, on every core
//! (goal: under 10 s on the 2-core reference machine).
//!
//! ```text
//! cargo bench -p tactalign-data --bench pairs                  # 10^6 x 10^6
//! TRANSITIONS=100000 REPEATS=1 cargo bench -p tactalign-data --bench pairs
//! ```
//!
//! The transitions imitate the alignment recordings (normalised units): 40
//! groups (10 reset/goal states x 4 fingertips) of demonstrations in which the
//! fingertip approaches the object, pushes it through a turn, then holds still
//! with sensor-level jitter, so that the held-still frames share one pose and
//! point their motion in random directions (the hard case for the search). The
//! glove demonstrations are shorter (30 fps against 100 fps) and more varied.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tactalign_data::pairs::{Groups, PairConfig, Transition, direction, pseudo_pairs};
use tactalign_data::preprocess::WindowIndex;

const GROUPS: usize = 40;

fn median(mut secs: Vec<f64>) -> f64 {
    secs.sort_by(f64::total_cmp);
    secs[secs.len() / 2]
}

/// One demonstration of `frames` frames in group `group`: its transitions.
fn demonstration(rng: &mut ChaCha8Rng, group: usize, episode: u32, frames: usize, spread: f64) -> Vec<Transition> {
    let jitter = |rng: &mut ChaCha8Rng, s: f64| [0; 3].map(|_| s * rng.random_range(-1.0..1.0));
    let base = (group % 10) as f64 * 0.2;
    let start = jitter(rng, spread).map(|v| v + base - 1.0);
    let contact = jitter(rng, 0.3 * spread).map(|v| v + base);
    let turn = 0.8 + 0.4 * rng.random_range(0.0..1.0);
    let pose_at = |i: usize, rng: &mut ChaCha8Rng| {
        let s = i as f64 / (frames - 1) as f64;
        let approach = (s / 0.4).min(1.0);
        let push = ((s - 0.4) / 0.3).clamp(0.0, 1.0);
        let mut pose = [0.0; 9];
        for a in 0..3 {
            pose[a] = start[a] + (contact[a] - start[a]) * approach + 0.3 * push;
        }
        pose[4] = turn * push; // object rotation about one axis
        for v in &mut pose {
            *v += 1e-3 * rng.random_range(-1.0..1.0);
        }
        (pose, (0.4..0.9).contains(&s))
    };
    let mut out = Vec::with_capacity(frames - 1);
    let (mut pose, mut contact_now) = pose_at(0, rng);
    for i in 0..frames - 1 {
        let (next, next_contact) = pose_at(i + 1, rng);
        let mut motion = [0.0; 9];
        motion[..3].copy_from_slice(&direction([0, 1, 2].map(|a| next[a] - pose[a])));
        motion[3..].copy_from_slice(&direction([3, 4, 5, 6, 7, 8].map(|a| next[a] - pose[a])));
        let finger = (group % 4) as u8;
        out.push(Transition {
            at: WindowIndex { episode, frame: i as u32, finger },
            pose,
            motion,
            contact: contact_now,
            level: 0.0,
        });
        (pose, contact_now) = (next, next_contact);
    }
    out
}

/// `total` transitions spread over the groups, in demonstrations of `frames`.
fn side(seed: u64, total: usize, frames: usize, spread: f64) -> Groups {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut groups = Groups::new();
    let per_group = total / GROUPS;
    let mut episode = 0;
    for g in 0..GROUPS {
        let key = ("pivoting".to_string(), "cheezit".to_string(), (g / 4) as u32, 0, (g % 4) as u8);
        let list: &mut Vec<Transition> = groups.entry(key).or_default();
        while list.len() < per_group {
            let mut demo = demonstration(&mut rng, g, episode, frames, spread);
            demo.truncate(per_group - list.len());
            list.extend(demo);
            episode += 1;
        }
    }
    groups
}

fn main() {
    // `cargo bench` passes `--bench`; anything else is ignored.
    let var = |name: &str, default: usize| std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    let (total, repeats) = (var("TRANSITIONS", 1_000_000), var("REPEATS", 3).max(1));
    let human = side(1, total, 300, 0.3);
    let robot = side(2, total, 1000, 0.15);
    let count = |g: &Groups| g.values().map(Vec::len).sum::<usize>();
    println!("{} human x {} robot transitions in {GROUPS} groups", count(&human), count(&robot));
    let cfg = PairConfig::default();
    let mut secs = Vec::new();
    let mut last = None;
    for _ in 0..repeats {
        let start = Instant::now();
        match pseudo_pairs(&human, &robot, &cfg) {
            Ok(p) => last = Some(p.counts),
            Err(e) => return eprintln!("pseudo-pairs failed: {e}"),
        }
        secs.push(start.elapsed().as_secs_f64());
    }
    if let Some(c) = last {
        println!("pairs: {} within delta, {} contact-consistent", c.within_delta, c.contact_consistent);
    }
    println!("pseudo-pair search: runs {secs:.2?}, median {:.2} s of {repeats}", median(secs.clone()));
}
