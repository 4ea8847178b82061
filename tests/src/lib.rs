//! Helpers for the end-to-end tests: locate the real binaries and run them.
//!
//! The binaries are `coordinator` and `worker` of the tests' own profile (`cargo test` uses the
//! dev build, `cargo test --release` the release one). The first test that needs them runs
//! `cargo build [--release] -p coordinator -p worker` once (with the `cargo` that runs the tests),
//! so `cargo test -p precog-e2e` works on its own; set `PRECOG_BIN_DIR=/path/to/dir` (relative
//! to the workspace root, e.g. `target/release`) to use binaries that are already built instead.
//!
//! Every process is killed when its handle drops, so a failing test leaves nothing running.

use std::collections::BTreeMap;
use std::fs;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use precog_proto::v1::coordinator_client::CoordinatorClient;
use precog_proto::v1::{CoordinatorMessage, Hello, WorkerMessage};
use precog_proto::{AUTHORIZATION_HEADER, WIRE_VERSION, WIRE_VERSION_HEADER};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Streaming;

/// The two binaries under test.
#[derive(Debug, Clone)]
pub struct Binaries {
    /// `coordinator`.
    pub coordinator: PathBuf,
    /// `worker`.
    pub worker: PathBuf,
}

/// The workspace root (the parent of this crate).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The directory of the binaries built in this test's own profile (`target/debug` or
/// `target/release`): the test executable lives in its `deps/` subdirectory.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    exe.parent()
        .and_then(Path::parent)
        .map_or_else(|| workspace().join("target/debug"), Path::to_path_buf)
}

/// The binaries, built once per test process in the tests' own profile (see the crate docs).
pub fn binaries() -> &'static Binaries {
    static BINS: OnceLock<Binaries> = OnceLock::new();
    BINS.get_or_init(|| {
        let dir = match std::env::var_os("PRECOG_BIN_DIR") {
            Some(dir) => workspace().join(dir),
            None => {
                let dir = profile_dir();
                let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
                let mut build = Command::new(cargo);
                build
                    .current_dir(workspace())
                    .args(["build", "-p", "coordinator", "-p", "worker"]);
                if dir.file_name().is_some_and(|n| n == "release") {
                    build.arg("--release");
                }
                // The variables cargo sets for this test process would make build scripts that
                // watch them (ring's: CARGO_MANIFEST_DIR) rebuild everything.
                for (key, _) in std::env::vars_os() {
                    if let Some(key) = key.to_str()
                        && (key.starts_with("CARGO_PKG_")
                            || key.starts_with("CARGO_BIN_")
                            || matches!(
                                key,
                                "CARGO_MANIFEST_DIR"
                                    | "CARGO_MANIFEST_PATH"
                                    | "CARGO_CRATE_NAME"
                                    | "CARGO_PRIMARY_PACKAGE"
                                    | "CARGO_TARGET_TMPDIR"
                            ))
                    {
                        build.env_remove(key);
                    }
                }
                let status = build.status().expect("running cargo build");
                assert!(status.success(), "cargo build of the binaries failed");
                dir
            }
        };
        let bins = Binaries {
            coordinator: dir.join("coordinator"),
            worker: dir.join("worker"),
        };
        for b in [&bins.coordinator, &bins.worker] {
            assert!(b.is_file(), "{} is not built", b.display());
        }
        bins
    })
}
/// Run `worker ARGS` to completion (a local subcommand, not a service), logging warnings only.
pub fn worker_output(args: &[&str]) -> Output {
    Command::new(&binaries().worker)
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("worker starts")
}

/// [`worker_output`] that must succeed; its standard output.
pub fn worker_ok(args: &[&str]) -> String {
    let out = worker_output(args);
    assert!(
        out.status.success(),
        "worker {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("worker prints UTF-8")
}

/// The standard output of a finished command that must have succeeded (its output and errors
/// in the failure message otherwise).
pub fn succeeded(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// One test at a time: each starts several processes, and the machine may have few cores.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A fresh, empty scratch directory, removed when dropped (also when a test panics). It
/// dereferences to its path.
#[derive(Debug)]
pub struct Scratch(tempfile::TempDir);

impl Deref for Scratch {
    type Target = Path;

    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        self.0.path()
    }
}

/// A fresh, empty scratch directory for `name` (its name starts `precog-e2e-NAME-`).
pub fn scratch(name: &str) -> Scratch {
    tempfile::Builder::new()
        .prefix(&format!("precog-e2e-{name}-"))
        .tempdir()
        .map(Scratch)
        .expect("creating a scratch directory")
}

/// `p` as the UTF-8 string a command line takes.
pub fn path(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// A running binary whose stderr goes to a log file; killed when dropped.
#[derive(Debug)]
pub struct Proc {
    child: Child,
    log: PathBuf,
    name: String,
}

/// Remove ANSI colour sequences from log text.
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

impl Proc {
    /// Start `program` with `args`; its stderr and stdout go to `log`.
    pub fn start(name: &str, program: &Path, args: &[String], log: PathBuf) -> Result<Proc> {
        let file = fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let child = Command::new(program)
            .args(args)
            .env_remove("PRECOG_TOKEN")
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .with_context(|| format!("starting {}", program.display()))?;
        Ok(Proc {
            child,
            log,
            name: name.to_string(),
        })
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Everything it logged so far, without colours.
    pub fn log(&self) -> String {
        strip_ansi(&fs::read_to_string(&self.log).unwrap_or_default())
    }

    /// Wait for a log line containing `needle`, up to `limit`; the line.
    pub fn wait_for_log(&mut self, needle: &str, limit: Duration) -> Result<String> {
        let start = Instant::now();
        loop {
            if let Some(line) = self.log().lines().find(|l| l.contains(needle)) {
                return Ok(line.to_string());
            }
            if let Some(status) = self.child.try_wait()? {
                bail!(
                    "{} exited ({status}) before logging {needle:?}:\n{}",
                    self.name,
                    self.log()
                );
            }
            if start.elapsed() > limit {
                bail!(
                    "{} did not log {needle:?} in {limit:?}:\n{}",
                    self.name,
                    self.log()
                );
            }
            thread::sleep(Duration::from_millis(50));
        }
    }

    /// Wait for the process to exit, up to `limit` (then kill it and fail).
    pub fn wait(&mut self, limit: Duration) -> Result<ExitStatus> {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if start.elapsed() > limit {
                let _ = self.child.kill();
                bail!(
                    "{} still running after {limit:?}:\n{}",
                    self.name,
                    self.log()
                );
            }
            thread::sleep(Duration::from_millis(50));
        }
    }

    /// Wait for a successful exit, with the log in the error otherwise.
    pub fn wait_success(&mut self, limit: Duration) -> Result<()> {
        let status = self.wait(limit)?;
        if !status.success() {
            bail!("{} failed ({status}):\n{}", self.name, self.log());
        }
        Ok(())
    }

    /// SIGKILL: no chance to clean up.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Send SIGTERM (graceful shutdown).
    pub fn terminate(&self) -> Result<()> {
        self.signal("TERM")
    }

    /// Send the signal `name` (`TERM`, `STOP`, `CONT`, ...) with `kill(1)`.
    pub fn signal(&self, name: &str) -> Result<()> {
        let status = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()?;
        if !status.success() {
            bail!("kill -{name} {} failed", self.child.id());
        }
        Ok(())
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The flags of the tiny experiment every test runs.
pub const TINY: &[&str] = &[
    "--trials",
    "1",
    "--generations",
    "2",
    "--population",
    "4",
    "--steps",
    "400",
    "--seed",
    "11",
];

/// Arguments: the tiny experiment plus `extra`.
pub fn tiny_args(extra: &[&str]) -> Vec<String> {
    TINY.iter().chain(extra).map(|s| s.to_string()).collect()
}

/// Arguments: the tiny experiment into `out`, served to remote workers only (no local threads)
/// on a free loopback port, plus `extra`.
pub fn remote_only(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "--out",
        path(out),
        "--local-workers",
        "0",
        "--listen",
        "127.0.0.1:0",
    ];
    args.extend_from_slice(extra);
    tiny_args(&args)
}

/// A finished run of the tiny experiment on two embedded threads and no worker service: the
/// bytes every distributed run of it must give.
#[derive(Debug)]
pub struct EmbeddedReference {
    /// The run directory.
    pub out: PathBuf,
    /// How long the run took.
    pub took: Duration,
    /// Holds the directory (with the coordinator's log beside the run).
    _dir: Scratch,
}

/// Run the tiny experiment on two embedded threads into a scratch directory named `name`,
/// waiting up to `limit`; panics if it fails (every test that compares with it would).
pub fn embedded_reference(name: &str, limit: Duration) -> EmbeddedReference {
    let dir = scratch(name);
    let out = dir.join("run");
    let args = tiny_args(&[
        "--out",
        path(&out),
        "--local-workers",
        "2",
        "--listen",
        "none",
    ]);
    let started = Instant::now();
    let mut c = coordinator(&dir, "coordinator", args).expect("the reference run starts");
    c.wait_success(limit).expect("the reference run finishes");
    EmbeddedReference {
        out,
        took: started.elapsed(),
        _dir: dir,
    }
}

/// Start a coordinator with `args`, logging to `<dir>/<name>.log`.
pub fn coordinator(dir: &Path, name: &str, args: Vec<String>) -> Result<Proc> {
    Proc::start(
        name,
        &binaries().coordinator,
        &args,
        dir.join(format!("{name}.log")),
    )
}

/// Start a worker connecting to `addr` with `extra` flags, logging to `<dir>/<name>.log`.
pub fn worker(dir: &Path, name: &str, addr: SocketAddr, extra: &[&str]) -> Result<Proc> {
    let mut args = vec![
        "--connect".to_string(),
        addr.to_string(),
        "--name".to_string(),
        name.to_string(),
        "--backoff-max-secs".to_string(),
        "1".to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    Proc::start(
        name,
        &binaries().worker,
        &args,
        dir.join(format!("{name}.log")),
    )
}

/// A worker session spoken by hand to the coordinator at `addr`: the `Hello` of `name` with
/// `threads` threads and as much credit, the wire version and, when given, `Bearer TOKEN`. The
/// sender of the session's further messages and the coordinator's stream.
pub async fn session(
    addr: SocketAddr,
    name: &str,
    threads: u32,
    token: Option<&str>,
) -> Result<(mpsc::Sender<WorkerMessage>, Streaming<CoordinatorMessage>)> {
    let mut client = CoordinatorClient::connect(format!("http://{addr}")).await?;
    let (tx, rx) = mpsc::channel::<WorkerMessage>(64);
    tx.send(WorkerMessage {
        hello: Some(Hello {
            wire_version: WIRE_VERSION,
            worker_name: name.into(),
            threads,
        }),
        credit: threads,
        ..Default::default()
    })
    .await?;
    let mut request = tonic::Request::new(ReceiverStream::new(rx));
    request
        .metadata_mut()
        .insert(WIRE_VERSION_HEADER, WIRE_VERSION.into());
    if let Some(token) = token {
        request
            .metadata_mut()
            .insert(AUTHORIZATION_HEADER, format!("Bearer {token}").parse()?);
    }
    let inbound = client.work(request).await?.into_inner();
    Ok((tx, inbound))
}

/// The address a coordinator serves workers on, read from its log.
pub fn service_addr(coordinator: &mut Proc) -> Result<SocketAddr> {
    let line = coordinator.wait_for_log("serving workers", Duration::from_secs(60))?;
    let addr = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("addr="))
        .with_context(|| format!("no addr= in {line:?}"))?;
    addr.parse()
        .with_context(|| format!("bad address in {line:?}"))
}

/// The address the coordinator serves metrics on, read from its log.
pub fn metrics_addr(coordinator: &mut Proc) -> Result<SocketAddr> {
    let line = coordinator.wait_for_log("serving metrics", Duration::from_secs(60))?;
    let addr = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("addr="))
        .with_context(|| format!("no addr= in {line:?}"))?;
    addr.parse()
        .with_context(|| format!("bad address in {line:?}"))
}

/// `GET /metrics` from `addr`: metric name -> value.
pub fn scrape(addr: SocketAddr) -> Result<BTreeMap<String, f64>> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: e2e\r\nConnection: close\r\n\r\n")?;
    let mut text = String::new();
    s.read_to_string(&mut text)?;
    let mut out = BTreeMap::new();
    let body = text.split("\r\n\r\n").nth(1).unwrap_or_default();
    for line in BufReader::new(body.as_bytes()).lines() {
        let line = line?;
        if line.starts_with('#') {
            continue;
        }
        if let Some((name, value)) = line.split_once(' ')
            && let Ok(v) = value.trim().parse()
        {
            out.insert(name.to_string(), v);
        }
    }
    Ok(out)
}

/// Wait until the metric `name` reaches `at_least` (up to `limit`).
pub fn wait_metric(addr: SocketAddr, name: &str, at_least: f64, limit: Duration) -> Result<f64> {
    let start = Instant::now();
    loop {
        if let Ok(m) = scrape(addr)
            && let Some(&v) = m.get(name)
            && v >= at_least
        {
            return Ok(v);
        }
        if start.elapsed() > limit {
            bail!("{name} did not reach {at_least} in {limit:?}");
        }
        thread::sleep(Duration::from_millis(50));
    }
}

/// Every result file of the run in `dir` (all but the wall-clock facts: `timings.csv`,
/// `timings.digest.json`, `run.json`, and `report/`; of `manifest.json`, all but its
/// `provenance`), by relative path.
pub fn result_files(dir: &Path) -> Result<BTreeMap<PathBuf, Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = e?.path();
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            if p.is_dir() {
                // The report is drawn from the results and shows their timings: not compared.
                if !(d == dir && name == "report") {
                    stack.push(p);
                }
            } else if d == dir && name == "manifest.json" {
                out.insert(p.strip_prefix(dir)?.to_path_buf(), manifest_results(&p)?);
            } else if !matches!(name, "timings.csv" | "timings.digest.json" | "run.json") {
                out.insert(p.strip_prefix(dir)?.to_path_buf(), fs::read(&p)?);
            }
        }
    }
    Ok(out)
}

/// `manifest.json` without its `provenance` (the machine and command line of the session that
/// created the run: not a result), as bytes to compare.
fn manifest_results(path: &Path) -> Result<Vec<u8>> {
    let text = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut json: serde_json::Value =
        serde_json::from_slice(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    if let Some(m) = json.as_object_mut() {
        m.remove("provenance");
    }
    Ok(serde_json::to_vec_pretty(&json)?)
}

/// Fail unless the runs in `a` and `b` have byte-identical result files (`manifest.json` apart
/// from its `provenance`); names the differences.
pub fn assert_same_results(a: &Path, b: &Path) -> Result<()> {
    let (fa, fb) = (result_files(a)?, result_files(b)?);
    if fa.len() < 5 {
        bail!("{} holds only {} result files", a.display(), fa.len());
    }
    let mut diff = Vec::new();
    for k in fa.keys().chain(fb.keys()) {
        if fa.get(k) != fb.get(k) && !diff.contains(k) {
            diff.push(k.clone());
        }
    }
    if !diff.is_empty() {
        bail!("{} and {} differ in {diff:?}", a.display(), b.display());
    }
    Ok(())
}

/// The coordinator with `args` (any `OsStr`, e.g. a path that is not UTF-8) run to completion in
/// `cwd`, logging warnings only, without a token in its environment.
pub fn coordinator_output<S: AsRef<std::ffi::OsStr>>(cwd: &Path, args: &[S]) -> Output {
    Command::new(&binaries().coordinator)
        .current_dir(cwd)
        .args(args)
        .env("RUST_LOG", "warn")
        .env("NO_COLOR", "1")
        .env_remove("PRECOG_TOKEN")
        .output()
        .expect("the coordinator starts")
}

/// Every file under `dir` (recursively) whose bytes contain `needle`, by path.
pub fn files_containing(dir: &Path, needle: &[u8]) -> Result<Vec<PathBuf>> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else if fs::read(&p)?.windows(needle.len()).any(|w| w == needle) {
                found.push(p);
            }
        }
    }
    Ok(found)
}
