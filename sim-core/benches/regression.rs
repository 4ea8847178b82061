//! Regression benchmark: fits a fixed set of simulated random-robot paths with a budget on one core and prints seconds
//! per path and predictability, beside the least-squares cubic baseline.
//!
//! `cargo bench -p sim-core --bench regression -- [--budget fast|paper] [--paths N] [--first I]
//! [--no-floor]`

use std::time::Instant;

use sim_core::episode::{self, EpisodeConfig};
use sim_core::regression::skeleton::polynomial_r2;
use sim_core::regression::{Budget, RegressionConfig, fit_path};
use sim_core::{Genome, Preset, Seed};

/// Path `i` of the fixed set: the torso's x and y over a 10,000-step episode of the random
/// `paper`-preset genome drawn from seed stream ("bench-genome", i).
fn robot_path(i: u64) -> (Vec<f64>, Vec<f64>) {
    let genome = Genome::from_seed(Preset::Paper, Seed::root(0).label("bench-genome").index(i));
    let path = episode::run(&genome, &EpisodeConfig::default()).expect("a random genome simulates");
    (path.x, path.y)
}

fn stats(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (mean, v[v.len() / 2], v[0])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let budget: Budget = get("--budget")
        .map(|b| b.parse().expect("--budget fast|paper"))
        .unwrap_or_default();
    let paths: u64 = get("--paths").map_or(20, |v| v.parse().expect("--paths N"));
    let first: u64 = get("--first").map_or(0, |v| v.parse().expect("--first I"));
    let config = RegressionConfig {
        budget,
        polynomial_floor: !args.iter().any(|a| a == "--no-floor"),
        ..RegressionConfig::default()
    };
    let n = 10_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let (mut secs, mut pred, mut cubic) = (Vec::new(), Vec::new(), Vec::new());
    let mut below_cubic = 0;
    println!("path\tseconds\tr2_x\tr2_y\tpredictability\tcubic\teq_x\teq_y");
    for i in first..first + paths {
        let (x, y) = robot_path(i);
        let start = Instant::now();
        let fit = fit_path(&x, &y, &config, Seed::root(0).label("bench-fit").index(i));
        let s = start.elapsed().as_secs_f64();
        let c = (polynomial_r2(&t, &x, 3) + polynomial_r2(&t, &y, 3)) / 2.0;
        if fit.r2_x < polynomial_r2(&t, &x, 3) - 1e-9 || fit.r2_y < polynomial_r2(&t, &y, 3) - 1e-9
        {
            below_cubic += 1;
        }
        println!(
            "{i}\t{s:.3}\t{:.5}\t{:.5}\t{:.5}\t{c:.5}\t{}\t{}",
            fit.r2_x, fit.r2_y, fit.predictability, fit.x.infix, fit.y.infix
        );
        secs.push(s);
        pred.push(fit.predictability);
        cubic.push(c);
    }
    let (_, med_s, _) = stats(&mut secs);
    let (mean_p, med_p, min_p) = stats(&mut pred);
    let (mean_c, med_c, min_c) = stats(&mut cubic);
    println!();
    println!("budget {budget}, {paths} paths");
    println!(
        "| budget | median s/path | mean pred | median pred | min pred | series below cubic |"
    );
    println!("|---|---|---|---|---|---|");
    println!(
        "| {budget} | {med_s:.3} | {mean_p:.4} | {med_p:.4} | {min_p:.4} | {below_cubic} paths |"
    );
    println!("| cubic | - | {mean_c:.4} | {med_c:.4} | {min_c:.4} | - |");
}
