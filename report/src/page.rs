//! `index.html`: one self-contained page (inline CSS, figures as relative `<img>` links, no
//! scripts, nothing fetched from the network) with the summary table and every section, built
//! with maud: every text is escaped as it is put in, and only the sections' own HTML (already
//! escaped by their builders) goes in as it is.

use maud::{DOCTYPE, Markup, PreEscaped, html};

use super::figure::Section;
use super::load::{METHODS, Run};
use super::replays::Replays;
use super::summary::{self, PAPER_EFFICACY, PAPER_PREDICTABILITY, Summary};
use results::{Method, Session, settings};

const STYLE: &str = "body{font-family:sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;\
color:#222;line-height:1.45}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid \
#ccc;padding:3px 8px;text-align:left;vertical-align:top;font-size:90%}th{background:#f2f2f2}\
img{max-width:100%;border:1px solid #eee}figure{margin:1em 0}figcaption{font-size:90%;color:#444}\
.missing{background:#fff4e5;border-left:4px solid #f0a020;padding:.5em 1em}\
.verdict{font-size:110%;font-weight:bold}code{font-size:90%}";

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.digits$}"))
}

/// Renders the page.
pub fn render(
    run: &Run,
    summary: &Summary,
    verdict: &str,
    missing: &[String],
    sections: &[Section],
    replays: &Replays,
) -> String {
    let dir = run.dir.display().to_string();
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                title { "precog report: " (dir) }
                style { (PreEscaped(STYLE)) }
            }
            body {
                h1 { "PRECOG vs AFPO: report of a run" }
                (settings_table(run))
                (found(run))
                @if !run.sessions.is_empty() {
                    p { (sessions_sentence(&run.sessions)) }
                }
                (lacks(missing, sections))
                (finding(summary, verdict, sections, replays))
                (contents(sections))
                @for s in sections {
                    (section(s))
                }
                @if let Some(m) = &run.manifest_json {
                    h2 id="manifest" { "The run's manifest" }
                    details {
                        summary { "manifest.json" }
                        pre { (serde_json::to_string_pretty(m).unwrap_or_default()) }
                    }
                }
            }
        }
    };
    page.into_string() + "\n"
}

/// What the run directory holds: its trials of each method, and the generations configured.
fn found(run: &Run) -> Markup {
    let trials = |m: Method| run.trials_of(m).len();
    let generations = run
        .settings()
        .and_then(|e| e.number("generations"))
        .map(|g| format!(", {g} generations configured"))
        .unwrap_or_default();
    html! {
        p {
            "Run directory " code { (run.dir.display().to_string()) } ": "
            (trials(Method::Precog)) " PRECOG and " (trials(Method::Afpo)) " AFPO trials found"
            (generations) "."
        }
    }
}

/// The box listing what the report lacks, the run's gaps and each section's; nothing when
/// nothing is lacking.
fn lacks(missing: &[String], sections: &[Section]) -> Markup {
    let lacking: Vec<&Section> = sections.iter().filter(|s| !s.missing.is_empty()).collect();
    html! {
        @if !missing.is_empty() || !lacking.is_empty() {
            div class="missing" {
                p { b { "What this report lacks" } }
                ul {
                    @for m in missing {
                        li { (m) }
                    }
                    @for s in &lacking {
                        li { a href={ "#" (s.id) } { (s.title) } ": " (s.missing.join("; ")) }
                    }
                }
            }
        }
    }
}

/// The finding: the verdict, each method's knee means next to the paper's, the knee robots, the
/// paper's two tests and their effect sizes.
fn finding(summary: &Summary, verdict: &str, sections: &[Section], replays: &Replays) -> Markup {
    let per_robot = sections
        .iter()
        .any(|s| s.data.iter().any(|d| d == "knees.csv"));
    html! {
        h2 id="finding" { "The finding" }
        p class="verdict" { (verdict) }
        (means_table(summary))
        (knee_table(summary, replays))
        (tests_table(summary))
        p {
            "U and p as " code { "scipy.stats.mannwhitneyu" } " computes them (exact without \
             ties when a sample has at most 8 values, else the normal approximation with tie and \
             continuity correction). The numbers: " a href="summary.json" { "summary.json" }
            @if per_robot {
                ", per robot in " a href="knees.csv" { "knees.csv" }
            }
            "."
        }
        (super::effect_table::html(summary))
        @if summary.demonstration {
            p {
                b { "A demonstration, not a reproduction:" }
                " fewer than " (summary::REPRODUCTION_TRIALS) " finished trials of a method (the \
                 paper ran 30 a side), so the tests have little power and their outcome is no \
                 evidence for or against the paper's finding."
            }
        }
    }
}

/// Each method's knee means and deviations next to the paper's.
fn means_table(summary: &Summary) -> Markup {
    html! {
        table {
            tr {
                th {} th { "knees" } th { "efficacy mean" } th { "efficacy std" }
                th { "paper efficacy" } th { "predictability mean" } th { "predictability std" }
                th { "paper predictability" }
            }
            @for method in METHODS {
                @let (pe, pp) = if method == Method::Afpo {
                    (PAPER_EFFICACY.0, PAPER_PREDICTABILITY.0)
                } else {
                    (PAPER_EFFICACY.1, PAPER_PREDICTABILITY.1)
                };
                @let row = summary.methods.get(method.name());
                tr {
                    th { (method.label()) }
                    td { (row.map_or(0, |r| r.knees.len())) }
                    td { (fmt(row.and_then(|r| r.mean.efficacy), 3)) }
                    td { (fmt(row.and_then(|r| r.std.efficacy), 3)) }
                    td { (pe) }
                    td { (fmt(row.and_then(|r| r.mean.predictability), 4)) }
                    td { (fmt(row.and_then(|r| r.std.predictability), 4)) }
                    td { (pp) }
                }
            }
        }
    }
}

/// The paper's two one-sided tests: U, p and the trials they ran on, next to the paper's.
fn tests_table(summary: &Summary) -> Markup {
    let finished = |m: Method| {
        summary
            .methods
            .get(m.name())
            .map_or(0, |s| s.finished_trials)
    };
    let counts = format!(
        "{}, {}{}",
        finished(Method::Precog),
        finished(Method::Afpo),
        if summary.demonstration {
            " (a demonstration)"
        } else {
            ""
        }
    );
    let tests = [
        (
            "efficacy: PRECOG less than AFPO",
            summary.tests.efficacy,
            "p > 0.05",
        ),
        (
            "predictability: PRECOG greater than AFPO",
            summary.tests.predictability,
            "p = 0.02",
        ),
    ];
    html! {
        table {
            tr {
                th { "one-sided Mann-Whitney U test" } th { "trials (PRECOG, AFPO)" }
                th { "U (PRECOG)" } th { "p" } th { "paper (30, 30 trials)" }
            }
            @for (name, test, paper) in tests {
                tr {
                    td { (name) }
                    td { (counts) }
                    td { (test.map_or("-".into(), |t| t.u.to_string())) }
                    td { (test.map_or("-".into(), |t| summary::fmt_p(t.p))) }
                    td { (paper) }
                }
            }
        }
    }
}

/// The list of sections, linked.
fn contents(sections: &[Section]) -> Markup {
    html! {
        h2 { "Contents" }
        ul {
            @for s in sections {
                li { a href={ "#" (s.id) } { (s.title) } }
            }
        }
    }
}

/// One section: its heading, caption, figures (each with its PNG and PDF), what it lacks, its
/// data files and its own HTML.
fn section(s: &Section) -> Markup {
    let lack = if s.figures.is_empty() {
        "Not drawn"
    } else {
        "Incomplete"
    };
    html! {
        h2 id=(s.id) { (s.title) }
        p { (s.caption) }
        @for f in &s.figures {
            @let stem = f.strip_suffix(".svg").unwrap_or(f);
            figure {
                img src=(f) alt=(f);
                figcaption {
                    (f) "; for print: " a href={ (stem) ".png" } { "PNG" } " (300 dpi), "
                    a href={ (stem) ".pdf" } { "PDF" }
                }
            }
        }
        @if !s.missing.is_empty() {
            p class="missing" { (lack) ": " (s.missing.join("; ")) "." }
        }
        @if !s.data.is_empty() {
            p {
                "Data: "
                @for (i, d) in s.data.iter().enumerate() {
                    @if i > 0 { ", " }
                    a href=(d) { (d) }
                }
            }
        }
        (PreEscaped(&s.html))
    }
}

/// The run's settings next to the paper's, so a reader sees how far a run is from the paper's:
/// every setting of [`results::settings::EXPERIMENT`] in its order (`-` where the manifest does
/// not record it), then any other key the manifest's experiment holds.
fn settings_table(run: &Run) -> Markup {
    let Some(e) = run.settings() else {
        return html! {};
    };
    let known = settings::EXPERIMENT
        .iter()
        .map(|s| (s.key, e.get(s.key), s.paper));
    let others = e
        .iter()
        .filter(|(k, _)| settings::setting(k).is_none())
        .map(|(k, v)| (k.as_str(), Some(v), "-"));
    html! {
        table {
            tr { th { "setting" } th { "this run" } th { "the paper" } }
            @for (key, value, paper) in known.chain(others) {
                tr {
                    td { (key) }
                    td { (value.map_or("-".to_string(), settings::show)) }
                    td { (paper) }
                }
            }
        }
    }
}

/// Every knee robot of each method: the best-performing populations the tests compare.
fn knee_table(summary: &Summary, replays: &Replays) -> Markup {
    let with_knees = METHODS.into_iter().filter_map(|method| {
        summary
            .methods
            .get(method.name())
            .filter(|m| !m.knees.is_empty())
            .map(|m| (method, m))
    });
    html! {
        @for (method, m) in with_knees {
            details open {
                summary {
                    (method.label()) " knee robots ("
                    @if m.fallback_knees > 0 {
                        (m.knees.len()) ", " (m.fallback_knees) " of them fallbacks"
                    } @else {
                        (m.knees.len())
                    }
                    ")"
                }
                table {
                    tr {
                        th { "trial" } th { "robot" } th { "efficacy" } th { "predictability" }
                        th { "knee found" } th { "replay" }
                    }
                    @for k in &m.knees {
                        tr {
                            td { (k.trial) }
                            td { (k.id) }
                            td { (format!("{:.3}", k.efficacy)) }
                            td { (fmt(k.predictability, 4)) }
                            td {
                                @if k.found_knee { "yes" }
                                @else { b { "no: fallback" } " (highest efficacy)" }
                            }
                            td {
                                @match replays.link(method, k.trial, k.id) {
                                    Some(href) => a href=(href) { "replay" },
                                    None => "-",
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The sessions of run.json in a sentence: the wall time of those that ended, and each one
/// without a recorded end (running now, or killed), so a live run is not said to have taken 0 s.
fn sessions_sentence(sessions: &[Session]) -> String {
    let ended: Vec<f64> = sessions.iter().filter_map(|s| s.seconds).collect();
    let mut text = format!("{} session(s) in run.json", sessions.len());
    if !ended.is_empty() {
        text.push_str(&format!(
            ", {:.0} s of wall time over the {} that ended",
            ended.iter().sum::<f64>(),
            ended.len()
        ));
    }
    for s in sessions.iter().filter(|s| s.seconds.is_none()) {
        text.push_str(&format!(
            "; the session started {} has no end recorded ({})",
            s.started,
            if s.status == "running" {
                "still running"
            } else {
                s.status.as_str()
            }
        ));
    }
    text.push('.');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn session(seconds: Option<f64>, status: &str) -> Session {
        Session {
            started: "2026-12-20T03:00:00Z".into(),
            status: status.into(),
            seconds,
            ..Session::default()
        }
    }

    #[test]
    fn a_running_session_is_not_counted_as_zero_seconds() {
        let done = session(Some(125.4), "finished");
        let live = session(None, "running");
        assert_eq!(
            sessions_sentence(&[done.clone(), live]),
            "2 session(s) in run.json, 125 s of wall time over the 1 that ended; the session \
             started 2026-12-20T03:00:00Z has no end recorded (still running)."
        );
        assert_eq!(
            sessions_sentence(&[done]),
            "1 session(s) in run.json, 125 s of wall time over the 1 that ended."
        );
    }
}
