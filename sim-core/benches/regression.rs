//! Regression benchmark: fits three fixed sets on one core and prints, per path and per set, wall
//! and CPU seconds, predictability, equations and operator use, beside the least-squares cubic.
//!
//! - `precog`: simulated random-robot paths (10,000 steps) of this project's physics;
//! - `pybullet`: recorded paths of the same robot in PyBullet (`benches/data/pybullet-seed*.csv`,
//!   seeds 1 to 8, 10,001 rows each), not precog's own physics;
//! - `nguyen`: the standard symbolic-regression curves Nguyen-1 to Nguyen-8 with known answers.
//!
//! `cargo bench -p sim-core --bench regression -- [--budgets fast,skeleton,paper]
//! [--set precog|pybullet|nguyen|all] [--paths N] [--first I] [--no-floor] [--scale]`
//!
//! With several budgets every path is fitted by each in turn, so their times share the load.
//! `--scale` also fits every precog and pybullet path with t in seconds (t/240) and shifted
//! (t + 1,000), and prints how far each moves the predictability.

use std::collections::BTreeMap;
use std::time::Instant;

use sim_core::episode::{self, EpisodeConfig};
use sim_core::regression::skeleton::polynomial_r2;
use sim_core::regression::{Budget, Expr, RegressionConfig, fit_samples, fit_series};
use sim_core::{Genome, Preset, Seed};

/// Path `i` of the precog set: the torso's x and y over a 10,000-step episode of the random
/// `paper`-preset genome drawn from seed stream ("bench-genome", i).
fn robot_path(i: u64) -> (Vec<f64>, Vec<f64>) {
    let genome = Genome::from_seed(Preset::Paper, Seed::root(0).label("bench-genome").index(i));
    let path = episode::run(&genome, &EpisodeConfig::default()).expect("a random genome simulates");
    (path.x, path.y)
}

/// A recorded PyBullet path: `step,x,y` rows.
fn pybullet_path(seed: u32) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let file = format!(
        "{}/benches/data/pybullet-seed{seed}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{file}: {e}"));
    let (mut t, mut x, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for (n, line) in text.lines().enumerate().skip(1) {
        let cells: Vec<f64> = line
            .split(',')
            .map(|c| {
                c.parse()
                    .unwrap_or_else(|_| panic!("{file} line {}: `{c}`", n + 1))
            })
            .collect();
        assert_eq!(cells.len(), 3, "{file} line {}", n + 1);
        t.push(cells[0]);
        x.push(cells[1]);
        y.push(cells[2]);
    }
    (t, x, y)
}

/// Nguyen-1 to Nguyen-8 (Uy et al. 2011), each on 20 evenly spaced points of its interval.
fn nguyen() -> Vec<(&'static str, &'static str, Vec<f64>, Vec<f64>)> {
    let grid = |lo: f64, hi: f64| -> Vec<f64> {
        (0..20)
            .map(|i| lo + (hi - lo) * f64::from(i) / 19.0)
            .collect()
    };
    let curve = |name, truth, lo, hi, f: fn(f64) -> f64| {
        let t = grid(lo, hi);
        let y = t.iter().map(|v| f(*v)).collect();
        (name, truth, t, y)
    };
    vec![
        curve("Nguyen-1", "t^3 + t^2 + t", -1.0, 1.0, |t| {
            t.powi(3) + t * t + t
        }),
        curve("Nguyen-2", "t^4 + t^3 + t^2 + t", -1.0, 1.0, |t| {
            t.powi(4) + t.powi(3) + t * t + t
        }),
        curve("Nguyen-3", "t^5 + ... + t", -1.0, 1.0, |t| {
            t.powi(5) + t.powi(4) + t.powi(3) + t * t + t
        }),
        curve("Nguyen-4", "t^6 + ... + t", -1.0, 1.0, |t| {
            t.powi(6) + t.powi(5) + t.powi(4) + t.powi(3) + t * t + t
        }),
        curve("Nguyen-5", "sin(t^2)*cos(t) - 1", -1.0, 1.0, |t| {
            (t * t).sin() * t.cos() - 1.0
        }),
        curve("Nguyen-6", "sin(t) + sin(t + t^2)", -1.0, 1.0, |t| {
            t.sin() + (t + t * t).sin()
        }),
        curve("Nguyen-7", "log(t + 1) + log(t^2 + 1)", 0.0, 2.0, |t| {
            (t + 1.0).ln() + (t * t + 1.0).ln()
        }),
        curve("Nguyen-8", "sqrt(t)", 0.0, 4.0, f64::sqrt),
    ]
}

/// CPU time of this thread in seconds (Linux `schedstat`), or `None` where unavailable.
fn thread_cpu() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return f64::NAN;
    }
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// What one budget produced on one set.
#[derive(Default)]
struct Tally {
    wall: Vec<f64>,
    cpu: Vec<f64>,
    pred: Vec<f64>,
    below_cubic: usize,
    operators: BTreeMap<&'static str, usize>,
    complexity: Vec<f64>,
    length: Vec<f64>,
    /// Largest change of predictability with t/240 or t + 1,000 instead of t (`--scale`).
    scale_moved: f64,
}

impl Tally {
    fn equation(&mut self, e: &Expr) {
        for op in e.operators() {
            *self.operators.entry(op).or_default() += 1;
        }
        self.complexity.push(f64::from(e.size()));
        self.length.push(e.to_string().chars().count() as f64);
    }
}

fn config(budget: Budget, floor: bool) -> RegressionConfig {
    RegressionConfig {
        budget,
        polynomial_floor: floor,
        ..RegressionConfig::default()
    }
}

/// The budgets compared, whether the polynomial floor is on, and whether to refit with t in
/// other units and origins.
struct Run {
    budgets: Vec<Budget>,
    floor: bool,
    scale: bool,
}

/// Fits one path with every budget and prints a row per budget.
fn fit_one(
    name: &str,
    t: &[f64],
    x: &[f64],
    y: &[f64],
    run: &Run,
    seed: Seed,
    tallies: &mut [Tally],
) {
    let (budgets, floor) = (&run.budgets, run.floor);
    let cubic_x = polynomial_r2(t, x, 3);
    let cubic_y = polynomial_r2(t, y, 3);
    for (b, tally) in budgets.iter().zip(tallies.iter_mut()) {
        let cpu0 = thread_cpu();
        let start = Instant::now();
        let fit = fit_samples(t, x, y, t.len(), &config(*b, floor), seed);
        let wall = start.elapsed().as_secs_f64();
        let cpu = cpu0.and_then(|c| thread_cpu().map(|d| d - c));
        if fit.r2_x < cubic_x - 1e-9 || fit.r2_y < cubic_y - 1e-9 {
            tally.below_cubic += 1;
        }
        let ex = sim_core::regression::parse(&fit.x.infix).expect("printed x reads back");
        let ey = sim_core::regression::parse(&fit.y.infix).expect("printed y reads back");
        tally.equation(&ex);
        tally.equation(&ey);
        println!(
            "{name}\t{b}\t{wall:.3}\t{}\t{:.5}\t{:.5}\t{:.5}\t{:.5}\t{}/{}\t{}/{}\t{}\t{}",
            cpu.map_or("-".to_owned(), |c| format!("{c:.3}")),
            fit.r2_x,
            fit.r2_y,
            fit.predictability,
            (cubic_x + cubic_y) / 2.0,
            fit.x.complexity,
            fit.x.length,
            fit.y.complexity,
            fit.y.length,
            fit.x.infix,
            fit.y.infix
        );
        tally.wall.push(wall);
        if let Some(c) = cpu {
            tally.cpu.push(c);
        }
        tally.pred.push(fit.predictability);
        if run.scale {
            let refit = |t: Vec<f64>| fit_samples(&t, x, y, t.len(), &config(*b, floor), seed);
            let seconds = refit(t.iter().map(|v| v / 240.0).collect()).predictability;
            let shifted = refit(t.iter().map(|v| v + 1000.0).collect()).predictability;
            let moved = (seconds - fit.predictability)
                .abs()
                .max((shifted - fit.predictability).abs());
            println!(
                "scale\t{name}\t{b}\t{:.5}\t{seconds:.5}\t{shifted:.5}\t{moved:.5}",
                fit.predictability
            );
            tally.scale_moved = tally.scale_moved.max(moved);
        }
    }
}

fn summary(set: &str, run: &Run, tallies: &[Tally], cubic: &[f64]) {
    let budgets = &run.budgets;
    println!();
    println!("set {set}, {} paths", cubic.len());
    println!(
        "| set | budget | median wall s/path | median CPU s/path | mean pred | median pred | min pred | series below cubic | mean complexity | mean length (chars) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (b, t) in budgets.iter().zip(tallies) {
        println!(
            "| {set} | {b} | {:.3} | {:.3} | {:.4} | {:.4} | {:.4} | {} paths | {:.1} | {:.1} |",
            median(&t.wall),
            median(&t.cpu),
            mean(&t.pred),
            median(&t.pred),
            min(&t.pred),
            t.below_cubic,
            mean(&t.complexity),
            mean(&t.length)
        );
    }
    println!(
        "| {set} | cubic | - | - | {:.4} | {:.4} | {:.4} | - | 13 | - |",
        mean(cubic),
        median(cubic),
        min(cubic)
    );
    for (b, t) in budgets.iter().zip(tallies).filter(|_| run.scale) {
        println!(
            "scale {set} {b}: largest change of predictability with t/240 or t + 1000: {:.5}",
            t.scale_moved
        );
        let ops: Vec<String> = t
            .operators
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "operators {set} {b} ({} equations): {}",
            t.complexity.len(),
            ops.join(", ")
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let budgets: Vec<Budget> = get("--budgets")
        .or_else(|| get("--budget"))
        .unwrap_or_else(|| "fast".to_owned())
        .split(',')
        .map(|b| b.parse().expect("--budgets fast,skeleton,paper"))
        .collect();
    let set = get("--set").unwrap_or_else(|| "all".to_owned());
    let paths: u64 = get("--paths").map_or(20, |v| v.parse().expect("--paths N"));
    let first: u64 = get("--first").map_or(0, |v| v.parse().expect("--first I"));
    let floor = !args.iter().any(|a| a == "--no-floor");
    let run = Run {
        budgets: budgets.clone(),
        floor,
        scale: args.iter().any(|a| a == "--scale"),
    };
    println!(
        "set\tpath\tbudget\twall_s\tcpu_s\tr2_x\tr2_y\tpredictability\tcubic\tcomplexity/length_x\tcomplexity/length_y\teq_x\teq_y"
    );
    if set == "precog" || set == "all" {
        let mut tallies: Vec<Tally> = budgets.iter().map(|_| Tally::default()).collect();
        let mut cubic = Vec::new();
        for i in first..first + paths {
            let (x, y) = robot_path(i);
            let t: Vec<f64> = (0..x.len()).map(|k| k as f64).collect();
            cubic.push((polynomial_r2(&t, &x, 3) + polynomial_r2(&t, &y, 3)) / 2.0);
            let seed = Seed::root(0).label("bench-fit").index(i);
            fit_one(
                &format!("precog\t{i}"),
                &t,
                &x,
                &y,
                &run,
                seed,
                &mut tallies,
            );
        }
        summary("precog", &run, &tallies, &cubic);
    }
    if set == "pybullet" || set == "all" {
        let mut tallies: Vec<Tally> = budgets.iter().map(|_| Tally::default()).collect();
        let mut cubic = Vec::new();
        for s in 1..=8u32 {
            let (t, x, y) = pybullet_path(s);
            cubic.push((polynomial_r2(&t, &x, 3) + polynomial_r2(&t, &y, 3)) / 2.0);
            let seed = Seed::root(0).label("bench-pybullet").index(u64::from(s));
            fit_one(
                &format!("pybullet\t{s}"),
                &t,
                &x,
                &y,
                &run,
                seed,
                &mut tallies,
            );
        }
        summary("pybullet", &run, &tallies, &cubic);
    }
    if set == "nguyen" || set == "all" {
        println!();
        println!(
            "| curve | truth | budget | R^2 | recovered (R^2 >= 1 - 1e-12) | complexity | equation |"
        );
        println!("|---|---|---|---|---|---|---|");
        for (k, (name, truth, t, y)) in nguyen().into_iter().enumerate() {
            for b in &budgets {
                let seed = Seed::root(0).label("bench-nguyen").index(k as u64);
                let fit = fit_series(&t, &y, &config(*b, floor), seed);
                println!(
                    "| {name} | {truth} | {b} | {:.12} | {} | {} | `{}` |",
                    fit.r2,
                    if fit.r2 >= 1.0 - 1e-12 { "yes" } else { "no" },
                    fit.expr.size(),
                    fit.expr
                );
            }
        }
    }
}
