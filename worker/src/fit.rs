//! `worker fit`: the predictability of any recorded path (a CSV with a step or time column and x,
//! y columns), fitted exactly as an evaluation fits its trajectory, optionally on the first N rows
//! only with the R^2 of the rows after N as the holdout.

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};
use sim_core::Seed;
use sim_core::regression::{Equation, Fit, RegressionConfig, fit_samples};
use thiserror::Error;

/// Fewest rows a path must have to be fitted.
pub const MIN_ROWS: usize = 10;

/// Names of the columns to read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    /// The step or time column (t in the equations).
    pub step: String,
    /// The x column.
    pub x: String,
    /// The y column.
    pub y: String,
}

impl Default for Columns {
    fn default() -> Self {
        Columns {
            step: "step".to_owned(),
            x: "x".to_owned(),
            y: "y".to_owned(),
        }
    }
}

/// A recorded path: t and (x, y) per row.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedPath {
    /// Step (or time) of each row, strictly increasing.
    pub t: Vec<f64>,
    /// x of each row.
    pub x: Vec<f64>,
    /// y of each row.
    pub y: Vec<f64>,
}

/// Why a path file cannot be fitted. Lines count from 1 with the header as line 1.
#[derive(Debug, Error)]
pub enum PathError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The CSV itself is malformed (e.g. a row with a different number of fields).
    #[error("malformed CSV: {0}")]
    Csv(#[from] csv::Error),
    /// A required column is not in the header.
    #[error("missing column `{name}` (header has: {available})")]
    MissingColumn { name: String, available: String },
    /// A cell that is not a number.
    #[error("line {line}, column `{column}`: `{value}` is not a number")]
    NotNumeric {
        line: usize,
        column: String,
        value: String,
    },
    /// A cell that is NaN or infinite.
    #[error("line {line}, column `{column}`: `{value}` is not finite")]
    NotFinite {
        line: usize,
        column: String,
        value: String,
    },
    /// Too few rows to fit.
    #[error("only {rows} data rows; at least {MIN_ROWS} are needed")]
    TooFewRows { rows: usize },
    /// A step that does not increase over the previous row's.
    #[error(
        "line {line}: step {step} is not after the previous step {previous} (steps must be sorted and unique)"
    )]
    Unsorted {
        line: usize,
        step: f64,
        previous: f64,
    },
    /// `--fit-steps` out of range.
    #[error("--fit-steps {fit_steps}: must be between {MIN_ROWS} and the {rows} rows of the path")]
    FitSteps { fit_steps: usize, rows: usize },
}

/// Read and validate a path CSV (header required).
pub fn read_path(reader: impl Read, columns: &Columns) -> Result<RecordedPath, PathError> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(reader);
    let header = rdr.headers()?.clone();
    let find = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| PathError::MissingColumn {
                name: name.to_owned(),
                available: header.iter().collect::<Vec<_>>().join(", "),
            })
    };
    let (it, ix, iy) = (find(&columns.step)?, find(&columns.x)?, find(&columns.y)?);
    let mut path = RecordedPath {
        t: vec![],
        x: vec![],
        y: vec![],
    };
    for (row, record) in rdr.records().enumerate() {
        let record = record?;
        let line = row + 2;
        let cell = |i: usize, name: &str| -> Result<f64, PathError> {
            let value = record.get(i).unwrap_or("");
            let v: f64 = value.parse().map_err(|_| PathError::NotNumeric {
                line,
                column: name.to_owned(),
                value: value.to_owned(),
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(PathError::NotFinite {
                    line,
                    column: name.to_owned(),
                    value: value.to_owned(),
                })
            }
        };
        let t = cell(it, &columns.step)?;
        let x = cell(ix, &columns.x)?;
        let y = cell(iy, &columns.y)?;
        if let Some(&previous) = path.t.last()
            && t <= previous
        {
            return Err(PathError::Unsorted {
                line,
                step: t,
                previous,
            });
        }
        path.t.push(t);
        path.x.push(x);
        path.y.push(y);
    }
    if path.t.len() < MIN_ROWS {
        return Err(PathError::TooFewRows { rows: path.t.len() });
    }
    Ok(path)
}

/// What `worker fit` writes to `DIR/fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The file fitted.
    pub trajectory: String,
    /// Data rows in the file.
    pub rows: usize,
    /// Rows fitted (the first ones); the rest are the holdout.
    pub fit_steps: usize,
    /// The regression settings.
    pub regression: RegressionConfig,
    /// The seed of the fit.
    pub seed: u64,
    /// Equation of x(t).
    pub x: Equation,
    /// Equation of y(t).
    pub y: Equation,
    /// R^2 of x on the fitted rows.
    #[serde(with = "sim_core::regression::float_serde")]
    pub r2_x: f64,
    /// R^2 of y on the fitted rows.
    #[serde(with = "sim_core::regression::float_serde")]
    pub r2_y: f64,
    /// Mean of the two.
    #[serde(with = "sim_core::regression::float_serde")]
    pub predictability: f64,
    /// R^2 of x on the rows after `fit_steps` (absent without a holdout).
    #[serde(with = "sim_core::regression::float_serde::option")]
    pub holdout_r2_x: Option<f64>,
    /// R^2 of y on the holdout rows.
    #[serde(with = "sim_core::regression::float_serde::option")]
    pub holdout_r2_y: Option<f64>,
    /// Mean of the two holdout R^2.
    #[serde(with = "sim_core::regression::float_serde::option")]
    pub holdout_predictability: Option<f64>,
    /// Whether the safety timeout cut a search short.
    pub timed_out: bool,
    /// Wall-clock seconds of the fit.
    pub seconds: f64,
}

/// Fit a recorded path on its first `fit_steps` rows (all when `None`).
pub fn fit_recorded(
    path: &RecordedPath,
    fit_steps: Option<usize>,
    config: &RegressionConfig,
    seed: u64,
) -> Result<(Fit, usize, f64), PathError> {
    let rows = path.t.len();
    let train = fit_steps.unwrap_or(rows);
    if !(MIN_ROWS..=rows).contains(&train) {
        return Err(PathError::FitSteps {
            fit_steps: train,
            rows,
        });
    }
    let start = Instant::now();
    let fit = fit_samples(
        &path.t,
        &path.x,
        &path.y,
        train,
        config,
        Seed::root(seed).label("fit"),
    );
    Ok((fit, train, start.elapsed().as_secs_f64()))
}

/// The `predicted.csv` text: `step,x,y` with the equations evaluated at every row.
pub fn predicted_csv(t: &[f64], fit: &Fit) -> String {
    crate::table::csv(
        "step,x,y",
        t.iter().map(|&v| sim_core::float::text(v)),
        &[&fit.predicted_x, &fit.predicted_y],
    )
}

/// Run `worker fit`: read, fit, and only then write `fit.json` and `predicted.csv` into `out`
/// (created if needed), so a bad file leaves `out` untouched.
pub fn run(
    trajectory: &Path,
    columns: &Columns,
    fit_steps: Option<usize>,
    config: &RegressionConfig,
    seed: u64,
    out: &Path,
) -> anyhow::Result<FitReport> {
    use anyhow::Context;
    let file = fs::File::open(trajectory).map_err(|source| PathError::Io {
        path: trajectory.to_owned(),
        source,
    })?;
    let path = read_path(std::io::BufReader::new(file), columns)
        .with_context(|| format!("reading {}", trajectory.display()))?;
    let (fit, train, seconds) = fit_recorded(&path, fit_steps, config, seed)?;
    let report = FitReport {
        trajectory: trajectory.display().to_string(),
        rows: path.t.len(),
        fit_steps: train,
        regression: config.clone(),
        seed,
        x: fit.x.clone(),
        y: fit.y.clone(),
        r2_x: fit.r2_x,
        r2_y: fit.r2_y,
        predictability: fit.predictability,
        holdout_r2_x: fit.holdout_r2_x,
        holdout_r2_y: fit.holdout_r2_y,
        holdout_predictability: fit.holdout_predictability,
        timed_out: fit.timed_out,
        seconds,
    };
    let json = serde_json::to_string_pretty(&report)?;
    let csv = predicted_csv(&path.t, &fit);
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("fit.json"), json.as_bytes())?;
    write_atomic(&out.join("predicted.csv"), csv.as_bytes())?;
    Ok(report)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use anyhow::Context;
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv_of(rows: impl Iterator<Item = (f64, f64, f64)>) -> String {
        let mut s = "step,x,y\n".to_owned();
        for (t, x, y) in rows {
            s.push_str(&format!("{t},{x},{y}\n"));
        }
        s
    }

    #[test]
    fn known_equation_is_recovered() {
        let text = csv_of((0..2000).map(|i| {
            let t = i as f64;
            (t, 0.003 * t - 1.0, 0.4 * (t * 0.004).sin())
        }));
        let path = read_path(text.as_bytes(), &Columns::default()).unwrap();
        let (fit, train, _) = fit_recorded(&path, None, &RegressionConfig::default(), 0).unwrap();
        assert_eq!(train, 2000);
        assert!(fit.r2_x > 0.999 && fit.r2_y > 0.999, "{fit:?}");
        assert!(fit.holdout_r2_x.is_none());
        let out = predicted_csv(&path.t, &fit);
        assert!(out.starts_with("step,x,y\n0.0,"), "{}", &out[..40]);
        assert_eq!(out.lines().count(), 2001);
    }

    #[test]
    fn holdout_separates_a_lasting_law_from_a_change() {
        let text = csv_of((0..3000).map(|i| {
            let t = i as f64;
            let y = if t < 2000.0 {
                0.002 * t
            } else {
                4.0 - 0.01 * (t - 2000.0)
            };
            (t, 0.001 * t * t * 1e-3 + 0.5, y)
        }));
        let path = read_path(text.as_bytes(), &Columns::default()).unwrap();
        let (fit, train, _) =
            fit_recorded(&path, Some(2000), &RegressionConfig::default(), 0).unwrap();
        assert_eq!(train, 2000);
        assert!(fit.holdout_r2_x.unwrap() > 0.99, "{:?}", fit.holdout_r2_x);
        assert!(fit.holdout_r2_y.unwrap() < 0.0, "{:?}", fit.holdout_r2_y);
    }

    #[test]
    fn custom_column_names_and_time_column() {
        let text = "time,px,py,other\n".to_owned()
            + &(0..20)
                .map(|i| format!("{},{},{},z\n", i as f64 * 0.5, i, 2 * i))
                .collect::<String>();
        let cols = Columns {
            step: "time".into(),
            x: "px".into(),
            y: "py".into(),
        };
        let path = read_path(text.as_bytes(), &cols).unwrap();
        assert_eq!(path.t[3], 1.5);
        assert_eq!(path.y[3], 6.0);
    }

    fn err(text: &str) -> String {
        read_path(text.as_bytes(), &Columns::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn each_bad_file_gives_its_error() {
        let good = |n: usize| csv_of((0..n).map(|i| (i as f64, 1.0, 2.0)));
        assert!(err("step,x\n0,1\n").contains("missing column `y`"));
        let mut bad = good(12);
        bad.push_str("12,abc,1\n");
        assert!(
            err(&bad).contains("line 14, column `x`: `abc` is not a number"),
            "{}",
            err(&bad)
        );
        let mut bad = good(12);
        bad.push_str("12,1,NaN\n");
        assert!(err(&bad).contains("line 14, column `y`: `NaN` is not finite"));
        let mut bad = good(12);
        bad.push_str("12,1,inf\n");
        assert!(err(&bad).contains("not finite"));
        assert!(err(&good(9)).contains("only 9 data rows"));
        let mut bad = good(12);
        bad.push_str("11,1,1\n");
        assert!(err(&bad).contains("line 14: step 11 is not after the previous step 11"));
        let mut bad = good(12);
        bad.push_str("5,1,1\n");
        assert!(err(&bad).contains("not after"));
        assert!(err("step,x,y\n0,1\n").contains("malformed CSV"));
        let path = read_path(good(12).as_bytes(), &Columns::default()).unwrap();
        let e = fit_recorded(&path, Some(20), &RegressionConfig::default(), 0).unwrap_err();
        assert!(e.to_string().contains("--fit-steps 20"));
    }

    #[test]
    fn nothing_is_written_on_error() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let input = dir.join("bad.csv");
        fs::write(&input, "step,x,y\n0,1,2\n").unwrap();
        let out = dir.join("out");
        let r = run(
            &input,
            &Columns::default(),
            None,
            &RegressionConfig::default(),
            0,
            &out,
        );
        assert!(r.is_err());
        assert!(!out.exists());

        let good = dir.join("good.csv");
        fs::write(
            &good,
            csv_of((0..50).map(|i| (i as f64, i as f64 * 0.1, 1.0))),
        )
        .unwrap();
        let report = run(
            &good,
            &Columns::default(),
            Some(40),
            &RegressionConfig::default(),
            0,
            &out,
        )
        .unwrap();
        assert!(report.holdout_predictability.is_some());
        let json: FitReport =
            serde_json::from_str(&fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
        assert_eq!(json.x, report.x);
        assert!(out.join("predicted.csv").exists());
    }
}
