//! The effect sizes, bootstrap intervals, smallest attainable p-values and equivalence tests of
//! `report::effect` against scipy and numpy. Fixtures: `tests/data/effect/cases.json`, made by
//! `generate.py` beside it.

mod fixtures;

use fixtures::{Cases, Sample, close_to, fixture};
use report::effect;
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    #[serde(flatten)]
    sample: Sample,
    seed: u64,
    margin: f64,
    common_language: f64,
    cliffs_delta: f64,
    median_difference: f64,
    median_ci95: (f64, f64),
    smallest_p: f64,
    tost_p_lower: f64,
    tost_p_upper: f64,
    tost_df: f64,
    welch_ci90: (f64, f64),
    smallest_margin: f64,
    tost_p_at_smallest_margin: f64,
    two_sided_p: f64,
    smallest_two_sided_p: f64,
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    close_to(a, b, tol, 1e-3)
}

#[test]
fn effects_match_scipy_and_numpy() {
    let cases: Cases<Case> = fixture("effect", "cases.json");
    assert!(cases.cases.len() >= 12, "too few fixtures");
    for c in &cases.cases {
        let what = format!("{} {:?}", c.sample.name, c.sample.alternative);
        let e =
            effect::effect(&c.sample.x, &c.sample.y, c.sample.alternative, c.seed).expect(&what);
        assert!(
            close(e.common_language, c.common_language, 1e-12),
            "{what}: CL {e:?}"
        );
        assert!(
            close(e.cliffs_delta, c.cliffs_delta, 1e-12),
            "{what}: delta {e:?}"
        );
        assert!(
            close(e.median_difference, c.median_difference, 1e-12),
            "{what}: {e:?}"
        );
        let (lo, hi) = e.median_difference_ci95.expect(&what);
        assert!(
            close(lo, c.median_ci95.0, 1e-12) && close(hi, c.median_ci95.1, 1e-12),
            "{what}: interval ({lo}, {hi}) vs numpy {:?}",
            c.median_ci95
        );
        assert!(
            close(e.smallest_p, c.smallest_p, 1e-9),
            "{what}: smallest p {} vs scipy {}",
            e.smallest_p,
            c.smallest_p
        );
        let t = effect::tost_welch(&c.sample.x, &c.sample.y, c.margin).expect(&what);
        assert!(
            close(t.df, c.tost_df, 1e-9),
            "{what}: df {} vs {}",
            t.df,
            c.tost_df
        );
        assert!(
            close(t.p_lower, c.tost_p_lower, 1e-8) && close(t.p_upper, c.tost_p_upper, 1e-8),
            "{what}: TOST ({}, {}) vs scipy ({}, {})",
            t.p_lower,
            t.p_upper,
            c.tost_p_lower,
            c.tost_p_upper
        );
        assert_eq!(t.p, t.p_lower.max(t.p_upper));
        equivalence_matches(c, &what);
        let p = effect::two_sided_p(&c.sample.x, &c.sample.y).expect(&what);
        assert!(
            close(p, c.two_sided_p, 1e-9),
            "{what}: two-sided p {p} vs {}",
            c.two_sided_p
        );
        let floor = effect::smallest_two_sided_p(c.sample.x.len(), c.sample.y.len()).expect(&what);
        assert!(
            close(floor, c.smallest_two_sided_p, 1e-9),
            "{what}: smallest two-sided p {floor} vs {}",
            c.smallest_two_sided_p
        );
    }
}

/// The equivalence reading without a margin against scipy's Welch interval, and TOST at the
/// smallest margin against scipy's TOST there (0.05, where equivalence turns).
fn equivalence_matches(c: &Case, what: &str) {
    let b = effect::equivalence_bound(&c.sample.x, &c.sample.y).expect(what);
    assert!(
        close(b.ci90.0, c.welch_ci90.0, 1e-9) && close(b.ci90.1, c.welch_ci90.1, 1e-9),
        "{what}: 90% interval {:?} vs scipy {:?}",
        b.ci90,
        c.welch_ci90
    );
    assert!(
        close(b.smallest_margin, c.smallest_margin, 1e-9),
        "{what}: smallest margin {} vs scipy {}",
        b.smallest_margin,
        c.smallest_margin
    );
    let at = effect::tost_welch(&c.sample.x, &c.sample.y, b.smallest_margin).expect(what);
    assert!(
        close(at.p, c.tost_p_at_smallest_margin, 1e-9)
            && close(at.p, effect::EQUIVALENCE_ALPHA, 1e-9),
        "{what}: TOST p at the smallest margin {} vs scipy {}",
        at.p,
        c.tost_p_at_smallest_margin
    );
}
