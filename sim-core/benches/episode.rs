//! Episode benchmark: the 10,000-step episode over a fixed set of random genomes, one core.
//!
//! `cargo bench -p sim-core --bench episode -- [--genomes N] [--steps S]` prints seconds per
//! episode for each genome and the median.

use std::time::Instant;

use sim_core::episode::{self, EpisodeConfig};
use sim_core::{Genome, Preset, Seed};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let genomes: u64 = get("--genomes").map_or(10, |v| v.parse().expect("--genomes N"));
    let steps: usize = get("--steps").map_or(10_000, |v| v.parse().expect("--steps S"));
    let config = EpisodeConfig {
        steps,
        ..EpisodeConfig::default()
    };
    println!("genome\tpreset\tseconds\tefficacy");
    let mut seconds = Vec::new();
    for i in 0..genomes {
        let preset = if i % 2 == 0 {
            Preset::Paper
        } else {
            Preset::Original
        };
        let genome = Genome::from_seed(preset, Seed::root(0).label("bench-genome").index(i));
        let start = Instant::now();
        let path = episode::run(&genome, &config).expect("a random genome simulates");
        let s = start.elapsed().as_secs_f64();
        println!("{i}\t{preset}\t{s:.3}\t{:.4}", path.efficacy());
        seconds.push(s);
    }
    seconds.sort_by(f64::total_cmp);
    println!();
    println!(
        "{genomes} episodes of {steps} steps: median {:.3} s, min {:.3} s, max {:.3} s",
        seconds[seconds.len() / 2],
        seconds[0],
        seconds[seconds.len() - 1]
    );
}
