//! Connections: accept on a std `TcpListener`, one thread per connection, one request per
//! connection (`Connection: close`), requests parsed by `httparse` (the parser hyper uses).
//!
//! Why not a server crate's connection handling: the first version used `tiny_http` 0.12, and
//! headless Chromium loading the page left some thumbnail requests unanswered for good (seen in
//! 2 of 4 cold page loads, Chromium's net log showing the request sent on a fresh socket and no
//! byte back). tiny_http hands each connection to a task pool whose "is a thread idle" check can
//! queue a new connection behind threads that a browser's idle keep-alive sockets hold open, so
//! that connection is never read. A thread per connection and no keep-alive has no such state:
//! every accepted socket is read at once, and loopback connections cost nothing to reopen.
//!
//! Under load and abuse (issue 28): at most [`MAX_CONNECTIONS`] are served at once and the rest
//! answered 503 by one rejecting thread (so a client that never reads its 503 cannot stall the
//! accept loop); a request must arrive whole within [`REQUEST_DEADLINE`] (a client sending a byte
//! a second is answered 408 and its thread freed, so slow clients cannot hold every slot);
//! bodies over the server's limit are answered 413 before they are read; a client that goes
//! away mid-reply only ends its own thread.
//!
//! Both pages (`homer prompt`, `homer view`) are served through this module: [`serve`] runs the
//! accept loop, [`answer`] turns a route's result into a reply (a panicking handler becomes a 500)
//! and [`Hosts`] is the DNS-rebinding guard, so the two servers follow the same rules.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use super::http::{ApiError, Reply};

/// Most bytes of request line plus headers.
const MAX_HEAD: usize = 32 * 1024;
/// Connections served at once; more are answered 503 at once.
const MAX_CONNECTIONS: usize = 64;
/// Rejected connections waiting for their 503; beyond this they are closed unanswered.
const MAX_REJECTS_QUEUED: usize = 256;
/// The longest a client may take to send its whole request (head and body), by default.
pub const REQUEST_DEADLINE: Duration = Duration::from_secs(10);

/// One parsed request.
pub struct Request {
    pub method: String,
    /// The request target as sent (path and query, still percent-encoded).
    pub target: String,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Request {
    /// The first header called `name` (case-insensitive).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// Host names a page may be reached by: the bound address (and `localhost:PORT` on the loopback).
/// A page on another site that resolves its own name to 127.0.0.1 sends its own name as `Host`,
/// so checking it keeps such pages out (DNS rebinding). Empty, any host passes: a server bound to
/// all interfaces cannot know every name it is reached by.
pub struct Hosts(Vec<String>);

impl Hosts {
    pub fn for_addr(addr: SocketAddr) -> Self {
        if addr.ip().is_unspecified() {
            return Self(Vec::new());
        }
        let mut h = vec![format!("{addr}")];
        if addr.ip().is_loopback() {
            h.push(format!("localhost:{}", addr.port()));
        }
        Self(h)
    }

    /// 403 for a `Host` header that names another address, 400 for none.
    pub fn check(&self, request: &Request) -> Result<(), ApiError> {
        if self.0.is_empty() {
            return Ok(());
        }
        match request.header("Host").map(str::to_ascii_lowercase) {
            Some(h) if self.0.contains(&h) => Ok(()),
            Some(h) => Err(ApiError::new(
                403,
                format!("Host `{h}` is not this server's address ({})", self.0[0]),
            )),
            None => Err(ApiError::bad_request("missing Host header")),
        }
    }
}

/// Runs `route` for `request` and turns its outcome into a reply: an error becomes its status and
/// `{"error": message}`, a panic a 500 (the server goes on); 5xx are logged as warnings.
pub fn answer(request: &Request, route: impl FnOnce(&Request) -> Result<Reply, ApiError>) -> Reply {
    let start = Instant::now();
    let reply = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| route(request)))
        .unwrap_or_else(|_| Err(ApiError::internal("internal error (see the server's log)")));
    let (method, url) = (&request.method, &request.target);
    let reply = match reply {
        Ok(r) => r,
        Err(e) => {
            if e.status >= 500 {
                tracing::warn!("{method} {url}: {}", e.message);
            } else {
                tracing::debug!("{method} {url}: {}", e.message);
            }
            Reply::error(&e)
        }
    };
    tracing::debug!(
        "{method} {url} → {} in {:.1} ms",
        reply.status,
        start.elapsed().as_secs_f64() * 1e3
    );
    reply
}

/// Serves `handle` on `bound` until `stop` is set, inside a thread scope of its own (for a server
/// with no other threads; `homer prompt`'s, with its job thread, calls [`accept_loop`] itself).
pub fn serve<H>(bound: &Bound, max_body: usize, deadline: Duration, stop: &AtomicBool, handle: &H)
where
    H: Fn(Request) -> Reply + Sync,
{
    let live = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        accept_loop(scope, bound, max_body, deadline, stop, &live, handle);
    });
}

/// A bound listening socket.
pub struct Bound {
    pub listener: TcpListener,
    pub addr: SocketAddr,
}

impl Bound {
    pub fn bind(addr: &str) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        // Non-blocking accept, so the loop can notice `stop`.
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        Ok(Self { listener, addr })
    }
}

/// Accepts connections until `stop` is set, handling each on its own scoped thread with
/// `handle` (which turns a request into a reply). Returns when every connection has ended.
pub fn accept_loop<'scope, 'env, H>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    bound: &'env Bound,
    max_body: usize,
    deadline: Duration,
    stop: &'env AtomicBool,
    live: &'env AtomicUsize,
    handle: &'env H,
) where
    H: Fn(Request) -> Reply + Sync,
{
    let (reject, rejected) = std::sync::mpsc::sync_channel::<TcpStream>(MAX_REJECTS_QUEUED);
    scope.spawn(move || {
        // Ends when the accept loop drops `reject`.
        for stream in rejected {
            // A short drain: this thread answers every rejected client in turn.
            let _ = stream
                .set_nonblocking(false)
                .and_then(|()| stream.set_write_timeout(Some(Duration::from_millis(500))));
            let busy = Reply::error(&ApiError::new(
                503,
                format!("busy: {MAX_CONNECTIONS} requests in progress; try again"),
            ));
            if let Ok(stream) = write_reply(stream, &busy) {
                drain(stream, Duration::from_millis(100));
            }
        }
    });
    while !stop.load(Ordering::Relaxed) {
        match bound.listener.accept() {
            Ok((stream, _)) => {
                if live.fetch_add(1, Ordering::SeqCst) >= MAX_CONNECTIONS {
                    live.fetch_sub(1, Ordering::SeqCst);
                    // A full queue: closing unanswered is all that is left to do.
                    let _ = reject.try_send(stream);
                    continue;
                }
                scope.spawn(move || {
                    let answered = serve_connection(stream, max_body, deadline, handle);
                    // The slot is free once the reply is out: a client that opens its next
                    // connection before it closes this one must not find the server full.
                    live.fetch_sub(1, Ordering::SeqCst);
                    if let Some(stream) = answered {
                        drain(stream, Duration::from_secs(2));
                    }
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                tracing::warn!("accepting a connection: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn serve_connection<H: Fn(Request) -> Reply>(
    stream: TcpStream,
    max_body: usize,
    deadline: Duration,
    handle: &H,
) -> Option<TcpStream> {
    // Accepted sockets can inherit non-blocking mode on some platforms.
    let setup = stream
        .set_nonblocking(false)
        .and_then(|()| stream.set_read_timeout(Some(Duration::from_secs(30))))
        .and_then(|()| stream.set_write_timeout(Some(Duration::from_secs(60))))
        // Header and body go out in one write, but no Nagle delay either way.
        .and_then(|()| stream.set_nodelay(true));
    if let Err(e) = setup {
        tracing::debug!("setting up a connection: {e}");
        return None;
    }
    let mut stream = stream;
    let reply = match read_request(&mut stream, max_body, deadline) {
        Ok(request) => handle(request),
        Err(e) => Reply::error(&e),
    };
    write_reply(stream, &reply)
        .map_err(|e| tracing::debug!("writing a reply: {e}"))
        .ok()
}

/// Reads and parses one request: head up to [`MAX_HEAD`], body by `Content-Length` up to
/// `max_body`, the whole within `allowed`.
fn read_request(
    stream: &mut TcpStream,
    max_body: usize,
    allowed: Duration,
) -> Result<Request, ApiError> {
    let deadline = Instant::now() + allowed;
    let late = || {
        ApiError::new(
            408,
            format!(
                "the request did not arrive within {:.1} s",
                allowed.as_secs_f64()
            ),
        )
    };
    let io = |e: std::io::Error| {
        if matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ) && Instant::now() >= deadline
        {
            late()
        } else {
            ApiError::bad_request(format!("reading the request: {e}"))
        }
    };
    // Each read may wait only for what is left of the deadline (a per-read timeout alone lets
    // a byte a second go on for ever).
    let time_left = |stream: &TcpStream| -> Result<(), ApiError> {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(late());
        }
        stream.set_read_timeout(Some(left)).map_err(io)
    };
    let mut buf = Vec::with_capacity(4096);
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
        if buf.len() > MAX_HEAD {
            return Err(ApiError::new(431, "request headers too large"));
        }
        time_left(stream)?;
        let n = stream.read(&mut chunk).map_err(io)?;
        if n == 0 {
            return Err(ApiError::bad_request(
                "connection closed before the request ended",
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
    };
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut parsed = httparse::Request::new(&mut headers);
    match parsed.parse(&buf[..head_end]) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) => return Err(ApiError::bad_request("incomplete request")),
        Err(e) => return Err(ApiError::bad_request(format!("malformed request: {e}"))),
    }
    let method = parsed.method.unwrap_or("").to_string();
    let target = parsed.path.unwrap_or("").to_string();
    let headers: Vec<(String, String)> = parsed
        .headers
        .iter()
        .map(|h| {
            (
                h.name.to_string(),
                String::from_utf8_lossy(h.value).trim().to_string(),
            )
        })
        .collect();
    let find = |name: &str| {
        headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    };
    if find("Transfer-Encoding").is_some() {
        return Err(ApiError::new(
            411,
            "chunked request bodies are not accepted: send Content-Length",
        ));
    }
    let length: usize = match find("Content-Length") {
        None => 0,
        Some(v) => v
            .parse()
            .map_err(|_| ApiError::bad_request(format!("bad Content-Length `{v}`")))?,
    };
    if length > max_body {
        return Err(ApiError::new(
            413,
            format!("request body of {length} bytes is over the limit of {max_body} bytes"),
        ));
    }
    let mut body = buf[head_end..].to_vec();
    if body.len() < length {
        let mut rest = vec![0u8; length - body.len()];
        let mut got = 0;
        while got < rest.len() {
            time_left(stream)?;
            match stream.read(&mut rest[got..]).map_err(io)? {
                0 => {
                    return Err(ApiError::bad_request(
                        "connection closed before the request body ended",
                    ));
                }
                n => got += n,
            }
        }
        body.extend_from_slice(&rest);
    }
    body.truncate(length);
    Ok(Request {
        method,
        target,
        headers,
        body,
    })
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        202 => "Accepted",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Payload Too Large",
        415 => "Unsupported Media Type",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "",
    }
}

/// Writes `reply` and half-closes; the caller then [`drain`]s what the client still sends.
fn write_reply(mut stream: TcpStream, reply: &Reply) -> std::io::Result<TcpStream> {
    let mut out = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\n\r\n",
        reply.status,
        reason(reply.status),
        reply.content_type,
        reply.body.len()
    )
    .into_bytes();
    out.extend_from_slice(&reply.body);
    stream.write_all(&out)?;
    stream.flush()?;
    let _ = stream.shutdown(std::net::Shutdown::Write);
    Ok(stream)
}

/// Lets the client finish for up to `time`: closing with unread input would reset the
/// connection and could lose the reply.
fn drain(mut stream: TcpStream, time: Duration) {
    let mut sink = [0u8; 1024];
    let _ = stream.set_read_timeout(Some(time));
    let until = Instant::now() + time;
    while Instant::now() < until && matches!(stream.read(&mut sink), Ok(n) if n > 0) {}
}
