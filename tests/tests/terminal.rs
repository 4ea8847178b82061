//! The coordinator's terminal output: in a real pseudo-terminal (util-linux `script`), log lines
//! print above one clean progress bar (never a stale copy of it in the scrollback) and the bar
//! shows trials done and each method's best scores; with standard error redirected to a file,
//! or `NO_COLOR` set, no colour codes.
//!
//! What the terminal shows is replayed through a terminal emulator (the `vt100` crate) tall
//! enough that nothing scrolls away, so the whole session can be inspected at every step.

use std::path::Path;
use std::process::{Command, Stdio};

use precog_e2e::{binaries, scratch, serial};

/// Rows and columns of the pseudo-terminal (and of the emulator that replays it).
const ROWS: u16 = 400;
const COLS: u16 = 1000;

/// The tiny run: 2 trials of each method, enough generations for the bar to be redrawn and for
/// the dashboard (at debug level) to log a rebuild while it is shown.
fn run_args(out: &Path) -> Vec<String> {
    [
        "--trials",
        "2",
        "--generations",
        "6",
        "--population",
        "4",
        "--steps",
        "400",
        "--seed",
        "3",
        "--local-workers",
        "2",
        "--listen",
        "none",
        "--dashboard",
        "127.0.0.1:0",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Runs the coordinator inside `script` (a pseudo-terminal of ROWS x COLS); everything the
/// terminal received.
fn in_pty(args: &[String], env: &[(&str, &str)]) -> Vec<u8> {
    let mut line = format!("stty rows {ROWS} cols {COLS}; exec");
    line.push(' ');
    line.push_str(&quote(&binaries().coordinator.display().to_string()));
    for a in args {
        line.push(' ');
        line.push_str(&quote(a));
    }
    let mut cmd = Command::new("script");
    cmd.args(["-q", "-e", "-f", "-c", &line, "/dev/null"])
        .env_remove("NO_COLOR")
        .env("SHELL", "/bin/sh")
        .env("TERM", "xterm-256color")
        .stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd
        .output()
        .expect("util-linux `script` runs (apt-get install bsdutils)");
    assert!(
        out.status.success(),
        "the coordinator in a pty failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout)
    );
    out.stdout
}

fn is_bar(line: &str) -> bool {
    line.contains("% ETA ") && line.contains(" | trials ")
}

/// The visible lines of the emulator's screen, trailing blank ones dropped.
fn lines(parser: &vt100::Parser) -> Vec<String> {
    let text = parser.screen().contents();
    let mut v: Vec<String> = text.lines().map(str::to_string).collect();
    while v.last().is_some_and(|l| l.trim().is_empty()) {
        v.pop();
    }
    v
}

#[test]
fn one_clean_bar_below_the_log_lines_in_a_pty_and_no_colours_elsewhere() {
    let _guard = serial();
    let dir = scratch("terminal");
    let bytes = in_pty(
        &run_args(&dir.join("pty")),
        &[("RUST_LOG", "info,coordinator::observe::dashboard=debug")],
    );
    let seen = watch(&bytes);
    let text = seen.screen.join("\n");
    assert!(
        seen.max_bars <= 1,
        "{} bars on the screen at once:\n{text}",
        seen.max_bars
    );
    assert!(!seen.bars.is_empty(), "no progress bar was drawn:\n{text}");
    assert!(
        seen.log_above_bar,
        "no log line appeared above the bar while it was shown:\n{text}"
    );
    assert!(
        !seen.screen.iter().any(|l| is_bar(l)),
        "a copy of the bar was left behind:\n{text}"
    );
    check_bars(&seen.bars);
    check_log(&seen.screen);
    let raw = String::from_utf8_lossy(&bytes);
    assert!(raw.contains("\u{1b}[32m"), "a terminal gets colours");
    no_colours_elsewhere(&dir);
}

/// What a pseudo-terminal showed over a run.
struct Watched {
    /// Every status line seen, in order.
    bars: Vec<String>,
    /// Whether a log line printed after the bar first appeared sat above it.
    log_above_bar: bool,
    /// The most status lines on the screen at once.
    max_bars: usize,
    /// The final screen.
    screen: Vec<String>,
}

/// Replays `bytes` in a terminal emulator, looking at the screen at the start of every redraw
/// or new line (by then the previous write is complete).
fn watch(bytes: &[u8]) -> Watched {
    let size = |n: u16| std::num::NonZeroU16::new(n).expect("a terminal has rows and columns");
    let mut parser = vt100::Parser::new(size(ROWS), size(COLS), 0);
    let mut bars_seen: Vec<String> = Vec::new();
    let mut log_above_bar = false;
    let mut max_bars = 0;
    for (i, &b) in bytes.iter().enumerate() {
        parser.process(&[b]);
        let next = bytes.get(i + 1).copied();
        if !(b == b'\n' || next == Some(b'\r') || next == Some(0x1b) || next.is_none()) {
            continue;
        }
        let screen = lines(&parser);
        let bars: Vec<&String> = screen.iter().filter(|l| is_bar(l)).collect();
        max_bars = max_bars.max(bars.len());
        if let Some(bar) = bars.first() {
            bars_seen.push(bar.to_string());
            // The bar is the last line, and some log line printed after the bar first appeared
            // sits above it.
            if screen.last().is_some_and(|l| is_bar(l))
                && screen.iter().any(|l| l.contains("dashboard rebuilt"))
                && bars_seen.len() > 1
            {
                log_above_bar = true;
            }
        }
    }
    Watched {
        bars: bars_seen,
        log_above_bar,
        max_bars,
        screen: lines(&parser),
    }
}

/// Every status line: the run's total from the start, within 80 columns, each method's best.
fn check_bars(bars_seen: &[String]) {
    // The whole run's total from the start: every bar has the same length (2 trials x (4 + 6
    // generations x 4 children) for PRECOG, 2 x (4 + 6 x (4 children + 1 newcomer)) for AFPO).
    let totals: std::collections::BTreeSet<&str> = bars_seen
        .iter()
        .filter_map(|b| {
            let count = b.rsplit(" | ").next()?.split_whitespace().next()?;
            count.split('/').nth(1)
        })
        .collect();
    assert_eq!(totals.len(), 1, "the total changed: {totals:?}");
    assert_eq!(totals.first().copied(), Some("124"), "{totals:?}");
    assert!(
        bars_seen
            .iter()
            // The spinner and its space are part of the line seen.
            .all(|b| b.trim_end().chars().count() <= 80),
        "a status line wider than 80 columns: {:?}",
        bars_seen.iter().max_by_key(|b| b.trim_end().len())
    );
    assert!(
        bars_seen
            .iter()
            .any(|b| b.contains(" | PRECOG ") && b.contains(" m R² ")),
        "no best scores on the bar: {:?}",
        bars_seen.last()
    );
    assert!(
        bars_seen.iter().any(|b| b.contains(" | AFPO ")),
        "{:?}",
        bars_seen.last()
    );
}

/// The log lines left on the screen: each whole, and the run's milestones among them.
fn check_log(screen: &[String]) {
    let text = screen.join("\n");
    // Every log line is whole: a timestamp, a level, a message.
    for l in screen.iter().filter(|l| !l.trim().is_empty()) {
        assert!(
            l.starts_with("20")
                && [" INFO ", " DEBUG ", " WARN "]
                    .iter()
                    .any(|level| l.contains(level)),
            "a broken log line {l:?}:\n{text}"
        );
    }
    assert!(text.contains("finished: results in"), "{text}");
    assert!(text.contains("trial 01 done"), "{text}");
    // A line per trial generation on a terminal too, and no queue lines without workers.
    assert!(
        text.contains("generation 6/6 done, best efficacy"),
        "{text}"
    );
    assert!(!text.contains(" queue "), "{text}");
}

/// With NO_COLOR a terminal gets the bar without colours, and a file gets no escape byte.
fn no_colours_elsewhere(dir: &Path) {
    // NO_COLOR in a terminal: the bar, but no colour codes.
    let bytes = in_pty(&run_args(&dir.join("no-color")), &[("NO_COLOR", "1")]);
    let raw = String::from_utf8_lossy(&bytes);
    assert!(raw.contains("% ETA "), "the bar is still drawn");
    assert!(!has_sgr(&raw), "colour codes despite NO_COLOR:\n{raw:?}");

    // Standard error to a file: not one escape byte.
    let log = dir.join("redirected.log");
    let file = std::fs::File::create(&log).unwrap();
    let status = Command::new(&binaries().coordinator)
        .args(run_args(&dir.join("file")))
        .env_remove("NO_COLOR")
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("generation 6/6 done, best efficacy") && text.contains("predictability"),
        "{text}"
    );
    assert!(
        !text.contains('\u{1b}'),
        "escape codes in a file:\n{text:?}"
    );
}

/// Whether `text` holds an SGR (colour) sequence `ESC [ ... m`.
fn has_sgr(text: &str) -> bool {
    text.split('\u{1b}').skip(1).any(|rest| {
        rest.strip_prefix('[').is_some_and(|r| {
            r.chars()
                .find(|c| !(c.is_ascii_digit() || *c == ';'))
                .is_some_and(|c| c == 'm')
        })
    })
}

#[test]
fn help_documents_quiet_rust_log_and_no_color() {
    let out = Command::new(&binaries().coordinator)
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for word in [
        "--quiet",
        "RUST_LOG",
        "NO_COLOR",
        "--dashboard",
        "--dashboard-public",
    ] {
        assert!(help.contains(word), "--help lacks {word}:\n{help}");
    }
}
