//! Speed and physics of one episode configuration: for the zero genome and three random ones
//! (two `paper`, one `original`), the final pose, the largest anchor gap, body speed and motor
//! torque, and the seconds per 10,000-step episode.
//!
//! `cargo run --release -p sim-core --example joint_models -- '{"joint_model": "impulse",
//! "solver_iterations": 4}'` (any `EpisodeConfig` fields as JSON; none: the default).

use sim_core::episode::{EpisodeConfig, run, run_observed};
use sim_core::{Genome, Preset, Seed};
use std::time::Instant;

fn main() {
    let config: EpisodeConfig = std::env::args()
        .nth(1)
        .map_or_else(EpisodeConfig::default, |j| {
            serde_json::from_str(&j).expect("an EpisodeConfig as JSON")
        });
    println!(
        "{}",
        serde_json::to_string(&config).expect("config serializes")
    );
    for (name, g) in [
        ("zeros", Genome::zeros(Preset::Paper)),
        ("r1", Genome::from_seed(Preset::Paper, Seed::root(1))),
        ("r2", Genome::from_seed(Preset::Paper, Seed::root(2))),
        ("o1", Genome::from_seed(Preset::Original, Seed::root(1))),
    ] {
        let mut gap: f64 = 0.0;
        let mut speed: f64 = 0.0;
        let mut torque: f64 = 0.0;
        let observed = run_observed(&g, &config, &mut |s| {
            for j in 0..8 {
                gap = gap.max(s.anchor_gap(j));
                torque = torque.max(s.motor_torque(j).unwrap_or(0.0).abs());
            }
            for i in 0..9 {
                speed = speed.max(s.link_speed(i));
            }
        })
        .expect("episode runs");
        let t0 = Instant::now();
        let plain = run(&g, &config).expect("episode runs");
        let seconds = t0.elapsed().as_secs_f64();
        assert_eq!(observed, plain, "observing changed the episode");
        let n = plain.len();
        println!(
            "{name}: x={:.4} y={:.4} z={:.4} touch={:?} gap={gap:.2e} speed={speed:.2} torque={torque:.2} seconds={seconds:.3}",
            plain.x[n - 1],
            plain.y[n - 1],
            plain.z[n - 1],
            plain.touch[n - 1]
        );
    }
}
