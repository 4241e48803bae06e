//! The HTTP interface (FORMATS.md §6): `POST /v1/captures`, `GET
//! /v1/results`, `GET /v1/parts/{part}`, `GET /v1/health`, `GET /metrics`.
//!
//! axum on a small tokio runtime of its own thread; the engine and the
//! store are synchronous (the `postgres` client blocks on a runtime of its
//! own), so every handler that touches them runs on tokio's blocking pool.
//! With a token configured, every write needs `Authorization: Bearer
//! TOKEN`; the configuration refuses a non-loopback listener without one.

use std::net::SocketAddr;
use std::sync::Arc;
use std::thread::JoinHandle;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Multipart, Path as UrlPath, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::engine::{CaptureIn, Refusal, Station};
use crate::{Result, StationError};

/// Results per `GET /v1/results` page when `limit` is not given.
pub const DEFAULT_PAGE: i64 = 1000;
/// The largest page.
pub const MAX_PAGE: i64 = 10_000;
/// Room for the multipart framing beyond the upload limit (bytes).
const MULTIPART_SLACK: usize = 64 * 1024;

/// A running HTTP listener.
#[derive(Debug)]
pub struct HttpServer {
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<std::io::Result<()>>>,
}

impl HttpServer {
    /// Binds `addr` (port 0 picks a free one) and serves `station` on it.
    /// With `signals`, SIGINT or SIGTERM stops the listener too (in-flight
    /// requests are finished first).
    pub fn start(station: Arc<Station>, addr: SocketAddr, signals: bool) -> Result<Self> {
        let io = |e: std::io::Error| StationError::Io { path: addr.to_string().into(), source: e };
        let listener = std::net::TcpListener::bind(addr).map_err(io)?;
        listener.set_nonblocking(true).map_err(io)?;
        let addr = listener.local_addr().map_err(io)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("station-http")
            .enable_all()
            .build()
            .map_err(io)?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let app = router(station);
        let thread = std::thread::Builder::new()
            .name("station-http-main".into())
            .spawn(move || {
                rt.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    let stop = async move {
                        if signals {
                            tokio::select! {
                                _ = rx => {}
                                _ = terminated() => {}
                            }
                        } else {
                            let _ = rx.await;
                        }
                    };
                    axum::serve(listener, app).with_graceful_shutdown(stop).await
                })
            })
            .map_err(io)?;
        Ok(Self { addr, stop: Some(tx), thread: Some(thread) })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Waits until the listener stops (a signal, or [`HttpServer::stop`] elsewhere).
    pub fn wait(mut self) -> Result<()> {
        self.join()
    }

    /// Stops taking connections, finishes the requests in flight, and waits.
    pub fn stop(mut self) -> Result<()> {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.join()
    }

    fn join(&mut self) -> Result<()> {
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(Err(e))) => Err(StationError::Io { path: self.addr.to_string().into(), source: e }),
            _ => Ok(()),
        }
    }
}

impl Drop for HttpServer {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        let _ = self.join();
    }
}

/// SIGINT or SIGTERM.
async fn terminated() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term => {}
    }
}

/// The routes over a station.
pub fn router(station: Arc<Station>) -> Router {
    let limit = station.config().station.upload_limit_bytes + MULTIPART_SLACK;
    Router::new()
        .route("/v1/captures", post(post_capture))
        .route("/v1/results", get(get_results))
        .route("/v1/parts/{part}", get(get_part))
        .route("/v1/health", get(health))
        .route("/metrics", get(metrics))
        .layer(DefaultBodyLimit::max(limit))
        .with_state(station)
}

fn error(status: StatusCode, reason: &str, message: impl std::fmt::Display) -> Response {
    (status, axum::Json(json!({ "ok": false, "reason": reason, "error": message.to_string() }))).into_response()
}

fn authorised(station: &Station, headers: &HeaderMap) -> bool {
    let Some(token) = station.config().station.token.as_deref() else { return true };
    let given =
        headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(|v| v.strip_prefix("Bearer "));
    given.is_some_and(|g| g.as_bytes() == token.as_bytes())
}

#[derive(Debug, Deserialize)]
struct CaptureQuery {
    source: Option<String>,
}

async fn post_capture(
    State(station): State<Arc<Station>>,
    Query(q): Query<CaptureQuery>,
    headers: HeaderMap,
    mut form: Multipart,
) -> Response {
    if !authorised(&station, &headers) {
        return error(StatusCode::UNAUTHORIZED, "unauthorised", "a token is required: Authorization: Bearer …");
    }
    if station.is_stopping() {
        return error(StatusCode::SERVICE_UNAVAILABLE, "shutting-down", Refusal::ShuttingDown);
    }
    let (mut image, mut sidecar, mut name) = (None, None, None);
    loop {
        let field = match form.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => {
                let status = e.status();
                let reason = if status == StatusCode::PAYLOAD_TOO_LARGE { "oversized" } else { "bad-request" };
                station.metrics().count(reason);
                return error(status, reason, e.body_text());
            }
        };
        let part = field.name().unwrap_or_default().to_string();
        if part == "image" {
            name = field.file_name().map(str::to_string);
        }
        let bytes = match field.bytes().await {
            Ok(b) => b.to_vec(),
            Err(e) => {
                let status = e.status();
                let reason = if status == StatusCode::PAYLOAD_TOO_LARGE { "oversized" } else { "bad-request" };
                station.metrics().count(reason);
                return error(status, reason, e.body_text());
            }
        };
        match part.as_str() {
            "image" => image = Some(bytes),
            "sidecar" => sidecar = Some(bytes),
            _ => {}
        }
    }
    let (Some(image), Some(sidecar)) = (image, sidecar) else {
        station.metrics().count("bad-request");
        return error(StatusCode::BAD_REQUEST, "bad-request", "expected multipart parts `image` and `sidecar`");
    };
    let cap = CaptureIn { source: q.source, name: name.unwrap_or_else(|| "upload".into()), image, sidecar };
    let st = Arc::clone(&station);
    let out = match tokio::task::spawn_blocking(move || st.process(cap)).await {
        Ok(o) => o,
        Err(e) => return error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e),
    };
    match out {
        Ok(a) => (StatusCode::OK, axum::Json(a.json())).into_response(),
        Err(r) => {
            let status = match &r {
                Refusal::Oversized { .. } => StatusCode::PAYLOAD_TOO_LARGE,
                Refusal::QueueFull => StatusCode::TOO_MANY_REQUESTS,
                Refusal::ShuttingDown | Refusal::TimedOut | Refusal::Store(_) => StatusCode::SERVICE_UNAVAILABLE,
                _ => StatusCode::BAD_REQUEST,
            };
            let mut resp = error(status, r.reason(), &r);
            if matches!(status, StatusCode::TOO_MANY_REQUESTS | StatusCode::SERVICE_UNAVAILABLE)
                && let Ok(v) = "1".parse()
            {
                resp.headers_mut().insert(header::RETRY_AFTER, v);
            }
            resp
        }
    }
}

#[derive(Debug, Deserialize)]
struct ResultsQuery {
    since: Option<String>,
    limit: Option<i64>,
}

async fn get_results(State(station): State<Arc<Station>>, Query(q): Query<ResultsQuery>) -> Response {
    let limit = q.limit.unwrap_or(DEFAULT_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return error(StatusCode::BAD_REQUEST, "bad-request", format!("`limit` must be 1 to {MAX_PAGE}, got {limit}"));
    }
    let since = q.since.clone();
    let rows = tokio::task::spawn_blocking(move || station.store().results_since(since.as_deref(), limit)).await;
    match rows {
        Ok(Ok(Some(rows))) => {
            let mut body = String::new();
            for r in rows {
                let mut v = serde_json::from_str::<Value>(&r.result).unwrap_or_else(|_| json!({}));
                if let Value::Object(m) = &mut v {
                    m.insert("id".into(), json!(r.id));
                }
                body.push_str(&v.to_string());
                body.push('\n');
            }
            ([(header::CONTENT_TYPE, "application/x-ndjson")], body).into_response()
        }
        Ok(Ok(None)) => error(
            StatusCode::BAD_REQUEST,
            "bad-request",
            format!("`since`: no stored result has id `{}`", q.since.unwrap_or_default()),
        ),
        Ok(Err(e)) => error(StatusCode::SERVICE_UNAVAILABLE, "store-error", e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e),
    }
}

async fn get_part(State(station): State<Arc<Station>>, UrlPath(part): UrlPath<String>) -> Response {
    let p = part.clone();
    match tokio::task::spawn_blocking(move || station.part(&p)).await {
        Ok(Ok(Some(v))) => axum::Json(v).into_response(),
        Ok(Ok(None)) => error(StatusCode::NOT_FOUND, "not-found", format!("no capture named part `{part}`")),
        Ok(Err(e)) => error(StatusCode::SERVICE_UNAVAILABLE, "store-error", e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e),
    }
}

async fn health(State(station): State<Arc<Station>>) -> Response {
    axum::Json(json!({
        "ok": !station.is_stopping(),
        "station": station.config().station.name,
        "queue_depth": station.queue_depth(),
        "queue_capacity": station.config().station.queue_capacity,
        "sources": station.config().sources.iter().map(|s| json!({"name": s.name, "kind": s.kind.as_str()})).collect::<Vec<_>>(),
    }))
    .into_response()
}

async fn metrics(State(station): State<Arc<Station>>) -> Response {
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], station.metrics_text()).into_response()
}
