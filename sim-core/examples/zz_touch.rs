use sim_core::Genome;
use sim_core::episode::{EpisodeConfig, run};
fn main() {
    let config = EpisodeConfig::default();
    for path in std::env::args().skip(1) {
        let genome: Genome =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let t = run(&genome, &config).unwrap();
        let n = t.touch.len() as f64;
        let mut frac = [0.0; 4];
        let mut flips = [0usize; 4];
        for (k, tv) in t.touch.iter().enumerate() {
            for f in 0..4 {
                if tv[f] > 0 {
                    frac[f] += 1.0 / n;
                }
                if k > 0 && t.touch[k - 1][f] != tv[f] {
                    flips[f] += 1;
                }
            }
        }
        // order back front left right
        println!(
            "{path} frac {:.2} {:.2} {:.2} {:.2} flips {:?} final {:.2} {:.2}",
            frac[0],
            frac[1],
            frac[2],
            frac[3],
            flips,
            t.x[t.x.len() - 1],
            t.y[t.y.len() - 1]
        );
    }
}
