//! The report of a run: the paper's figures and statistics, drawn from the files of a results
//! directory (and nothing else) into `DIR/report/`: `index.html`, an SVG per figure with a PNG
//! and a PDF beside it, the CSV behind each figure, `summary.json`, and a replay page per knee
//! robot and per front robot of each method's sample trial under `replays/`.
//!
//! A partial run (stopped, one method, one trial) gives a partial report that lists what it
//! lacks; only a directory that is no run at all, or a file that cannot be written, is an error.

pub mod compare;
pub mod effect;
mod effect_table;
pub mod export;
pub mod figure;
pub mod load;
mod page;
pub mod plot;
pub mod refit;
pub mod repick;
pub mod replays;
pub mod stats;
pub mod summary;
pub mod tidy;

use std::fs;
use std::path::{Path, PathBuf};

use thiserror::Error;

pub use summary::Summary;

/// Why a report could not be built.
#[derive(Debug, Error)]
pub enum ReportError {
    /// The directory is not a results directory.
    #[error("{dir} is not a precog results directory: {reason}")]
    NotARun {
        /// The directory given.
        dir: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file of the run does not have the expected content.
    #[error("{path}: {reason}")]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, with line and column where known.
        reason: String,
    },
    /// A figure could not be drawn.
    #[error("drawing {path}: {reason}")]
    Draw {
        /// The figure's file.
        path: PathBuf,
        /// The plotting error.
        reason: String,
    },
}

/// What [`build`] produced.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// The content of `summary.json`.
    pub summary: Summary,
    /// The plain sentence on whether the paper's finding reproduced.
    pub verdict: String,
    /// Everything the report lacks (also listed on the page).
    pub missing: Vec<String>,
    /// The page: `DIR/report/index.html`.
    pub index: PathBuf,
    /// Every figure drawn (SVG; a PNG and a PDF beside each), relative to `DIR/report/`.
    pub figures: Vec<String>,
    /// Every replay page written, relative to `DIR/report/`.
    pub replays: Vec<String>,
}

/// Builds `dir/report/` from the run in `dir`, replacing a previous report there.
///
/// The new report is written into `dir/report.partial/` and moved into place at the end, so a
/// failure never leaves a half-written report behind an old page.
pub fn build(dir: &Path) -> Result<ReportSummary, ReportError> {
    build_to(
        dir,
        &dir.join(results::names::REPORT),
        &dir.join(results::names::REPORT_STAGING),
    )
}

/// Builds the report of the run in `dir` into `report` (staged in `staging`, then moved into
/// place) instead of `dir/report/`: for a live view or a comparison that must not write into
/// the run.
pub fn build_to(dir: &Path, report: &Path, staging: &Path) -> Result<ReportSummary, ReportError> {
    build_run(load::load(dir)?, report, staging, &[])
}

/// Builds the report of the run in `dir` with every trial's knee picked again under `variant`
/// ([`repick`]) into `report` (staged in `staging`), with `repicked.json` saying what it is;
/// `dir` is only read.
pub fn build_repicked(
    dir: &Path,
    variant: repick::Variant,
    report: &Path,
    staging: &Path,
) -> Result<(ReportSummary, repick::Repicked), ReportError> {
    // The run's absolute path, so that `coordinator compare` finds it from anywhere.
    let dir = dir.canonicalize().map_err(|_| ReportError::NotARun {
        dir: dir.to_path_buf(),
        reason: "no such directory".into(),
    })?;
    let (run, record) = repick::repick(load::load(&dir)?, variant)?;
    let json = serde_json::to_string_pretty(&record).map_err(|e| ReportError::BadFile {
        path: staging.join(repick::RECORD),
        reason: e.to_string(),
    })?;
    let section = repick::section(&record, &record.knees);
    let built = build_run(
        run,
        report,
        staging,
        &[(repick::RECORD, json + "\n", section)],
    )?;
    Ok((built, record))
}

/// The physics record of `summary.json`: the run's, this build's, and what it meant for the
/// replays and the report's own fits.
fn physics(run: &load::Run, replays: &replays::Replays) -> summary::Physics {
    let (mut refits_left_out, mut refits_other_physics) = (Vec::new(), Vec::new());
    for method in run.methods() {
        for t in run.trials_of(method) {
            for (id, r) in t.refits.iter().filter(|(_, r)| !r.run_episode) {
                let robot = format!("{method} trial {} robot {id}", t.number);
                if r.fit.is_none() {
                    refits_left_out.push(robot);
                } else {
                    refits_other_physics.push(robot);
                }
            }
        }
    }
    summary::Physics {
        run: run.physics().map(str::to_string),
        report: sim_core::PHYSICS.to_string(),
        replays_kept: replays.kept,
        replays_other_physics: replays.other_physics,
        refits_left_out,
        refits_other_physics,
    }
}

/// The report of `run` into `report` (staged in `staging`), with `extra` files written beside
/// `index.html` and their sections put first on the page.
fn build_run(
    mut run: load::Run,
    report: &Path,
    staging: &Path,
    extra: &[(&str, String, figure::Section)],
) -> Result<ReportSummary, ReportError> {
    let staging = staging.to_path_buf();
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    if staging.exists() {
        fs::remove_dir_all(&staging).map_err(io(&staging))?;
    }
    fs::create_dir_all(&staging).map_err(io(&staging))?;
    let out = figure::Out {
        dir: staging.clone(),
    };
    let mut fit_notes = refit::sample_best(&mut run);
    run.missing.append(&mut fit_notes);

    let (mut summary, mut missing) = summary::summarize(&run);
    let mut all_missing = run.missing.clone();
    all_missing.append(&mut missing);
    let verdict = summary::verdict(&summary);

    let mut secs: Vec<figure::Section> = extra.iter().map(|e| e.2.clone()).collect();
    secs.append(&mut figure::all(&run, &out)?);
    let replays = replays::build(&run, &staging)?;
    secs.push(replays.section.clone());
    summary.physics = Some(physics(&run, &replays));

    let json = serde_json::to_string_pretty(&summary).map_err(|e| ReportError::BadFile {
        path: staging.join("summary.json"),
        reason: e.to_string(),
    })?;
    let summary_path = staging.join("summary.json");
    fs::write(&summary_path, json + "\n").map_err(io(&summary_path))?;
    for (name, text, _) in extra {
        let path = staging.join(name);
        fs::write(&path, text).map_err(io(&path))?;
    }
    let html = page::render(&run, &summary, &verdict, &all_missing, &secs, &replays);
    let index_path = staging.join("index.html");
    fs::write(&index_path, html).map_err(io(&index_path))?;

    let final_dir = report.to_path_buf();
    if final_dir.exists() {
        fs::remove_dir_all(&final_dir).map_err(io(&final_dir))?;
    }
    fs::rename(&staging, &final_dir).map_err(io(&final_dir))?;
    for s in &secs {
        all_missing.extend(s.missing.iter().cloned());
    }
    Ok(ReportSummary {
        summary,
        verdict,
        missing: all_missing,
        index: final_dir.join("index.html"),
        figures: secs
            .iter()
            .flat_map(|s| s.figures.iter().cloned())
            .collect(),
        replays: replays.pages().cloned().collect(),
    })
}
