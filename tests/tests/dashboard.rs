//! `coordinator --dashboard`: the run's report served over HTTP while the run goes on, rebuilt
//! as generations finish, refreshing itself; gone when the run ends.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use std::path::Path;

use precog_e2e::{Proc, coordinator, scratch, serial};

/// `GET path` from `addr`: the status line and the body.
fn get(addr: SocketAddr, path: &str) -> Result<(String, String)> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: e2e\r\nConnection: close\r\n\r\n"
    )?;
    let mut text = String::new();
    s.read_to_string(&mut text)?;
    let (head, body) = text.split_once("\r\n\r\n").context("no HTTP header")?;
    Ok((
        head.lines().next().unwrap_or_default().to_string(),
        body.to_string(),
    ))
}

/// The number in the page's banner "... after N trial generations".
fn generations(page: &str) -> Option<u64> {
    // The banner's "report rebuilt N times, last at T after G trial generations; ..."
    // (its progress part, "D of T trial generations done", comes first).
    let (before, _) = page.split_once(" trial generations;")?;
    before.rsplit(' ').next()?.parse().ok()
}

#[test]
fn the_page_is_served_during_the_run_and_changes_between_generations() -> Result<()> {
    let _guard = serial();
    let dir = scratch("dashboard");
    let out = dir.join("run");
    let (mut c, addr) = start(&dir, &out)?;
    let (first, svg_served) = watch(&c, addr)?;
    let (_, later) = get(addr, "/")?;
    assert_ne!(
        first.as_deref(),
        Some(later.as_str()),
        "the page did not change"
    );
    assert!(svg_served, "the report's figure was not served");
    let (status, _) = get(addr, "/../manifest.json")?;
    assert!(!status.contains("200"), "{status}");
    final_page(&c, addr)?;
    assert!(
        c.wait_for_log("finished: results in", Duration::from_secs(600))
            .is_ok()
    );
    c.wait_success(Duration::from_secs(120))?;
    assert!(
        get(addr, "/").is_err(),
        "the dashboard still answers after the run"
    );
    assert!(!out.join("dashboard").exists() && out.join("report/index.html").is_file());
    Ok(())
}

/// A small run with the dashboard on a free loopback port, and the port.
fn start(dir: &Path, out: &Path) -> Result<(Proc, SocketAddr)> {
    let args: Vec<String> = [
        "--trials",
        "1",
        "--generations",
        "12",
        "--population",
        "4",
        "--steps",
        "1500",
        "--seed",
        "5",
        "--local-workers",
        "1",
        "--listen",
        "none",
        "--dashboard",
        "127.0.0.1:0",
        "--out",
        out.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut c = coordinator(dir, "coordinator", args)?;
    let line = c.wait_for_log("serving the dashboard", Duration::from_secs(60))?;
    let addr: SocketAddr = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix("addr="))
        .with_context(|| format!("no addr= in {line:?}"))?
        .parse()?;
    Ok((c, addr))
}

/// Reads the page while the run goes on until it has shown two generation counts: the first
/// such page, and whether the figure it shows was served too.
fn watch(c: &Proc, addr: SocketAddr) -> Result<(Option<String>, bool)> {
    let start = Instant::now();
    let mut seen = std::collections::BTreeSet::new();
    let mut svg_served = false;
    let mut first: Option<String> = None;
    while seen.len() < 2 {
        if start.elapsed() > Duration::from_secs(300) {
            bail!(
                "the page did not change while the run went on: {seen:?}\n{}",
                c.log()
            );
        }
        if c.log().contains("finished: results in") {
            bail!(
                "the run ended before the page changed twice: {seen:?}\n{}",
                c.log()
            );
        }
        let Ok((status, page)) = get(addr, "/") else {
            continue;
        };
        assert!(status.contains("200"), "{status}");
        if page.contains("The run has ended") {
            bail!(
                "the run ended before the page changed twice: {seen:?}\n{}",
                c.log()
            );
        }
        assert!(
            page.contains("<meta http-equiv=\"refresh\""),
            "the page does not refresh itself"
        );
        assert!(
            !page.contains("http://") && !page.contains("https://") && !page.contains("<script")
        );
        if let Some(g) = generations(&page).filter(|g| *g > 0) {
            if seen.insert(g) && first.is_none() {
                first = Some(page.clone());
            }
            if !svg_served && page.contains("efficacy-over-generations.svg") {
                let (status, svg) = get(addr, "/efficacy-over-generations.svg")?;
                assert!(status.contains("200") && svg.contains("<svg"), "{status}");
                svg_served = true;
            }
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    Ok((first, svg_served))
}

/// When the run ends, an open tab's next reload gets the final page (which no longer reloads),
/// not a refused connection.
fn final_page(c: &Proc, addr: SocketAddr) -> Result<()> {
    let ending = Instant::now();
    loop {
        if let Ok((_, page)) = get(addr, "/")
            && page.contains("The run has ended")
        {
            assert!(
                !page.contains("http-equiv=\"refresh\""),
                "the final page reloads"
            );
            break;
        }
        if ending.elapsed() > Duration::from_secs(600) || c.log().contains("finished: results in") {
            bail!("no final page was served when the run ended\n{}", c.log());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    Ok(())
}
