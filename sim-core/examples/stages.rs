//! Where a 10,000-step episode's time goes: Rapier's per-stage timers, the controller, the touch
//! lookup and setting the motor targets (heap allocations per step: run it under
//! `valgrind --tool=dhat` with two step counts and take the difference).
//!
//! `cargo run --release -p sim-core --features profile --example stages -- [--genomes N]
//! [--steps S] [--config JSON]` prints, for each stage, microseconds per step (median over the
//! genomes, which alternate presets as in the episode benchmark). Without `--features profile`
//! Rapier's own stages read zero and only the outer split is measured.

use std::time::{Duration, Instant};

use sim_core::episode::{EpisodeConfig, Simulation};
use sim_core::{Genome, Preset, Seed};

const STAGES: [&str; 16] = [
    "rapier step (whole)",
    "  user changes",
    "  collision detection",
    "    broad phase",
    "    narrow phase",
    "    final broad phase (AABB update)",
    "  island construction",
    "  island constraints collection",
    "  update (forward kinematics, integration)",
    "  solver",
    "    velocity assembly",
    "    velocity resolution",
    "    velocity update + writeback",
    "  CCD",
    "touch lookup",
    "controller + set motor targets",
];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let genomes: u64 = get("--genomes").map_or(6, |v| v.parse().expect("--genomes N"));
    let steps: usize = get("--steps").map_or(10_000, |v| v.parse().expect("--steps S"));
    let mut config: EpisodeConfig = get("--config").map_or_else(EpisodeConfig::default, |j| {
        serde_json::from_str(&j).expect("--config: an EpisodeConfig as JSON")
    });
    config.steps = steps;

    let mut per_genome: Vec<[f64; STAGES.len()]> = Vec::new();
    let mut totals = Vec::new();
    for i in 0..genomes {
        let preset = if i.is_multiple_of(2) {
            Preset::Paper
        } else {
            Preset::Original
        };
        let genome = Genome::from_seed(preset, Seed::root(0).label("bench-genome").index(i));
        let mut sim = Simulation::new(&genome, &config).expect("valid config");
        sim.enable_counters();
        let mut t = [Duration::ZERO; STAGES.len()];
        let start = Instant::now();
        for _ in 0..steps {
            let s = Instant::now();
            sim.advance();
            t[0] += s.elapsed();
            let c = sim.counters();
            let st = &c.stages;
            t[1] += st.user_changes.time();
            t[2] += st.collision_detection_time.time();
            t[3] += c.cd.broad_phase_time.time();
            t[4] += c.cd.narrow_phase_time.time();
            t[5] += c.cd.final_broad_phase_time.time();
            t[6] += st.island_construction_time.time();
            t[7] += st.island_constraints_collection_time.time();
            t[8] += st.update_time.time();
            t[9] += st.solver_time.time();
            t[10] += c.solver.velocity_assembly_time.time();
            t[11] += c.solver.velocity_resolution_time.time();
            t[12] += c.solver.velocity_update_time.time() + c.solver.velocity_writeback_time.time();
            t[13] += st.ccd_time.time();
            let s = Instant::now();
            sim.read_touch();
            t[14] += s.elapsed();
            let s = Instant::now();
            let targets = sim.think();
            sim.act(&targets);
            t[15] += s.elapsed();
        }
        let total = start.elapsed().as_secs_f64();
        totals.push(total);
        per_genome.push(t.map(|d| d.as_secs_f64() * 1e6 / steps as f64));
        println!(
            "genome {i} ({preset}): {total:.3} s, x {:.3}",
            sim.torso_position()[0]
        );
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!();
    println!("stage\tus/step (median of {genomes} genomes, {steps} steps)");
    for (k, name) in STAGES.iter().enumerate() {
        println!(
            "{name}\t{:.2}",
            median(per_genome.iter().map(|t| t[k]).collect())
        );
    }
    println!(
        "whole loop\t{:.2}",
        median(totals.iter().map(|s| s * 1e6 / steps as f64).collect())
    );
    println!("episode seconds (median)\t{:.3}", median(totals));
}
