//! `coordinator report DIR --knee ... --afpo-knee ...`: the knees of a finished run picked again
//! under the other settings give, byte for byte, the knees and the tests of a run made with those
//! settings from the start (same seed), AFPO's new knees fitted as that run fitted them; the run
//! directory is left as it was, and `coordinator compare` sets the reading beside the run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use precog_e2e::{binaries, scratch, serial, succeeded};

/// The settings that are not the defaults.
const VARIANT: [&str; 4] = ["--knee", "kneed-0.9", "--afpo-knee", "age-over-efficacy"];

fn run(out: &Path, extra: &[&str]) {
    let status = Command::new(&binaries().coordinator)
        .args(["--trials", "3", "--generations", "3"])
        .args(["--population", "4", "--steps", "400", "--seed", "11"])
        .args(["--local-workers", "2", "--listen", "none", "--quiet"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .status()
        .expect("coordinator starts");
    assert!(status.success(), "the run into {} failed", out.display());
}

fn coordinator(args: &[&str]) -> Output {
    Command::new(&binaries().coordinator)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("coordinator starts")
}

/// Every file under `dir` with its bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

/// `p` as a command-line word (scratch paths are UTF-8).
fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 scratch path")
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_repicked_report_is_the_report_of_a_run_made_with_its_settings() {
    let _guard = serial();
    let dir = scratch("repick");
    let (default, variant) = (dir.join("default"), dir.join("variant"));
    run(&default, &[]);
    run(&variant, &VARIANT);
    let before = tree(&default);

    let out = dir.join("repicked");
    let mut args = vec!["report", s(&default)];
    args.extend(VARIANT);
    args.extend(["--out", s(&out)]);
    let o = coordinator(&args);
    let stdout = succeeded(&o);
    assert!(
        stdout.contains("knees picked again under kneed-0.9"),
        "{stdout}"
    );
    assert_eq!(tree(&default), before, "the run directory changed");

    // The knees and the tests are the variant run's, byte for byte.
    for file in ["knees.csv", "evaluations.csv"] {
        assert_eq!(
            std::fs::read_to_string(out.join(file)).unwrap(),
            std::fs::read_to_string(variant.join("report").join(file)).unwrap(),
            "{file} differs"
        );
    }
    let (got, want) = (
        json(&out.join("summary.json")),
        json(&variant.join("report/summary.json")),
    );
    for key in ["methods", "tests"] {
        assert_eq!(got[key], want[key], "summary.json {key} differs");
    }
    // Not vacuous: some AFPO knee changed and was fitted again by the report.
    let record = json(&out.join("repicked.json"));
    assert!(
        record["refitted_knees"].as_u64().unwrap() > 0,
        "no knee was fitted again: {record}"
    );
    assert_eq!(got["repicked"]["variant"]["afpo_knee"], "age-over-efficacy");
    assert_eq!(got["repicked"]["run"]["knee"], "kneed-0.8.5");

    // compare sets the reading beside the run, and says which each side is.
    let page = dir.join("page");
    let o = coordinator(&["compare", s(&default), s(&out), "--out", s(&page)]);
    let stdout = succeeded(&o);
    assert!(
        stdout.contains("afpo_knee") && stdout.contains("knee"),
        "{stdout}"
    );
    let html = std::fs::read_to_string(page.join("index.html")).unwrap();
    assert!(
        html.contains("the run&#x27;s own knees") || html.contains("the run's own knees"),
        "side A's reading is not named"
    );
    assert!(html.contains("knees picked again under kneed-0.9, AFPO age-over-efficacy"));
    assert_eq!(tree(&default), before, "compare changed the run directory");

    // A report into the run directory is refused: a re-pick only reads it.
    let inside = default.join("variant-report");
    let o = coordinator(&[
        "report",
        s(&default),
        "--knee",
        "kneed-0.9",
        "--out",
        s(&inside),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("only reads"));
    assert_eq!(
        tree(&default),
        before,
        "a refused re-pick wrote into the run"
    );
}
