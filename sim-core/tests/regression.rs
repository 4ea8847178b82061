//! The regression's contract on paths with known answers (the `fast` budget; the `paper` budget's
//! tests are `#[ignore]`d because each takes minutes).

use sim_core::Seed;
use sim_core::regression::{Budget, RegressionConfig, fit_path, fit_path_holdout, parse};

const N: usize = 10_000;

fn path(f: impl Fn(f64) -> f64) -> Vec<f64> {
    (0..N).map(|i| f(i as f64)).collect()
}

fn check_printed(fit: &sim_core::regression::Fit, x: &[f64], y: &[f64]) {
    // The printed equations evaluate (with the project's parser) to the reported predictions,
    // and the reported R^2 is theirs.
    let ex = parse(&fit.x.infix).unwrap();
    let ey = parse(&fit.y.infix).unwrap();
    for (i, (px, py)) in fit.predicted_x.iter().zip(&fit.predicted_y).enumerate() {
        let t = i as f64;
        assert_eq!(ex.eval(t).to_bits(), px.to_bits());
        assert_eq!(ey.eval(t).to_bits(), py.to_bits());
    }
    assert_eq!(fit.r2_x, sim_core::fitness::r2(x, &fit.predicted_x));
    assert_eq!(fit.r2_y, sim_core::fitness::r2(y, &fit.predicted_y));
    assert!(fit.x.complexity <= 20 && fit.y.complexity <= 20);
    assert_eq!(ex.size(), fit.x.complexity);
    assert_eq!(fit.x.length as usize, fit.x.infix.chars().count());
    assert_eq!(fit.y.length as usize, fit.y.infix.chars().count());
    // Written as a person would: no added negative constants.
    for eq in [&fit.x.infix, &fit.y.infix] {
        assert!(!eq.contains("+ (-") && !eq.contains("- (-"), "{eq}");
    }
}

#[test]
fn line_parabola_and_slow_sine_are_recovered() {
    let cfg = RegressionConfig::default();
    let line = path(|t| 0.0021 * t - 0.3);
    let parabola = path(|t| -3e-8 * t * t + 4e-4 * t + 0.05);
    let fit = fit_path(&line, &parabola, &cfg, Seed::root(1));
    check_printed(&fit, &line, &parabola);
    assert!(fit.r2_x > 0.999, "{fit:?}");
    assert!(fit.r2_y > 0.999, "{}", fit.y.infix);

    let sine = path(|t| 0.8 * (t * 0.0013 + 0.4).sin());
    let sine_trend = path(|t| 1e-4 * t + 0.2 * (t * 0.004).sin());
    let fit = fit_path(&sine, &sine_trend, &cfg, Seed::root(2));
    check_printed(&fit, &sine, &sine_trend);
    assert!(fit.r2_x > 0.999, "{}: {}", fit.x.infix, fit.r2_x);
    assert!(fit.r2_y > 0.999, "{}: {}", fit.y.infix, fit.r2_y);
    assert!(fit.predictability > 0.999);
    assert!(!fit.timed_out);
}

#[test]
fn constant_path_scores_one() {
    let c = vec![0.1; N];
    let z = vec![0.0; N];
    let fit = fit_path(&c, &z, &RegressionConfig::default(), Seed::root(3));
    assert_eq!(fit.r2_x, 1.0, "{}", fit.x.infix);
    assert_eq!(fit.r2_y, 1.0, "{}", fit.y.infix);
    assert_eq!(fit.x.infix, "0.1");
    assert_eq!(fit.x.complexity, 1);
    assert_eq!(fit.predictability, 1.0);
}

#[test]
fn overflowing_path_does_not_crash_and_scores_by_the_rule() {
    // exp(0.08 t) overflows f64 near t = 8,900: the path itself is infinite at the end.
    let x = path(|t| (0.08 * t).exp());
    let y = path(|t| 2f64.powf(t * 0.11));
    let fit = fit_path(&x, &y, &RegressionConfig::default(), Seed::root(4));
    assert!(x.last().unwrap().is_infinite());
    // No finite equation can match infinite data: every candidate's loss is infinite, the
    // score is -inf by the rule, and nothing panics.
    assert_eq!(fit.r2_x, f64::NEG_INFINITY);
    assert_eq!(fit.predictability, f64::NEG_INFINITY);

    // A huge but finite path (1e130 at the end): candidates whose exp or pow overflow at
    // t = 9,999 score an infinite loss and are passed over; the chosen one is finite.
    let big = path(|t| (t * 0.03).exp());
    let fit = fit_path(&big, &big, &RegressionConfig::default(), Seed::root(4));
    check_printed(&fit, &big, &big);
    assert!(fit.predicted_x.iter().all(|v| v.is_finite()));
    assert!(fit.r2_x > 0.99, "{} {}", fit.x.infix, fit.r2_x);

    // An equation that overflows at the last step scores -inf however good it is elsewhere.
    let e = parse("exp(0.0710*t)").unwrap();
    let pred = e.eval_all(&(0..N).map(|i| i as f64).collect::<Vec<_>>());
    assert!(pred[..9000].iter().all(|v| v.is_finite()));
    assert_eq!(sim_core::fitness::r2(&big, &pred), f64::NEG_INFINITY);
}

#[test]
fn same_seed_same_fit() {
    let x = path(|t| 1e-3 * t + 0.05 * (t * 0.02).sin() + 0.01 * (t * 0.3).cos());
    let y = path(|t| (t * 1e-3).sqrt() * 0.1);
    let cfg = RegressionConfig::default();
    let a = fit_path(&x, &y, &cfg, Seed::root(9).label("fit"));
    let b = fit_path(&x, &y, &cfg, Seed::root(9).label("fit"));
    assert_eq!(a, b);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

#[test]
fn holdout_is_high_when_the_law_holds_and_low_when_it_changes() {
    let cfg = RegressionConfig::default();
    let x = path(|t| 0.002 * t + 0.1);
    let y = path(|t| {
        if t < 8000.0 {
            0.001 * t
        } else {
            8.0 - 0.003 * (t - 8000.0)
        }
    });
    let fit = fit_path_holdout(&x, &y, 8000, &cfg, Seed::root(5));
    assert!(fit.r2_x > 0.999 && fit.r2_y > 0.999);
    assert!(fit.holdout_r2_x.unwrap() > 0.99, "{:?}", fit.holdout_r2_x);
    assert!(fit.holdout_r2_y.unwrap() < 0.0, "{:?}", fit.holdout_r2_y);
    assert_eq!(fit.predicted_x.len(), N);
    assert!(fit_path(&x, &y, &cfg, Seed::root(5)).holdout_r2_x.is_none());
}

#[test]
fn budget_names() {
    assert_eq!("fast".parse::<Budget>().unwrap(), Budget::Fast);
    assert_eq!("paper".parse::<Budget>().unwrap(), Budget::Paper);
    assert_eq!("skeleton".parse::<Budget>().unwrap(), Budget::Skeleton);
    let err = "slow".parse::<Budget>().unwrap_err().to_string();
    assert!(err.contains("`slow`") && err.contains("skeleton"), "{err}");
    assert_eq!(serde_json::to_string(&Budget::Paper).unwrap(), "\"paper\"");
    assert_eq!(Budget::default(), Budget::Fast);
}

/// The paper budget on a parabola: minutes per path (90 s timeout per equation). Run with
/// `cargo test -p sim-core --release --test regression -- --ignored`.
#[test]
#[ignore = "paper budget: minutes per path"]
fn paper_budget_fits_a_parabola() {
    let cfg = RegressionConfig {
        budget: Budget::Paper,
        ..RegressionConfig::default()
    };
    let x = path(|t| -3e-8 * t * t + 4e-4 * t + 0.05);
    let fit = fit_path(&x, &x, &cfg, Seed::root(6));
    check_printed(&fit, &x, &x);
    assert!(fit.r2_x > 0.99, "{} {}", fit.x.infix, fit.r2_x);
}

/// A gait-like path (a trend, a transient and an oscillation whose amplitude grows) that no
/// single skeleton matches: the beam search must be at least as good as the skeleton engine
/// alone and the cubic, and its printed equations must score what they report.
#[test]
fn fast_is_never_below_the_skeleton_engine_or_the_cubic() {
    let x = path(|t| 2e-4 * t + 0.3 * (1.0 - (-t / 700.0).exp()) + 2e-5 * t * (t * 0.006).sin());
    let y = path(|t| 0.4 * (t * 0.0011 + 0.5).sin() - 1e-4 * t + 0.05 * (t / 2000.0).powf(1.5));
    let t: Vec<f64> = (0..N).map(|i| i as f64).collect();
    let fast = fit_path(&x, &y, &RegressionConfig::default(), Seed::root(11));
    check_printed(&fast, &x, &y);
    let skeleton = fit_path(
        &x,
        &y,
        &RegressionConfig {
            budget: Budget::Skeleton,
            ..RegressionConfig::default()
        },
        Seed::root(11),
    );
    check_printed(&skeleton, &x, &y);
    let cubic = |v: &[f64]| sim_core::regression::skeleton::polynomial_r2(&t, v, 3);
    assert!(fast.r2_x >= cubic(&x) - 1e-9 && fast.r2_y >= cubic(&y) - 1e-9);
    // The chosen equation may be simpler than the best one found, so compare the fronts' best.
    let best = |v: &[f64], budget: Budget| {
        let cfg = RegressionConfig {
            budget,
            ..RegressionConfig::default()
        };
        let f = sim_core::regression::fit_series(&t, v, &cfg, Seed::root(11).label("x"));
        f.front.iter().map(|c| c.loss).fold(f64::INFINITY, f64::min)
    };
    assert!(best(&x, Budget::Fast) <= best(&x, Budget::Skeleton));
    assert!(best(&y, Budget::Fast) <= best(&y, Budget::Skeleton));
}

/// Reads a recorded PyBullet path of the benchmark (`benches/data`), fits it, and checks the
/// printed equations against the reported scores. Minutes in a debug build:
/// `cargo test -p sim-core --release --test regression -- --ignored`.
#[test]
#[ignore = "slow in a debug build"]
fn recorded_pybullet_path_fits_as_printed() {
    let (t, x, y) = pybullet_path(1);
    let fit = sim_core::regression::fit_samples(
        &t,
        &x,
        &y,
        t.len(),
        &RegressionConfig::default(),
        Seed::root(1),
    );
    let ex = parse(&fit.x.infix).unwrap();
    assert_eq!(fit.r2_x, sim_core::fitness::r2(&x, &ex.eval_all(&t)));
    let ey = parse(&fit.y.infix).unwrap();
    assert_eq!(fit.r2_y, sim_core::fitness::r2(&y, &ey.eval_all(&t)));
    assert!(fit.predictability > 0.5, "{fit:?}");
}

/// A recorded PyBullet path of the benchmark (`benches/data/pybullet-seed{seed}.csv`): t, x, y.
fn pybullet_path(seed: u32) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let file = format!(
        "{}/benches/data/pybullet-seed{seed}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(file).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 10_001);
    (
        rows.iter().map(|r| r[0]).collect(),
        rows.iter().map(|r| r[1]).collect(),
        rows.iter().map(|r| r[2]).collect(),
    )
}

/// A named path: its name, t, x and y.
type NamedPath = (String, Vec<f64>, Vec<f64>, Vec<f64>);

/// The benchmark's paths fitted with t in steps, in seconds (t/240) and shifted (t + 1,000)
/// score the same predictability within 0.005: the engines search in the step index, the same
/// bits whatever the unit and origin of t, and the equations are written in t afterwards.
/// 33 fits: a few seconds (sim-core is optimised in the dev profile too).
#[test]
fn predictability_does_not_depend_on_the_unit_or_origin_of_t() {
    let cfg = RegressionConfig::default();
    let mut paths: Vec<NamedPath> = (1..=8)
        .map(|s| {
            let (t, x, y) = pybullet_path(s);
            (format!("pybullet {s}"), t, x, y)
        })
        .collect();
    for i in 0..3 {
        let genome = sim_core::Genome::from_seed(
            sim_core::Preset::Paper,
            Seed::root(0).label("bench-genome").index(i),
        );
        let path = sim_core::episode::run(&genome, &sim_core::episode::EpisodeConfig::default())
            .expect("a random genome simulates");
        let t = (0..path.x.len()).map(|k| k as f64).collect();
        paths.push((format!("precog {i}"), t, path.x, path.y));
    }
    for (name, t, x, y) in &paths {
        let seed = Seed::root(12).label(name);
        let fit = |t: &[f64]| {
            sim_core::regression::fit_samples(t, x, y, t.len(), &cfg, seed).predictability
        };
        let steps = fit(t);
        let seconds = fit(&t.iter().map(|v| v / 240.0).collect::<Vec<_>>());
        let shifted = fit(&t.iter().map(|v| v + 1000.0).collect::<Vec<_>>());
        assert!(
            (steps - seconds).abs() <= 0.005 && (steps - shifted).abs() <= 0.005,
            "{name}: {steps} (t), {seconds} (t/240), {shifted} (t + 1000)"
        );
    }
}
