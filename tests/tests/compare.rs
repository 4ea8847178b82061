//! `coordinator compare`: two small real runs that differ in one setting (and so in size) give a
//! page with that setting highlighted, Figure 3 overlaid, the knees and the tests of each; a
//! partial run compares too, and a directory that is no run is refused.

use std::path::Path;
use std::process::Command;

use precog_e2e::{binaries, scratch, serial, succeeded};

fn run(out: &Path, generations: &str) {
    let status = Command::new(&binaries().coordinator)
        .args(["--trials", "2", "--generations", generations])
        .args(["--population", "4", "--steps", "400", "--seed", "11"])
        .args(["--local-workers", "2", "--listen", "none", "--quiet"])
        .arg("--out")
        .arg(out)
        .status()
        .expect("coordinator starts");
    assert!(status.success(), "the run into {} failed", out.display());
}

fn compare(a: &Path, b: &Path, out: &Path) -> std::process::Output {
    Command::new(&binaries().coordinator)
        .arg("compare")
        .arg(a)
        .arg(b)
        .arg("--out")
        .arg(out)
        .env("RUST_LOG", "warn")
        .output()
        .expect("coordinator starts")
}

/// The table row of `setting` on the page.
fn row<'a>(html: &'a str, setting: &str) -> &'a str {
    let cell = format!("<td>{setting}</td>");
    let at = html
        .find(&cell)
        .unwrap_or_else(|| panic!("no row {setting}"));
    let start = html[..at].rfind("<tr").expect("a row");
    let end = at + html[at..].find("</tr>").expect("row end");
    &html[start..end]
}

#[test]
fn two_runs_differing_in_one_setting_and_a_partial_one() {
    let _guard = serial();
    let dir = scratch("compare");
    let (a, b) = (dir.join("a"), dir.join("b"));
    run(&a, "2");
    run(&b, "3");
    let out = dir.join("page");
    let o = compare(&a, &b, &out);
    let stdout = succeeded(&o);
    assert!(
        stdout.contains("settings that differ: generations\n"),
        "{stdout}"
    );
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(
        row(&html, "generations").starts_with("<tr class=\"differs\">")
            && row(&html, "generations").contains("<td>2</td><td>3</td>"),
        "{}",
        row(&html, "generations")
    );
    for same in ["seed", "population", "trials", "build.rapier3d"] {
        assert!(
            row(&html, same).starts_with("<tr>"),
            "{same} is highlighted: {}",
            row(&html, same)
        );
    }
    // Figure 3 of both runs on one chart, with its data: run B has one generation more.
    let csv = std::fs::read_to_string(out.join("compare-efficacy-over-generations.csv")).unwrap();
    let count = |run: &str| csv.lines().filter(|l| l.starts_with(run)).count();
    assert_eq!((count("A,"), count("B,")), (2 * 3, 2 * 4), "{csv}");
    let svg = std::fs::read_to_string(out.join("compare-efficacy-over-generations.svg")).unwrap();
    assert!(svg.contains("A: PRECOG") && svg.contains("B: AFPO"));
    assert!(out.join("compare-knees.svg").is_file());
    // The runs' files are read directly: no full report of either is built.
    assert!(!out.join("run-a").exists() && !out.join("run-b").exists());
    // The test between the runs, per method.
    let tests = std::fs::read_to_string(out.join("compare-tests.csv")).unwrap();
    assert!(
        tests.lines().count() >= 3
            && tests.to_lowercase().contains("precog")
            && tests.to_lowercase().contains("afpo"),
        "{tests}"
    );
    assert!(html.contains("Mann-Whitney") && html.contains("Knee robots"));
    assert!(
        !a.join("report.partial").exists() && !out.join("run-a.partial").exists(),
        "staging left behind"
    );

    // A partial run: B's PRECOG trials stopped before their end.
    for t in ["trial-00", "trial-01"] {
        for f in ["knee.json", "front.csv"] {
            std::fs::remove_file(b.join("precog").join(t).join(f)).unwrap();
        }
    }
    let o = compare(&a, &b, &dir.join("partial"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("missing: run B:"), "{stderr}");
    let html = std::fs::read_to_string(dir.join("partial/index.html")).unwrap();
    assert!(
        html.contains("<td>B</td><td>-</td><td>-</td>"),
        "no tests for B"
    );

    // Not a run: refused before any work, and nothing is written.
    let o = compare(&a, &dir.join("nothing"), &dir.join("x"));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a precog results directory"));
    assert!(
        !dir.join("x").exists(),
        "a refused compare wrote its output directory"
    );
}
