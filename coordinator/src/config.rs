//! The run's configuration: every command-line flag is also a key of the TOML file given with
//! `--config FILE` (a flag overrides the file), validated once into an [`Experiment`] (what
//! determines the results) and the execution settings (where and with how many threads).

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;
use serde::{Deserialize, Serialize};
use sim_core::Preset;

use crate::dispatch::service::TlsFiles;
use crate::experiment::evolution::{AfpoCurve, KneedVersion};
pub use crate::experiment::settings::{Experiment, MethodChoice, Objective, RunConfig};
use results::settings::about;
use sim_core::regression::Budget;

/// The flags of `coordinator run`, each also a key of the `--config` TOML file (same name): the
/// experiment's (what determines the results) and the session's (how this process serves and
/// evaluates). A flag wins over the file; what neither sets takes its default, written once, in
/// [`Experiment::default`] or beside the session flag.
#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct RunArgs {
    /// What determines the results.
    #[command(flatten)]
    pub experiment: ExperimentArgs,
    /// How this session serves workers and evaluates.
    #[command(flatten)]
    pub session: SessionArgs,
}

fn default_help(what: &str, default: impl std::fmt::Display) -> String {
    format!("{what} [default: {default}]")
}

/// The flags that determine a run's results. They are recorded in `manifest.json`, so a
/// `--resume` takes none of them.
#[derive(Debug, Clone, Default, PartialEq, Args, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct ExperimentArgs {
    /// Independent trials per method.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = default_help(about("trials"), Experiment::default().trials))]
    pub trials: Option<u32>,
    /// Which methods to evolve.
    #[arg(long, value_name = "METHOD", value_enum,
          help = default_help(about("method"), Experiment::default().method.name()))]
    pub method: Option<MethodChoice>,
    /// Generations after the initial population.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = default_help(about("generations"), Experiment::default().generations))]
    pub generations: Option<u32>,
    /// Parents kept each generation.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = default_help(about("population"), Experiment::default().population))]
    pub population: Option<u32>,
    /// The run seed every random stream derives from.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = default_help(about("seed"), Experiment::default().seed))]
    pub seed: Option<u64>,
    /// Directory for the results (must not hold a run) [default: runs/run-YYYY-MM-DDTHHMMSSZ, the
    /// start time in UTC]
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Robot preset.
    #[arg(long, value_name = "PRESET",
          help = default_help(about("preset"), Experiment::default().preset.name()))]
    pub preset: Option<Preset>,
    /// Symbolic-regression budget.
    #[arg(long, value_name = "BUDGET",
          help = default_help(about("regression"), Experiment::default().regression))]
    pub regression: Option<Budget>,
    /// Physics steps per training episode.
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = default_help(about("steps"), Experiment::default().steps))]
    pub steps: Option<usize>,
    /// Steps simulated, at least --steps (the fit scores the steps after them as a holdout).
    #[arg(long, value_name = "N", allow_negative_numbers = true,
          help = format!("{} [default: --steps, no holdout]", about("horizon")))]
    pub horizon: Option<usize>,
    /// PRECOG's second objective.
    #[arg(long, value_name = "OBJECTIVE", value_enum,
          help = default_help(about("objective"),
                              Experiment::default().objective.name()))]
    pub objective: Option<Objective>,
    /// The `kneed` release the knee step follows.
    #[arg(long, value_name = "KNEED",
          help = default_help(about("knee"),
                              Experiment::default().knee.name()))]
    pub knee: Option<KneedVersion>,
    /// The curve AFPO's knee is read on.
    #[arg(long, value_name = "CURVE",
          help = default_help(about("afpo_knee"),
                              Experiment::default().afpo_knee.name()))]
    pub afpo_knee: Option<AfpoCurve>,
}

/// The flags of one session of work on a run (a start or a resume): where workers connect, how
/// many local threads evaluate. They never change the results and may differ on resume.
#[derive(Debug, Clone, Default, PartialEq, Args, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct SessionArgs {
    /// Evaluation threads in this process; 0 = remote workers only [default: the number of cores]
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    pub local_workers: Option<usize>,
    /// Where remote workers connect, or `none`.
    #[arg(long, value_name = "ADDR",
          help = default_help("Serve remote workers on this address, or `none`", default_listen()))]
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
    /// Seconds a silent worker keeps its tasks.
    #[arg(long, value_name = "SECS", allow_negative_numbers = true,
          help = default_help("Seconds a silent worker keeps its tasks before they are re-queued", DEFAULT_LEASE_TIMEOUT_SECS))]
    pub lease_timeout_secs: Option<u64>,
    /// Serve Prometheus text metrics on this address (GET /metrics); a loopback address unless
    /// --metrics-public [default: none]
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<String>,
    /// Allow --metrics on a non-loopback address (anyone who can reach it reads the queue's
    /// figures; there is no token)
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "true",
          value_name = "BOOL")]
    pub metrics_public: Option<bool>,
    /// Fraction of remote results confirmed by a second evaluation before use, 0 to 1
    /// [default: 0.02]
    #[arg(long, value_name = "FRACTION")]
    pub verify_fraction: Option<f64>,
    /// Memory for all the worker messages being received at once, MiB [default: 1024]
    #[arg(long, value_name = "MIB", allow_negative_numbers = true)]
    pub message_memory_mib: Option<u64>,
    /// No progress bar, and only warnings and errors in the log (unless RUST_LOG says otherwise)
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "true",
          value_name = "BOOL")]
    pub quiet: Option<bool>,
    /// Serve the run's report while it runs on this address (HTTP; rebuilt as generations
    /// finish, the page refreshes itself); a loopback address unless --dashboard-public
    /// [default: none]
    #[arg(long, value_name = "ADDR")]
    pub dashboard: Option<String>,
    /// Allow --dashboard on a non-loopback address (anyone who can reach it sees the run)
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "true",
          value_name = "BOOL")]
    pub dashboard_public: Option<bool>,
}

/// Seconds a silent worker keeps its leases by default.
pub const DEFAULT_LEASE_TIMEOUT_SECS: u64 = 10;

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
    /// Memory for all the worker messages being received at once.
    pub message_memory_bytes: usize,
    /// Where the live report is served.
    pub dashboard: Option<SocketAddr>,
    /// No progress bar, warnings and errors only.
    pub quiet: bool,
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
            .field("message_memory_bytes", &self.message_memory_bytes)
            .field("dashboard", &self.dashboard)
            .field("quiet", &self.quiet)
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

/// The keys of a flag group, as `--config` files spell them (`local-workers`).
fn keys<T: Serialize + Default>() -> Vec<String> {
    match serde_json::to_value(T::default()) {
        Ok(serde_json::Value::Object(m)) => m.into_iter().map(|(k, _)| k).collect(),
        _ => Vec::new(),
    }
}

/// The keys of a flag group that are set, in name order.
fn keys_set<T: Serialize>(args: &T) -> Vec<String> {
    match serde_json::to_value(args) {
        Ok(serde_json::Value::Object(m)) => m
            .into_iter()
            .filter(|(_, v)| !v.is_null())
            .map(|(k, _)| k)
            .collect(),
        _ => Vec::new(),
    }
}

/// `top` over `base`: every key `top` sets wins, the others come from `base`.
fn overlay<T: Serialize + serde::de::DeserializeOwned + Clone>(top: &T, base: &T) -> T {
    let (Ok(serde_json::Value::Object(top_map)), Ok(serde_json::Value::Object(mut merged))) =
        (serde_json::to_value(top), serde_json::to_value(base))
    else {
        return top.clone();
    };
    for (k, v) in top_map {
        if !v.is_null() {
            merged.insert(k, v);
        }
    }
    serde_json::from_value(serde_json::Value::Object(merged)).unwrap_or_else(|_| top.clone())
}

/// The 1-based line of the first `key = ...` in a TOML text.
fn line_of_key(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            l.trim_start()
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map(|i| i + 1)
}

fn at_least<T: Copy + PartialOrd + std::fmt::Display>(
    field: &'static str,
    value: T,
    min: T,
) -> Result<T, ConfigError> {
    if value >= min {
        Ok(value)
    } else {
        Err(invalid(
            field,
            value,
            &format!("must be a whole number >= {min}"),
        ))
    }
}

impl RunArgs {
    /// Read a TOML config file whose keys are the flag names (`local-workers = 2`). A bad key or
    /// value is one line naming the line, the key and the value.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let fail = |line: Option<usize>, message: String| {
            let message = message.replace('\n', " ");
            ConfigError::File {
                path: path.to_path_buf(),
                message: match line {
                    Some(l) => format!("line {l}: {}", message.trim()),
                    None => message.trim().to_string(),
                },
            }
        };
        let text =
            std::fs::read_to_string(path).map_err(|e| fail(None, format!("cannot read: {e}")))?;
        let table: toml::Table = toml::from_str(&text).map_err(|e: toml::de::Error| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            fail(line, e.message().to_string())
        })?;
        let (experiment_keys, session_keys) = (keys::<ExperimentArgs>(), keys::<SessionArgs>());
        let mut args = RunArgs::default();
        for (key, value) in table {
            let line = line_of_key(&text, &key);
            let shown = value.to_string();
            let one = toml::Value::Table(toml::Table::from_iter([(key.clone(), value)]));
            let bad = |e: toml::de::Error| fail(line, format!("{key} = {shown}: {}", e.message()));
            if experiment_keys.contains(&key) {
                let part: ExperimentArgs = one.try_into().map_err(bad)?;
                args.experiment = overlay(&part, &args.experiment);
            } else if session_keys.contains(&key) {
                let part: SessionArgs = one.try_into().map_err(bad)?;
                args.session = overlay(&part, &args.session);
            } else {
                return Err(fail(
                    line,
                    format!(
                        "unknown key {key} (the keys are the flags: {})",
                        [experiment_keys.clone(), session_keys.clone()]
                            .concat()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(args)
    }

    /// These flags over `base` (a flag given on the command line wins over the file).
    pub fn over(&self, base: &RunArgs) -> RunArgs {
        RunArgs {
            experiment: overlay(&self.experiment, &base.experiment),
            session: overlay(&self.session, &base.session),
        }
    }

    /// The names of the flags set that determine results (these cannot change on resume).
    pub fn experiment_fields_set(&self) -> Vec<String> {
        keys_set(&self.experiment)
    }

    /// Validate the local worker count alone (also used on resume); 0 = remote workers only,
    /// at most [`THREADS_PER_CORE`] per core of this machine.
    pub fn local_workers(&self) -> Result<usize, ConfigError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let n = self.session.local_workers.unwrap_or(cores);
        let max = cores.saturating_mul(THREADS_PER_CORE);
        if n > max {
            return Err(invalid(
                "local-workers",
                n,
                &format!(
                    "must be at most {max} ({THREADS_PER_CORE} per core of the {cores} this machine has): more threads only share the cores, each holding a physics world"
                ),
            ));
        }
        Ok(n)
    }

    /// Validate the settings of the worker service (session settings: they never change the
    /// results, are not recorded in `manifest.json`, and may differ on resume).
    pub fn serving(&self) -> Result<ServeConfig, ConfigError> {
        let s = &self.session;
        let listen = match s.listen.as_deref() {
            None => Some(default_listen()),
            Some("none") => None,
            Some(text) => Some(address("listen", text)?),
        };
        let token = token(s.token.as_deref())?;
        let tls = tls_files(s)?;
        let secs = at_least(
            "lease-timeout-secs",
            s.lease_timeout_secs.unwrap_or(DEFAULT_LEASE_TIMEOUT_SECS),
            1,
        )?;
        if secs > 86_400 {
            return Err(invalid("lease-timeout-secs", secs, "must be at most 86400"));
        }
        let metrics = metrics_address(s, listen)?;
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
        let verify_fraction = s.verify_fraction.unwrap_or(0.02);
        if !(0.0..=1.0).contains(&verify_fraction) {
            return Err(invalid(
                "verify-fraction",
                verify_fraction,
                "must be a number from 0 to 1",
            ));
        }
        let message_memory_bytes = message_memory(s.message_memory_mib, memory_bytes())?;
        let dashboard = dashboard_address(s, listen, metrics)?;
        Ok(ServeConfig {
            listen,
            listen_given: s.listen.is_some(),
            token,
            tls,
            lease_timeout: Duration::from_secs(secs),
            metrics,
            verify_fraction,
            message_memory_bytes,
            dashboard,
            quiet: s.quiet == Some(true),
        })
    }

    /// Validate everything, filling defaults; `default_out` names the default output directory.
    /// The sizes are checked against this machine ([`Limits::here`]).
    pub fn validate(
        &self,
        default_out: impl FnOnce() -> PathBuf,
    ) -> Result<RunConfig, ConfigError> {
        let out = self.experiment.out.clone().unwrap_or_else(default_out);
        let limits = Limits::here(&out);
        self.validate_within(out, &limits)
    }

    /// [`RunArgs::validate`] against given limits, into the output directory `out`.
    pub fn validate_within(&self, out: PathBuf, limits: &Limits) -> Result<RunConfig, ConfigError> {
        let d = Experiment::default();
        let e = &self.experiment;
        let steps = at_least("steps", e.steps.unwrap_or(d.steps), 1)?;
        let horizon = match e.horizon {
            None => None,
            Some(h) if h >= steps => Some(h),
            Some(h) => {
                return Err(invalid(
                    "horizon",
                    h,
                    &format!("must be a whole number >= steps ({steps})"),
                ));
            }
        };
        let objective = e.objective.unwrap_or(d.objective);
        if objective == Objective::Holdout && horizon.is_none() {
            return Err(invalid(
                "objective",
                "\"holdout\"",
                "needs a horizon beyond the training steps (--horizon)",
            ));
        }
        let experiment = Experiment {
            trials: at_least("trials", e.trials.unwrap_or(d.trials), 1)?,
            method: e.method.unwrap_or(d.method),
            generations: e.generations.unwrap_or(d.generations),
            population: at_least("population", e.population.unwrap_or(d.population), 2)?,
            seed: e.seed.unwrap_or(d.seed),
            preset: e.preset.unwrap_or(d.preset),
            regression: e.regression.unwrap_or(d.regression),
            steps,
            horizon,
            objective,
            knee: e.knee.unwrap_or(d.knee),
            afpo_knee: e.afpo_knee.unwrap_or(d.afpo_knee),
        };
        limits.check(&experiment, e.horizon.is_some())?;
        Ok(RunConfig {
            experiment,
            out,
            local_workers: self.local_workers()?,
        })
    }
}

/// `--token`: 1 to 1024 printable ASCII characters, at least [`MIN_TOKEN_CHARS`] of them.
fn token(token: Option<&str>) -> Result<Option<String>, ConfigError> {
    match token {
        None => Ok(None),
        Some(t) if t.is_empty() || t.len() > 1024 || !t.chars().all(|c| c.is_ascii_graphic()) => {
            Err(invalid(
                "token",
                "(hidden)",
                "must be 1 to 1024 printable ASCII characters without spaces",
            ))
        }
        Some(t) if t.len() < MIN_TOKEN_CHARS => Err(invalid(
            "token",
            "(hidden)",
            &format!(
                "is {} characters, fewer than {MIN_TOKEN_CHARS}: a short token is guessed in seconds; make one with `openssl rand -hex 16` or `head -c 16 /dev/urandom | xxd -p`",
                t.len()
            ),
        )),
        Some(t) => Ok(Some(t.to_string())),
    }
}

/// `--tls-cert` and `--tls-key`: both or neither, files that hold a certificate and its key.
fn tls_files(s: &SessionArgs) -> Result<Option<TlsFiles>, ConfigError> {
    match (&s.tls_cert, &s.tls_key) {
        (None, None) => Ok(None),
        (Some(cert), Some(key)) => {
            for (field, path) in [("tls-cert", cert), ("tls-key", key)] {
                if !path.is_file() {
                    return Err(invalid(field, path.display(), "no such file"));
                }
            }
            check_tls_identity(cert, key)?;
            Ok(Some(TlsFiles {
                cert: cert.clone(),
                key: key.clone(),
            }))
        }
        (Some(cert), None) => Err(invalid("tls-cert", cert.display(), "needs tls-key too")),
        (None, Some(key)) => Err(invalid("tls-key", key.display(), "needs tls-cert too")),
    }
}

/// `--metrics`: an address other than the workers', a loopback one unless `--metrics-public`.
fn metrics_address(
    s: &SessionArgs,
    listen: Option<SocketAddr>,
) -> Result<Option<SocketAddr>, ConfigError> {
    let metrics = match s.metrics.as_deref() {
        None | Some("none") => None,
        Some(text) => Some(address("metrics", text)?),
    };
    if metrics.is_some_and(|m| m.port() != 0) && metrics == listen {
        return Err(invalid(
            "metrics",
            s.metrics.as_deref().unwrap_or_default(),
            "must differ from listen",
        ));
    }
    if let Some(addr) = metrics
        && !addr.ip().is_loopback()
        && s.metrics_public != Some(true)
    {
        return Err(invalid(
            "metrics",
            addr,
            "is not a loopback address: pass --metrics-public to serve the metrics to the network",
        ));
    }
    Ok(metrics)
}

/// `--dashboard`: an address other than the workers' and the metrics', a loopback one unless
/// `--dashboard-public`.
fn dashboard_address(
    s: &SessionArgs,
    listen: Option<SocketAddr>,
    metrics: Option<SocketAddr>,
) -> Result<Option<SocketAddr>, ConfigError> {
    let dashboard = match s.dashboard.as_deref() {
        None | Some("none") => None,
        Some(text) => Some(address("dashboard", text)?),
    };
    if let Some(addr) = dashboard {
        if !addr.ip().is_loopback() && s.dashboard_public != Some(true) {
            return Err(invalid(
                "dashboard",
                addr,
                "is not a loopback address: pass --dashboard-public to serve the run to the network",
            ));
        }
        if addr.port() != 0 && (Some(addr) == listen || Some(addr) == metrics) {
            return Err(invalid(
                "dashboard",
                addr,
                "must differ from listen and metrics",
            ));
        }
    }
    Ok(dashboard)
}

/// The bytes of `--message-memory-mib` (default
/// [`crate::dispatch::service::DEFAULT_MESSAGE_MEMORY_BYTES`]), checked against the message limit and the
/// machine's `memory` (when known).
fn message_memory(mib: Option<u64>, memory: Option<u64>) -> Result<usize, ConfigError> {
    const MIB: u64 = 1024 * 1024;
    let max_message = crate::dispatch::service::DEFAULT_MAX_MESSAGE_BYTES as u64;
    let Some(mib) = mib else {
        let default = crate::dispatch::service::DEFAULT_MESSAGE_MEMORY_BYTES;
        // A small machine gets a quarter of its memory, never less than one message.
        return Ok(match memory {
            Some(m) => default.min(usize::try_from(m / 4).unwrap_or(usize::MAX)),
            None => default,
        }
        .max(max_message as usize));
    };
    let field = "message-memory-mib";
    let bytes = mib.saturating_mul(MIB);
    if bytes < max_message {
        return Err(invalid(
            field,
            mib,
            &format!(
                "must be at least {} (the message limit, {}): the largest message a worker may send must fit",
                max_message / MIB,
                self::bytes(u128::from(max_message))
            ),
        ));
    }
    if let Some(memory) = memory.filter(|&m| bytes > m) {
        return Err(invalid(
            field,
            mib,
            &format!(
                "must be at most {} (this machine's {} of memory): a budget the machine cannot hold bounds nothing",
                memory / MIB,
                self::bytes(u128::from(memory))
            ),
        ));
    }
    usize::try_from(bytes).map_err(|_| invalid(field, mib, "too large for this machine"))
}

/// Fewest characters a `--token` may have: 16 hexadecimal digits are 64 bits, beyond guessing
/// at any rate the service answers (and failed attempts are throttled).
pub const MIN_TOKEN_CHARS: usize = 16;

/// Local evaluation threads allowed per core: generous (a worker thread waiting on nothing
/// costs little), but a typo such as `--local-workers 100000` is refused before it spawns.
pub const THREADS_PER_CORE: usize = 16;

/// Bytes a worker's result carries per simulated step: x, y, z and the predicted x and y as
/// doubles (8 bytes each, packed) and 4 contact bytes.
pub const RESULT_BYTES_PER_STEP: u64 = 5 * 8 + 4;

/// Room in a result message for everything but the per-step arrays (ids, scores, equations).
pub const RESULT_OVERHEAD_BYTES: u64 = 64 * 1024;

/// Bytes one robot takes in memory while its generation is evaluated, besides its trajectory
/// ([`RESULT_BYTES_PER_STEP`] per simulated step): genome, task, row and bookkeeping.
pub const ROBOT_BYTES: u64 = 2048;

/// Bytes an evaluation appends to a trial's files at the least: its `genomes.jsonl` line (40
/// weights of about 19 characters), its `evaluations.csv` and `timings.csv` rows.
pub const APPENDED_BYTES_PER_EVALUATION: u64 = 800;

/// Bytes a front robot's final files take per simulated step at the least (its `trajectories/`
/// row of four numbers).
pub const FINAL_BYTES_PER_STEP: u64 = 40;

/// What a run may take of this machine and of the wire: checked before the run directory is
/// created, so a run that cannot fit is refused with its field instead of failing later.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// The largest message a worker may send ([`crate::dispatch::service::ServiceConfig`]'s limit).
    pub max_message_bytes: u64,
    /// The machine's memory, when known.
    pub memory_bytes: Option<u64>,
    /// Free space on the file system of the output directory, when known.
    pub free_disk_bytes: Option<u64>,
}

/// A byte count for messages: `1.5 GiB`.
fn bytes(n: u128) -> String {
    let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = n as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < units.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} bytes")
    } else {
        format!("{v:.1} {}", units[unit])
    }
}

impl Limits {
    /// The limits of this machine for a run written into `out`.
    pub fn here(out: &Path) -> Self {
        Limits {
            max_message_bytes: crate::dispatch::service::ServiceConfig::default().max_message_bytes
                as u64,
            memory_bytes: memory_bytes(),
            free_disk_bytes: free_disk_bytes(out),
        }
    }

    /// The most steps an episode may simulate so that a worker's result fits a message.
    pub fn max_simulated_steps(&self) -> u64 {
        self.max_message_bytes.saturating_sub(RESULT_OVERHEAD_BYTES) / RESULT_BYTES_PER_STEP
    }

    /// Refuse `e` when a worker's result would not fit a message, a generation would not fit
    /// in memory, or the results would not fit on disk; `horizon_given` names the field.
    fn check(&self, e: &Experiment, horizon_given: bool) -> Result<(), ConfigError> {
        let simulated = e.horizon.unwrap_or(e.steps) as u64;
        let max_steps = self.max_simulated_steps();
        if simulated > max_steps {
            let field = if horizon_given { "horizon" } else { "steps" };
            return Err(invalid(
                field,
                simulated,
                &format!(
                    "must be at most {max_steps}: a worker's result carries {RESULT_BYTES_PER_STEP} bytes per simulated step and must fit the {} message limit",
                    bytes(u128::from(self.max_message_bytes))
                ),
            ));
        }
        let methods = e.method.methods();
        let newcomers = methods
            .iter()
            .map(|m| m.spec().newcomers)
            .max()
            .unwrap_or(0);
        let robots = u128::from(e.population) + u128::from(newcomers);
        let robot =
            u128::from(ROBOT_BYTES) + u128::from(simulated) * u128::from(RESULT_BYTES_PER_STEP);
        if let Some(memory) = self.memory_bytes.map(u128::from) {
            let one = robots * robot;
            if one > memory {
                return Err(invalid(
                    "population",
                    e.population,
                    &format!(
                        "one trial's generation would hold {robots} robots with their {simulated}-step trajectories, about {}, more than this machine's {} of memory",
                        bytes(one),
                        bytes(memory)
                    ),
                ));
            }
            let trials = u128::from(e.trials) * methods.len() as u128;
            let all = trials * one;
            if all > memory {
                return Err(invalid(
                    "trials",
                    e.trials,
                    &format!(
                        "the {trials} trials evaluate their generations at once, about {} with these population and steps, more than this machine's {} of memory",
                        bytes(all),
                        bytes(memory)
                    ),
                ));
            }
        }
        if let Some(free) = self.free_disk_bytes.map(u128::from) {
            // Every trial evaluates its population, then each generation's newborns (population
            // plus newcomers); its front holds at least one robot.
            let trials = u128::from(e.trials) * methods.len() as u128;
            let evaluations =
                trials * (u128::from(e.population) + u128::from(e.generations) * robots);
            let appended = evaluations * u128::from(APPENDED_BYTES_PER_EVALUATION);
            let finals = trials * u128::from(simulated) * u128::from(FINAL_BYTES_PER_STEP);
            if appended + finals > free {
                let (field, value) = if appended >= finals {
                    ("generations", e.generations.to_string())
                } else {
                    ("steps", simulated.to_string())
                };
                return Err(invalid(
                    field,
                    value,
                    &format!(
                        "the run would write at least {} ({} appended over the generations, {} of final paths), more than the {} free where it goes",
                        bytes(appended + finals),
                        bytes(appended),
                        bytes(finals),
                        bytes(free)
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// This machine's memory, on Linux.
fn memory_bytes() -> Option<u64> {
    #[cfg(target_os = "linux")]
    {
        let info = rustix::system::sysinfo();
        #[allow(
            clippy::useless_conversion,
            reason = "the field is 32 bits wide on 32-bit targets"
        )]
        let total = u64::from(info.totalram);
        Some(total.saturating_mul(u64::from(info.mem_unit)))
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// Free space (for an unprivileged writer) on the file system `out` will be created on: that
/// of its nearest existing ancestor.
fn free_disk_bytes(out: &Path) -> Option<u64> {
    let absolute = std::path::absolute(out).ok()?;
    let existing = absolute.ancestors().find(|p| p.exists())?;
    let st = rustix::fs::statvfs(existing).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// Read and parse the TLS certificate chain and key as the server will load them, so that a
/// bad file is refused (naming it) before the run directory is created.
fn check_tls_identity(cert: &Path, key: &Path) -> Result<(), ConfigError> {
    use rustls_pki_types::pem::PemObject;
    use rustls_pki_types::{CertificateDer, PrivateKeyDer};
    use tonic::transport::{Identity, Server, ServerTlsConfig};
    let read = |field: &'static str, path: &Path| {
        std::fs::read(path)
            .map_err(|e| invalid(field, path.display(), &format!("cannot be read: {e}")))
    };
    let cert_pem = read("tls-cert", cert)?;
    let chain = CertificateDer::pem_slice_iter(&cert_pem)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| {
            invalid(
                "tls-cert",
                cert.display(),
                &format!("not a PEM certificate chain: {e}"),
            )
        })?;
    if chain.is_empty() {
        return Err(invalid(
            "tls-cert",
            cert.display(),
            "holds no PEM certificate (-----BEGIN CERTIFICATE-----)",
        ));
    }
    crate::dispatch::tls_dates::check_now(&chain[0])
        .map_err(|e| invalid("tls-cert", cert.display(), &e.to_string()))?;
    let key_pem = read("tls-key", key)?;
    PrivateKeyDer::from_pem_slice(&key_pem).map_err(|e| {
        invalid(
            "tls-key",
            key.display(),
            &format!("not a PEM private key: {e}"),
        )
    })?;
    Server::builder()
        .tls_config(ServerTlsConfig::new().identity(Identity::from_pem(cert_pem, key_pem)))
        .map_err(|e| {
            let mut reason = e.to_string();
            let mut source = std::error::Error::source(&e);
            while let Some(s) = source {
                reason = format!("{reason}: {s}");
                source = s.source();
            }
            invalid(
                "tls-key",
                key.display(),
                &format!(
                    "does not form a TLS identity with tls-cert {}: {reason}",
                    cert.display()
                ),
            )
        })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::evaluator::Method;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: RunArgs,
    }

    /// The flags as `coordinator` parses them; a refusal as the one line the binary prints.
    fn parse(flags: &[&str]) -> Result<RunArgs, String> {
        Cli::try_parse_from(std::iter::once("coordinator").chain(flags.iter().copied()))
            .map(|c| c.args)
            .map_err(|e| {
                e.render()
                    .to_string()
                    .lines()
                    .next()
                    .unwrap_or("")
                    .to_string()
            })
    }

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
        assert_eq!(parse(&[]).unwrap(), RunArgs::default());
    }

    /// `results::settings::EXPERIMENT` is the one list of the experiment's settings: the keys
    /// the manifest records, the flags and TOML keys, and the paper's values the report shows
    /// are the typed settings' own.
    #[test]
    fn the_settings_list_is_the_experiment_and_its_flags() {
        let list: Vec<&str> = results::settings::EXPERIMENT
            .iter()
            .map(|s| s.key)
            .collect();
        let serde_json::Value::Object(recorded) =
            serde_json::to_value(Experiment::default()).unwrap()
        else {
            panic!("the experiment is not a JSON object");
        };
        let mut recorded_keys: Vec<&str> = recorded.keys().map(String::as_str).collect();
        let (mut sorted, mut flags) = (list.clone(), keys::<ExperimentArgs>());
        recorded_keys.sort_unstable();
        sorted.sort_unstable();
        assert_eq!(recorded_keys, sorted, "manifest keys against the list");
        flags.retain(|f| f != "out");
        flags.sort_unstable();
        let mut listed: Vec<String> = results::settings::EXPERIMENT
            .iter()
            .map(|s| s.flag())
            .collect();
        listed.sort_unstable();
        assert_eq!(flags, listed, "flags against the list");
        // The defaults are the paper's, but for the seed (the paper gives none), the regression
        // budget (the paper ran PySR, the default is the fast engine) and AFPO's knee curve (the
        // authors' call reads age over efficacy, the default efficacy over age).
        for s in &results::settings::EXPERIMENT {
            if !["seed", "regression", "afpo_knee"].contains(&s.key) {
                let shown = results::settings::show(&recorded[s.key]);
                assert!(
                    s.paper.starts_with(&shown),
                    "{}: {shown} vs {}",
                    s.key,
                    s.paper
                );
            }
        }
    }

    #[test]
    fn bad_values_name_the_field_and_value() {
        let cases: [(&[&str], &[&str]); 11] = [
            (&["--trials", "-1"], &["--trials", "-1"]),
            (
                &["--trials", "0"],
                &["trials = 0: must be a whole number >= 1"],
            ),
            (
                &["--population", "1"],
                &["population = 1: must be a whole number >= 2"],
            ),
            (&["--generations", "-5"], &["--generations", "-5"]),
            (&["--local-workers", "-1"], &["--local-workers", "-1"]),
            (&["--method", "nsga"], &["--method", "nsga"]),
            (&["--preset", "x"], &["--preset", "'x'"]),
            (&["--regression", "slow"], &["--regression", "slow"]),
            (
                &["--steps", "0"],
                &["steps = 0: must be a whole number >= 1"],
            ),
            (
                &["--trials", "1099511627776"],
                &["--trials", "1099511627776"],
            ),
            (
                &["--steps", "10", "--horizon", "5"],
                &["horizon = 5: must be a whole number >= steps (10)"],
            ),
        ];
        for (flags, wants) in cases {
            let err = match parse(flags) {
                Err(e) => e,
                Ok(args) => args.validate(default_out).unwrap_err().to_string(),
            };
            for want in wants {
                assert!(
                    err.contains(want),
                    "{flags:?}: {err:?} should contain {want:?}"
                );
            }
            assert!(!err.contains('\n'));
        }
        let err = parse(&["--objective", "holdout"])
            .unwrap()
            .validate(default_out)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("objective = \"holdout\": needs a horizon"),
            "{err}"
        );
    }

    /// Every flag of `coordinator run` with a value, as a TOML file writes it.
    const EVERY_KEY: [(&str, &str); 26] = [
        ("trials", "3"),
        ("method", "\"precog\""),
        ("generations", "4"),
        ("population", "5"),
        ("seed", "6"),
        ("out", "\"o\""),
        ("preset", "\"paper\""),
        ("regression", "\"paper\""),
        ("steps", "7"),
        ("horizon", "8"),
        ("objective", "\"holdout\""),
        ("knee", "\"kneed-0.9\""),
        ("afpo-knee", "\"age-over-efficacy\""),
        ("local-workers", "1"),
        ("listen", "\"none\""),
        ("token", "\"t\""),
        ("tls-cert", "\"c\""),
        ("tls-key", "\"k\""),
        ("lease-timeout-secs", "9"),
        ("metrics", "\"127.0.0.1:1\""),
        ("quiet", "true"),
        ("dashboard", "\"127.0.0.1:2\""),
        ("dashboard-public", "false"),
        ("metrics-public", "false"),
        ("message-memory-mib", "64"),
        ("verify-fraction", "0.5"),
    ];

    #[test]
    fn toml_keys_are_the_flags_and_flags_win() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("run.toml");
        std::fs::write(
            &file,
            "trials = 4\nmethod = \"afpo\"\nlocal-workers = 3\nsteps = 200\npreset = \"original\"\n",
        )
        .unwrap();
        let from_file = RunArgs::from_toml_file(&file).unwrap();
        let flags = parse(&["--trials", "2"]).unwrap();
        let c = flags.over(&from_file).validate(default_out).unwrap();
        assert_eq!(c.experiment.trials, 2);
        assert_eq!(c.experiment.method, MethodChoice::Afpo);
        assert_eq!(c.experiment.steps, 200);
        assert_eq!(c.experiment.preset, Preset::Original);
        assert_eq!(c.local_workers, 3);

        // Every flag is a key: a file setting all of them reads back to the same arguments.
        let flags: Vec<String> = EVERY_KEY
            .iter()
            .map(|(k, v)| format!("--{k}={}", v.trim_matches('"')))
            .collect();
        let all = parse(&flags.iter().map(String::as_str).collect::<Vec<_>>()).unwrap();
        let text: String = EVERY_KEY
            .iter()
            .map(|(k, v)| format!("{k} = {v}\n"))
            .collect();
        std::fs::write(&file, text).unwrap();
        assert_eq!(RunArgs::from_toml_file(&file).unwrap(), all);
        let mut every: Vec<String> = EVERY_KEY.iter().map(|(k, _)| k.to_string()).collect();
        let mut keys = [keys::<ExperimentArgs>(), keys::<SessionArgs>()].concat();
        every.sort_unstable();
        keys.sort_unstable();
        assert_eq!(every, keys, "EVERY_KEY holds every key");
    }

    #[test]
    fn a_bad_toml_key_or_value_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("run.toml");
        std::fs::write(&file, "trials = 4\nlocal_workers = 3\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("local_workers"),
            "{err}"
        );
        assert!(!err.contains('\n'), "{err:?}");
        std::fs::write(&file, "trials = \"many\"\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("line 1") && err.contains("trials = \"many\""),
            "{err}"
        );
        std::fs::write(&file, "steps = 5\nmethod = \"nsga\"\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("method = \"nsga\""),
            "{err}"
        );
        assert!(!err.contains('\n'), "{err:?}");
        std::fs::write(&file, "trials = = 4\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(err.contains("line 1"), "{err}");
        let err = RunArgs::from_toml_file(&dir.path().join("missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("cannot read"), "{err}");
    }

    #[test]
    fn serving_flags_are_validated_and_stay_out_of_the_experiment() {
        let s = RunArgs::default().serving().unwrap();
        assert_eq!(s.listen, Some(default_listen()));
        assert!(!s.listen_given);
        assert_eq!(s.lease_timeout, Duration::from_secs(10));
        assert_eq!((s.token.as_deref(), s.metrics), (None, None));
        let args = parse(&[
            "--listen",
            "0.0.0.0:7000",
            "--token",
            "s3cret-s3cret-s3cret",
            "--lease-timeout-secs",
            "3",
            "--metrics",
            "127.0.0.1:9100",
            "--local-workers",
            "0",
        ])
        .unwrap();
        assert!(
            args.experiment_fields_set().is_empty(),
            "allowed with --resume"
        );
        let s = args.serving().unwrap();
        assert_eq!(s.listen, Some(SocketAddr::from(([0, 0, 0, 0], 7000))));
        assert_eq!(s.lease_timeout, Duration::from_secs(3));
        assert!(
            !format!("{s:?}").contains("s3cret-s3cret-s3cret"),
            "the token is never printed"
        );
        assert_eq!(
            parse(&["--seed", "1", "--out", "x"])
                .unwrap()
                .experiment_fields_set(),
            vec!["out", "seed"]
        );
        let none = parse(&["--listen", "none"]).unwrap();
        assert_eq!(none.serving().unwrap().listen, None);
        let cases: [(&[&str], &str); 8] = [
            (
                &["--listen", "nowhere"],
                "listen = nowhere: expected HOST:PORT",
            ),
            (&["--token", "two words"], "token = (hidden): must be"),
            (
                &["--token", "short"],
                "token = (hidden): is 5 characters, fewer than 16: a short token is guessed in seconds; make one with `openssl rand -hex 16`",
            ),
            (
                &["--tls-cert", "cert.pem"],
                "tls-cert = cert.pem: needs tls-key too",
            ),
            (
                &[
                    "--tls-cert",
                    "/nonexistent/cert.pem",
                    "--tls-key",
                    "/nonexistent/key.pem",
                ],
                "tls-cert = /nonexistent/cert.pem: no such file",
            ),
            (
                &["--lease-timeout-secs", "0"],
                "lease-timeout-secs = 0: must be a whole number >= 1",
            ),
            (
                &["--metrics", "127.0.0.1:50051"],
                "metrics = 127.0.0.1:50051: must differ from listen",
            ),
            (
                &["--listen", "none", "--local-workers", "0"],
                "local-workers = 0: with listen = none",
            ),
        ];
        for (flags, want) in cases {
            let err = parse(flags).unwrap().serving().unwrap_err().to_string();
            assert!(err.starts_with(want), "{err:?} should start with {want:?}");
        }
    }

    #[test]
    fn the_message_memory_holds_the_largest_message_and_fits_the_machine() {
        let default = crate::dispatch::service::DEFAULT_MESSAGE_MEMORY_BYTES;
        assert_eq!(message_memory(None, None), Ok(default));
        assert_eq!(message_memory(None, Some(1 << 40)), Ok(default));
        assert_eq!(
            message_memory(None, Some(2 << 30)),
            Ok(512 << 20),
            "a quarter"
        );
        assert_eq!(
            message_memory(None, Some(1 << 20)),
            Ok(16 << 20),
            "one message"
        );
        assert_eq!(message_memory(Some(64), Some(8 << 30)), Ok(64 << 20));
        let err = message_memory(Some(8), None).unwrap_err().to_string();
        assert!(
            err.starts_with("message-memory-mib = 8: must be at least 16 (the message limit"),
            "{err}"
        );
        let err = message_memory(Some(9000), Some(8 << 30))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(
                "message-memory-mib = 9000: must be at most 8192 (this machine's 8.0 GiB"
            ),
            "{err}"
        );
        let s = parse(&["--message-memory-mib", "32"])
            .unwrap()
            .serving()
            .unwrap();
        assert_eq!(s.message_memory_bytes, 32 << 20);
    }

    /// A 64 MiB message limit, 8 GiB of memory and 100 GiB of disk.
    fn roomy_limits() -> Limits {
        Limits {
            max_message_bytes: 64 << 20,
            memory_bytes: Some(8 << 30),
            free_disk_bytes: Some(100 << 30),
        }
    }

    #[test]
    fn sizes_are_bounded_by_the_machine_and_the_wire() {
        let limits = roomy_limits();
        let check = |flags: &[&str]| {
            parse(flags)
                .unwrap()
                .validate_within(PathBuf::from("runs/x"), &limits)
                .map(|_| ())
                .map_err(|e| e.to_string())
        };
        // The paper's experiment fits.
        check(&[]).unwrap();
        let max = limits.max_simulated_steps();
        assert_eq!(max, ((64 << 20) - (64 << 10)) / 44);
        check(&["--steps", &max.to_string()]).unwrap_err(); // 60 trials of that do not fit
        check(&[
            "--steps",
            &max.to_string(),
            "--trials",
            "1",
            "--population",
            "2",
        ])
        .unwrap();
        let cases: [(&[&str], &str); 6] = [
            (&["--steps", &(max + 1).to_string()], "steps = "),
            (
                &["--steps", "9223372036854775807"],
                "steps = 9223372036854775807: must be at most",
            ),
            (
                &["--horizon", "100000000"],
                "horizon = 100000000: must be at most",
            ),
            (
                &["--population", "4294967295"],
                "population = 4294967295: one trial's generation",
            ),
            (
                &["--trials", "4294967295"],
                "trials = 4294967295: the 8589934590 trials",
            ),
            (
                &["--generations", "4294967295"],
                "generations = 4294967295: the run would write",
            ),
        ];
        for (flags, want) in cases {
            let err = check(flags).unwrap_err();
            assert!(
                err.starts_with(want),
                "{flags:?}: {err:?} should start with {want:?}"
            );
        }
        // Unknown memory and disk: only the wire bounds.
        let unknown = Limits {
            memory_bytes: None,
            free_disk_bytes: None,
            ..limits
        };
        parse(&["--trials", "4294967295"])
            .unwrap()
            .validate_within(PathBuf::from("x"), &unknown)
            .unwrap();
    }

    #[test]
    fn the_largest_result_fits_the_message_limit() {
        let limits = roomy_limits();
        let max = limits.max_simulated_steps();
        // The worst case of a result really fits: the size of an encoded result at the limit.
        let steps = max as usize;
        // An equation as long as the regression's complexity limit allows, with room to spare.
        let equation = sim_core::regression::Equation {
            infix: "sin(t * 1.2345678901234567) + ".repeat(64),
            complexity: 200,
            length: 2048,
        };
        let evaluation = sim_core::Evaluation {
            efficacy: 1.0,
            diverged: false,
            fit: Some(sim_core::regression::Fit {
                x: equation.clone(),
                y: equation,
                r2_x: 0.5,
                r2_y: 0.5,
                predictability: 0.5,
                timed_out: false,
                predicted_x: vec![0.5; steps],
                predicted_y: vec![0.5; steps],
                holdout_r2_x: Some(0.5),
                holdout_r2_y: Some(0.5),
                holdout_predictability: Some(0.5),
            }),
            trajectory: sim_core::Trajectory {
                x: vec![0.5; steps],
                y: vec![0.5; steps],
                z: vec![0.5; steps],
                touch: vec![[1; 4]; steps],
                steps,
            },
            sim_seconds: 1.0,
            regression_seconds: 1.0,
        };
        let id = precog_proto::v1::TaskId {
            method: "precog".into(),
            trial: 1,
            robot: 2,
        };
        let message = precog_proto::convert::result_message(u64::MAX, Some(id), &evaluation);
        let len = prost::Message::encoded_len(&message) as u64;
        assert!(
            len + RESULT_OVERHEAD_BYTES / 2 <= limits.max_message_bytes,
            "{len}"
        );
        assert!(len >= max * RESULT_BYTES_PER_STEP, "{len}");
    }

    #[test]
    fn local_workers_are_a_multiple_of_the_cores_at_most() {
        // Threads: a generous multiple of the cores, no more.
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let ok = (cores * THREADS_PER_CORE).to_string();
        assert!(
            parse(&["--local-workers", &ok])
                .unwrap()
                .local_workers()
                .is_ok()
        );
        let err = parse(&["--local-workers", "100000"])
            .unwrap()
            .serving()
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("local-workers = 100000: must be at most"),
            "{err}"
        );
    }

    #[test]
    fn unparsable_tls_files_are_refused_naming_them() {
        let tmp = tempfile::tempdir().unwrap();
        let garbage = tmp.path().join("garbage.pem");
        std::fs::write(&garbage, "not a certificate\n").unwrap();
        let g = garbage.to_str().unwrap();
        let err = parse(&["--tls-cert", g, "--tls-key", g])
            .unwrap()
            .serving()
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(&format!("tls-cert = {g}: holds no PEM certificate")),
            "{err}"
        );
    }

    #[test]
    fn the_dashboard_is_off_by_default_and_loopback_unless_public() {
        let s = RunArgs::default().serving().unwrap();
        assert_eq!((s.dashboard, s.quiet), (None, false));
        let s = parse(&["--dashboard", "127.0.0.1:0", "--quiet"])
            .unwrap()
            .serving()
            .unwrap();
        assert_eq!(s.dashboard, Some(SocketAddr::from(([127, 0, 0, 1], 0))));
        assert!(s.quiet);
        let err = parse(&["--dashboard", "0.0.0.0:8080"])
            .unwrap()
            .serving()
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("dashboard = 0.0.0.0:8080: is not a loopback address")
                && err.contains("--dashboard-public"),
            "{err}"
        );
        let s = parse(&["--dashboard", "0.0.0.0:8080", "--dashboard-public"])
            .unwrap()
            .serving()
            .unwrap();
        assert_eq!(s.dashboard, Some(SocketAddr::from(([0, 0, 0, 0], 8080))));
        let err = parse(&["--metrics", "0.0.0.0:9100"])
            .unwrap()
            .serving()
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("metrics = 0.0.0.0:9100: is not a loopback address")
                && err.contains("--metrics-public"),
            "{err}"
        );
        let s = parse(&["--metrics", "0.0.0.0:9100", "--metrics-public"])
            .unwrap()
            .serving()
            .unwrap();
        assert_eq!(s.metrics, Some(SocketAddr::from(([0, 0, 0, 0], 9100))));
        let err = parse(&[
            "--dashboard",
            "127.0.0.1:9100",
            "--metrics",
            "127.0.0.1:9100",
        ])
        .unwrap()
        .serving()
        .unwrap_err()
        .to_string();
        assert!(err.contains("must differ from listen and metrics"), "{err}");
        let err = parse(&["--dashboard", "here"])
            .unwrap()
            .serving()
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("dashboard = here: expected HOST:PORT"),
            "{err}"
        );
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

    #[test]
    fn knee_method_from_flag_and_file() {
        assert_eq!(Experiment::default().knee, KneedVersion::Kneed085);
        let e = parse(&["--knee", "kneed-0.9"])
            .unwrap()
            .validate(default_out)
            .unwrap()
            .experiment;
        assert_eq!(e.knee, KneedVersion::Kneed09);
        let err = parse(&["--knee", "kneed-1"]).unwrap_err();
        assert!(err.contains("--knee") && err.contains("kneed-1"), "{err}");
        let err = parse(&["--afpo-knee", "age"]).unwrap_err();
        assert!(err.contains("--afpo-knee") && err.contains("age"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("run.toml");
        std::fs::write(
            &file,
            "knee = \"kneed-0.8.5\"\nafpo-knee = \"age-over-efficacy\"\n",
        )
        .unwrap();
        let from_file = RunArgs::from_toml_file(&file).unwrap();
        assert_eq!(from_file.experiment.knee, Some(KneedVersion::Kneed085));
        let e = from_file.validate(default_out).unwrap().experiment;
        assert_eq!(e.afpo_knee, AfpoCurve::AgeOverEfficacy);
        std::fs::write(&file, "knee = \"kneed-1\"\n").unwrap();
        let err = RunArgs::from_toml_file(&file).unwrap_err().to_string();
        assert!(err.contains("line 1") && err.contains("kneed-1"), "{err}");
        // A manifest written before the keys existed reads as the defaults.
        let mut old = serde_json::to_value(Experiment::default()).unwrap();
        old.as_object_mut().unwrap().remove("knee");
        old.as_object_mut().unwrap().remove("afpo_knee");
        let old: Experiment = serde_json::from_value(old).unwrap();
        assert_eq!(old.knee, KneedVersion::Kneed085);
        assert_eq!(old.afpo_knee, AfpoCurve::EfficacyOverAge);
    }
}
