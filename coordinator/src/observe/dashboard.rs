//! `--dashboard ADDR`: the run's report served over HTTP while the run goes on.
//!
//! A background task watches the run directory (the lengths of the trials' `generations.csv`,
//! which grow by one generation at a time) and, when a generation has been added, rebuilds the
//! report on a blocking thread: never on the evaluation path, at most one build at a time and
//! at most one every [`MIN_REBUILD_INTERVAL`], so a fast run does not rebuild constantly. The
//! report is built into a directory of its own (`report::build_to`), never into the run, and
//! served by axum: `/` is the report's page with a banner and a `<meta http-equiv="refresh">`
//! (no script, nothing from the network), every other path a file of the report, or of the run
//! for the report's links to trajectories (`/precog/...`, `/afpo/...`). The banner says how many
//! of the run's trial generations are done and, from the rate since the dashboard started, an
//! ETA. When the run ends, `/` is a final page without the refresh for [`FINAL_PAGE`], so an open
//! tab's last reload lands on it instead of a refused connection.

use std::io;
use std::net::SocketAddr;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::experiment::run::utc_now;
use results::Method;

/// The shortest time between two rebuilds.
pub const MIN_REBUILD_INTERVAL: Duration = Duration::from_secs(2);
/// How often the run directory is looked at.
const POLL: Duration = Duration::from_millis(500);
/// Seconds after which the page reloads itself.
const REFRESH_SECS: u32 = 5;
/// How long the final page is served after the run ends: one reload of an open tab and a second.
pub const FINAL_PAGE: Duration = Duration::from_secs(REFRESH_SECS as u64 + 1);

/// What the server shows besides the report.
#[derive(Debug, Default)]
struct Status {
    /// Builds so far.
    builds: u64,
    /// When the last build finished (UTC).
    built_at: Option<String>,
    /// Generations finished over all trials when the last build started.
    generations: u64,
    /// Why the last build failed.
    error: Option<String>,
    /// Trial generations of the whole run (from `manifest.json`), when known.
    total: Option<u64>,
    /// The first build's time and generations done: the ETA's rate is measured from it.
    first: Option<(Instant, u64)>,
    /// The run has ended: the final page is served.
    finished: bool,
}

#[derive(Debug)]
struct Live {
    run: PathBuf,
    site: PathBuf,
    status: Mutex<Status>,
}

impl Live {
    fn report(&self) -> PathBuf {
        self.site.join("report")
    }
}

/// A dashboard being served; [`Dashboard::stop`] ends it.
#[derive(Debug)]
pub struct Dashboard {
    addr: SocketAddr,
    stop: watch::Sender<bool>,
    rebuild: JoinHandle<()>,
    server: JoinHandle<()>,
    shutdown: watch::Sender<bool>,
    live: Arc<Live>,
    site: PathBuf,
}

/// Bind the dashboard's address (before the run starts, so a taken port fails at once).
pub async fn bind(addr: SocketAddr) -> io::Result<TcpListener> {
    TcpListener::bind(addr).await
}

impl Dashboard {
    /// Serve the report of the run in `run` on `listener`, rebuilding it as generations finish.
    pub fn start(listener: TcpListener, run: &Path) -> io::Result<Dashboard> {
        let addr = listener.local_addr()?;
        let site = std::env::temp_dir().join(format!(
            "precog-dashboard-{}-{}",
            std::process::id(),
            addr.port()
        ));
        if site.exists() {
            std::fs::remove_dir_all(&site)?;
        }
        std::fs::create_dir_all(&site)?;
        let live = Arc::new(Live {
            run: run.to_path_buf(),
            site: site.clone(),
            status: Mutex::new(Status::default()),
        });
        let (stop, stopped) = watch::channel(false);
        let rebuild = tokio::spawn(rebuild_loop(Arc::clone(&live), stopped));
        let app = Router::new().fallback(serve).with_state(Arc::clone(&live));
        let (shutdown, mut until) = watch::channel(false);
        let server = tokio::spawn(async move {
            let shutdown = async move {
                let _ = until.wait_for(|s| *s).await;
            };
            if let Err(error) = axum::serve(
                crate::observe::http::GuardedListener::new(listener, "dashboard"),
                app,
            )
            .with_graceful_shutdown(shutdown)
            .await
            {
                tracing::warn!(%error, "the dashboard server stopped");
            }
        });
        tracing::info!(addr = %addr, "serving the dashboard at http://{addr}/");
        Ok(Dashboard {
            addr,
            stop,
            rebuild,
            server,
            shutdown,
            live,
            site,
        })
    }

    /// The address served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop rebuilding (waiting for a build under way), serve the final page for
    /// [`FINAL_PAGE`], then stop serving and remove the built pages.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.rebuild.await;
        self.live
            .status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .finished = true;
        tokio::time::sleep(FINAL_PAGE).await;
        let _ = self.shutdown.send(true);
        self.server.abort();
        let _ = self.server.await;
        let _ = std::fs::remove_dir_all(&self.site);
    }
}

/// What changes when a trial finishes a generation or the whole trial: the lengths of its
/// `generations.csv` (appended to after every generation) and `knee.json` (written at its end).
fn fingerprint(run: &Path) -> u64 {
    let mut total = 0;
    for method in Method::ALL {
        let Ok(entries) = std::fs::read_dir(run.join(method.name())) else {
            continue;
        };
        for e in entries.flatten() {
            for file in [results::names::GENERATIONS, results::names::KNEE] {
                if let Ok(m) = std::fs::metadata(e.path().join(file)) {
                    total += m.len();
                }
            }
        }
    }
    total
}

/// Generations finished over all trials (the highest generation of each trial's
/// `generations.csv`, plus one for generation 0).
fn generations_done(run: &Path) -> u64 {
    let mut total = 0;
    for method in Method::ALL {
        let Ok(entries) = std::fs::read_dir(run.join(method.name())) else {
            continue;
        };
        for e in entries.flatten() {
            if let Ok(rows) = results::read::survivors(&e.path().join(results::names::GENERATIONS))
                && let Some(g) = rows.iter().map(|r| r.generation).max()
            {
                total += u64::from(g) + 1;
            }
        }
    }
    total
}

async fn rebuild_loop(live: Arc<Live>, mut stopped: watch::Receiver<bool>) {
    let mut built: Option<u64> = None;
    let mut last: Option<Instant> = None;
    loop {
        tokio::select! {
            _ = stopped.wait_for(|s| *s) => return,
            () = tokio::time::sleep(POLL) => {}
        }
        let run = live.run.clone();
        let now = tokio::task::spawn_blocking(move || fingerprint(&run))
            .await
            .unwrap_or_default();
        if built == Some(now) || last.is_some_and(|l| l.elapsed() < MIN_REBUILD_INTERVAL) {
            continue;
        }
        built = Some(now);
        last = Some(Instant::now());
        let me = Arc::clone(&live);
        let result = tokio::task::spawn_blocking(move || {
            let generations = generations_done(&me.run);
            let total = generations_total(&me.run);
            let staging = me.site.join("report.partial");
            let r = report::build_to(&me.run, &me.report(), &staging);
            (generations, total, r.map(|_| ()).map_err(|e| e.to_string()))
        })
        .await;
        let mut status = live.status.lock().unwrap_or_else(|e| e.into_inner());
        match result {
            Ok((generations, total, Ok(()))) => {
                status.builds += 1;
                status.generations = generations;
                status.total = total;
                status.first.get_or_insert((Instant::now(), generations));
                status.built_at = Some(utc_now());
                status.error = None;
                tracing::debug!(generations, "dashboard rebuilt");
            }
            Ok((_, _, Err(e))) => status.error = Some(e),
            Err(e) => status.error = Some(e.to_string()),
        }
    }
}

/// Trial generations of the whole run, generation 0 included, from `manifest.json`'s
/// `experiment` (trials, generations, method); `None` when it does not say.
fn generations_total(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join(results::names::MANIFEST)).ok()?;
    let manifest: serde_json::Value = serde_json::from_str(&text).ok()?;
    let e = manifest.get("experiment")?;
    let trials = e.get("trials")?.as_u64()?;
    let generations = e.get("generations")?.as_u64()?;
    let methods = match e.get("method").and_then(|m| m.as_str()) {
        Some("precog" | "afpo") => 1,
        _ => 2,
    };
    Some(methods * trials * (generations + 1))
}

/// How far the run is: `12 of 24 trial generations done (50%), ETA 3 min`, the ETA from the
/// rate since the first build (absent until a generation was added after it).
fn progress(status: &Status) -> String {
    let done = status.generations;
    let Some(total) = status.total.filter(|t| *t > 0) else {
        return format!("{done} trial generations done");
    };
    let mut s = format!(
        "{done} of {total} trial generations done ({}%)",
        done.min(total) * 100 / total
    );
    if let Some((at, g0)) = status.first
        && done > g0
    {
        let rate = (done - g0) as f64 / at.elapsed().as_secs_f64().max(1e-9);
        let left = total.saturating_sub(done) as f64 / rate;
        s.push_str(&format!(", ETA {:.0} min", (left / 60.0).ceil()));
    }
    s
}

/// The page's banner and refresh, put into the report's `<head>` and at the top of its body;
/// once the run has ended, the final banner and no refresh.
fn live_page(html: &str, status: &Status) -> String {
    if status.finished {
        let banner = "<p style=\"background:#e8ffe8;padding:.5em 1em\"><b>The run has \
                      ended</b> and this dashboard has stopped: the page no longer reloads. The \
                      final report is written to the run directory's report/index.html.</p>";
        return match html.find("<body>") {
            Some(i) => format!("{}{banner}{}", &html[..i + 6], &html[i + 6..]),
            None => format!("{html}{banner}"),
        };
    }
    let refresh = format!("<meta http-equiv=\"refresh\" content=\"{REFRESH_SECS}\">");
    let mut banner = format!(
        "<p style=\"background:#e8f4ff;padding:.5em 1em\"><b>Live</b>: {}; report rebuilt {} \
         times, last at {} after {} trial generations; this page reloads every {REFRESH_SECS} s.",
        progress(status),
        status.builds,
        status.built_at.as_deref().unwrap_or("-"),
        status.generations
    );
    if let Some(e) = &status.error {
        banner.push_str(&format!(
            " The last rebuild failed: {}",
            report::figure::esc(e)
        ));
    }
    banner.push_str("</p>");
    let html = html.replacen("<head>", &format!("<head>{refresh}"), 1);
    match html.find("<body>") {
        Some(i) => format!("{}{banner}{}", &html[..i + 6], &html[i + 6..]),
        None => format!("{html}{banner}"),
    }
}

/// The path of `uri` under `root`, if it names no parent directory.
fn under(root: &Path, uri: &str) -> Option<PathBuf> {
    let rel = Path::new(uri.trim_start_matches('/'));
    rel.components()
        .all(|c| matches!(c, Component::Normal(_)))
        .then(|| root.join(rel))
}

fn content_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("html") => "text/html; charset=utf-8",
        Some("svg") => "image/svg+xml",
        Some("csv") => "text/csv; charset=utf-8",
        Some("json") => "application/json",
        Some("png") => "image/png",
        _ => "text/plain; charset=utf-8",
    }
}

async fn serve(State(live): State<Arc<Live>>, uri: Uri) -> Response {
    let path = uri.path();
    if path == "/" || path == "/index.html" {
        let index = live.report().join("index.html");
        let html = tokio::fs::read_to_string(&index).await.unwrap_or_else(|_| {
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>precog \
             dashboard</title></head><body><h1>precog dashboard</h1><p>Waiting for the first \
             generation.</p></body></html>\n"
                .to_string()
        });
        let status = live.status.lock().unwrap_or_else(|e| e.into_inner());
        let page = live_page(&html, &status);
        return (
            [
                (header::CONTENT_TYPE, "text/html; charset=utf-8"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            page,
        )
            .into_response();
    }
    let in_run = Method::ALL
        .iter()
        .any(|m| path.starts_with(&format!("/{}/", m.name())));
    let root = if in_run {
        live.run.clone()
    } else {
        live.report()
    };
    let Some(file) = under(&root, path) else {
        return (StatusCode::BAD_REQUEST, "bad path").into_response();
    };
    match tokio::fs::read(&file).await {
        Ok(bytes) => (
            [
                (header::CONTENT_TYPE, content_type(&file)),
                (header::CACHE_CONTROL, "no-store"),
            ],
            bytes,
        )
            .into_response(),
        Err(_) => (StatusCode::NOT_FOUND, "not found").into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_under_their_root() {
        let root = Path::new("/r");
        assert_eq!(under(root, "/a/b.svg"), Some(PathBuf::from("/r/a/b.svg")));
        assert_eq!(under(root, "/../etc/passwd"), None);
        assert_eq!(under(root, "/a/../../x"), None);
    }

    #[test]
    fn the_live_page_refreshes_and_says_how_fresh_it_is() {
        let status = Status {
            builds: 3,
            built_at: Some("2026-12-15T08:00:00Z".into()),
            generations: 7,
            error: None,
            total: Some(14),
            first: None,
            finished: false,
        };
        let page = live_page(
            "<html><head><title>t</title></head><body><h1>r</h1>",
            &status,
        );
        assert!(page.starts_with("<html><head><meta http-equiv=\"refresh\" content=\"5\">"));
        assert!(page.contains("<body><p style"));
        assert!(page.contains("rebuilt 3 times, last at 2026-12-15T08:00:00Z after 7 trial"));
        assert!(
            page.contains("<b>Live</b>: 7 of 14 trial generations done (50%);"),
            "{page}"
        );
        let first = Some((Instant::now() - Duration::from_secs(60), 1));
        let going = Status { first, ..status };
        assert!(progress(&going).starts_with("7 of 14 trial generations done (50%), ETA "));
        let ended = Status {
            finished: true,
            ..going
        };
        let page = live_page("<html><head></head><body><h1>r</h1>", &ended);
        assert!(
            !page.contains("refresh") && page.contains("The run has ended"),
            "{page}"
        );
    }

    #[tokio::test]
    async fn serves_the_waiting_page_and_refuses_escapes() {
        let run = tempfile::tempdir().unwrap();
        let listener = bind("127.0.0.1:0".parse().unwrap()).await.unwrap();
        let d = Dashboard::start(listener, run.path()).unwrap();
        let addr = d.addr();
        let get = |path: &'static str| async move {
            use tokio::io::{AsyncReadExt, AsyncWriteExt};
            let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
            s.write_all(
                format!("GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n").as_bytes(),
            )
            .await
            .unwrap();
            let mut text = String::new();
            s.read_to_string(&mut text).await.unwrap();
            text
        };
        let page = get("/").await;
        assert!(page.starts_with("HTTP/1.1 200"), "{page}");
        assert!(page.contains("Waiting for the first generation") && page.contains("refresh"));
        assert!(get("/nothing.svg").await.starts_with("HTTP/1.1 404"));
        assert!(
            get("/precog/../../etc/passwd")
                .await
                .starts_with("HTTP/1.1 4")
        );
        d.stop().await;
    }
}
