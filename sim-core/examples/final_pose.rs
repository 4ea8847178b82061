//! The torso's final x and y after an episode, for genome files given on the command line.
//!
//! `cargo run --release -p sim-core --example final_pose -- [--config JSON] GENOME.json...`
//! prints one line per genome: the file, x and y at the last training step. The episode is the
//! default `EpisodeConfig` with any fields of `--config` replaced. Used by
//! `fidelity_vs_pybullet.py` to put precog's displacements beside the PyBullet peer's.

use sim_core::Genome;
use sim_core::episode::{EpisodeConfig, run};

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut config = EpisodeConfig::default();
    if let Some(i) = args.iter().position(|a| a == "--config") {
        let json = args.get(i + 1).expect("--config JSON").clone();
        config = serde_json::from_str(&json).expect("--config: EpisodeConfig fields as JSON");
        args.drain(i..i + 2);
    }
    for path in args {
        let text = std::fs::read_to_string(&path).expect("a readable genome file");
        let genome: Genome = serde_json::from_str(&text).expect("a valid genome");
        let t = run(&genome, &config).expect("the episode runs");
        let last = config.steps - 1;
        println!("{path}\t{}\t{}", t.x[last], t.y[last]);
    }
}
