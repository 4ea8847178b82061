//! `index.html`: one self-contained page (inline CSS, figures as relative `<img>` links, no
//! scripts, nothing fetched from the network) with the summary table and every section.

use std::fmt::Write as _;

use super::figure::{Section, esc};
use super::load::{METHODS, Run};
use super::replays::Replays;
use super::summary::{self, PAPER_EFFICACY, PAPER_PREDICTABILITY, Summary};
use results::{Method, Session};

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
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>precog report: {}</title><style>{STYLE}</style></head><body>\n",
        esc(&run.dir.display().to_string())
    );
    let _ = writeln!(h, "<h1>PRECOG vs AFPO: report of a run</h1>");
    settings_table(&mut h, run);
    let trials = |m: Method| run.trials_of(m).len();
    let _ = writeln!(
        h,
        "<p>Run directory <code>{}</code>: {} PRECOG and {} AFPO trials found{}.</p>",
        esc(&run.dir.display().to_string()),
        trials(Method::Precog),
        trials(Method::Afpo),
        run.settings()
            .and_then(|e| e.generations)
            .map(|g| format!(", {g} generations configured"))
            .unwrap_or_default()
    );
    if !run.sessions.is_empty() {
        let _ = writeln!(h, "<p>{}</p>", esc(&sessions_sentence(&run.sessions)));
    }
    let lacking: Vec<&Section> = sections.iter().filter(|s| !s.missing.is_empty()).collect();
    if !missing.is_empty() || !lacking.is_empty() {
        h.push_str("<div class=\"missing\"><p><b>What this report lacks</b></p><ul>");
        for m in missing {
            let _ = write!(h, "<li>{}</li>", esc(m));
        }
        for s in &lacking {
            let _ = write!(
                h,
                "<li><a href=\"#{}\">{}</a>: {}</li>",
                esc(&s.id),
                esc(&s.title),
                esc(&s.missing.join("; "))
            );
        }
        h.push_str("</ul></div>\n");
    }

    h.push_str("<h2 id=\"finding\">The finding</h2>\n");
    let _ = writeln!(h, "<p class=\"verdict\">{}</p>", esc(verdict));
    h.push_str(
        "<table><tr><th></th><th>knees</th><th>efficacy mean</th><th>efficacy std</th>\
         <th>paper efficacy</th><th>predictability mean</th><th>predictability std</th>\
         <th>paper predictability</th></tr>",
    );
    for method in METHODS {
        let (pe, pp) = if method == Method::Afpo {
            (PAPER_EFFICACY.0, PAPER_PREDICTABILITY.0)
        } else {
            (PAPER_EFFICACY.1, PAPER_PREDICTABILITY.1)
        };
        let row = summary.methods.get(method.name());
        let _ = write!(
            h,
            "<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td><td>{pe}</td><td>{}</td><td>{}</td>\
             <td>{pp}</td></tr>",
            method.label(),
            row.map_or(0, |r| r.knees.len()),
            fmt(row.and_then(|r| r.mean.efficacy), 3),
            fmt(row.and_then(|r| r.std.efficacy), 3),
            fmt(row.and_then(|r| r.mean.predictability), 4),
            fmt(row.and_then(|r| r.std.predictability), 4),
        );
    }
    h.push_str("</table>\n");
    knee_table(&mut h, summary, replays);
    h.push_str(
        "<table><tr><th>one-sided Mann-Whitney U test</th><th>trials (PRECOG, AFPO)</th>\
         <th>U (PRECOG)</th><th>p</th><th>paper (30, 30 trials)</th></tr>",
    );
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
    for (name, test, paper) in [
        (
            "efficacy: PRECOG less than AFPO",
            summary.tests.efficacy,
            "p &gt; 0.05",
        ),
        (
            "predictability: PRECOG greater than AFPO",
            summary.tests.predictability,
            "p = 0.02",
        ),
    ] {
        let _ = write!(
            h,
            "<tr><td>{name}</td><td>{counts}</td><td>{}</td><td>{}</td><td>{paper}</td></tr>",
            test.map_or("-".into(), |t| t.u.to_string()),
            test.map_or("-".into(), |t| summary::fmt_p(t.p)),
        );
    }
    let per_robot = if sections
        .iter()
        .any(|s| s.data.iter().any(|d| d == "knees.csv"))
    {
        ", per robot in <a href=\"knees.csv\">knees.csv</a>"
    } else {
        ""
    };
    let _ = writeln!(
        h,
        "</table>\n<p>U and p as <code>scipy.stats.mannwhitneyu</code> computes them (exact \
         without ties when a sample has at most 8 values, else the normal approximation with tie \
         and continuity correction). The numbers: <a href=\"summary.json\">summary.json</a>\
         {per_robot}.</p>"
    );
    h.push_str(&super::effect_table::html(summary));
    if summary.demonstration {
        let _ = writeln!(
            h,
            "<p><b>A demonstration, not a reproduction:</b> fewer than {} finished trials of a \
             method (the paper ran 30 a side), so the tests have little power and their outcome \
             is no evidence for or against the paper's finding.</p>",
            summary::REPRODUCTION_TRIALS
        );
    }

    h.push_str("<h2>Contents</h2><ul>");
    for s in sections {
        let _ = write!(
            h,
            "<li><a href=\"#{}\">{}</a></li>",
            esc(&s.id),
            esc(&s.title)
        );
    }
    h.push_str("</ul>\n");
    for s in sections {
        let _ = writeln!(h, "<h2 id=\"{}\">{}</h2>", esc(&s.id), esc(&s.title));
        let _ = writeln!(h, "<p>{}</p>", esc(&s.caption));
        for f in &s.figures {
            let stem = f.strip_suffix(".svg").unwrap_or(f);
            let _ = writeln!(
                h,
                "<figure><img src=\"{0}\" alt=\"{0}\"><figcaption>{0}; for print: \
                 <a href=\"{1}.png\">PNG</a> (300 dpi), <a href=\"{1}.pdf\">PDF</a>\
                 </figcaption></figure>",
                esc(f),
                esc(stem)
            );
        }
        if !s.missing.is_empty() {
            let what = if s.figures.is_empty() {
                "Not drawn"
            } else {
                "Incomplete"
            };
            let _ = writeln!(
                h,
                "<p class=\"missing\">{what}: {}.</p>",
                esc(&s.missing.join("; "))
            );
        }
        if !s.data.is_empty() {
            h.push_str("<p>Data: ");
            let links: Vec<String> = s
                .data
                .iter()
                .map(|d| format!("<a href=\"{0}\">{0}</a>", esc(d)))
                .collect();
            h.push_str(&links.join(", "));
            h.push_str("</p>\n");
        }
        h.push_str(&s.html);
        h.push('\n');
    }
    if let Some(m) = &run.manifest_json {
        let pretty = serde_json::to_string_pretty(m).unwrap_or_default();
        let _ = writeln!(
            h,
            "<h2 id=\"manifest\">The run's manifest</h2><details><summary>manifest.json</summary>\
             <pre>{}</pre></details>",
            esc(&pretty)
        );
    }
    h.push_str("</body></html>\n");
    h
}

/// The run's settings next to the paper's, so a reader sees how far a run is from the paper's.
fn settings_table(h: &mut String, run: &Run) {
    let Some(e) = run.settings() else {
        return;
    };
    let number = |v: Option<u64>| v.map(|n| n.to_string());
    let horizon = e
        .horizon
        .map(|h| h.map_or("none".to_string(), |n| n.to_string()));
    let rows = [
        ("method", e.method.clone(), "both"),
        ("trials", number(e.trials), "30"),
        ("generations", number(e.generations), "50"),
        ("population", number(e.population), "25"),
        ("steps", number(e.steps), "10000"),
        ("horizon", horizon, "none (no holdout)"),
        ("objective", e.objective.clone(), "predictability"),
        ("preset", e.preset.clone(), "paper"),
        ("regression", e.regression.clone(), "PySR"),
        ("knee", e.knee.clone(), "kneed-0.8.5"),
        ("afpo_knee", e.afpo_knee.clone(), "age-over-efficacy"),
        ("seed", number(e.seed), "-"),
    ];
    h.push_str("<table><tr><th>setting</th><th>this run</th><th>the paper</th></tr>");
    for (key, value, paper) in rows {
        let _ = write!(
            h,
            "<tr><td>{key}</td><td>{}</td><td>{paper}</td></tr>",
            esc(&value.unwrap_or_else(|| "-".to_string()))
        );
    }
    h.push_str("</table>\n");
}

/// Every knee robot of each method: the best-performing populations the tests compare.
fn knee_table(h: &mut String, summary: &Summary, replays: &Replays) {
    for method in METHODS {
        let Some(m) = summary
            .methods
            .get(method.name())
            .filter(|m| !m.knees.is_empty())
        else {
            continue;
        };
        let _ = write!(
            h,
            "<details open><summary>{} knee robots ({})</summary><table><tr><th>trial</th>\
             <th>robot</th><th>efficacy</th><th>predictability</th><th>knee found</th>\
             <th>replay</th></tr>",
            method.label(),
            if m.fallback_knees > 0 {
                format!("{}, {} of them fallbacks", m.knees.len(), m.fallback_knees)
            } else {
                m.knees.len().to_string()
            }
        );
        for k in &m.knees {
            let found = if k.found_knee {
                "yes"
            } else {
                "<b>no: fallback</b> (highest efficacy)"
            };
            let replay = replays
                .link(method, k.trial, k.id)
                .map_or("-".to_string(), |href| {
                    format!("<a href=\"{}\">replay</a>", esc(&href))
                });
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{:.3}</td><td>{}</td><td>{found}</td>\
                 <td>{replay}</td></tr>",
                k.trial,
                k.id,
                k.efficacy,
                fmt(k.predictability, 4)
            );
        }
        h.push_str("</table></details>\n");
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
