use sim_core::Genome;
use sim_core::episode::{EpisodeConfig, Placement, Simulation};
fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let (amp, freq, steps) = (args[0], args[1], args[2] as usize);
    let cap = args.get(3).copied().unwrap_or(30.0);
    let g: Genome = serde_json::from_str(&format!(
        "{{\"preset\":\"original\",\"weights\":{}}}",
        serde_json::to_string(&vec![vec![0.0f64; 5]; 8]).unwrap()
    ))
    .unwrap();
    let config = EpisodeConfig {
        motor_max_torque: cap,
        ..Default::default()
    };
    let mut sim = Simulation::with_placement(
        &g,
        &config,
        Placement {
            lift: 0.0,
            pinned: false,
        },
    )
    .unwrap();
    // hips back, front, left, right: phases
    let ph = [
        0.0,
        std::f64::consts::PI,
        std::f64::consts::FRAC_PI_2,
        -std::f64::consts::FRAC_PI_2,
    ];
    for k in 0..steps {
        let t = k as f64 * config.dt;
        for j in 0..4 {
            sim.set_joint_target(
                j,
                amp * (2.0 * std::f64::consts::PI * freq * t + ph[j]).sin(),
            );
        }
        for j in 4..8 {
            sim.set_joint_target(j, 0.0);
        }
        sim.physics_step();
        if (k + 1) % (steps / 5) == 0 {
            let p = sim.torso_position();
            println!("{} {:.4} {:.4} {:.4}", k + 1, p[0], p[1], p[2]);
        }
    }
}
