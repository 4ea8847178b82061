use sim_core::episode::{EpisodeConfig, JointModel, Placement, Simulation};
use sim_core::{Genome, Preset};
fn main() {
    let g: Genome = serde_json::from_str(&format!(
        "{{\"preset\":\"paper\",\"weights\":{}}}",
        serde_json::to_string(&vec![vec![0.0f64; 8]; 5]).unwrap()
    ))
    .unwrap();
    for model in [JointModel::Multibody, JointModel::Impulse] {
        for j in [0usize, 4] {
            let config = EpisodeConfig {
                joint_model: model,
                gravity: 0.0,
                ..Default::default()
            };
            let mut sim = Simulation::with_placement(
                &g,
                &config,
                Placement {
                    lift: 3.0,
                    pinned: true,
                },
            )
            .unwrap();
            sim.set_joint_target(j, 1.5);
            let mut a = vec![sim.joint_angle(j)];
            for _ in 0..12 {
                sim.physics_step();
                a.push(sim.joint_angle(j));
            }
            let dt = config.dt;
            let acc: Vec<String> = a
                .windows(3)
                .map(|w| format!("{:.1}", (w[2] - 2.0 * w[1] + w[0]) / (dt * dt)))
                .collect();
            let vel: Vec<String> = a
                .windows(2)
                .map(|w| format!("{:.2}", (w[1] - w[0]) / dt))
                .collect();
            println!("{model:?} joint {j}: acc {acc:?}\n   vel {vel:?}");
        }
    }
    let _ = Preset::Paper;
}
