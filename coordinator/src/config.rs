//! The run's configuration: every command-line flag is also a key of the TOML file given with
//! `--config FILE` (a flag overrides the file), validated once into an [`Experiment`] (what
//! determines the results) and the execution settings (where and with how many threads).

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;
use serde::{Deserialize, Serialize};
use sim_core::Preset;

use crate::evaluator::Method;
use crate::service::TlsFiles;
use sim_core::EvaluationConfig;
use sim_core::episode::EpisodeConfig;
use sim_core::regression::{Budget, RegressionConfig};

/// The flags of `coordinator run`, each also a TOML key (same name). Unset = file, then default.
#[derive(Debug, Clone, Default, PartialEq, Args, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct RunArgs {
    /// Independent trials per method [default: 30]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub trials: Option<i64>,
    /// precog, afpo or both [default: both]
    #[arg(long, value_name = "METHOD")]
    pub method: Option<String>,
    /// Generations after the initial population [default: 50]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub generations: Option<i64>,
    /// Parents kept each generation [default: 25]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub population: Option<i64>,
    /// The run seed every random stream derives from [default: 0]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub seed: Option<i64>,
    /// Directory for the results (must not hold a run) [default: runs/run-<UTC time>]
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Evaluation threads in this process [default: the number of cores]
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    pub local_workers: Option<i64>,
    /// Robot preset: paper or original [default: paper]
    #[arg(long, value_name = "PRESET")]
    pub preset: Option<String>,
    /// Symbolic-regression budget: fast or paper [default: fast]
    #[arg(long, value_name = "BUDGET")]
    pub regression: Option<String>,
    /// Physics steps per training episode [default: 10000]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub steps: Option<i64>,
    /// Steps simulated, at least --steps; the fit scores the steps after --steps as a holdout
    /// (column holdout_predictability) [default: --steps, no holdout]
    #[arg(long, value_name = "N", allow_negative_numbers = true)]
    pub horizon: Option<i64>,
    /// PRECOG's second objective: predictability (the paper) or holdout (needs --horizon)
    /// [default: predictability]
    #[arg(long, value_name = "OBJECTIVE")]
    pub objective: Option<String>,
    /// Serve remote workers on this address, or `none` [default: 127.0.0.1:50051]
    #[arg(long, value_name = "ADDR")]
    pub listen: Option<String>,
    /// Shared secret every remote worker must present [default: none]
    #[arg(
        long,
        value_name = "TOKEN",
        env = "PRECOG_TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
    /// TLS certificate chain (PEM) to serve workers with; needs --tls-key
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// TLS private key (PEM) of --tls-cert
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// Seconds a silent worker keeps its tasks before they are re-queued [default: 10]
    #[arg(long, value_name = "SECS", allow_negative_numbers = true)]
    pub lease_timeout_secs: Option<i64>,
    /// Serve Prometheus text metrics on this address (GET /metrics) [default: none]
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<String>,
    /// Fraction of remote results confirmed by a second evaluation before use, 0 to 1
    /// [default: 0.02]
    #[arg(long, value_name = "FRACTION")]
    pub verify_fraction: Option<f64>,
}

/// PRECOG's second objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// R^2 on the training steps, as in the paper.
    #[default]
    Predictability,
    /// R^2 on the steps after the training steps (an option for experiments).
    Holdout,
}

/// A bad flag, key or file: one line naming the field and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A value out of range or of the wrong kind.
    #[error("{field} = {value}: {reason}")]
    Invalid {
        /// The flag / key.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is expected.
        reason: String,
    },
    /// The TOML file could not be read or parsed.
    #[error("config file {path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong (one line).
        message: String,
    },
}

/// Which methods a run evolves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MethodChoice {
    /// PRECOG only.
    Precog,
    /// AFPO only.
    Afpo,
    /// Both, PRECOG first.
    Both,
}

impl MethodChoice {
    /// The methods in output order.
    pub fn methods(self) -> Vec<Method> {
        match self {
            MethodChoice::Precog => vec![Method::Precog],
            MethodChoice::Afpo => vec![Method::Afpo],
            MethodChoice::Both => Method::ALL.to_vec(),
        }
    }
}

/// Everything that determines a run's results (and nothing else): recorded in `manifest.json` and
/// in every checkpoint, compared on resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Trials per method.
    pub trials: u32,
    /// The methods evolved.
    pub method: MethodChoice,
    /// Generations after the initial population.
    pub generations: u32,
    /// Parents kept each generation.
    pub population: u32,
    /// The run seed.
    pub seed: u64,
    /// Robot preset.
    pub preset: Preset,
    /// Symbolic-regression budget.
    pub regression: Budget,
    /// Physics steps per training episode.
    pub steps: usize,
    /// Steps simulated (at least `steps`); `None` simulates exactly `steps`.
    #[serde(default)]
    pub horizon: Option<usize>,
    /// PRECOG's second objective.
    #[serde(default)]
    pub objective: Objective,
}

impl Default for Experiment {
    /// The paper's experiment.
    fn default() -> Self {
        Experiment {
            trials: 30,
            method: MethodChoice::Both,
            generations: 50,
            population: 25,
            seed: 0,
            preset: Preset::Paper,
            regression: Budget::Fast,
            steps: 10_000,
            horizon: None,
            objective: Objective::Predictability,
        }
    }
}

impl Experiment {
    /// The evaluation settings of a task; `fit` turns symbolic regression on.
    pub fn evaluation_config(&self, fit: bool) -> EvaluationConfig {
        EvaluationConfig {
            episode: EpisodeConfig {
                steps: self.steps,
                horizon: self.horizon,
                ..EpisodeConfig::default()
            },
            regression: fit.then(|| RegressionConfig {
                budget: self.regression,
                ..RegressionConfig::default()
            }),
        }
    }

    /// Evaluations a full run makes (every trial, every generation, plus the final re-evaluations
    /// of the fronts, which are counted as they are known).
    pub fn evolution_evaluations(&self) -> u64 {
        let p = u64::from(self.population);
        let g = u64::from(self.generations);
        self.method
            .methods()
            .iter()
            .map(|m| {
                let per_gen = p + u64::from(*m == Method::Afpo);
                u64::from(self.trials) * (p + g * per_gen)
            })
            .sum()
    }
}

/// A validated new run: the experiment, where it goes and how many local threads evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// What determines the results.
    pub experiment: Experiment,
    /// The results directory.
    pub out: PathBuf,
    /// Local evaluation threads.
    pub local_workers: usize,
}

/// The address workers connect to when `--listen` is not given: loopback only.
pub fn default_listen() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 50051))
}

fn address(field: &'static str, text: &str) -> Result<SocketAddr, ConfigError> {
    let reason =
        "expected HOST:PORT, e.g. 127.0.0.1:50051 or 0.0.0.0:50051 (port 0 = any free port)";
    match text.to_socket_addrs() {
        Ok(mut addrs) => addrs.next().ok_or_else(|| invalid(field, text, reason)),
        Err(_) => Err(invalid(field, text, reason)),
    }
}

/// How the coordinator serves remote workers during one session.
#[derive(Clone, PartialEq)]
pub struct ServeConfig {
    /// Where workers connect (`None`: no worker service, local threads only).
    pub listen: Option<SocketAddr>,
    /// Whether the address was asked for (then failing to bind it is an error; the default
    /// address being taken only disables the service when local threads can do the work).
    pub listen_given: bool,
    /// The shared secret every call must carry.
    pub token: Option<String>,
    /// Serve TLS with this identity.
    pub tls: Option<TlsFiles>,
    /// A worker silent this long loses its tasks.
    pub lease_timeout: Duration,
    /// Where Prometheus metrics are served.
    pub metrics: Option<SocketAddr>,
    /// Fraction of remote results confirmed by a second evaluation before use.
    pub verify_fraction: f64,
}

impl std::fmt::Debug for ServeConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServeConfig")
            .field("listen", &self.listen)
            .field("listen_given", &self.listen_given)
            .field("token", &self.token.as_ref().map(|_| "(hidden)"))
            .field("tls", &self.tls)
            .field("lease_timeout", &self.lease_timeout)
            .field("metrics", &self.metrics)
            .field("verify_fraction", &self.verify_fraction)
            .finish()
    }
}

fn invalid(field: &'static str, value: impl ToString, reason: &str) -> ConfigError {
    ConfigError::Invalid {
        field,
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

fn count(
    field: &'static str,
    value: Option<i64>,
    default: u64,
    min: u64,
) -> Result<u64, ConfigError> {
    match value {
        None => Ok(default),
        Some(v) if v >= 0 && v as u64 >= min => Ok(v as u64),
        Some(v) => Err(invalid(
            field,
            v,
            &format!("must be a whole number >= {min}"),
        )),
    }
}

fn narrow<T: TryFrom<u64>>(field: &'static str, v: u64) -> Result<T, ConfigError> {
    T::try_from(v).map_err(|_| invalid(field, v, "is too large"))
}

impl RunArgs {
    /// Read a TOML config file whose keys are the flag names (`local-workers = 2`).
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::File {
            path: path.to_path_buf(),
            message: format!("cannot read: {e}"),
        })?;
        toml::from_str(&text).map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let message = e.message().replace('\n', " ");
            ConfigError::File {
                path: path.to_path_buf(),
                message: match line {
                    Some(l) => format!("line {l}: {}", message.trim()),
                    None => message.trim().to_string(),
                },
            }
        })
    }

    /// These flags over `base` (a flag given on the command line wins over the file).
    pub fn over(self, base: RunArgs) -> RunArgs {
        RunArgs {
            trials: self.trials.or(base.trials),
            method: self.method.or(base.method),
            generations: self.generations.or(base.generations),
            population: self.population.or(base.population),
            seed: self.seed.or(base.seed),
            out: self.out.or(base.out),
            local_workers: self.local_workers.or(base.local_workers),
            preset: self.preset.or(base.preset),
            regression: self.regression.or(base.regression),
            steps: self.steps.or(base.steps),
            horizon: self.horizon.or(base.horizon),
            objective: self.objective.or(base.objective),
            listen: self.listen.or(base.listen),
            token: self.token.or(base.token),
            tls_cert: self.tls_cert.or(base.tls_cert),
            tls_key: self.tls_key.or(base.tls_key),
            lease_timeout_secs: self.lease_timeout_secs.or(base.lease_timeout_secs),
            metrics: self.metrics.or(base.metrics),
            verify_fraction: self.verify_fraction.or(base.verify_fraction),
        }
    }

    /// The names of the flags set that determine results (these cannot change on resume).
    pub fn experiment_fields_set(&self) -> Vec<&'static str> {
        let mut set = Vec::new();
        let mut note = |on: bool, name| {
            if on {
                set.push(name);
            }
        };
        note(self.trials.is_some(), "trials");
        note(self.method.is_some(), "method");
        note(self.generations.is_some(), "generations");
        note(self.population.is_some(), "population");
        note(self.seed.is_some(), "seed");
        note(self.out.is_some(), "out");
        note(self.preset.is_some(), "preset");
        note(self.regression.is_some(), "regression");
        note(self.steps.is_some(), "steps");
        note(self.horizon.is_some(), "horizon");
        note(self.objective.is_some(), "objective");
        set
    }

    /// Validate the local worker count alone (also used on resume); 0 = remote workers only.
    pub fn local_workers(&self) -> Result<usize, ConfigError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
        narrow(
            "local-workers",
            count("local-workers", self.local_workers, cores, 0)?,
        )
    }

    /// Validate the settings of the worker service (session settings: they never change the
    /// results, are not recorded in `manifest.json`, and may differ on resume).
    pub fn serving(&self) -> Result<ServeConfig, ConfigError> {
        let listen = match self.listen.as_deref() {
            None => Some(default_listen()),
            Some("none") => None,
            Some(text) => Some(address("listen", text)?),
        };
        let token = match &self.token {
            None => None,
            Some(t)
                if t.is_empty() || t.len() > 1024 || !t.chars().all(|c| c.is_ascii_graphic()) =>
            {
                return Err(invalid(
                    "token",
                    "(hidden)",
                    "must be 1 to 1024 printable ASCII characters without spaces",
                ));
            }
            Some(t) => Some(t.clone()),
        };
        let tls = match (&self.tls_cert, &self.tls_key) {
            (None, None) => None,
            (Some(cert), Some(key)) => {
                for (field, path) in [("tls-cert", cert), ("tls-key", key)] {
                    if !path.is_file() {
                        return Err(invalid(field, path.display(), "no such file"));
                    }
                }
                Some(TlsFiles {
                    cert: cert.clone(),
                    key: key.clone(),
                })
            }
            (Some(cert), None) => {
                return Err(invalid("tls-cert", cert.display(), "needs tls-key too"));
            }
            (None, Some(key)) => {
                return Err(invalid("tls-key", key.display(), "needs tls-cert too"));
            }
        };
        let secs = count("lease-timeout-secs", self.lease_timeout_secs, 10, 1)?;
        if secs > 86_400 {
            return Err(invalid("lease-timeout-secs", secs, "must be at most 86400"));
        }
        let metrics = match self.metrics.as_deref() {
            None | Some("none") => None,
            Some(text) => Some(address("metrics", text)?),
        };
        if metrics.is_some_and(|m| m.port() != 0) && metrics == listen {
            return Err(invalid(
                "metrics",
                self.metrics.as_deref().unwrap_or_default(),
                "must differ from listen",
            ));
        }
        let local_workers = self.local_workers()?;
        if local_workers == 0 && listen.is_none() {
            return Err(invalid(
                "local-workers",
                0,
                "with listen = none nothing would evaluate (give local workers or an address)",
            ));
        }
        if listen.is_none() && (token.is_some() || tls.is_some()) {
            return Err(invalid(
                "listen",
                "none",
                "token and TLS settings need an address to serve on",
            ));
        }
        let verify_fraction = self.verify_fraction.unwrap_or(0.02);
        if !(0.0..=1.0).contains(&verify_fraction) {
            return Err(invalid(
                "verify-fraction",
                verify_fraction,
                "must be a number from 0 to 1",
            ));
        }
        Ok(ServeConfig {
            listen,
            listen_given: self.listen.is_some(),
            token,
            tls,
            lease_timeout: Duration::from_secs(secs),
            metrics,
            verify_fraction,
        })
    }

    /// Validate everything, filling defaults; `now` names the default output directory.
    pub fn validate(
        &self,
        default_out: impl FnOnce() -> PathBuf,
    ) -> Result<RunConfig, ConfigError> {
        let d = Experiment::default();
        let method = match self.method.as_deref() {
            None => d.method,
            Some("precog") => MethodChoice::Precog,
            Some("afpo") => MethodChoice::Afpo,
            Some("both") => MethodChoice::Both,
            Some(other) => {
                return Err(invalid(
                    "method",
                    format!("{other:?}"),
                    "expected \"precog\", \"afpo\" or \"both\"",
                ));
            }
        };
        let preset = match self.preset.as_deref() {
            None => d.preset,
            Some(p) => p.parse().map_err(|_| {
                invalid(
                    "preset",
                    format!("{p:?}"),
                    "expected \"paper\" or \"original\"",
                )
            })?,
        };
        let regression = match self.regression.as_deref() {
            None => d.regression,
            Some(r) => r.parse().map_err(|_| {
                invalid(
                    "regression",
                    format!("{r:?}"),
                    "expected \"fast\" or \"paper\"",
                )
            })?,
        };
        let objective = match self.objective.as_deref() {
            None | Some("predictability") => Objective::Predictability,
            Some("holdout") => Objective::Holdout,
            Some(other) => {
                return Err(invalid(
                    "objective",
                    format!("{other:?}"),
                    "expected \"predictability\" or \"holdout\"",
                ));
            }
        };
        let mut experiment = Experiment {
            trials: narrow("trials", count("trials", self.trials, d.trials.into(), 1)?)?,
            method,
            generations: narrow(
                "generations",
                count("generations", self.generations, d.generations.into(), 0)?,
            )?,
            population: narrow(
                "population",
                count("population", self.population, d.population.into(), 2)?,
            )?,
            seed: count("seed", self.seed, d.seed, 0)?,
            preset,
            regression,
            steps: narrow("steps", count("steps", self.steps, d.steps as u64, 1)?)?,
            horizon: None,
            objective,
        };
        if let Some(h) = self.horizon {
            let min = experiment.steps as u64;
            let h = count("horizon", Some(h), min, min).map_err(|_| {
                invalid(
                    "horizon",
                    h,
                    &format!("must be a whole number >= steps ({min})"),
                )
            })?;
            experiment.horizon = Some(narrow("horizon", h)?);
        }
        if objective == Objective::Holdout && experiment.horizon.is_none() {
            return Err(invalid(
                "objective",
                "\"holdout\"",
                "needs a horizon beyond the training steps (--horizon)",
            ));
        }
        Ok(RunConfig {
            experiment,
            out: self.out.clone().unwrap_or_else(default_out),
            local_workers: self.local_workers()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_out() -> PathBuf {
        PathBuf::from("runs/x")
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = RunArgs::default().validate(default_out).unwrap();
        assert_eq!(c.experiment, Experiment::default());
        assert_eq!(c.experiment.trials, 30);
        assert_eq!(c.experiment.generations, 50);
        assert_eq!(c.experiment.population, 25);
        assert_eq!(
            c.experiment.method.methods(),
            vec![Method::Precog, Method::Afpo]
        );
        assert_eq!(c.experiment.steps, 10_000);
        assert!(c.local_workers >= 1);
        assert_eq!(c.out, default_out());
        // 30 trials x (25 + 50 x 25) PRECOG + 30 x (25 + 50 x 26) AFPO.
        assert_eq!(c.experiment.evolution_evaluations(), 30 * 1275 + 30 * 1325);
    }

    #[test]
    fn bad_values_name_the_field_and_value() {
        let cases = [
            (
                RunArgs {
                    trials: Some(-1),
                    ..Default::default()
                },
                "trials = -1: must be a whole number >= 1",
            ),
            (
                RunArgs {
                    population: Some(1),
                    ..Default::default()
                },
                "population = 1: must be a whole number >= 2",
            ),
            (
                RunArgs {
                    generations: Some(-5),
                    ..Default::default()
                },
                "generations = -5",
            ),
            (
                RunArgs {
                    local_workers: Some(-1),
                    ..Default::default()
                },
                "local-workers = -1",
            ),
            (
                RunArgs {
                    method: Some("nsga".into()),
                    ..Default::default()
                },
                "method = \"nsga\": expected",
            ),
            (
                RunArgs {
                    preset: Some("x".into()),
                    ..Default::default()
                },
                "preset = \"x\"",
            ),
            (
                RunArgs {
                    regression: Some("slow".into()),
                    ..Default::default()
                },
                "regression = \"slow\"",
            ),
            (
                RunArgs {
                    steps: Some(0),
                    ..Default::default()
                },
                "steps = 0",
            ),
            (
                RunArgs {
                    trials: Some(1 << 40),
                    ..Default::default()
                },
                "trials = 1099511627776: is too large",
            ),
        ];
        for (args, want) in cases {
            let err = args.validate(default_out).unwrap_err().to_string();
            assert!(err.starts_with(want), "{err:?} should start with {want:?}");
            assert!(!err.contains('\n'));
        }
    }

    #[test]
    fn toml_keys_are_the_flags_and_flags_win() {
        let dir = std::env::temp_dir().join(format!("precog-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("run.toml");
        std::fs::write(
            &file,
            "trials = 4\nmethod = \"afpo\"\nlocal-workers = 3\nsteps = 200\n",
        )
        .unwrap();
        let from_file = RunArgs::from_toml_file(&file).unwrap();
        let flags = RunArgs {
            trials: Some(2),
            ..Default::default()
        };
        let c = flags.over(from_file).validate(default_out).unwrap();
        assert_eq!(c.experiment.trials, 2);
        assert_eq!(c.experiment.method, MethodChoice::Afpo);
        assert_eq!(c.experiment.steps, 200);
        assert_eq!(c.local_workers, 3);

        std::fs::write(&file, "trials = 4\nlocal_workers = 3\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("local_workers"),
            "{err}"
        );
        assert!(!err.contains('\n'), "{err:?}");
        std::fs::write(&file, "trials = \"many\"\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(err.contains("line 1"), "{err}");
        let err = RunArgs::from_toml_file(&dir.join("missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("cannot read"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn serving_flags_are_validated_and_stay_out_of_the_experiment() {
        let s = RunArgs::default().serving().unwrap();
        assert_eq!(s.listen, Some(default_listen()));
        assert!(!s.listen_given);
        assert_eq!(s.lease_timeout, Duration::from_secs(10));
        assert_eq!((s.token.as_deref(), s.metrics), (None, None));
        let args = RunArgs {
            listen: Some("0.0.0.0:7000".into()),
            token: Some("s3cret".into()),
            lease_timeout_secs: Some(3),
            metrics: Some("127.0.0.1:9100".into()),
            local_workers: Some(0),
            ..Default::default()
        };
        assert!(
            args.experiment_fields_set().is_empty(),
            "allowed with --resume"
        );
        let s = args.serving().unwrap();
        assert_eq!(s.listen, Some(SocketAddr::from(([0, 0, 0, 0], 7000))));
        assert_eq!(s.lease_timeout, Duration::from_secs(3));
        assert!(
            !format!("{s:?}").contains("s3cret"),
            "the token is never printed"
        );
        let none = RunArgs {
            listen: Some("none".into()),
            ..Default::default()
        };
        assert_eq!(none.serving().unwrap().listen, None);
        let cases = [
            (
                RunArgs {
                    listen: Some("nowhere".into()),
                    ..Default::default()
                },
                "listen = nowhere: expected HOST:PORT",
            ),
            (
                RunArgs {
                    token: Some("two words".into()),
                    ..Default::default()
                },
                "token = (hidden): must be",
            ),
            (
                RunArgs {
                    tls_cert: Some("cert.pem".into()),
                    ..Default::default()
                },
                "tls-cert = cert.pem: needs tls-key too",
            ),
            (
                RunArgs {
                    tls_cert: Some("/nonexistent/cert.pem".into()),
                    tls_key: Some("/nonexistent/key.pem".into()),
                    ..Default::default()
                },
                "tls-cert = /nonexistent/cert.pem: no such file",
            ),
            (
                RunArgs {
                    lease_timeout_secs: Some(0),
                    ..Default::default()
                },
                "lease-timeout-secs = 0: must be a whole number >= 1",
            ),
            (
                RunArgs {
                    metrics: Some("127.0.0.1:50051".into()),
                    ..Default::default()
                },
                "metrics = 127.0.0.1:50051: must differ from listen",
            ),
            (
                RunArgs {
                    listen: Some("none".into()),
                    local_workers: Some(0),
                    ..Default::default()
                },
                "local-workers = 0: with listen = none",
            ),
        ];
        for (args, want) in cases {
            let err = args.serving().unwrap_err().to_string();
            assert!(err.starts_with(want), "{err:?} should start with {want:?}");
        }
    }

    #[test]
    fn evaluation_configs() {
        let e = Experiment {
            steps: 300,
            ..Experiment::default()
        };
        assert_eq!(e.evaluation_config(false).episode.steps, 300);
        assert!(e.evaluation_config(false).regression.is_none());
        assert_eq!(
            e.evaluation_config(true).regression.unwrap().budget,
            Budget::Fast
        );
    }
}
