//! The page's reading of the paper's tests beyond their p-values: each test's effect size,
//! median difference with its bootstrap interval and smallest attainable p, the equivalence
//! test of the paper's "equal efficacy", and the knee robots that walk backwards (which a mean
//! hides). Markup for [`crate::page`].

use maud::{Markup, html};

use crate::effect::{EQUIVALENCE_ALPHA, Equivalence, MEDIAN_BOOTSTRAP_RESAMPLES};
use crate::load::METHODS;
use crate::summary::{ALPHA, MEDIAN_BOOTSTRAP_SEEDS, Summary, UTest, fmt_p};

/// The effect-size table, the equivalence sentence and the backward walkers.
pub fn html(summary: &Summary) -> Markup {
    let tests = [
        ("efficacy (m)", summary.tests.efficacy, 3),
        ("predictability", summary.tests.predictability, 4),
    ];
    html! {
        table {
            tr {
                th { "test" } th { "common-language effect P(PRECOG > AFPO)" }
                th { "Cliff's delta" } th { "median difference (PRECOG - AFPO)" }
                th { "its 95% bootstrap interval" } th { "smallest attainable p" }
            }
            @for (name, test, digits) in tests {
                tr { td { (name) } (row(test, digits)) }
            }
        }
        p {
            "The common-language effect is U / (n1 n2), the chance that a PRECOG knee beats an \
             AFPO knee (ties count half; 0.5 is no effect); Cliff's delta is 2 CL - 1. The \
             interval is the 2.5% and 97.5% quantiles of " (MEDIAN_BOOTSTRAP_RESAMPLES)
            " differences of medians of the knees resampled with replacement within each method \
             (seeds " (MEDIAN_BOOTSTRAP_SEEDS[0]) " and " (MEDIAN_BOOTSTRAP_SEEDS[1]) ": the same \
             on every build). The smallest attainable p is that of completely separated samples \
             of these sizes: a test whose p cannot fall below " (ALPHA) " cannot find anything."
        }
        @if let Some(e) = summary.tests.efficacy_equivalence {
            p { (equivalence(&e)) }
        }
        (backward(summary))
    }
}

/// The sentences of the equivalence reading of the paper's "equal efficacy".
fn equivalence(e: &Equivalence) -> String {
    let share = e.smallest_margin_share.map_or(String::new(), |s| {
        format!("{:.0}% of AFPO's mean, ", s * 100.0)
    });
    format!(
        "The paper's \"equal efficacy\" as an equivalence reading (TOST, two one-sided Welch t \
         tests of the mean knee efficacy at the {EQUIVALENCE_ALPHA} level), with no margin \
         chosen: the difference of means (PRECOG - AFPO) is {:.3} m, its {:.0}% Welch interval \
         [{:.3}, {:.3}] m ({:.1} degrees of freedom), so TOST calls the means equivalent at any \
         margin above {:.3} m ({share}{:.2} pooled standard deviations) and at none below it. \
         For comparison, bioequivalence's 80-125% rule is a margin of 20% of a mean and \
         Cohen's medium effect is 0.5 standard deviations; the report applies neither.",
        e.difference,
        (1.0 - 2.0 * EQUIVALENCE_ALPHA) * 100.0,
        e.ci90.0,
        e.ci90.1,
        e.df,
        e.smallest_margin,
        e.smallest_margin_d
    )
}

/// The cells of one test's row.
fn row(test: Option<UTest>, digits: usize) -> Markup {
    let Some(e) = test.and_then(|t| t.effect) else {
        return html! { td { "-" } td { "-" } td { "-" } td { "-" } td { "-" } };
    };
    let ci = e.median_difference_ci95.map_or("-".into(), |(lo, hi)| {
        format!("[{lo:.digits$}, {hi:.digits$}]")
    });
    html! {
        td { (format!("{:.3}", e.common_language)) }
        td { (format!("{:.3}", e.cliffs_delta)) }
        td { (format!("{:.digits$}", e.median_difference)) }
        td { (ci) }
        td { (fmt_p(e.smallest_p)) }
    }
}

/// The knee robots whose efficacy is below zero: they walked backwards.
fn backward(summary: &Summary) -> Markup {
    let mut walkers = Vec::new();
    for method in METHODS {
        let Some(m) = summary.methods.get(method.name()) else {
            continue;
        };
        for k in m.knees.iter().filter(|k| k.efficacy < 0.0) {
            walkers.push(format!(
                "{} trial {} robot {} ({:.2} m)",
                method.label(),
                k.trial,
                k.id,
                k.efficacy
            ));
        }
    }
    html! {
        @if walkers.is_empty() {
            p { "No knee robot walks backwards (every knee's efficacy is at least 0)." }
        } @else {
            p {
                b { "Knee robots that walk backwards" }
                " (efficacy below 0, counted in the means and tests above): "
                (walkers.join("; ")) "."
            }
        }
    }
}
