use sim_core::episode::{EpisodeConfig, JointModel, run_observed};
use sim_core::{Genome, Preset, Seed};
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let jm = if args.get(1).map(|s| s.as_str()) == Some("mb") {
        JointModel::Multibody
    } else {
        JointModel::Impulse
    };
    let iters: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let config = EpisodeConfig {
        joint_model: jm,
        solver_iterations: iters,
        ..Default::default()
    };
    for (name, g) in [
        ("zeros", Genome::zeros(Preset::Paper)),
        ("r1", Genome::from_seed(Preset::Paper, Seed::root(1))),
        ("r2", Genome::from_seed(Preset::Paper, Seed::root(2))),
        ("o1", Genome::from_seed(Preset::Original, Seed::root(1))),
    ] {
        let mut gap: f64 = 0.0;
        let mut speed: f64 = 0.0;
        let mut torque: f64 = 0.0;
        let t0 = Instant::now();
        let tr = run_observed(&g, &config, &mut |s| {
            for j in 0..8 {
                gap = gap.max(s.anchor_gap(j));
                torque = torque.max(s.motor_torque(j).unwrap_or(0.0).abs());
            }
            for i in 0..9 {
                speed = speed.max(s.link_speed(i));
            }
        })
        .unwrap();
        let obs = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let tr2 = sim_core::episode::run(&g, &config).unwrap();
        let plain = t0.elapsed().as_secs_f64();
        assert_eq!(tr, tr2);
        let n = tr.len();
        println!(
            "{name}: x={:.4} y={:.4} z={:.4} z0={:.4} touch={:?} gap={gap:.2e} speed={speed:.2} torque={torque:.2} obs={obs:.3}s plain={plain:.3}s",
            tr.x[n - 1],
            tr.y[n - 1],
            tr.z[n - 1],
            tr.z[0],
            tr.touch[n - 1]
        );
    }
}
