//! The HTTP interface (FORMATS.md §6): `POST /v1/captures`, `GET
//! /v1/results`, `GET /v1/parts/{part}`, `GET /v1/health`, `GET /metrics`,
//! and the station's page: `GET /` (plain HTML and JS compiled into the
//! binary), `GET /v1/events` (server-sent events: each committed result
//! and decided part as it happens), `GET /v1/recent` (the last events, for
//! a page that opens) and `GET /v1/overlay/{id}` (one of the last captures
//! as a PNG with its detections drawn over it). The event streams end when
//! the listener stops, so that a shutdown does not wait for the browsers.
//!
//! axum on a small tokio runtime of its own thread; the engine and the
//! store are synchronous (the `postgres` client blocks on a runtime of its
//! own), so every handler that touches them runs on tokio's blocking pool.
//! With a token configured, every write needs `Authorization: Bearer
//! TOKEN`; the configuration refuses a non-loopback listener without one.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread::JoinHandle;

use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRef, Multipart, Path as UrlPath, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::engine::{CaptureIn, Refusal, Station, page_event};
use crate::{Result, StationError};

/// Results per `GET /v1/results` page when `limit` is not given.
pub const DEFAULT_PAGE: i64 = 1000;
/// The largest page.
pub const MAX_PAGE: i64 = 10_000;
/// Room for the multipart framing beyond the upload limit (bytes).
const MULTIPART_SLACK: usize = 64 * 1024;
/// The station's page (`GET /`).
const PAGE: &str = include_str!("page.html");

/// The routes' state: the station, and the signal that ends the event streams.
#[derive(Clone)]
struct App {
    station: Arc<Station>,
    stop: Arc<tokio::sync::watch::Sender<bool>>,
    page_clients: Arc<AtomicUsize>,
}

impl FromRef<App> for Arc<Station> {
    fn from_ref(app: &App) -> Arc<Station> {
        Arc::clone(&app.station)
    }
}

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
        let stop_streams = Arc::new(tokio::sync::watch::Sender::new(false));
        let app = routes(station, Arc::clone(&stop_streams));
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
                        stop_streams.send_replace(true);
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

/// The routes over a station (its event streams end only when the
/// connection does).
pub fn router(station: Arc<Station>) -> Router {
    routes(station, Arc::new(tokio::sync::watch::Sender::new(false)))
}

fn routes(station: Arc<Station>, stop: Arc<tokio::sync::watch::Sender<bool>>) -> Router {
    let limit = station.config().station.upload_limit_bytes + MULTIPART_SLACK;
    let app = App { station, stop, page_clients: Arc::new(AtomicUsize::new(0)) };
    Router::new()
        .route("/", get(page))
        .route("/v1/events", get(events))
        .route("/v1/recent", get(recent))
        .route("/v1/overlay/{id}", get(overlay))
        .route("/v1/captures", post(post_capture))
        .route("/v1/results", get(get_results))
        .route("/v1/parts/{part}", get(get_part))
        .route("/v1/health", get(health))
        .route("/metrics", get(metrics))
        .layer(DefaultBodyLimit::max(limit))
        .with_state(app)
}

async fn page() -> Response {
    Html(PAGE).into_response()
}

/// Counts an open event stream while it lives.
struct ClientGuard(Arc<AtomicUsize>);

impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn events(State(app): State<App>) -> Response {
    let rx = app.station.subscribe();
    let name = app.station.config().station.name.clone();
    let (tx, events) = tokio::sync::mpsc::unbounded_channel::<Value>();
    // The engine's listeners are std channels: a thread per stream forwards
    // them, and ends at the first event after the stream is gone.
    let spawned = std::thread::Builder::new().name("station-sse".into()).spawn(move || {
        while let Ok(e) = rx.recv() {
            if tx.send(page_event(&name, &e)).is_err() {
                return;
            }
        }
    });
    if let Err(e) = spawned {
        return error(StatusCode::SERVICE_UNAVAILABLE, "internal", e);
    }
    app.page_clients.fetch_add(1, Ordering::Relaxed);
    let guard = ClientGuard(Arc::clone(&app.page_clients));
    let stop = app.stop.subscribe();
    let stream = futures_util::stream::unfold((events, stop, guard), |(mut events, mut stop, guard)| async move {
        if *stop.borrow() {
            return None;
        }
        let next = tokio::select! {
            v = events.recv() => v,
            _ = stop.wait_for(|s| *s) => None,
        };
        let v = next?;
        let kind = v.get("type").and_then(Value::as_str).unwrap_or("result").to_string();
        let e = SseEvent::default().event(kind).data(v.to_string());
        Some((Ok::<_, Infallible>(e), (events, stop, guard)))
    });
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

async fn recent(State(app): State<App>) -> Response {
    axum::Json(json!({
        "station": app.station.config().station.name,
        "events": app.station.recent_events(),
        "overlays": app.station.recent_ids(),
    }))
    .into_response()
}

async fn overlay(State(app): State<App>, UrlPath(id): UrlPath<String>) -> Response {
    let id = id.trim_end_matches(".png").to_string();
    let st = Arc::clone(&app.station);
    let shown = id.clone();
    match tokio::task::spawn_blocking(move || st.overlay_png(&id)).await {
        Ok(Some(Ok(png))) => {
            ([(header::CONTENT_TYPE, "image/png"), (header::CACHE_CONTROL, "max-age=3600")], png).into_response()
        }
        Ok(Some(Err(e))) => error(StatusCode::INTERNAL_SERVER_ERROR, "overlay", e),
        Ok(None) => error(StatusCode::NOT_FOUND, "not-found", format!("capture `{shown}` is not among the last kept")),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e),
    }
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

async fn health(State(app): State<App>) -> Response {
    let station = &app.station;
    axum::Json(json!({
        "page_clients": app.page_clients.load(Ordering::Relaxed),
        "mqtt": station.config().mqtt.is_some(),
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
