//! The station's page (`GET /`) in headless Chromium: it loads, shows the
//! results committed before it opened (`/v1/recent`), and a capture posted
//! while it is open appears on it through the server-sent events (its row
//! in the live verdicts, its overlay among the last frames). Chromium's
//! `--virtual-time-budget` returns once the page is idle, which for a page
//! with an open event stream is when the stream ends: the test stops the
//! listener after its post (ending the streams), then reads the DOM.
//! A screenshot of the page is taken the same way and checked not blank;
//! with `STATION_PAGE_SCREENSHOT=PATH` it is also copied there (the README's
//! docs/station-page.png).
//!
//! Without Chromium the test says so and passes, except in CI (`CI=true`),
//! where Chromium is installed by `.ci/run` and its absence fails.

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use data::sim::{Scene, SimRequest, simulate};
use serde_json::Value;
use station::config::StationConfig;
use station::engine::Station;
use station::http::HttpServer;
use station::load::HttpClient;

mod common;

type R = common::TestResult;
type Res<T> = Result<T, Box<dyn Error>>;

fn capture(path: &Path, part: Option<&str>) -> Res<(String, Vec<u8>, Vec<u8>)> {
    let mut sc: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    if let Some(p) = part {
        sc["part"] = Value::String(p.into());
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    Ok((name, std::fs::read(path)?, serde_json::to_vec(&sc)?))
}

fn post(c: &mut HttpClient, cap: &(String, Vec<u8>, Vec<u8>)) -> Res<Value> {
    let r = c.post_capture(&cap.0, &cap.1, &cap.2)?;
    if r.status != 200 {
        return Err(format!("POST {}: {} {}", cap.0, r.status, String::from_utf8_lossy(&r.body)).into());
    }
    Ok(r.json()?)
}

fn chromium(args: &[String], url: &str, profile: &Path) -> Res<Child> {
    let chrome = common::chromium().ok_or("no chromium")?;
    Ok(Command::new(chrome)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])
        .args(["--disable-component-update", "--disable-sync", "--no-first-run", "--virtual-time-budget=5000"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(url)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()?)
}

fn wait_for_page(addr: std::net::SocketAddr) -> R {
    let start = Instant::now();
    let mut c = HttpClient::new(addr);
    while start.elapsed() < Duration::from_secs(60) {
        let h = c.get("/v1/health")?.json()?;
        if h["page_clients"].as_u64().unwrap_or(0) >= 1 {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    Err("the page did not open its event stream within 60 s".into())
}

fn wait_output(child: Child, what: &str) -> Res<String> {
    let o = child.wait_with_output()?;
    if !o.status.success() {
        return Err(format!("chromium ({what}) failed: {}", o.status).into());
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

#[test]
fn the_page_shows_a_capture_posted_while_it_is_open() -> R {
    if common::chromium().is_none() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            return Err("chromium is missing in CI (.ci/run installs Debian's chromium)".into());
        }
        eprintln!("SKIPPED: chromium is not installed; the station page test needs Debian's `chromium`");
        return Ok(());
    }
    let dir = common::TempDir::new("station-page")?;
    let mut sets = Vec::new();
    for (scene, sub, seed) in [(Scene::Bead, "bead", 7501), (Scene::ButtJoint, "joint", 7502)] {
        let s =
            simulate(&SimRequest { scene, count: 3, seed, shift: 0, out: dir.join(sub), without: Default::default() })?;
        sets.push(s.captures);
    }
    let joints: Vec<PathBuf> = sets.pop().unwrap_or_default();
    let beads: Vec<PathBuf> = sets.pop().unwrap_or_default();
    let text = "[station]\nname = \"page-cell\"\nlisten = \"127.0.0.1:0\"\nworkers = 2\n\n\
         [[source]]\nname = \"bead-cam\"\nkind = \"bead\"\ncalibration = \"bead/calib.toml\"\nframes_per_part = 2\n\n\
         [[source]]\nname = \"joint-cam\"\nkind = \"butt-joint\"\ncalibration = \"joint/calib.toml\"\n";
    let config = StationConfig::parse(text, Path::new("station.toml"), dir.path())?;
    let addr = config.listen_addr()?;
    let st = Arc::new(Station::start(config, None)?);

    // Committed before the page opens: shown from /v1/recent.
    let server = HttpServer::start(Arc::clone(&st), addr, false)?;
    let mut c = HttpClient::new(server.addr());
    let before = post(&mut c, &capture(&beads[0], Some("vessel-p"))?)?;
    let page = c.get("/")?;
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("EventSource"));
    let overlay = c.get(&format!("/v1/overlay/{}.png", before["id"].as_str().unwrap_or_default()))?;
    assert_eq!(overlay.status, 200);
    assert_eq!(overlay.body.get(..8), Some(&b"\x89PNG\r\n\x1a\n"[..]), "an overlay is a PNG");
    assert_eq!(c.get("/v1/overlay/none.png")?.status, 404);

    let url = format!("http://{}/", server.addr());
    let dom = chromium(&["--dump-dom".to_string()], &url, &dir.join("profile-dom"))?;
    wait_for_page(server.addr())?;
    // Posted while the page is open: it arrives through the event stream.
    let live = post(&mut c, &capture(&joints[0], None)?)?;
    let live_id = live["id"].as_str().ok_or("no id")?.to_string();
    std::thread::sleep(Duration::from_millis(1500));
    server.stop()?;
    let html = wait_output(dom, "dump-dom")?;
    let before_id = before["id"].as_str().ok_or("no id")?;
    assert!(html.contains(&format!("id=\"r-{before_id}\"")), "the earlier result is not on the page:\n{html}");
    assert!(html.contains(&format!("id=\"r-{live_id}\"")), "the live result is not on the page:\n{html}");
    assert!(html.contains(&format!("id=\"f-{live_id}\"")), "the live frame is not among the last frames:\n{html}");
    let label = live["label"].as_str().ok_or("no joint label")?;
    assert!(html.contains(&format!("data-verdict=\"{label}\"")), "the live verdict `{label}` is not shown");
    assert!(html.contains("page-cell"), "the station's name is not shown");

    // The screenshot: a few more captures, the page open, then the listener stopped.
    let server = HttpServer::start(Arc::clone(&st), "127.0.0.1:0".parse()?, false)?;
    let mut c = HttpClient::new(server.addr());
    let shot = dir.join("station-page.png");
    let url = format!("http://{}/", server.addr());
    let args = [format!("--screenshot={}", shot.display()), "--window-size=1280,860".to_string()];
    let child = chromium(&args, &url, &dir.join("profile-shot"))?;
    wait_for_page(server.addr())?;
    for (p, part) in [(&beads[1], Some("vessel-p")), (&joints[1], None), (&beads[2], None), (&joints[2], None)] {
        post(&mut c, &capture(p, part)?)?;
        std::thread::sleep(Duration::from_millis(300));
    }
    std::thread::sleep(Duration::from_millis(1500));
    server.stop()?;
    wait_output(child, "screenshot")?;
    let img = image::open(&shot)?.to_luma8();
    let (min, max) = img.pixels().fold((255u8, 0u8), |(lo, hi), p| (lo.min(p.0[0]), hi.max(p.0[0])));
    let dark = img.pixels().filter(|p| p.0[0] < 128).count();
    assert!(max > min + 100 && dark > 1000, "blank screenshot: grey {min}..{max}, {dark} dark pixels");
    if let Ok(to) = std::env::var("STATION_PAGE_SCREENSHOT") {
        std::fs::copy(&shot, &to)?;
    }
    st.shutdown();
    Ok(())
}
