//! `hpa serve`: the physician's web assistant. A small JSON API over the same library as the CLI
//! (`GET /api/presets`, `POST /api/simulate`, `POST /api/recommend`, `POST /api/fit`, documented in
//! `docs/web.md`) and one embedded page that calls it.
//!
//! Bounded by design: request bodies up to [`MAX_BODY_BYTES`], at most 14 days per request, at
//! most [`MAX_CONCURRENT`] computations at once, each on a blocking thread with a
//! [`COMPUTE_TIMEOUT`]; a panic becomes a JSON 500, never a dropped connection.

mod assets;
mod error;
mod fit;
mod presets;
pub mod recommend;
mod request;
mod simulate;
pub mod tablets;

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderValue, StatusCode, Uri, header};
use axum::response::{IntoResponse, Json, Response};
use axum::routing::{any, get, post};
use tokio::sync::Semaphore;
use tower_http::catch_panic::CatchPanicLayer;

pub use error::ApiError;

/// Largest request body accepted [bytes].
pub const MAX_BODY_BYTES: usize = 64 * 1024;
/// Computations running at once; more wait up to [`QUEUE_TIMEOUT`], then get 503.
pub const MAX_CONCURRENT: usize = 2;
/// How long a request waits for a free computation slot.
pub const QUEUE_TIMEOUT: Duration = Duration::from_secs(10);
/// Longest a computation may take before the client gets 503.
pub const COMPUTE_TIMEOUT: Duration = Duration::from_secs(60);

#[derive(clap::Args, Debug)]
pub struct Args {
    /// TCP port to listen on (0 picks a free one; the address is printed).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to bind. Loopback by default: the page is meant for the physician's own machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
}

/// Shared state: the computation slots and the time limits.
#[derive(Clone)]
pub struct AppState {
    slots: Arc<Semaphore>,
    queue_timeout: Duration,
    compute_timeout: Duration,
}

impl Default for AppState {
    fn default() -> Self {
        AppState {
            slots: Arc::new(Semaphore::new(MAX_CONCURRENT)),
            queue_timeout: QUEUE_TIMEOUT,
            compute_timeout: COMPUTE_TIMEOUT,
        }
    }
}

/// The application: API routes, the embedded page, limits and panic catching.
pub fn router() -> Router {
    with_layers(routes(), AppState::default())
}

/// The body limit and the panic catcher around `routes`.
fn with_layers(routes: Router<AppState>, state: AppState) -> Router {
    routes
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(CatchPanicLayer::custom(panic_response))
        .with_state(state)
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
        .route("/api", any(|| async { api_not_found() }))
        .route("/api/{*rest}", any(|| async { api_not_found() }))
        .fallback(static_asset)
}

fn method_not_allowed() -> ApiError {
    ApiError::status(
        StatusCode::METHOD_NOT_ALLOWED,
        "method not allowed: use GET for /api/presets and POST with a JSON body for \
         /api/simulate, /api/recommend and /api/fit",
    )
}

fn api_not_found() -> ApiError {
    ApiError::status(
        StatusCode::NOT_FOUND,
        "no such API endpoint; the API has GET /api/presets, POST /api/simulate, POST \
         /api/recommend and POST /api/fit",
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

/// Run `f` on a blocking thread once a computation slot is free, with a timeout.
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
    let task = tokio::task::spawn_blocking(move || {
        let _permit = permit; // released when the computation ends, even after a timeout
        f()
    });
    match tokio::time::timeout(state.compute_timeout, task).await {
        Err(_) => Err(ApiError::status(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "the computation took longer than {:.1} s; ask for fewer days or a simpler setup",
                state.compute_timeout.as_secs_f64()
            ),
        )),
        Ok(Err(_join)) => Err(ApiError::status(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal error during the computation (a bug in hpa; please report it with the \
             request)",
        )),
        Ok(Ok(r)) => r,
    }
}

async fn simulate_handler(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<simulate::SimulateResponse>, ApiError> {
    let req: simulate::SimulateRequest = error::parse_json(body)?;
    compute(&state, move || simulate::simulate(&req))
        .await
        .map(Json)
}

async fn fit_handler(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let req: fit::FitRequest = error::parse_json(body)?;
    compute(&state, move || fit::fit_patient(&req))
        .await
        .map(Json)
}

async fn recommend_handler(
    State(state): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<recommend::RecommendResponse>, ApiError> {
    let req: recommend::RecommendRequest = error::parse_json(body)?;
    compute(&state, move || recommend::recommend(&req))
        .await
        .map(Json)
}

/// Whether a `Host` header names this machine's loopback (`localhost`, `127.x.x.x`, `[::1]`,
/// any port). A server on loopback answers only those, so a web page elsewhere cannot reach it by
/// DNS rebinding (pointing its own host name at 127.0.0.1). No header (HTTP/1.0) is allowed.
pub fn loopback_host(host: Option<&str>) -> bool {
    let Some(host) = host else { return true };
    let name = if let Some(rest) = host.strip_prefix('[') {
        rest.split(']').next().unwrap_or_default()
    } else {
        host.rsplit_once(':').map_or(host, |(h, port)| {
            if port.chars().all(|c| c.is_ascii_digit()) {
                h
            } else {
                host
            }
        })
    };
    name.eq_ignore_ascii_case("localhost")
        || name.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

async fn loopback_host_only(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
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

/// Bind and serve until Ctrl-C or SIGTERM.
pub fn run(a: Args) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(MAX_CONCURRENT + 2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    rt.block_on(async move {
        let addr = SocketAddr::new(a.bind, a.port);
        let listener = tokio::net::TcpListener::bind(addr).await.with_context(|| {
            format!("cannot listen on {addr}: is the port in use? try another --port")
        })?;
        let local = listener
            .local_addr()
            .context("cannot read the bound address")?;
        let shutdown = shutdown_signal()?;
        if !a.bind.is_loopback() {
            eprintln!(
                "hpa: warning: listening on {} (not loopback): anyone who can reach this \
                 machine can use the assistant",
                a.bind
            );
        }
        println!("hpa: serving the assistant on http://{local}/ (Ctrl-C to stop)");
        use std::io::Write;
        std::io::stdout().flush().ok();
        let app = if a.bind.is_loopback() {
            router().layer(axum::middleware::from_fn(loopback_host_only))
        } else {
            router()
        };
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown)
            .await
            .context("server error")
    })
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
mod tests;
