//! `hpa serve`: the physician's web assistant. A small JSON API over the same library as the CLI
//! (`GET /api/presets`, `POST /api/simulate`, `POST /api/recommend`, `POST /api/fit`, documented in
//! `docs/web.md`) and one embedded page that calls it.
//!
//! Bounded by design against slow, idle or hostile clients: at most [`MAX_CONNECTIONS`] open
//! connections (a new one beyond them closes the oldest connection that is not serving a
//! request, or is closed itself when every one is); request headers within [`HEADER_TIMEOUT`]
//! (which also closes a kept-alive connection idle that long); a body within [`BODY_TIMEOUT`]
//! and up to [`MAX_BODY_BYTES`], read only when it is declared `application/json` (a POST that
//! is not is answered 415 before its body is read); at most 14 days per request; at most
//! [`MAX_CONCURRENT`] computations at once, each on a blocking thread with a
//! [`COMPUTE_TIMEOUT`] after which it is cancelled ([`hpa_core::cancel`]: the integrators and
//! the fit stop within a step), as it is when its client goes away; a panic becomes a JSON 500,
//! never a dropped connection. SIGTERM or Ctrl-C cancels every computation and ends the server
//! within [`SHUTDOWN_GRACE`].

mod assets;
mod compare;
mod error;
mod fit;
pub mod limits;
mod next;
mod presets;
pub mod recommend;
mod render;
mod request;
mod simulate;
pub mod tablets;
mod warnings;

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, Uri, Version, header};
use axum::response::{IntoResponse, Json, Response};
use axum::routing::{any, get, post};
use hpa_core::cancel::Cancel;
use tokio::sync::{Notify, Semaphore};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::timeout::RequestBodyDeadlineLayer;

pub use error::ApiError;

pub use limits::{
    BODY_TIMEOUT, COMPUTE_TIMEOUT, EVICT_GRACE, HEADER_TIMEOUT, MAX_BODY_BYTES, MAX_CONCURRENT,
    MAX_CONNECTIONS, MAX_WAITING_CONNECTIONS, QUEUE_TIMEOUT, SHUTDOWN_GRACE,
};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// TCP port to listen on (0 picks a free one; the address is printed).
    #[arg(
        long,
        default_value_t = 8080,
        value_parser = crate::app::parse::whole::<u16>,
        allow_negative_numbers = true
    )]
    pub port: u16,
    /// Address to bind. Loopback by default: the page is meant for the physician's own machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// Longest one computation may run [s]; past it the request is answered 503 and its work
    /// is stopped.
    #[arg(
        long,
        default_value_t = COMPUTE_TIMEOUT.as_secs_f64(),
        value_name = "SECONDS",
        allow_negative_numbers = true
    )]
    pub compute_timeout: f64,
}

/// Largest `--compute-timeout` [s].
pub const MAX_COMPUTE_TIMEOUT_S: f64 = 3600.0;

/// Shared state: the computation slots, the time limits and the server's stop token (every
/// computation's token is a child of it).
#[derive(Clone)]
pub struct AppState {
    slots: Arc<Semaphore>,
    queue_timeout: Duration,
    compute_timeout: Duration,
    stop: Cancel,
}

impl Default for AppState {
    fn default() -> Self {
        AppState {
            slots: Arc::new(Semaphore::new(MAX_CONCURRENT)),
            queue_timeout: QUEUE_TIMEOUT,
            compute_timeout: COMPUTE_TIMEOUT,
            stop: Cancel::new(),
        }
    }
}

impl AppState {
    /// The token that, cancelled, stops every computation of this server.
    pub fn stop_token(&self) -> Cancel {
        self.stop.clone()
    }
}

/// The application: API routes, the embedded page, limits and panic catching.
pub fn router() -> Router {
    with_layers(routes(), AppState::default())
}

/// The body limits, the content-type and Host checks and the panic catcher around `routes`.
fn with_layers(routes: Router<AppState>, state: AppState) -> Router {
    routes
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(RequestBodyDeadlineLayer::new(BODY_TIMEOUT))
        .layer(axum::middleware::from_fn(json_posts_only))
        .layer(axum::middleware::from_fn(valid_host_only))
        .layer(CatchPanicLayer::custom(panic_response))
        .with_state(state)
}

/// A POST to the API whose body is not declared JSON is answered 415 at once, before its body
/// is read (a slow or endless body then costs nothing).
async fn json_posts_only(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let json = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(error::is_json_content_type);
    if req.method() == Method::POST && req.uri().path().starts_with("/api/") && !json {
        return error::not_json(req.headers()).into_response();
    }
    next.run(req).await
}

fn routes() -> Router<AppState> {
    Router::new()
        .route(
            "/api/presets",
            get(|| async { Json(presets::presets()) }).fallback(|| async { method_not_allowed() }),
        )
        .route(
            "/api/simulate",
            post(simulate_handler).fallback(|| async { method_not_allowed() }),
        )
        .route(
            "/api/recommend",
            post(recommend_handler).fallback(|| async { method_not_allowed() }),
        )
        .route(
            "/api/fit",
            post(fit_handler).fallback(|| async { method_not_allowed() }),
        )
        .route(
            "/api/next",
            post(next_handler).fallback(|| async { method_not_allowed() }),
        )
        .route(
            "/api/compare",
            post(compare_handler).fallback(|| async { method_not_allowed() }),
        )
        .route("/api", any(|| async { api_not_found() }))
        .route("/api/{*rest}", any(|| async { api_not_found() }))
        .fallback(static_asset)
}

fn method_not_allowed() -> ApiError {
    ApiError::status(
        StatusCode::METHOD_NOT_ALLOWED,
        "method not allowed: use GET for /api/presets and POST with a JSON body for \
         /api/simulate, /api/recommend, /api/fit, /api/next and /api/compare",
    )
}

fn api_not_found() -> ApiError {
    ApiError::status(
        StatusCode::NOT_FOUND,
        "no such API endpoint; the API has GET /api/presets, POST /api/simulate, POST \
         /api/recommend, POST /api/fit, POST /api/next and POST /api/compare",
    )
}

fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    ApiError::status(
        StatusCode::INTERNAL_SERVER_ERROR,
        "internal error while answering this request (a bug in hpa; please report it with the \
         request)",
    )
    .into_response()
}

async fn static_asset(uri: Uri) -> Response {
    match assets::find(uri.path()) {
        Some(a) => {
            let mut r = a.body.into_response();
            let h = r.headers_mut();
            h.insert(
                header::CONTENT_TYPE,
                HeaderValue::from_static(a.content_type),
            );
            h.insert(
                header::CONTENT_SECURITY_POLICY,
                HeaderValue::from_static(
                    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; \
                     img-src 'self' data: blob:; connect-src 'self'",
                ),
            );
            h.insert(
                header::X_CONTENT_TYPE_OPTIONS,
                HeaderValue::from_static("nosniff"),
            );
            r
        }
        None => (StatusCode::NOT_FOUND, "not found\n").into_response(),
    }
}

/// Cancels its token when dropped: a computation whose request is abandoned (timed out, client
/// gone, server stopping) stops too.
struct CancelOnDrop(Cancel);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// Run `f` on a blocking thread once a computation slot is free, with a timeout. `f` runs under
/// a cancellation token ([`hpa_core::cancel`]) that is cancelled when the time limit passes,
/// when this future is dropped (the client went away) and when the server stops, so the
/// computation ends within an integrator step and frees its slot.
async fn compute<T, F>(state: &AppState, f: F) -> Result<T, ApiError>
where
    T: Send + 'static,
    F: FnOnce() -> Result<T, ApiError> + Send + 'static,
{
    let busy = || {
        ApiError::status(
            StatusCode::SERVICE_UNAVAILABLE,
            "the server is busy with other computations; try again in a moment",
        )
    };
    let permit = tokio::time::timeout(state.queue_timeout, state.slots.clone().acquire_owned())
        .await
        .map_err(|_| busy())?
        .map_err(|_| busy())?;
    let token = state
        .stop
        .child(Some(Instant::now() + state.compute_timeout));
    let guard = CancelOnDrop(token.clone());
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit; // released when the computation ends, even after a timeout
        token.run(f)
    });
    let timed_out = || {
        let why = if state.stop.is_cancelled() {
            "the server is stopping; the computation was cancelled".to_string()
        } else {
            format!(
                "the computation took longer than {:.1} s and was stopped; ask for fewer days, \
                 fewer free parameters or a simpler setup",
                state.compute_timeout.as_secs_f64()
            )
        };
        ApiError::status(StatusCode::SERVICE_UNAVAILABLE, why)
    };
    let outcome = tokio::time::timeout(state.compute_timeout, task).await;
    let cancelled = guard.0.is_cancelled();
    drop(guard);
    match outcome {
        Err(_) => Err(timed_out()),
        Ok(Err(_join)) => Err(ApiError::status(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error during the computation (a bug in hpa; please report it with the \
             request)",
        )),
        // Whatever a cancelled computation answered (an error naming a field, a fallback), it
        // is the time limit's or the shutdown's doing.
        Ok(Ok(_)) if cancelled => Err(timed_out()),
        Ok(Ok(r)) => r,
    }
}

/// A handler: the JSON body parsed into `B`, `f` computed off the async runtime, its answer
/// as JSON.
async fn answer<B, T>(
    state: AppState,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
    f: fn(&B) -> Result<T, ApiError>,
) -> Result<Json<T>, ApiError>
where
    B: serde::de::DeserializeOwned + Send + 'static,
    T: Send + 'static,
{
    let req: B = error::parse_json(&headers, body)?;
    compute(&state, move || f(&req)).await.map(Json)
}

async fn simulate_handler(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<simulate::SimulateResponse>, ApiError> {
    answer(state, headers, body, simulate::simulate).await
}

async fn fit_handler(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    answer(state, headers, body, fit::fit_patient).await
}

async fn recommend_handler(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<render::RecommendResponse>, ApiError> {
    answer(state, headers, body, recommend::recommend).await
}

async fn next_handler(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<next::NextResponse>, ApiError> {
    answer(state, headers, body, next::next).await
}

async fn compare_handler(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    answer(state, headers, body, compare::compare).await
}

/// The host name of a well-formed `Host` header value (RFC 9110 `uri-host [":" port]`): a name
/// of letters, digits, `-` and `.`, or a bracketed IPv6 literal, then an optional numeric port.
/// `None` for anything else (`[::1]evil`, `a b`, `host:port:x`, an empty name).
pub fn host_name(host: &str) -> Option<&str> {
    let (name, port) = if let Some(inner) = host.strip_prefix('[') {
        let (v6, rest) = inner.split_once(']')?;
        v6.parse::<std::net::Ipv6Addr>().ok()?;
        (v6, rest)
    } else {
        let (name, rest) = host.find(':').map_or((host, ""), |i| host.split_at(i));
        let name_ok = !name.is_empty()
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.');
        if !name_ok {
            return None;
        }
        (name, rest)
    };
    let port_ok = port.is_empty()
        || port
            .strip_prefix(':')
            .is_some_and(|p| (1..=5).contains(&p.len()) && p.chars().all(|c| c.is_ascii_digit()));
    port_ok.then_some(name)
}

/// Whether `ip` is this machine's loopback, also as an IPv4-mapped IPv6 address
/// (`::ffff:127.0.0.1`, which `IpAddr::is_loopback` does not count).
pub fn is_loopback(ip: IpAddr) -> bool {
    ip.to_canonical().is_loopback()
}

/// Whether a `Host` header names this machine's loopback (`localhost`, `127.x.x.x`, `[::1]`,
/// `[::ffff:127.0.0.1]`, any port). A server on loopback answers only those, so a web page
/// elsewhere cannot reach it by DNS rebinding (pointing its own host name at 127.0.0.1). No
/// header (HTTP/1.0) is allowed.
pub fn loopback_host(host: Option<&str>) -> bool {
    let Some(host) = host else { return true };
    let Some(name) = host_name(host) else {
        return false;
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<IpAddr>().is_ok_and(is_loopback)
}

/// A 400 for a request with more than one `Host` header or a malformed one. (An HTTP/1.1
/// request without one is refused by the connection, [`missing_host`].)
fn bad_host(headers: &HeaderMap) -> Option<Response> {
    let hosts: Vec<_> = headers.get_all(header::HOST).iter().collect();
    let well_formed = match hosts.as_slice() {
        [] => true,
        [h] => h.to_str().ok().and_then(host_name).is_some(),
        _ => false,
    };
    (!well_formed).then(|| {
        ApiError::status(
            StatusCode::BAD_REQUEST,
            "the request needs exactly one well-formed Host header (a name or IP address and an \
             optional port)",
        )
        .into_response()
    })
}

async fn valid_host_only(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    match bad_host(req.headers()) {
        Some(refusal) => refusal,
        None => next.run(req).await,
    }
}

async fn loopback_host_only(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    if let Some(refusal) = bad_host(req.headers()) {
        return refusal;
    }
    let host = req
        .headers()
        .get(header::HOST)
        .map(|h| h.to_str().unwrap_or("\u{fffd}"));
    if loopback_host(host) {
        next.run(req).await
    } else {
        ApiError::status(
            StatusCode::MISDIRECTED_REQUEST,
            "this assistant answers only requests addressed to localhost or 127.0.0.1",
        )
        .into_response()
    }
}

/// The application as served on `bind`: on loopback, only requests addressed to loopback.
pub fn app_for(bind: IpAddr) -> Router {
    app_with(bind, AppState::default())
}

/// [`app_for`] with the given state (whose stop token the caller keeps).
pub fn app_with(bind: IpAddr, state: AppState) -> Router {
    let app = with_layers(routes(), state);
    if is_loopback(bind) {
        app.layer(axum::middleware::from_fn(loopback_host_only))
    } else {
        app
    }
}

/// One open connection: whether it is serving a request, and how to ask it to close.
struct OpenConnection {
    busy: Arc<AtomicBool>,
    close: Arc<Notify>,
}

/// The open connections by age (the key counts up).
#[derive(Default)]
struct Connections {
    next_id: u64,
    open: BTreeMap<u64, OpenConnection>,
}

impl Connections {
    fn add(&mut self) -> (u64, Arc<AtomicBool>, Arc<Notify>) {
        let id = self.next_id;
        self.next_id += 1;
        let (busy, close) = (Arc::new(AtomicBool::new(false)), Arc::new(Notify::new()));
        self.open.insert(
            id,
            OpenConnection {
                busy: busy.clone(),
                close: close.clone(),
            },
        );
        (id, busy, close)
    }

    /// Ask the oldest connection that is not serving a request to close; false if every one is.
    fn evict_oldest_idle(&mut self) -> bool {
        let oldest = self
            .open
            .iter()
            .find(|(_, c)| !c.busy.load(Ordering::Relaxed))
            .map(|(id, _)| *id);
        match oldest.and_then(|id| self.open.remove(&id)) {
            Some(c) => {
                c.close.notify_one();
                true
            }
            None => false,
        }
    }
}

/// Marks its connection busy while a request is being served.
struct Busy(Arc<AtomicBool>);

impl Busy {
    fn new(flag: Arc<AtomicBool>) -> Self {
        flag.store(true, Ordering::Relaxed);
        Busy(flag)
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.store(false, Ordering::Relaxed);
    }
}

/// Serve `app` on `listener` until `shutdown` resolves, within the connection bounds of this
/// module; then give open connections [`SHUTDOWN_GRACE`] to finish.
pub async fn serve_bounded(
    listener: tokio::net::TcpListener,
    app: Router,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let waiting = Arc::new(Semaphore::new(MAX_WAITING_CONNECTIONS));
    let connections = Arc::new(Mutex::new(Connections::default()));
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    tokio::pin!(shutdown);
    loop {
        let (stream, _) = tokio::select! {
            _ = &mut shutdown => break,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                // Out of file descriptors and the like: wait a moment rather than spin.
                Err(_) => {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let permit = match slots.clone().try_acquire_owned() {
            Ok(p) => p,
            Err(_) => {
                // Full: the oldest connection not serving a request makes room (an idle
                // kept-alive one or a slow client's); a browser reopens it when needed.
                let Ok(wait) = waiting.clone().try_acquire_owned() else {
                    continue; // too many already waiting: closed at once
                };
                let evicted = connections.lock().expect("no panics").evict_oldest_idle();
                if !evicted {
                    continue; // every connection is serving a request: closed at once
                }
                let slots = slots.clone();
                let (app, connections, stop) = (app.clone(), connections.clone(), stop_rx.clone());
                tokio::spawn(async move {
                    let _wait = wait;
                    let wait_for = EVICT_GRACE + Duration::from_millis(100);
                    if let Ok(Ok(p)) = tokio::time::timeout(wait_for, slots.acquire_owned()).await {
                        let entry = connections.lock().expect("no panics").add();
                        serve_connection(stream, p, entry, app, connections, stop).await;
                    }
                });
                continue;
            }
        };
        // Registered here, in the order of acceptance, so that "oldest" is the first accepted
        // (a spawned task may start after a later one).
        let entry = connections.lock().expect("no panics").add();
        tokio::spawn(serve_connection(
            stream,
            permit,
            entry,
            app.clone(),
            connections.clone(),
            stop_rx.clone(),
        ));
    }
    let _ = stop_tx.send(true);
    let _ = tokio::time::timeout(SHUTDOWN_GRACE, slots.acquire_many(MAX_CONNECTIONS as u32)).await;
    Ok(())
}

/// The 400 for an HTTP/1.1 request without a `Host` header (RFC 9112 §3.2: a server must answer
/// it so; HTTP/1.0 may omit the header).
fn missing_host<B>(req: &hyper::Request<B>) -> Option<Response> {
    (req.version() >= Version::HTTP_11 && !req.headers().contains_key(header::HOST)).then(|| {
        ApiError::status(
            StatusCode::BAD_REQUEST,
            "an HTTP/1.1 request needs a Host header",
        )
        .into_response()
    })
}

/// Serve one connection until it ends, is evicted or the server stops.
async fn serve_connection(
    stream: tokio::net::TcpStream,
    permit: tokio::sync::OwnedSemaphorePermit,
    (id, busy, close): (u64, Arc<AtomicBool>, Arc<Notify>),
    app: Router,
    connections: Arc<Mutex<Connections>>,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    let _permit = permit;
    let service = hyper::service::service_fn(move |req: hyper::Request<hyper::body::Incoming>| {
        let busy = Busy::new(busy.clone());
        let app = app.clone();
        async move {
            if let Some(refusal) = missing_host(&req) {
                return Ok(refusal);
            }
            let r = tower::ServiceExt::oneshot(app, req.map(axum::body::Body::new)).await;
            drop(busy);
            r
        }
    });
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(HEADER_TIMEOUT)
        .max_buf_size(64 * 1024);
    let conn = builder.serve_connection(hyper_util::rt::TokioIo::new(stream), service);
    tokio::pin!(conn);
    tokio::select! {
        _ = conn.as_mut() => {}
        _ = close.notified() => {
            conn.as_mut().graceful_shutdown();
            let _ = tokio::time::timeout(EVICT_GRACE, conn).await;
        }
        _ = async { drop(stop.wait_for(|s| *s).await) } => {
            conn.as_mut().graceful_shutdown();
            let _ = tokio::time::timeout(SHUTDOWN_GRACE, conn).await;
        }
    }
    connections.lock().expect("no panics").open.remove(&id);
}

/// Bind and serve until Ctrl-C or SIGTERM.
pub fn run(a: Args) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(MAX_CONCURRENT + 2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let s = a.compute_timeout;
    if !(s.is_finite() && s > 0.0 && s <= MAX_COMPUTE_TIMEOUT_S) {
        anyhow::bail!(
            "--compute-timeout {s}: expected a number of seconds > 0 and at most \
             {MAX_COMPUTE_TIMEOUT_S}"
        );
    }
    let served = rt.block_on(async move {
        let addr = SocketAddr::new(a.bind, a.port);
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| {
            format!("cannot listen on {addr}: is the port in use? try another --port")
        })?;
        let local = listener
            .local_addr()
            .context("cannot read the bound address")?;
        let signal = shutdown_signal()?;
        let state = AppState {
            compute_timeout: Duration::from_secs_f64(a.compute_timeout),
            ..AppState::default()
        };
        let stop = state.stop_token();
        let shutdown = async move {
            signal.await;
            stop.cancel(); // every running computation ends within an integrator step
        };
        if !is_loopback(a.bind) {
            crate::note!(
                "hpa: warning: listening on {} (not loopback): anyone who can reach this \
                 machine can use the assistant",
                a.bind
            );
        }
        use std::io::Write;
        let mut stdout = std::io::stdout();
        let _ = writeln!(
            stdout,
            "hpa: serving the assistant on http://{local}/ (Ctrl-C to stop)"
        );
        stdout.flush().ok();
        serve_bounded(listener, app_with(a.bind, state), shutdown).await
    });
    // A computation that does not check its token (none should remain) is not waited for.
    rt.shutdown_timeout(Duration::from_millis(100));
    served
}

/// Resolves on Ctrl-C or SIGTERM. The handlers are installed when this is called (before the
/// address is printed), so a signal sent right after start-up still stops the server cleanly.
fn shutdown_signal() -> Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("cannot install the SIGTERM handler")?;
    let ctrl_c = tokio::signal::ctrl_c();
    Ok(async move {
        #[cfg(unix)]
        tokio::select! {
            _ = ctrl_c => {},
            _ = term.recv() => {},
        }
        #[cfg(not(unix))]
        ctrl_c.await.ok();
    })
}

#[cfg(test)]
mod test_requests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_clinical;
#[cfg(test)]
mod tests_formulations;
#[cfg(test)]
mod tests_plausible;
