//! The HTTP/1.1 server under the API: the accept loop with a connection cap, and per connection
//! the header, idle, body and stalled-response timeouts, graceful shutdown, the peer address
//! for the loopback rule ([`axum::extract::ConnectInfo`]) and websocket upgrades.
//!
//! `axum::serve` has none of these limits: 20,000 idle or half-sent connections exhausted the
//! process's file descriptors ("accept error: Too many open files") and took `/api/v1/health`
//! down without a token. Here:
//!
//! - at most `api.max_connections` connections are open at once (a websocket counts until it
//!   closes); further ones wait in the kernel's listen backlog until a slot frees;
//! - a connection that has not sent a request's complete headers within `api.header_timeout_s`
//!   (from its opening, or from the first byte of its next request) is closed;
//! - a kept-alive connection with no request for `api.idle_timeout_s` is closed, and so is one
//!   whose response makes no progress for that long (its client stopped reading);
//! - a request body that has not fully arrived within `api.body_timeout_s` of its headers fails
//!   (tower-http's [`DeadlineBody`]).
//!
//! The header and idle timeouts are this module's own watchdog rather than hyper's
//! `header_read_timeout`: hyper 1.x restarts that timer as soon as a response is written
//! (`proto/h1/conn.rs`, `poll_read_head`), so it also closes idle keep-alive connections after
//! the header timeout and leaves no separate idle timeout.

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::ConnectInfo;
use axum::http::{Request, Response};
use hyper::body::Incoming;
use hyper_util::rt::TokioIo;
use std::convert::Infallible;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, watch};
use tokio::time::Instant;
use tower::ServiceExt;
use tower_http::timeout::DeadlineBody;

/// The limits the server enforces, from the `api` section of the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionLimits {
    /// Longest wait for a request's complete headers, from the connection's opening or from the
    /// first byte of the next request on a kept-alive connection (`api.header_timeout_s`).
    pub header_timeout: Duration,
    /// A kept-alive connection without a request, or a response without progress, is closed
    /// after this (`api.idle_timeout_s`).
    pub idle_timeout: Duration,
    /// Longest time for a request's whole body to arrive after its headers
    /// (`api.body_timeout_s`).
    pub body_timeout: Duration,
    /// Most connections open at once (`api.max_connections`).
    pub max_connections: usize,
}

impl ConnectionLimits {
    /// The limits of a validated configuration.
    pub fn from_config(api: &crate::config::ApiConfig) -> ConnectionLimits {
        ConnectionLimits {
            header_timeout: Duration::from_secs_f64(api.header_timeout_s),
            idle_timeout: Duration::from_secs_f64(api.idle_timeout_s),
            body_timeout: Duration::from_secs_f64(api.body_timeout_s),
            max_connections: api.max_connections,
        }
    }
}

/// Where a connection is between requests, for its watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Waiting for a request's complete headers since `since`.
    ReadingHead {
        /// The connection's opening, or the first byte of this request.
        since: Instant,
    },
    /// A handler is working on the request (its own business: no timeout here; the body has
    /// its deadline).
    Handling,
    /// The response is being written; the last write that made progress was at `progress`.
    Writing {
        /// Last progress.
        progress: Instant,
    },
    /// Kept alive with nothing in flight since `since`.
    Idle {
        /// When the last response was finished.
        since: Instant,
    },
}

/// A connection's phase, shared by its socket, its service and its watchdog.
#[derive(Debug, Clone)]
struct Watchdog(Arc<Mutex<Phase>>);

impl Watchdog {
    fn new(now: Instant) -> Watchdog {
        Watchdog(Arc::new(Mutex::new(Phase::ReadingHead { since: now })))
    }

    fn update(&self, f: impl FnOnce(Phase) -> Phase) {
        let mut phase = self.0.lock().unwrap_or_else(|p| p.into_inner());
        *phase = f(*phase);
    }

    fn phase(&self) -> Phase {
        *self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Bytes came in: a kept-alive connection starts its next request.
    fn on_read(&self, now: Instant) {
        self.update(|p| match p {
            Phase::Idle { .. } => Phase::ReadingHead { since: now },
            other => other,
        });
    }

    /// Bytes went out: a response makes progress.
    fn on_write(&self, now: Instant) {
        self.update(|p| match p {
            Phase::Writing { .. } => Phase::Writing { progress: now },
            other => other,
        });
    }

    fn request_started(&self) {
        self.update(|_| Phase::Handling);
    }

    fn response_started(&self, now: Instant) {
        self.update(|_| Phase::Writing { progress: now });
    }

    fn response_finished(&self, now: Instant) {
        self.update(|_| Phase::Idle { since: now });
    }

    /// When the connection is to be closed if nothing happens first, and why; `None` while a
    /// handler works.
    fn deadline(&self, limits: &ConnectionLimits) -> Option<(Instant, &'static str)> {
        match self.phase() {
            Phase::ReadingHead { since } => Some((
                since + limits.header_timeout,
                "no complete request headers within api.header_timeout_s",
            )),
            Phase::Handling => None,
            Phase::Writing { progress } => Some((
                progress + limits.idle_timeout,
                "response stalled for api.idle_timeout_s (the client stopped reading)",
            )),
            Phase::Idle { since } => {
                Some((since + limits.idle_timeout, "idle for api.idle_timeout_s"))
            }
        }
    }
}

/// The connection's socket: tells the watchdog about traffic, and holds the connection's slot
/// for as long as the socket lives (also after a websocket upgrade, which takes the socket).
struct WatchedIo {
    stream: TcpStream,
    watchdog: Watchdog,
    _slot: OwnedSemaphorePermit,
}

impl AsyncRead for WatchedIo {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let polled = Pin::new(&mut self.stream).poll_read(cx, buf);
        if matches!(polled, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.watchdog.on_read(Instant::now());
        }
        polled
    }
}

impl AsyncWrite for WatchedIo {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let polled = Pin::new(&mut self.stream).poll_write(cx, buf);
        if matches!(polled, Poll::Ready(Ok(n)) if n > 0) {
            self.watchdog.on_write(Instant::now());
        }
        polled
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let polled = Pin::new(&mut self.stream).poll_write_vectored(cx, bufs);
        if matches!(polled, Poll::Ready(Ok(n)) if n > 0) {
            self.watchdog.on_write(Instant::now());
        }
        polled
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// Marks the response finished when hyper drops its body (written out, or abandoned).
struct ResponseDone(Watchdog);

impl Drop for ResponseDone {
    fn drop(&mut self) {
        self.0.response_finished(Instant::now());
    }
}

/// A response body that reports its end to the watchdog.
struct WatchedBody {
    body: Body,
    _done: ResponseDone,
}

impl http_body::Body for WatchedBody {
    type Data = Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, axum::Error>>> {
        Pin::new(&mut self.body).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.body.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.body.size_hint()
    }
}

/// Serves `router` on `listener` with `limits` until `shutdown` completes; then stops accepting,
/// lets every open request finish (idle connections close at once) and returns. Websockets are
/// not waited for: their streams end with the application's own stop signal.
pub async fn serve_with_limits(
    listener: TcpListener,
    router: Router,
    limits: ConnectionLimits,
    shutdown: impl Future<Output = ()>,
) -> io::Result<()> {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let (stop_tx, stop_rx) = watch::channel(false);
    // Every connection task holds a receiver; `closed()` completes when the last one ends.
    let (open_tx, open_rx) = watch::channel(());
    tokio::pin!(shutdown);
    loop {
        let slot = tokio::select! {
            slot = slots.clone().acquire_owned() => match slot {
                Ok(slot) => slot,
                Err(_) => break,
            },
            () = &mut shutdown => break,
        };
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    accept_error(e).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let _ = stream.set_nodelay(true);
        let io = WatchedIo {
            stream,
            watchdog: Watchdog::new(Instant::now()),
            _slot: slot,
        };
        tokio::spawn(serve_connection(
            io,
            peer,
            router.clone(),
            limits,
            stop_rx.clone(),
            open_rx.clone(),
        ));
    }
    drop(listener);
    stop_tx.send_replace(true);
    drop(open_rx);
    open_tx.closed().await;
    Ok(())
}

/// What the accept loop does with an error: connection-level errors are the client's, others
/// (EMFILE when the process is out of file descriptors) pause accepting for a second, as
/// hyper 0.14 and axum do, instead of spinning.
async fn accept_error(e: io::Error) {
    if matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
    ) {
        return;
    }
    tracing::error!("accept error: {e}");
    tokio::time::sleep(Duration::from_secs(1)).await;
}

/// One connection: HTTP/1.1 with upgrades, watched until it ends, times out, or the server
/// stops (then it finishes its request and closes).
async fn serve_connection(
    io: WatchedIo,
    peer: SocketAddr,
    router: Router,
    limits: ConnectionLimits,
    mut stop: watch::Receiver<bool>,
    _open: watch::Receiver<()>,
) {
    let watchdog = io.watchdog.clone();
    let service = {
        let watchdog = watchdog.clone();
        hyper::service::service_fn(move |req: Request<Incoming>| {
            watchdog.request_started();
            let done = ResponseDone(watchdog.clone());
            let mut req = req.map(|b| Body::new(DeadlineBody::new(limits.body_timeout, b)));
            req.extensions_mut().insert(ConnectInfo(peer));
            let handled = router.clone().oneshot(req);
            let watchdog = watchdog.clone();
            async move {
                let response = handled.await?;
                watchdog.response_started(Instant::now());
                Ok::<Response<Body>, Infallible>(
                    response.map(|body| Body::new(WatchedBody { body, _done: done })),
                )
            }
        })
    };
    let conn = hyper::server::conn::http1::Builder::new()
        .keep_alive(true)
        .serve_connection(TokioIo::new(io), service)
        .with_upgrades();
    tokio::pin!(conn);
    let mut draining = false;
    loop {
        // While a handler works there is no deadline; look again after the shorter timeout.
        let recheck = Instant::now() + limits.header_timeout.min(limits.idle_timeout);
        let wake = watchdog.deadline(&limits).map_or(recheck, |(at, _)| at);
        tokio::select! {
            served = conn.as_mut() => {
                if let Err(e) = served {
                    tracing::debug!(%peer, "connection ended: {e}");
                }
                break;
            }
            () = tokio::time::sleep_until(wake) => {
                if let Some((at, why)) = watchdog.deadline(&limits)
                    && at <= Instant::now()
                {
                    tracing::debug!(%peer, why, "closing connection");
                    break;
                }
            }
            _ = stop.changed(), if !draining => {
                draining = true;
                conn.as_mut().graceful_shutdown();
            }
        }
    }
}
