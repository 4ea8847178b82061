//! `--dashboard ADDR`: the run's report served over HTTP while the run goes on.
//!
//! A background task watches the run directory (the lengths of the trials' `generations.csv`,
//! which grow by one generation at a time) and, when a generation has been added, rebuilds the
//! report on a blocking thread: never on the evaluation path, at most one build at a time and
//! at most one every [`MIN_REBUILD_INTERVAL`], so a fast run does not rebuild constantly. The
//! report is built into a directory of its own (`report::build_to`), never into the run, and
//! served by axum: `/` is the report's page with a banner and a `<meta http-equiv="refresh">`
//! (no script, nothing from the network), every other path a file of the report, or of the run
//! for the report's links to trajectories (`/precog/...`, `/afpo/...`).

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
        let rebuild = tokio::spawn(rebuild_loop(Arc::clone(&live), stopped.clone()));
        let app = Router::new().fallback(serve).with_state(live);
        let mut until = stopped;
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
            site,
        })
    }

    /// The address served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop serving and rebuilding (waiting for a build under way) and remove the built pages.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.rebuild.await;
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
            let staging = me.site.join("report.partial");
            let r = report::build_to(&me.run, &me.report(), &staging);
            (generations, r.map(|_| ()).map_err(|e| e.to_string()))
        })
        .await;
        let mut status = live.status.lock().unwrap_or_else(|e| e.into_inner());
        match result {
            Ok((generations, Ok(()))) => {
                status.builds += 1;
                status.generations = generations;
                status.built_at = Some(utc_now());
                status.error = None;
                tracing::debug!(generations, "dashboard rebuilt");
            }
            Ok((_, Err(e))) => status.error = Some(e),
            Err(e) => status.error = Some(e.to_string()),
        }
    }
}

/// The page's banner and refresh, put into the report's `<head>` and at the top of its body.
fn live_page(html: &str, status: &Status) -> String {
    let refresh = format!("<meta http-equiv=\"refresh\" content=\"{REFRESH_SECS}\">");
    let mut banner = format!(
        "<p style=\"background:#e8f4ff;padding:.5em 1em\"><b>Live</b>: report rebuilt {} times, \
         last at {} after {} trial generations; this page reloads every {REFRESH_SECS} s.",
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
        };
        let page = live_page(
            "<html><head><title>t</title></head><body><h1>r</h1>",
            &status,
        );
        assert!(page.starts_with("<html><head><meta http-equiv=\"refresh\" content=\"5\">"));
        assert!(page.contains("<body><p style"));
        assert!(page.contains("rebuilt 3 times, last at 2026-12-15T08:00:00Z after 7 trial"));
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
