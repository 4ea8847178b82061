//! The report's statistics against scipy: Mann-Whitney U tests and t confidence intervals.
//! Fixtures: `tests/data/mannwhitney/{cases,t_intervals}.json`, made by `generate.py` beside them.

mod fixtures;

use fixtures::{Cases, Sample, close_to, fixture};
use report::stats::{self, Alternative, UMethod};
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    #[serde(flatten)]
    sample: Sample,
    method: UMethod,
    u: f64,
    p: f64,
}

#[derive(Deserialize)]
struct Intervals {
    intervals: Vec<Interval>,
    ppf: Vec<Quantile>,
}

#[derive(Deserialize)]
struct Interval {
    sample: Vec<f64>,
    mean: f64,
    std: Option<f64>,
    low: Option<f64>,
    high: Option<f64>,
}

#[derive(Deserialize)]
struct Quantile {
    df: f64,
    q: f64,
    t: f64,
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    close_to(a, b, tol, 1.0)
}

#[test]
fn mann_whitney_matches_scipy() {
    let cases: Cases<Case> = fixture("mannwhitney", "cases.json");
    assert!(cases.cases.len() >= 20, "too few fixtures");
    let mut methods = std::collections::BTreeSet::new();
    for c in &cases.cases {
        let r = stats::mann_whitney_u(&c.sample.x, &c.sample.y, c.sample.alternative)
            .unwrap_or_else(|| panic!("{}: no result", c.sample.name));
        assert_eq!(
            r.method, c.method,
            "{} {:?}: method",
            c.sample.name, c.sample.alternative
        );
        assert!(
            close(r.u, c.u, 1e-12),
            "{} {:?}: U {} vs scipy {}",
            c.sample.name,
            c.sample.alternative,
            r.u,
            c.u
        );
        assert!(
            (r.p - c.p).abs() <= 1e-9 * c.p.max(1e-3),
            "{} {:?}: p {} vs scipy {}",
            c.sample.name,
            c.sample.alternative,
            r.p,
            c.p
        );
        methods.insert(format!("{:?}{:?}", c.method, c.sample.alternative));
    }
    // Both methods and both alternatives are covered.
    assert_eq!(methods.len(), 4, "{methods:?}");
}

#[test]
fn mann_whitney_alternatives_are_complementary_in_direction() {
    // x clearly below y: "less" is significant, "greater" is not.
    let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
    let y = [11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0];
    let less = stats::mann_whitney_u(&x, &y, Alternative::Less).unwrap();
    let greater = stats::mann_whitney_u(&x, &y, Alternative::Greater).unwrap();
    assert_eq!(less.u, 0.0);
    assert!(less.p < 0.001 && greater.p > 0.999);
}

#[test]
fn t_intervals_match_scipy() {
    let fx: Intervals = fixture("mannwhitney", "t_intervals.json");
    for q in &fx.ppf {
        let t = stats::student_t_quantile(q.q, q.df);
        assert!(
            close(t, q.t, 1e-10),
            "t.ppf({}, {}) = {t} vs {}",
            q.q,
            q.df,
            q.t
        );
    }
    for i in &fx.intervals {
        let m = stats::moments(&i.sample).unwrap();
        assert!(close(m.mean, i.mean, 1e-12), "{:?}", i.sample);
        match (m.std, i.std) {
            (Some(a), Some(b)) => assert!(close(a, b, 1e-12), "std {a} vs {b}"),
            (a, b) => assert_eq!(a.is_some(), b.is_some(), "std of {:?}", i.sample),
        }
        match (m.ci95, i.low, i.high) {
            (Some((lo, hi)), Some(l), Some(h)) => {
                assert!(
                    close(lo, l, 1e-10) && close(hi, h, 1e-10),
                    "{lo},{hi} vs {l},{h}"
                )
            }
            (None, None, None) => {}
            other => panic!("interval of {:?}: {other:?}", i.sample),
        }
    }
}
