//! `worker replay`: poses.csv agrees with `worker eval`, bad input is refused by name, and the page
//! plays in headless Chromium.
//!
//! The browser test needs `chromium` (Debian's package) on PATH, or `PRECOG_CHROMIUM=/path`. Without
//! one it prints `SKIPPED` and passes, unless `PRECOG_REQUIRE_CHROMIUM=1` (as CI sets) makes a
//! missing browser a failure.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use precog_e2e::{Scratch, coordinator, scratch, tiny_args, worker_ok, worker_output};
use serde_json::Value;

/// A random genome written to `dir/genome.json`.
fn genome_file(dir: &Path, seed: &str) -> PathBuf {
    let file = dir.join("genome.json");
    fs::write(&file, worker_ok(&["random-genome", "--seed", seed])).unwrap();
    file
}

/// The JSON embedded in a replay page.
fn page_data(html: &str) -> Value {
    let tag = "id=\"replay-data\">";
    let start = html.find(tag).expect("the page embeds its data") + tag.len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end]).unwrap()
}

fn csv_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn replay_poses_match_eval_and_the_page_is_self_contained() {
    let dir = scratch("replay");
    let genome = genome_file(&dir, "3");
    let (e, r, f) = (dir.join("eval"), dir.join("replay"), dir.join("from-file"));
    let g = genome.to_str().unwrap();
    worker_ok(&[
        "eval",
        "--genome",
        g,
        "--steps",
        "400",
        "--out",
        e.to_str().unwrap(),
    ]);
    let printed = worker_ok(&[
        "replay",
        "--genome",
        g,
        "--steps",
        "400",
        "--every",
        "25",
        "--out",
        r.to_str().unwrap(),
    ]);
    assert!(printed.contains("(17 rows)"), "{printed}");

    // Steps 0, 25, ..., 375 and the last one, 399; the torso is eval's trajectory.csv.
    let poses = csv_rows(&fs::read_to_string(r.join("poses.csv")).unwrap());
    let path = csv_rows(&fs::read_to_string(e.join("trajectory.csv")).unwrap());
    assert_eq!(poses.len(), 1 + 17);
    assert_eq!(
        &poses[0][..5],
        ["step", "time", "torso_x", "torso_y", "torso_z"]
    );
    assert_eq!(poses[0].len(), 2 + 63 + 8 + 4 + 8);
    let steps: Vec<usize> = poses[1..].iter().map(|p| p[0].parse().unwrap()).collect();
    assert_eq!(steps.last(), Some(&399));
    for p in &poses[1..] {
        let step: usize = p[0].parse().unwrap();
        assert_eq!(p[2..5], path[1 + step][1..4], "torso at step {step}");
    }

    // The page draws the equations `worker eval` fitted, and loads nothing from anywhere.
    let html = fs::read_to_string(r.join("replay.html")).unwrap();
    for remote in ["http://", "https://", "src=", "url(", "@import"] {
        assert!(!html.contains(remote), "the page refers to {remote}");
    }
    let data = page_data(&html);
    // The page records the physics that simulated it (docs/replay.md, "Physics").
    assert!(
        data["physics"]
            .as_str()
            .is_some_and(|p| p.starts_with("rapier3d 0.36.1")),
        "{}",
        data["physics"]
    );
    assert!(data["run_path"].is_null());
    let evaluation: Value =
        serde_json::from_str(&fs::read_to_string(e.join("evaluation.json")).unwrap()).unwrap();
    assert_eq!(data["predicted"]["eq_x"], evaluation["eq_x"]["infix"]);
    assert_eq!(data["predicted"]["eq_y"], evaluation["eq_y"]["infix"]);
    assert_eq!(
        data["predicted"]["x"].as_array().unwrap().len(),
        steps.len()
    );
    assert_eq!(
        data["frames"]["step"].as_array().unwrap().len(),
        steps.len()
    );

    // Taking the equations from evaluation.json draws the same predicted path.
    worker_ok(&[
        "replay",
        "--genome",
        g,
        "--steps",
        "400",
        "--every",
        "25",
        "--evaluation",
        e.join("evaluation.json").to_str().unwrap(),
        "--out",
        f.to_str().unwrap(),
    ]);
    let from_file = page_data(&fs::read_to_string(f.join("replay.html")).unwrap());
    assert_eq!(from_file["predicted"]["x"], data["predicted"]["x"]);
    assert_eq!(from_file["predicted"]["y"], data["predicted"]["y"]);
    assert_eq!(
        fs::read(f.join("poses.csv")).unwrap(),
        fs::read(r.join("poses.csv")).unwrap()
    );
}

#[test]
fn replay_refuses_bad_input_by_name() {
    let dir = scratch("replay-bad");
    let genome = genome_file(&dir, "1");
    let g = genome.to_str().unwrap();
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let broken = dir.join("broken.json");
    fs::write(&broken, r#"{"preset": "paper", "weights": [[0.5]]}"#).unwrap();
    let not_eval = dir.join("not-eval.json");
    fs::write(&not_eval, r#"{"efficacy": 1.0}"#).unwrap();
    let under_file = genome.join("out");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["replay", "--genome", "/nonexistent/g.json", "--out", o],
            "/nonexistent/g.json",
        ),
        (
            vec!["replay", "--genome", broken.to_str().unwrap(), "--out", o],
            "broken.json",
        ),
        (
            vec!["replay", "--genome", g, "--steps", "0", "--out", o],
            "--steps = 0",
        ),
        (
            vec!["replay", "--genome", g, "--every", "0", "--out", o],
            "--every = 0",
        ),
        (
            vec!["replay", "--genome", g, "--steps", "ten", "--out", o],
            "--steps",
        ),
        (
            vec![
                "replay",
                "--genome",
                g,
                "--evaluation",
                not_eval.to_str().unwrap(),
                "--out",
                o,
            ],
            "eq_x.infix",
        ),
        (
            vec![
                "replay",
                "--genome",
                g,
                "--steps",
                "50",
                "--out",
                under_file.to_str().unwrap(),
            ],
            "genome.json/out",
        ),
    ];
    for (args, needle) in cases {
        let result = worker_output(&args);
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(!result.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
    assert!(!out.exists(), "nothing is written when the input is bad");
}

/// The Chromium to test with: `PRECOG_CHROMIUM`, else `chromium` or `chromium-browser` on PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(path) = std::env::var_os("PRECOG_CHROMIUM") {
        return Some(PathBuf::from(path));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|dir| ["chromium", "chromium-browser"].map(|name| dir.join(name)))
        .find(|p| p.is_file())
}

/// Load `url` in headless Chromium at 900x600, let `virtual_ms` of page time pass, and return
/// the screenshot's RGBA pixels.
fn screenshot(browser: &Path, dir: &Path, name: &str, url: &str, virtual_ms: u32) -> Image {
    let png = dir.join(format!("{name}.png"));
    let mut child = headless(browser, dir, name, virtual_ms)
        .arg(format!("--screenshot={}", png.display()))
        .arg(url)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium starts");
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("chromium took over 120 s for {url}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Image::read(&png)
}

/// A decoded screenshot.
struct Image {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

impl Image {
    fn read(path: &Path) -> Image {
        let file = fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf.truncate(info.buffer_size());
        let channels = info.color_type.samples();
        let rgba = buf
            .chunks(channels)
            .flat_map(|p| match channels {
                3 => [p[0], p[1], p[2], 255],
                4 => [p[0], p[1], p[2], p[3]],
                _ => [p[0], p[0], p[0], 255],
            })
            .collect();
        Image {
            width: info.width,
            height: info.height,
            rgba,
        }
    }

    fn pixels(&self) -> impl Iterator<Item = [u8; 3]> + '_ {
        self.rgba.chunks(4).map(|p| [p[0], p[1], p[2]])
    }

    /// Share of pixels that are not the most common colour.
    fn busy(&self) -> f64 {
        let mut counts = std::collections::HashMap::new();
        for p in self.pixels() {
            *counts.entry(p).or_insert(0usize) += 1;
        }
        let modal = counts.values().copied().max().unwrap_or(0);
        1.0 - modal as f64 / (self.width * self.height) as f64
    }

    /// Pixels of the torso's orange (any shading): the robot is on screen.
    fn torso_pixels(&self) -> usize {
        self.pixels()
            .filter(|&[r, g, b]| {
                let (r, g, b) = (f64::from(r), f64::from(g), f64::from(b));
                r > 60.0 && (g / r - 0.60).abs() < 0.08 && (b / r - 0.21).abs() < 0.08
            })
            .count()
    }

    /// Share of pixels that differ from `other`'s.
    fn differs(&self, other: &Image) -> f64 {
        assert_eq!((self.width, self.height), (other.width, other.height));
        let n = self
            .pixels()
            .zip(other.pixels())
            .filter(|(a, b)| a != b)
            .count();
        n as f64 / (self.width * self.height) as f64
    }
}

/// The browser to screenshot with, or `None` after saying that `test` is skipped (a failure
/// instead when `PRECOG_REQUIRE_CHROMIUM=1`).
fn chromium_or_skip(test: &str) -> Option<PathBuf> {
    let browser = chromium();
    if browser.is_none() {
        let required = std::env::var_os("PRECOG_REQUIRE_CHROMIUM").is_some_and(|v| v == "1");
        assert!(
            !required,
            "PRECOG_REQUIRE_CHROMIUM=1 but no chromium on PATH (apt-get install chromium)"
        );
        eprintln!(
            "SKIPPED {test}: no chromium on PATH (apt-get install chromium, or set \
             PRECOG_CHROMIUM)"
        );
    }
    browser
}

/// The replay page at `url`, held at its first step and then played at 4x for `play_ms` of page
/// time: both screenshots show the robot on a drawn scene, and they differ.
fn assert_plays(browser: &Path, dir: &Path, url: &str, play_ms: u32) {
    let first = screenshot(browser, dir, "first", &format!("{url}?step=0"), 500);
    let played = screenshot(
        browser,
        dir,
        "played",
        &format!("{url}?play=1&speed=4"),
        play_ms,
    );
    for (name, image) in [("first", &first), ("played", &played)] {
        assert_eq!((image.width, image.height), (900, 600), "{name}");
        let busy = image.busy();
        assert!(busy > 0.2, "{name} screenshot is nearly blank: {busy:.3}");
        let torso = image.torso_pixels();
        assert!(torso > 500, "{name}: the torso covers {torso} pixels");
    }
    let changed = first.differs(&played);
    assert!(
        changed > 0.01,
        "playing changed only {changed:.4} of the pixels"
    );
}

/// Seed 7's replay page of `steps` steps in a new scratch directory `name`: the directory and
/// the page's absolute path.
fn replayed_seed_7(name: &str, steps: u32) -> (Scratch, PathBuf) {
    let dir = scratch(name);
    let genome = genome_file(&dir, "7");
    let out = dir.join("replay");
    let steps = steps.to_string();
    worker_ok(&[
        "replay",
        "--genome",
        genome.to_str().unwrap(),
        "--steps",
        &steps,
        "--out",
        out.to_str().unwrap(),
    ]);
    let page = fs::canonicalize(out.join("replay.html")).unwrap();
    (dir, page)
}

#[test]
fn replay_page_plays_in_headless_chromium() {
    let Some(browser) = chromium_or_skip("replay_page_plays_in_headless_chromium") else {
        return;
    };
    let (dir, page) = replayed_seed_7("replay-browser", 2400);
    let url = format!("file://{}", page.display());
    // Held at the first step, then playing at 4x for 3 s of page time.
    assert_plays(&browser, &dir, &url, 3000);
}

#[test]
fn report_replay_page_of_a_knee_robot_plays_in_headless_chromium() {
    let Some(browser) =
        chromium_or_skip("report_replay_page_of_a_knee_robot_plays_in_headless_chromium")
    else {
        return;
    };
    let dir = scratch("report-replay-browser");
    let run = dir.join("run");
    let mut args = tiny_args(&["--method", "precog", "--local-workers", "2", "--out"]);
    args.push(run.to_str().unwrap().to_string());
    let mut c = coordinator(&dir, "coordinator", args).unwrap();
    c.wait_success(Duration::from_secs(300)).unwrap();
    // The run ends with its report, and the report with a replay of the knee robot.
    let knee: Value =
        serde_json::from_str(&fs::read_to_string(run.join("precog/trial-00/knee.json")).unwrap())
            .unwrap();
    let page = run.join(format!(
        "report/replays/precog-trial-00-robot-{}.html",
        knee["id"]
    ));
    let html = fs::read_to_string(&page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    assert!(!html.contains("http://") && !html.contains("https://"));
    let data = page_data(&html);
    assert!(
        data["predicted"]["x"].is_array(),
        "the knee's equations are drawn"
    );
    let url = format!("file://{}", fs::canonicalize(&page).unwrap().display());
    assert_plays(&browser, &dir, &url, 1500);
}

/// Headless Chromium at 900 x 600 with its own profile `name` in `dir`, running `virtual_ms` of
/// page time.
fn headless(browser: &Path, dir: &Path, name: &str, virtual_ms: u32) -> Command {
    let mut cmd = Command::new(browser);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--no-first-run",
        "--window-size=900,600",
    ])
    .arg(format!(
        "--user-data-dir={}",
        dir.join(format!("profile-{name}")).display()
    ))
    .arg(format!("--virtual-time-budget={virtual_ms}"));
    cmd
}

/// The page's DOM after `virtual_ms` of page time in headless Chromium (`--dump-dom`).
fn dom(browser: &Path, dir: &Path, name: &str, url: &str, virtual_ms: u32) -> String {
    let out = headless(browser, dir, name, virtual_ms)
        .arg("--dump-dom")
        .arg(url)
        .stderr(Stdio::null())
        .output()
        .expect("chromium starts");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `?camera=whole` (the menu's "whole path") is honoured, as its old name `fixed` is, and an
/// unknown camera is refused visibly on the page (not only in the console), falling back to
/// `follow`.
#[test]
fn replay_page_honours_the_camera_parameter() {
    let Some(browser) = chromium_or_skip("replay_page_honours_the_camera_parameter") else {
        return;
    };
    let (dir, page) = replayed_seed_7("replay-camera", 400);
    let url = |query: &str| format!("file://{}?step=200&{query}", page.display());
    for (query, camera) in [
        ("camera=whole", "fixed"),
        ("camera=fixed", "fixed"),
        ("camera=orbit", "orbit"),
        ("", "follow"),
        ("camera=bogus", "follow"),
    ] {
        let html = dom(&browser, &dir, &format!("cam-{camera}"), &url(query), 500);
        assert!(
            html.contains(&format!("data-camera=\"{camera}\"")),
            "{query}: not the {camera} camera:\n{}",
            &html[..html.len().min(2000)]
        );
        let refused = html.contains("camera=bogus is not one of follow, orbit, whole, fixed");
        assert_eq!(refused, query == "camera=bogus", "{query}: the notice");
    }
    let whole = screenshot(&browser, &dir, "whole", &url("camera=whole"), 500);
    let follow = screenshot(&browser, &dir, "follow", &url("camera=follow"), 500);
    assert!(
        whole.differs(&follow) > 0.01,
        "the whole-path view looks like the follow view"
    );
}
