//! A report built from a real (tiny) run: the coordinator library runs both methods in-process
//! with the real simulation and regression, writes its results directory with its own writer,
//! and the report must draw every figure from it with every link of the page resolving.

use std::collections::BTreeSet;
use std::fs;
use std::path::Path;
use std::sync::Arc;

use coordinator::config::{ExperimentArgs, RunArgs, SessionArgs};
use coordinator::dispatch::local::LocalEvaluator;
use coordinator::experiment::run;
use coordinator::observe::provenance;
use coordinator::report;
use coordinator::session;
use results::Method;

/// Runs 2 trials of each method, 10 generations of 4 parents, 120-step episodes, into `dir`.
fn tiny_run(dir: &Path) {
    let args = RunArgs {
        experiment: ExperimentArgs {
            trials: Some(2),
            generations: Some(10),
            population: Some(4),
            steps: Some(120),
            seed: Some(3),
            out: Some(dir.to_path_buf()),
            ..ExperimentArgs::default()
        },
        session: SessionArgs {
            local_workers: Some(2),
            ..SessionArgs::default()
        },
    };
    let config = args.validate(|| dir.to_path_buf()).expect("a valid config");
    let prepared = run::prepare_new(&config, provenance::current()).expect("a new run");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime
        .block_on(session::recorded(
            prepared,
            Arc::new(LocalEvaluator::new(2)),
            2,
            false,
            std::future::pending(),
        ))
        .expect("the run finishes");
}

/// The highest efficacy among the surviving parents of `generation` in a trial's generations.csv.
fn best_efficacy(trial: &Path, generation: u32) -> f64 {
    let text = fs::read_to_string(trial.join("generations.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[0].parse::<u32>().unwrap() == generation)
        .map(|c| c[2].parse::<f64>().unwrap())
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The relative `href` and `src` targets of the page; panics on an absolute or remote one.
fn links(index: &Path) -> Vec<String> {
    let html = fs::read_to_string(index).unwrap();
    let mut out = Vec::new();
    for attr in ["href=\"", "src=\""] {
        for piece in html.split(attr).skip(1) {
            let link = piece[..piece.find('"').unwrap()].replace("&amp;", "&");
            assert!(
                !link.contains("://") && !link.starts_with('/'),
                "the page links outside the report: {link}"
            );
            out.push(link);
        }
    }
    out
}

#[test]
fn report_of_a_real_tiny_run_has_every_figure_and_resolving_links() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    tiny_run(&dir);
    let rep = report::build(&dir).expect("the report builds");
    let out = dir.join("report");
    let expected = check_figures(&rep, &out);
    let page_links = check_links(&rep, &out, &expected);
    check_knees(&rep, &dir, &out, &page_links);
    let html = fs::read_to_string(&rep.index).unwrap();
    assert!(html.contains(&rep.verdict), "the page states the verdict");
    check_figure_3(&html, &dir, &out);
    fs::remove_dir_all(&dir).unwrap();
}

/// Every figure is drawn, as an SVG with its CSV beside it; the figures' names.
fn check_figures(rep: &report::ReportSummary, out: &Path) -> Vec<String> {
    let expected: Vec<String> = report::figure::stems(&Method::ALL)
        .iter()
        .map(|stem| format!("{stem}.svg"))
        .collect();
    let drawn: BTreeSet<&String> = rep.figures.iter().collect();
    assert_eq!(drawn, expected.iter().collect(), "figures drawn");
    for f in &expected {
        let svg = fs::read_to_string(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}"
        );
        let csv = out.join(f.replace(".svg", ".csv"));
        let rows = fs::read_to_string(&csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
        assert!(rows.lines().count() > 1, "{} has no rows", csv.display());
    }
    expected
}

/// Every link of the page resolves, and it shows every figure; the page's links.
fn check_links(rep: &report::ReportSummary, out: &Path, expected: &[String]) -> Vec<String> {
    let html = fs::read_to_string(&rep.index).unwrap();
    let page_links = links(&rep.index);
    for link in &page_links {
        match link.strip_prefix('#') {
            Some(anchor) => assert!(
                html.contains(&format!("id=\"{anchor}\"")),
                "dangling anchor {link}"
            ),
            None => assert!(out.join(link).is_file(), "broken link {link}"),
        }
    }
    for f in expected {
        assert!(
            page_links.iter().any(|l| l == f),
            "the page does not show {f}"
        );
    }
    assert!(page_links.iter().any(|l| l == "summary.json"));
    // The trajectory tables link into the run's own files.
    assert!(
        page_links
            .iter()
            .any(|l| l.starts_with("../precog/trial-00/trajectories/")),
        "{page_links:?}"
    );
    page_links
}

/// Every trial's knee robot is replayed, linked, and summarised as its knee.json says.
fn check_knees(rep: &report::ReportSummary, dir: &Path, out: &Path, page_links: &[String]) {
    // Every trial finished, so the report lacks nothing a finished run has: in particular every
    // replay, simulated again from front-genomes.jsonl under the manifest's physics, walks exactly
    // as far as the run recorded (a difference would be listed here).
    assert!(rep.missing.is_empty(), "{:?}", rep.missing);
    for method in ["precog", "afpo"] {
        for trial in 0..2 {
            let tdir = dir.join(method).join(format!("trial-{trial:02}"));
            let kept = fs::read_to_string(tdir.join("front-genomes.jsonl")).unwrap();
            let front = fs::read_to_string(tdir.join("front.csv")).unwrap();
            assert_eq!(kept.lines().count(), front.lines().count() - 1, "{tdir:?}");
            let knee: serde_json::Value =
                serde_json::from_str(&fs::read_to_string(tdir.join("knee.json")).unwrap()).unwrap();
            let page = format!(
                "replays/{method}-trial-{trial:02}-robot-{}.html",
                knee["id"]
            );
            assert!(rep.replays.contains(&page), "{page}: {:?}", rep.replays);
            assert!(page_links.contains(&page), "{page} is not linked");
            let html = fs::read_to_string(out.join(&page)).unwrap();
            assert!(!html.contains("http://") && !html.contains("https://"));
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for method in ["precog", "afpo"] {
        let knees = summary["methods"][method]["knees"].as_array().unwrap();
        assert_eq!(knees.len(), 2, "{method}");
        for (trial, k) in knees.iter().enumerate() {
            let file = dir.join(method).join(format!("trial-{trial:02}/knee.json"));
            let knee: serde_json::Value =
                serde_json::from_str(&fs::read_to_string(file).unwrap()).unwrap();
            assert_eq!(k["id"], knee["id"]);
            assert_eq!(k["efficacy"], knee["efficacy"]);
        }
    }
    for test in ["efficacy", "predictability"] {
        let p = summary["tests"][test]["p"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{test}: p = {p}");
    }
}

/// Figure 3's sentence and band, recomputed from the run's files.
fn check_figure_3(html: &str, dir: &Path, out: &Path) {
    // The page's sentence on Figure 3 counts the generations where PRECOG's mean is in AFPO's band.
    let bands = fs::read_to_string(out.join("efficacy-over-generations.csv")).unwrap();
    let row = |method: &str, g: u32| -> Vec<f64> {
        bands
            .lines()
            .find(|l| l.starts_with(&format!("{method},{g},")))
            .unwrap()
            .split(',')
            .skip(2)
            .map(|c| c.parse().unwrap())
            .collect()
    };
    let inside = (0..=10)
        .filter(|&g| {
            let (p, a) = (row("precog", g), row("afpo", g));
            a[3] <= p[1] && p[1] <= a[4]
        })
        .count();
    assert!(
        html.contains(&format!(
            "PRECOG's mean lies inside AFPO's 95% band in {inside} of 11 generations"
        )),
        "{inside}"
    );

    // Figure 3's band, recomputed from generations.csv: two trials, so t(0.975, 1).
    for method in ["precog", "afpo"] {
        let best: Vec<f64> = (0..2)
            .map(|t| best_efficacy(&dir.join(method).join(format!("trial-{t:02}")), 10))
            .collect();
        let mean = (best[0] + best[1]) / 2.0;
        let half = 12.706_204_736_174_707 * (best[0] - best[1]).abs() / 2.0;
        let row: Vec<f64> = bands
            .lines()
            .find(|l| l.starts_with(&format!("{method},10,")))
            .unwrap_or_else(|| panic!("no {method} generation 10 in {bands}"))
            .split(',')
            .skip(2)
            .map(|c| c.parse().unwrap())
            .collect();
        let [n, m, _std, low, high] = row[..] else {
            panic!("{row:?}")
        };
        assert_eq!(n, 2.0);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
        assert!(close(m, mean), "{method}: mean {m} vs {mean}");
        assert!(
            close(low, mean - half) && close(high, mean + half),
            "{method}: band {low}..{high} vs {}..{}",
            mean - half,
            mean + half
        );
    }
}
