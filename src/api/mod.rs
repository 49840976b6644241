//! The operator API: HTTP + websocket (axum) over the persistent [`store`](crate::store) and the
//! gateway's [`MissionControl`], and the dashboard at `/`.
//!
//! - [`router`] builds the axum [`Router`] from the route table ([`routes::table`]), which the
//!   OpenAPI document ([`openapi::document`]) is generated from as well.
//! - [`serve`] serves a router on a listener until a shutdown future completes, with the
//!   connection cap and the header, idle and body timeouts of [`http`].
//! - [`start`] / [`run`] are what `skyhook serve` and `skyhook demo` call: open the store in
//!   `api.data_dir`, resolve the token, bind `api.bind`, record missions, serve.
//!
//! Errors are one [`ApiError`] type answering `{"error": {"code", "message", "field"}}`;
//! authentication is [`auth`]; the telemetry websocket is [`ws`]. Blocking work (SQLite, the
//! planner, the direct SOCP) runs off the async threads; the planner runs on its own thread pool
//! with one core left free, one planner step at a time, so planning never starves the control
//! loop. Plans are [`jobs`]: queued, run in turns, cancelled, recorded.
//!
//! ```no_run
//! # async fn demo(control: std::sync::Arc<dyn skyhook::gateway::mission::MissionControl>)
//! # -> Result<(), skyhook::api::RunError> {
//! let config = std::sync::Arc::new(skyhook::config::Config::load("config/default.toml").unwrap());
//! skyhook::api::run(config, control, skyhook::api::shutdown_signal()).await
//! # }
//! ```

pub mod assets;
pub mod auth;
pub mod error;
pub mod extract;
pub mod http;
pub mod jobs;
pub mod openapi;
pub mod routes;
pub mod whole;
pub mod ws;

pub use auth::{Access, Auth, AuthError, Caller, generate_token, hash_token};
pub use error::{ApiError, ErrorCode};

use crate::config::Config;
use crate::gateway::clock::{Clock, WallClock};
use crate::gateway::mission::MissionControl;
use crate::mechanics::Payload;
use crate::planning::Planner;
use crate::store::{Store, StoreError};
use axum::Router;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::Method;
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::MethodRouter;
use std::collections::BTreeMap;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::trace::TraceLayer;

/// Why the API server could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The token from the environment is unusable.
    #[error(transparent)]
    Auth(#[from] AuthError),
    /// The store could not be opened.
    #[error("store: {0}")]
    Store(#[from] StoreError),
    /// The address could not be bound.
    #[error("cannot listen on {addr} (api.bind): {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The operating system's error.
        source: io::Error,
    },
    /// The planner's thread pool could not be created.
    #[error("cannot start the planning threads: {0}")]
    Threads(String),
    /// Serving failed.
    #[error("serving: {0}")]
    Serve(#[from] io::Error),
    /// The OpenAPI document could not be built.
    #[error("OpenAPI document: {0}")]
    OpenApi(#[from] openapi::OpenApiError),
    /// A server task panicked.
    #[error("server task failed: {0}")]
    Task(String),
}

/// Everything a request handler needs; cheap to clone.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Shared>,
}

struct Shared {
    config: Arc<Config>,
    store: Store,
    control: Arc<dyn MissionControl>,
    auth: Auth,
    clock: Arc<dyn Clock>,
    planner: Planner,
    payload: Payload,
    planning_pool: rayon::ThreadPool,
    jobs: jobs::Jobs,
    hub: ws::Hub,
    openapi: Bytes,
}

impl std::fmt::Debug for AppState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AppState")
            .field("store", &self.inner.store)
            .field("auth", &self.inner.auth)
            .finish_non_exhaustive()
    }
}

impl AppState {
    /// The state for a validated `config`, with the wall clock.
    pub fn new(
        config: Arc<Config>,
        store: Store,
        control: Arc<dyn MissionControl>,
        auth: Auth,
    ) -> Result<AppState, RunError> {
        AppState::with_clock(config, store, control, auth, Arc::new(WallClock::new()))
    }

    /// The state with `clock` for the stored timestamps.
    pub fn with_clock(
        config: Arc<Config>,
        store: Store,
        control: Arc<dyn MissionControl>,
        auth: Auth,
        clock: Arc<dyn Clock>,
    ) -> Result<AppState, RunError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let planning_pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cores.saturating_sub(1).max(1))
            .thread_name(|i| format!("skyhook-plan-{i}"))
            .build()
            .map_err(|e| RunError::Threads(e.to_string()))?;
        let openapi = Bytes::from(openapi::document(&config)?.to_string());
        let jobs = jobs::Jobs::new(config.api.max_queued_plans);
        Ok(AppState {
            inner: Arc::new(Shared {
                planner: Planner::new(&config),
                payload: Payload::from_config(&config.payload),
                config,
                store,
                control,
                auth,
                clock,
                planning_pool,
                jobs,
                hub: ws::Hub::new(),
                openapi,
            }),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.inner.store
    }

    /// The gateway's mission interface.
    pub fn control(&self) -> &Arc<dyn MissionControl> {
        &self.inner.control
    }

    /// The authentication policy.
    pub fn auth(&self) -> &Auth {
        &self.inner.auth
    }

    /// The payload model of the configuration.
    pub fn payload(&self) -> &Payload {
        &self.inner.payload
    }

    /// Telemetry websocket clients connected now.
    pub fn telemetry_clients(&self) -> usize {
        self.inner.hub.clients()
    }

    /// Ends every telemetry stream and the mission recorder (part of shutting down).
    pub fn stop(&self) {
        self.inner.hub.stop();
    }

    /// Now, in milliseconds since 1970 (from the state's clock).
    pub fn now_unix_ms(&self) -> u64 {
        self.inner.clock.unix_us() / 1000
    }

    pub(crate) fn hub(&self) -> &ws::Hub {
        &self.inner.hub
    }

    /// The OpenAPI document of this configuration as JSON bytes (built with the state).
    pub fn openapi_json(&self) -> Bytes {
        self.inner.openapi.clone()
    }

    /// The plan jobs queued or running.
    pub fn jobs(&self) -> &jobs::Jobs {
        &self.inner.jobs
    }

    /// Spawns the task that records the gateway's missions in the store until [`Self::stop`].
    pub fn spawn_recorder(&self) -> JoinHandle<()> {
        let clock = self.inner.clock.clone();
        tokio::spawn(self.store().clone().record_missions(
            self.control().subscribe(),
            self.hub().stop_signal(),
            move || clock.unix_us() / 1000,
        ))
    }
}

/// Checks the request against the route's access class before the handler runs.
async fn guard(state: AppState, access: Access, req: Request, next: Next) -> Response {
    let (mut parts, body) = req.into_parts();
    match state.auth().check(access, &parts) {
        Ok(caller) => {
            parts.extensions.insert(caller);
            next.run(Request::from_parts(parts, body)).await
        }
        Err(e) => e.into_response(),
    }
}

/// Records a mutating request in the audit trail with its actor, client, request, small body
/// and outcome, after the handler (or the guard's refusal) answered.
async fn audit_layer(state: AppState, req: Request, next: Next) -> Response {
    let (parts, body) = req.into_parts();
    let actor = state.auth().actor(&parts);
    let client = parts
        .extensions
        .get::<axum::extract::ConnectInfo<SocketAddr>>()
        .map_or("unknown".to_string(), |c| c.0.to_string());
    let request = format!(
        "{} {}",
        parts.method,
        parts.uri.path_and_query().map_or("", |p| p.as_str())
    );
    let (response, note) = match audit_body(&parts, body).await {
        Ok((body, note)) => (next.run(Request::from_parts(parts, body)).await, note),
        Err((e, note)) => (e.into_response(), Some(note)),
    };
    let outcome = response
        .extensions()
        .get::<error::ErrorNote>()
        .map_or("ok".to_string(), |n| n.0.clone());
    let entry = crate::audit::AuditEntry {
        time_ms: state.now_unix_ms(),
        actor,
        client,
        request,
        body: note,
        status: response.status().as_u16(),
        outcome,
    };
    crate::audit::record(state.store(), entry).await;
    response
}

/// The body of a request for its audit record: read whole when it declares a length of at most
/// [`crate::audit::MAX_AUDIT_BODY_BYTES`] (and passed on as read), else passed on untouched and
/// noted by its declared length.
async fn audit_body(
    parts: &axum::http::request::Parts,
    body: axum::body::Body,
) -> Result<(axum::body::Body, Option<String>), (ApiError, String)> {
    let declared = parts
        .headers
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok()?.parse::<usize>().ok());
    match declared {
        Some(0) => Ok((body, None)),
        Some(n) if n <= crate::audit::MAX_AUDIT_BODY_BYTES => {
            match axum::body::to_bytes(body, crate::audit::MAX_AUDIT_BODY_BYTES).await {
                Ok(bytes) => {
                    let note = crate::audit::body_note(&bytes);
                    Ok((axum::body::Body::from(bytes), note))
                }
                // The client broke off, or the body deadline passed: answered here as the
                // handler's extractor would have.
                Err(e) => Err((extract::unreadable_body(&e), format!("<{n} bytes, unread>"))),
            }
        }
        Some(n) => Ok((body, Some(format!("<{n} bytes>")))),
        None => Ok((body, Some("<body of undeclared length>".into()))),
    }
}

/// `Content-Security-Policy` of the API's own answers (JSON, not a page): nothing may load,
/// nothing may frame it.
pub const API_CONTENT_SECURITY_POLICY: &str = "default-src 'none'; frame-ancestors 'none'";

/// Adds the headers every answer carries: `X-Content-Type-Options: nosniff`,
/// `Referrer-Policy: no-referrer`, `X-Frame-Options: DENY`, and [`API_CONTENT_SECURITY_POLICY`]
/// unless the answer set its own (the dashboard's files, [`assets::CONTENT_SECURITY_POLICY`]).
async fn security_headers(mut response: Response) -> Response {
    use axum::http::{HeaderValue, header};
    let h = response.headers_mut();
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.entry(header::CONTENT_SECURITY_POLICY)
        .or_insert(HeaderValue::from_static(API_CONTENT_SECURITY_POLICY));
    response
}

async fn no_route(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        ErrorCode::NotFound,
        format!("no route {method} {}", uri.path()),
    )
}

async fn method_not_allowed(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        ErrorCode::MethodNotAllowed,
        format!("{} does not take {method}", uri.path()),
    )
}

fn panic_response(panic: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let detail = panic
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| panic.downcast_ref::<&str>().copied())
        .unwrap_or("(no message)");
    ApiError::internal(format!("handler panicked: {detail}")).into_response()
}

/// The API's router: every route of [`routes::table`] behind its access check, the JSON 404 and
/// 405 answers, the body limit, panic catching and request tracing.
pub fn router(state: AppState) -> Router {
    let mut by_path: BTreeMap<&'static str, MethodRouter<AppState>> = BTreeMap::new();
    for route in routes::table() {
        let mut handler = (route.handler)();
        let access = route.access;
        if access.needs_token() {
            handler = handler.route_layer(middleware::from_fn_with_state(
                state.clone(),
                move |State(s): State<AppState>, req: Request, next: Next| {
                    guard(s, access, req, next)
                },
            ));
        }
        if route.method != Method::GET {
            handler = handler.route_layer(middleware::from_fn_with_state(
                state.clone(),
                |State(s): State<AppState>, req: Request, next: Next| audit_layer(s, req, next),
            ));
        }
        let merged = match by_path.remove(route.path) {
            Some(existing) => existing.merge(handler),
            None => handler,
        };
        by_path.insert(route.path, merged);
    }
    let mut router = Router::new();
    for (path, handler) in by_path {
        router = router.route(path, handler);
    }
    let max_body = state.config().api.max_body_bytes;
    router
        .fallback(no_route)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(max_body))
        .layer(CatchPanicLayer::custom(panic_response))
        .layer(middleware::map_response(security_headers))
        .layer(TraceLayer::new_for_http())
        .with_state(state)
}

/// Serves [`router`]`(state)` on `listener` with the connection limits and timeouts of
/// `api` ([`http::ConnectionLimits`]) until `shutdown` completes, then stops the telemetry
/// streams and waits for the open requests to finish.
pub async fn serve(
    listener: TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    let limits = http::ConnectionLimits::from_config(&state.config().api);
    let app = router(state.clone());
    let stopping = state.clone();
    http::serve_with_limits(listener, app, limits, async move {
        shutdown.await;
        stopping.stop();
    })
    .await
}

/// A running API server (see [`start`]).
pub struct Server {
    addr: SocketAddr,
    state: AppState,
    stop: Option<oneshot::Sender<()>>,
    server: JoinHandle<io::Result<()>>,
    recorder: JoinHandle<()>,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl Server {
    /// The address it listens on (useful with port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Its state.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Stops serving, ends the telemetry streams and the recorder, and waits for them.
    pub async fn stop(mut self) -> Result<(), RunError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        let served = (&mut self.server).await;
        self.state.stop();
        let recorded = (&mut self.recorder).await;
        served.map_err(|e| RunError::Task(e.to_string()))??;
        recorded.map_err(|e| RunError::Task(e.to_string()))?;
        Ok(())
    }

    /// Waits until `shutdown` completes (then stops) or the server fails.
    pub async fn run_until(mut self, shutdown: impl Future<Output = ()>) -> Result<(), RunError> {
        tokio::select! {
            () = shutdown => self.stop().await,
            served = &mut self.server => {
                self.state.stop();
                served.map_err(|e| RunError::Task(e.to_string()))??;
                Ok(())
            }
        }
    }
}

/// Starts the API for `config` with the gateway's `control`: resolves the token (`api.token` or
/// the variable named by `api.token_env`), opens the store in `api.data_dir` (marking missions
/// that were flying as interrupted), binds `api.bind`, starts recording missions, serves.
pub async fn start(
    config: Arc<Config>,
    control: Arc<dyn MissionControl>,
) -> Result<Server, RunError> {
    let auth = Auth::from_config(&config.api)?;
    let clock: Arc<dyn Clock> = Arc::new(WallClock::new());
    let dir = config.api.data_dir.clone();
    let now_ms = clock.unix_us() / 1000;
    let store = tokio::task::spawn_blocking(move || Store::open(dir, now_ms))
        .await
        .map_err(|e| RunError::Task(e.to_string()))??;
    let addr = config.api.bind;
    let listener = TcpListener::bind(addr)
        .await
        .map_err(|source| RunError::Bind { addr, source })?;
    let addr = listener.local_addr()?;
    let state = AppState::with_clock(config, store, control, auth, clock)?;
    let recorder = state.spawn_recorder();
    let (stop_tx, stop_rx) = oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, state.clone(), async move {
        let _ = stop_rx.await;
    }));
    let auth = state.auth();
    if !auth.token_configured() {
        tracing::warn!(
            "no API token configured (api.token or ${}): every endpoint that needs one answers 401",
            state.config().api.token_env
        );
    }
    tracing::info!(%addr, store = %state.store().path().display(), "operator API listening");
    Ok(Server {
        addr,
        state,
        stop: Some(stop_tx),
        server,
        recorder,
    })
}

/// [`start`]s the API and serves until `shutdown` completes (e.g. [`shutdown_signal`]).
pub async fn run(
    config: Arc<Config>,
    control: Arc<dyn MissionControl>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RunError> {
    start(config, control).await?.run_until(shutdown).await
}

/// The signals that stop `skyhook serve` and `skyhook demo`: Ctrl-C (SIGINT) and, on Unix,
/// SIGTERM and SIGHUP. Registered when created, so a signal that arrives before anyone waits is
/// kept (and no longer kills the process before its simulator and store are shut down).
#[derive(Debug)]
pub struct StopSignals {
    #[cfg(unix)]
    unix: [(tokio::signal::unix::Signal, &'static str); 3],
}

impl StopSignals {
    /// Registers the handlers (inside a tokio runtime).
    pub fn register() -> io::Result<StopSignals> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            Ok(StopSignals {
                unix: [
                    (signal(SignalKind::interrupt())?, "SIGINT"),
                    (signal(SignalKind::terminate())?, "SIGTERM"),
                    (signal(SignalKind::hangup())?, "SIGHUP"),
                ],
            })
        }
        #[cfg(not(unix))]
        Ok(StopSignals {})
    }

    /// Completes with the name of the first signal received.
    pub async fn wait(&mut self) -> &'static str {
        #[cfg(unix)]
        {
            let [(int, a), (term, b), (hup, c)] = &mut self.unix;
            tokio::select! {
                _ = int.recv() => a,
                _ = term.recv() => b,
                _ = hup.recv() => c,
            }
        }
        #[cfg(not(unix))]
        {
            match tokio::signal::ctrl_c().await {
                Ok(()) => "Ctrl-C",
                Err(_) => std::future::pending().await,
            }
        }
    }
}

/// Completes on Ctrl-C (SIGINT) or, on Unix, SIGTERM or SIGHUP (see [`StopSignals`]); never,
/// if the handlers cannot be installed.
pub async fn shutdown_signal() {
    match StopSignals::register() {
        Ok(mut signals) => {
            signals.wait().await;
        }
        Err(e) => {
            tracing::warn!("cannot install the signal handlers: {e}");
            std::future::pending::<()>().await;
        }
    }
}
