//! The station's HTTP interface (FORMATS.md §6) over real loopback TCP: an
//! upload answered with its stored result and id, a re-send answered from
//! the store, refusals with their status codes, results paged with
//! `since`, a part's verdict, health and Prometheus metrics, and the token
//! required for writes when one is configured.
//!
//! The client is a few lines of HTTP/1.1 over `TcpStream` (one request per
//! connection), so that the test needs no HTTP client crate.

use std::error::Error;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use data::sim::{Scene, SimRequest, simulate};
use serde_json::Value;
use station::config::StationConfig;
use station::engine::Station;
use station::http::HttpServer;
use station::id::capture_id;

mod common;

type R = common::TestResult;
type Res<T> = Result<T, Box<dyn Error>>;

struct Reply {
    status: u16,
    headers: String,
    body: String,
}

fn request(addr: SocketAddr, method: &str, path: &str, headers: &[(&str, String)], body: &[u8]) -> Res<Reply> {
    let mut s = TcpStream::connect(addr)?;
    let mut head =
        format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n", body.len());
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes())?;
    s.write_all(body)?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw)?;
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (headers, body) = text.split_once("\r\n\r\n").ok_or("no end of headers in the reply")?;
    let status = headers.split(' ').nth(1).ok_or("no status")?.parse()?;
    Ok(Reply { status, headers: headers.to_string(), body: body.to_string() })
}

const BOUNDARY: &str = "weldsight-test-boundary-7f3a";

fn multipart(image: &[u8], sidecar: &[u8]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(
        format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"image\"; filename=\"cap.png\"\r\nContent-Type: application/octet-stream\r\n\r\n").as_bytes(),
    );
    b.extend_from_slice(image);
    b.extend_from_slice(format!("\r\n--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"sidecar\"\r\nContent-Type: application/json\r\n\r\n").as_bytes());
    b.extend_from_slice(sidecar);
    b.extend_from_slice(format!("\r\n--{BOUNDARY}--\r\n").as_bytes());
    b
}

fn post(addr: SocketAddr, path: &str, image: &[u8], sidecar: &[u8], token: Option<&str>) -> Res<Reply> {
    let mut h = vec![("Content-Type", format!("multipart/form-data; boundary={BOUNDARY}"))];
    if let Some(t) = token {
        h.push(("Authorization", format!("Bearer {t}")));
    }
    request(addr, "POST", path, &h, &multipart(image, sidecar))
}

fn start(dir: &common::TempDir, extra: &str) -> Res<(Arc<Station>, HttpServer, Vec<PathBuf>)> {
    let s = simulate(&SimRequest {
        scene: Scene::Bead,
        count: 3,
        seed: 7201,
        shift: 0,
        out: dir.join("bead"),
        without: Default::default(),
    })?;
    let text = format!(
        "[station]\nname = \"http-cell\"\nlisten = \"127.0.0.1:0\"\nupload_limit_bytes = 3000000\n{extra}\n\
         [[source]]\nname = \"bead-cam\"\nkind = \"bead\"\ncalibration = \"bead/calib.toml\"\nframes_per_part = 2\n"
    );
    let config = StationConfig::parse(&text, Path::new("station.toml"), dir.path())?;
    let addr = config.listen_addr()?;
    let st = Arc::new(Station::start(config, None)?);
    let server = HttpServer::start(Arc::clone(&st), addr, false)?;
    Ok((st, server, s.captures))
}

fn with_part(path: &Path, part: &str) -> Res<(Vec<u8>, Vec<u8>)> {
    let mut sc: Value = serde_json::from_slice(&std::fs::read(path.with_extension("json"))?)?;
    sc["part"] = Value::String(part.into());
    Ok((std::fs::read(path)?, serde_json::to_vec(&sc)?))
}

#[test]
fn uploads_results_parts_health_and_metrics_over_loopback() -> R {
    let dir = common::TempDir::new("station-http")?;
    let (st, server, caps) = start(&dir, "")?;
    let addr = server.addr();
    assert!(addr.ip().is_loopback());

    let mut ids = Vec::new();
    for p in &caps[..2] {
        let (image, sidecar) = with_part(p, "vessel-h")?;
        let r = post(addr, "/v1/captures?source=bead-cam", &image, &sidecar, None)?;
        assert_eq!(r.status, 200, "{}", r.body);
        let v: Value = serde_json::from_str(&r.body)?;
        assert_eq!(v["id"], Value::String(capture_id(&image, &sidecar)));
        assert_eq!(v["ok"], true);
        assert_eq!(v["capture"], "cap.png");
        ids.push(v["id"].as_str().unwrap_or_default().to_string());
        if ids.len() == 2 {
            assert!(v["part_verdict"].is_string(), "the second of two frames decides the part: {v}");
        }
        // Sent again: the stored result, same id.
        let again = post(addr, "/v1/captures", &image, &sidecar, None)?;
        assert_eq!(again.status, 200);
        let w: Value = serde_json::from_str(&again.body)?;
        assert_eq!((w["id"].clone(), w["width_mm"].clone()), (v["id"].clone(), v["width_mm"].clone()));
    }
    let (image, sidecar) = with_part(&caps[2], "vessel-other")?;
    for (img, sc, status, reason) in [
        (b"garbage".to_vec(), sidecar.clone(), 400, "corrupt"),
        (image.clone(), br#"{"kind":"nugget"}"#.to_vec(), 400, "unknown-source"),
        (image.clone(), b"[]".to_vec(), 400, "bad-sidecar"),
        (vec![0u8; 3_010_000], sidecar.clone(), 413, "oversized"),
    ] {
        let r = post(addr, "/v1/captures", &img, &sc, None)?;
        assert_eq!(r.status, status, "{reason}: {}", r.body);
        let v: Value = serde_json::from_str(&r.body)?;
        assert_eq!((v["ok"].clone(), v["reason"].as_str()), (Value::Bool(false), Some(reason)), "{v}");
    }
    let r = request(addr, "POST", "/v1/captures", &[("Content-Type", "text/plain".into())], b"hello")?;
    assert_eq!(r.status, 400, "{}", r.body);

    let all = request(addr, "GET", "/v1/results", &[], b"")?;
    assert_eq!(all.status, 200);
    assert!(all.headers.to_ascii_lowercase().contains("application/x-ndjson"));
    let lines: Vec<Value> = all.body.lines().map(serde_json::from_str).collect::<Result<_, _>>()?;
    assert_eq!(lines.iter().map(|v| v["id"].as_str().unwrap_or_default()).collect::<Vec<_>>(), ids);
    let after = request(addr, "GET", &format!("/v1/results?since={}&limit=5", ids[0]), &[], b"")?;
    assert_eq!(after.body.lines().count(), 1);
    assert!(after.body.contains(&ids[1]));
    assert_eq!(request(addr, "GET", "/v1/results?since=nope", &[], b"")?.status, 400);
    assert_eq!(request(addr, "GET", "/v1/results?limit=0", &[], b"")?.status, 400);

    let part = request(addr, "GET", "/v1/parts/vessel-h", &[], b"")?;
    assert_eq!(part.status, 200);
    let v: Value = serde_json::from_str(&part.body)?;
    assert_eq!(v["captures"], serde_json::json!(ids));
    assert_ne!(v["verdict"], "open");
    assert_eq!(request(addr, "GET", "/v1/parts/none-such", &[], b"")?.status, 404);

    let h: Value = serde_json::from_str(&request(addr, "GET", "/v1/health", &[], b"")?.body)?;
    assert_eq!((h["ok"].clone(), h["station"].clone()), (Value::Bool(true), Value::String("http-cell".into())));
    let m = request(addr, "GET", "/metrics", &[], b"")?;
    assert_eq!(m.status, 200);
    for line in [
        "weldsight_captures_total{station=\"http-cell\",outcome=\"ok\"} 2",
        "weldsight_captures_total{station=\"http-cell\",outcome=\"duplicate\"} 2",
        "weldsight_captures_total{station=\"http-cell\",outcome=\"corrupt\"} 1",
        "weldsight_captures_total{station=\"http-cell\",outcome=\"oversized\"} 1",
        "weldsight_latency_seconds_count{station=\"http-cell\"} 2",
        "weldsight_queue_depth{station=\"http-cell\"} 0",
    ] {
        assert!(m.body.contains(line), "missing `{line}` in\n{}", m.body);
    }
    server.stop()?;
    st.shutdown();
    Ok(())
}

#[test]
fn a_configured_token_is_required_for_writes() -> R {
    let dir = common::TempDir::new("station-token")?;
    let (_st, server, caps) = start(&dir, "token = \"s3cret\"")?;
    let addr = server.addr();
    let image = std::fs::read(&caps[0])?;
    let sidecar = std::fs::read(caps[0].with_extension("json"))?;
    assert_eq!(post(addr, "/v1/captures", &image, &sidecar, None)?.status, 401);
    assert_eq!(post(addr, "/v1/captures", &image, &sidecar, Some("wrong"))?.status, 401);
    assert_eq!(post(addr, "/v1/captures", &image, &sidecar, Some("s3cret"))?.status, 200);
    // Reads need no token.
    assert_eq!(request(addr, "GET", "/v1/results", &[], b"")?.body.lines().count(), 1);
    Ok(())
}
