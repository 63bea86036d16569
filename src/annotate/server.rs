//! The HTTP/1.1 side of `mpeds annotate`: hyper's server on a tokio runtime.
//!
//! hyper parses; this module bounds. The header section may be 16 KB (more: hyper's
//! 431) and must arrive within [`REQUEST_DEADLINE`] (hyper's header timeout, which
//! also ends a keep-alive connection left idle that long); a body may be 64 KB,
//! declared by Content-Length (any Transfer-Encoding is a 400), and must arrive
//! within the same deadline after its head (else 408). At most [`MAX_CONNECTIONS`]
//! are open at once; more get a 503 rather than a queue. Connections are kept alive
//! between requests; one older than [`CONNECTION_LIMIT`] ends once the request in
//! flight is answered.
//!
//! The routes themselves are synchronous code (`super::route`): each request runs
//! on tokio's blocking pool, where the journal's fsync may take milliseconds without
//! stalling a worker that other connections need.

use std::convert::Infallible;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use http_body_util::{BodyExt, Full, Limited};
use hyper::body::{Body, Bytes, Incoming};
use hyper::header::{HeaderValue, CONNECTION, CONTENT_TYPE, TRANSFER_ENCODING};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::StatusCode;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::auth::parse_query;

pub const MAX_HEAD: usize = 16 * 1024;
pub const MAX_BODY: usize = 64 * 1024;
/// A client gets this long to send a request's header section, and as long again
/// for its body, so a slow one cannot hold a connection by trickling bytes.
pub const REQUEST_DEADLINE: Duration = Duration::from_secs(10);
/// Connections served at once: a browser keeps a few open per page, and each costs
/// a task, not a thread.
pub const MAX_CONNECTIONS: usize = 256;
/// A backstop against a client that reads its responses too slowly to be cut by
/// the request deadline: the browser simply opens a new connection.
const CONNECTION_LIMIT: Duration = Duration::from_secs(600);
/// After a connection is closed, what the client still sends is read and dropped
/// for this long (at most): closing a socket with unread bytes resets it, and the
/// reset can destroy the 400 or 431 before the client has read it.
const LINGER: Duration = Duration::from_secs(2);
/// 503s being written at once; a flood past it is closed without a reply, so it
/// cannot use up the file descriptors the listener needs.
const MAX_REFUSALS: usize = 64;

#[derive(Debug)]
pub struct Request {
    pub method: String,
    /// The path without the query string, exactly as sent (never percent-decoded:
    /// it is only compared with the known routes).
    pub path: String,
    /// `name=value` pairs of the query string, percent-decoded.
    pub query: Vec<(String, String)>,
    /// Header names in lower case.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Request {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    pub fn param(&self, name: &str) -> Option<&str> {
        self.query
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

pub struct Response {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
    /// Close the connection after this response (the request was refused before its
    /// body was read, so the rest of the stream cannot be trusted as a next request).
    pub close: bool,
}

impl Response {
    pub fn json(status: u16, value: &serde_json::Value) -> Response {
        Response {
            status,
            content_type: "application/json",
            body: serde_json::to_vec(value).expect("JSON serialises"),
            close: false,
        }
    }

    /// `{"error": msg}` with the given status.
    pub fn error(status: u16, msg: &str) -> Response {
        Response::json(status, &serde_json::json!({ "error": msg }))
    }

    pub fn html(body: &'static str) -> Response {
        Response {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: body.as_bytes().to_vec(),
            close: false,
        }
    }

    /// This response, then close the connection.
    pub fn closing(mut self) -> Response {
        self.close = true;
        self
    }

    fn into_hyper(self) -> hyper::Response<Full<Bytes>> {
        let mut r = hyper::Response::new(Full::new(Bytes::from(self.body)));
        *r.status_mut() = StatusCode::from_u16(self.status).unwrap_or(StatusCode::OK);
        let h = r.headers_mut();
        h.insert(CONTENT_TYPE, HeaderValue::from_static(self.content_type));
        // The page is the only document: nothing may load from elsewhere, nothing is
        // cached (answers and progress change), nothing is sniffed or framed.
        for (name, value) in SECURITY_HEADERS {
            h.insert(*name, HeaderValue::from_static(value));
        }
        if self.close {
            h.insert(CONNECTION, HeaderValue::from_static("close"));
        }
        r
    }
}

const SECURITY_HEADERS: &[(&str, &str)] = &[
    ("cache-control", "no-store"),
    ("x-content-type-options", "nosniff"),
    ("x-frame-options", "DENY"),
    ("referrer-policy", "no-referrer"),
    (
        "content-security-policy",
        "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
         connect-src 'self'; img-src data:",
    ),
];

/// Serve `listener` until the process ends, answering each request with `route`
/// (called on the blocking pool).
pub fn run<F>(listener: std::net::TcpListener, route: F) -> std::io::Result<()>
where
    F: Fn(&Request) -> Response + Send + Sync + 'static,
{
    // Two workers: the work is in the routes, on the blocking pool; the workers only
    // move bytes.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    listener.set_nonblocking(true)?;
    let listener = {
        let _in_runtime = rt.enter();
        tokio::net::TcpListener::from_std(listener)?
    };
    rt.block_on(accept(listener, Arc::new(route)));
    Ok(())
}

async fn accept<F>(listener: tokio::net::TcpListener, route: Arc<F>)
where
    F: Fn(&Request) -> Response + Send + Sync + 'static,
{
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let refusals = Arc::new(Semaphore::new(MAX_REFUSALS));
    let mut builder = http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(REQUEST_DEADLINE)
        .max_header_size(MAX_HEAD)
        // A connection buffers one head and a little more, not a pipeline of them.
        .max_buf_size(MAX_HEAD + 1024)
        // A client that shuts its side after sending (nc -N, a script) still gets its
        // reply: the answer it sent is stored either way.
        .half_close(true);
    let builder = Arc::new(builder);
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            // Out of file descriptors, or a connection reset before it was
            // accepted: wait a moment rather than spin, and carry on.
            Err(_) => {
                tokio::time::sleep(Duration::from_millis(10)).await;
                continue;
            }
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            // Refusals are bounded too: past that, a connection is just closed.
            if let Ok(refusing) = refusals.clone().try_acquire_owned() {
                tokio::spawn(async move {
                    refuse(stream).await;
                    drop(refusing);
                });
            }
            continue;
        };
        let (route, builder) = (route.clone(), builder.clone());
        tokio::spawn(async move {
            let io = TokioIo::new(Lingering {
                stream: Some(stream),
                permit: Some(permit),
            });
            let service = service_fn(move |req| handle(route.clone(), req));
            let mut conn = std::pin::pin!(builder.serve_connection(io, service));
            if tokio::time::timeout(CONNECTION_LIMIT, conn.as_mut())
                .await
                .is_err()
            {
                // Old enough: finish the request in flight (its reply says
                // Connection: close) rather than cut an answer off from its 200.
                conn.as_mut().graceful_shutdown();
                let _ = tokio::time::timeout(2 * REQUEST_DEADLINE, conn).await;
            }
        });
    }
}

async fn refuse(mut stream: TcpStream) {
    let body = br#"{"error":"too many connections"}"#;
    let head = format!(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let write = async {
        stream.write_all(head.as_bytes()).await?;
        stream.write_all(body).await?;
        stream.flush().await
    };
    if let Ok(Ok(())) = tokio::time::timeout(REQUEST_DEADLINE, write).await {
        linger(stream).await;
    }
}

/// Shut our side, then read and drop what the client still sends, for [`LINGER`] at
/// most, so the close does not reset away the last response.
async fn linger(mut stream: TcpStream) {
    let _ = stream.shutdown().await;
    let until = tokio::time::Instant::now() + LINGER;
    let mut sink = [0u8; 4096];
    while let Ok(Ok(n)) = tokio::time::timeout_at(until, stream.read(&mut sink)).await {
        if n == 0 {
            break;
        }
    }
}

/// A connection's socket and its slot: when hyper drops it, the socket lingers (in
/// its own task) and only then gives the slot back.
struct Lingering {
    stream: Option<TcpStream>,
    permit: Option<OwnedSemaphorePermit>,
}

impl Lingering {
    fn stream(&mut self) -> Pin<&mut TcpStream> {
        Pin::new(self.stream.as_mut().expect("present until dropped"))
    }
}

impl Drop for Lingering {
    fn drop(&mut self) {
        let (Some(stream), permit) = (self.stream.take(), self.permit.take()) else {
            return;
        };
        if let Ok(rt) = tokio::runtime::Handle::try_current() {
            rt.spawn(async move {
                linger(stream).await;
                drop(permit);
            });
        }
    }
}

impl AsyncRead for Lingering {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        self.get_mut().stream().poll_read(cx, buf)
    }
}

impl AsyncWrite for Lingering {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        self.get_mut().stream().poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        self.get_mut().stream().poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        self.get_mut().stream().poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        self.get_mut().stream().poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.as_ref().is_some_and(|s| s.is_write_vectored())
    }
}

async fn handle<F>(
    route: Arc<F>,
    req: hyper::Request<Incoming>,
) -> Result<hyper::Response<Full<Bytes>>, Infallible>
where
    F: Fn(&Request) -> Response + Send + Sync + 'static,
{
    let response = match read(req).await {
        Ok(req) => tokio::task::spawn_blocking(move || route(&req))
            .await
            .unwrap_or_else(|_| Response::error(500, "the request failed on the server")),
        Err(refused) => refused,
    };
    Ok(response.into_hyper())
}

/// The request as the routes see it, or the response that refuses it.
async fn read(req: hyper::Request<Incoming>) -> Result<Request, Response> {
    let bad = |why: &str| Response::error(400, why).closing();
    let (parts, body) = req.into_parts();
    // Origin form only (`/path?query`): no absolute URLs, no `*`.
    if parts.uri.scheme().is_some() || !parts.uri.path().starts_with('/') {
        return Err(bad("malformed request line"));
    }
    if parts.headers.contains_key(TRANSFER_ENCODING) {
        return Err(bad("chunked bodies are not accepted"));
    }
    // hyper has checked Content-Length (a number, one value): it is the body's size.
    if body.size_hint().lower() > MAX_BODY as u64 {
        return Err(bad("body over 64 KB"));
    }
    let mut headers = Vec::with_capacity(parts.headers.len());
    for (name, value) in &parts.headers {
        let value = std::str::from_utf8(value.as_bytes()).map_err(|_| bad("not UTF-8"))?;
        headers.push((name.as_str().to_string(), value.trim().to_string()));
    }
    let query = match parts.uri.query() {
        Some(q) => parse_query(q).map_err(bad)?,
        None => Vec::new(),
    };
    let body = match tokio::time::timeout(REQUEST_DEADLINE, Limited::new(body, MAX_BODY).collect())
        .await
    {
        Ok(Ok(collected)) => collected.to_bytes().to_vec(),
        Ok(Err(_)) => return Err(bad("body cut short")),
        Err(_) => {
            return Err(Response::error(
                408,
                &format!("the body took over {} s", REQUEST_DEADLINE.as_secs()),
            )
            .closing())
        }
    };
    Ok(Request {
        method: parts.method.as_str().to_string(),
        path: parts.uri.path().to_string(),
        query,
        headers,
        body,
    })
}
