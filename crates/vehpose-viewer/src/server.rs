//! The localhost server of `vehpose view`: the page at `/`, the set's index at
//! `/api/index.json` and each sample at `/api/sample/K.json`, where `K` is the sample's
//! position in the index (0-based).
//!
//! HTTP/1.1 by hyper on a tokio runtime of one thread. A request is bounded before anything
//! is allocated for it: its head must fit in [`MAX_HEAD_BYTES`] and arrive within
//! [`HEAD_TIMEOUT`]; a body is never read (GET and HEAD only; a declared body is answered
//! 413), so a `Content-Length` of 10¹⁴ costs nothing (it made tiny_http abort the process).
//! The `Host` header must name this server by IP address or as `localhost` with its port,
//! so that a web page cannot reach it through a DNS name rebound to 127.0.0.1.

use crate::{Error, Result, ViewerSet, script_json, served_page};
use bytes::Bytes;
use http_body_util::Full;
use hyper::body::Incoming;
use hyper::header::{CACHE_CONTROL, CONTENT_LENGTH, CONTENT_TYPE, HOST, HeaderValue};
use hyper::server::conn::http1;
use hyper::service::service_fn;
use hyper::{Method, Request, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Notify;

/// The largest request head (request line and headers) read, bytes.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;

/// How long a client may take to send a request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// How long one connection may stay open.
const CONNECTION_TIMEOUT: Duration = Duration::from_secs(120);

/// A bound viewer server; [`ViewerServer::serve`] answers requests until stopped.
pub struct ViewerServer {
    listener: std::net::TcpListener,
    addr: SocketAddr,
    url: String,
    stop: Arc<Notify>,
}

/// Stops a running [`ViewerServer::serve`] from another thread.
#[derive(Clone)]
pub struct ServerStopper(Arc<Notify>);

impl ServerStopper {
    /// Makes `serve` return (at once, or as soon as it starts); open connections are closed.
    pub fn stop(&self) {
        self.0.notify_one();
    }
}

/// What every connection answers from, prepared once.
struct Pages {
    page: Bytes,
    index: Bytes,
    samples: Vec<Bytes>,
    port: u16,
}

impl ViewerServer {
    /// Listens on `addr` (`host:port`; port 0 picks a free one).
    pub fn bind(addr: &str) -> Result<Self> {
        let bind_err = |e: std::io::Error| Error::Bind {
            addr: addr.to_string(),
            message: e.to_string(),
        };
        let listener = std::net::TcpListener::bind(addr).map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let local = listener.local_addr().map_err(bind_err)?;
        Ok(Self {
            listener,
            addr: local,
            url: format!("http://{local}/"),
            stop: Arc::new(Notify::new()),
        })
    }

    /// The page's address, e.g. `http://127.0.0.1:8080/`.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// A handle that stops [`ViewerServer::serve`].
    pub fn stopper(&self) -> ServerStopper {
        ServerStopper(Arc::clone(&self.stop))
    }

    /// Answers requests for `set` until [`ServerStopper::stop`] is called.
    pub fn serve(&self, set: &ViewerSet) -> Result<()> {
        let io_err = |e: std::io::Error| Error::Bind {
            addr: self.addr.to_string(),
            message: e.to_string(),
        };
        let samples = set
            .samples
            .iter()
            .map(|s| serde_json::to_vec(s).map(Bytes::from))
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| Error::Invalid(format!("a sample does not serialise: {e}")))?;
        let pages = Arc::new(Pages {
            page: Bytes::from(served_page()),
            index: Bytes::from(script_json(&set.meta)?),
            samples,
            port: self.addr.port(),
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(io_err)?;
        let listener = self.listener.try_clone().map_err(io_err)?;
        runtime.block_on(async {
            let listener = tokio::net::TcpListener::from_std(listener).map_err(io_err)?;
            loop {
                let (stream, _) = tokio::select! {
                    _ = self.stop.notified() => return Ok(()),
                    accepted = listener.accept() => match accepted {
                        Ok(c) => c,
                        // A client that went away before it was accepted.
                        Err(_) => continue,
                    },
                };
                let pages = Arc::clone(&pages);
                tokio::spawn(async move {
                    let service = service_fn(move |request| {
                        let reply = route(&request, &pages);
                        async move { Ok::<_, std::convert::Infallible>(reply) }
                    });
                    let connection = http1::Builder::new()
                        .max_buf_size(MAX_HEAD_BYTES)
                        .timer(TokioTimer::new())
                        .header_read_timeout(HEAD_TIMEOUT)
                        .serve_connection(TokioIo::new(stream), service);
                    // A client that misbehaves or goes away is not the server's failure.
                    let _ = tokio::time::timeout(CONNECTION_TIMEOUT, connection).await;
                });
            }
        })
    }
}

/// Whether `host` (a `Host` header) names this server: an IP address or `localhost`, with
/// this server's port.
fn host_is_ours(host: &str, port: u16) -> bool {
    let Some((name, p)) = host.rsplit_once(':') else {
        return false;
    };
    let name = name.trim_start_matches('[').trim_end_matches(']');
    p.parse::<u16>().ok() == Some(port)
        && (name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::IpAddr>().is_ok())
}

fn route(request: &Request<Incoming>, pages: &Pages) -> Response<Full<Bytes>> {
    let host = request
        .headers()
        .get(HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    if !host_is_ours(host, pages.port) {
        return text(
            StatusCode::FORBIDDEN,
            format!(
                "Host {host:?} is not this server (use http://127.0.0.1:{}/)",
                pages.port
            ),
        );
    }
    if request.method() != Method::GET && request.method() != Method::HEAD {
        return text(
            StatusCode::METHOD_NOT_ALLOWED,
            format!("{} is not served; use GET", request.method()),
        );
    }
    let declared = request
        .headers()
        .get(CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.trim() != "0");
    if declared
        || request
            .headers()
            .contains_key(hyper::header::TRANSFER_ENCODING)
    {
        return text(
            StatusCode::PAYLOAD_TOO_LARGE,
            "a GET carries no body".to_string(),
        );
    }
    let path = request.uri().path();
    match path {
        "/" | "/index.html" => with_type(
            pages.page.clone(),
            StatusCode::OK,
            "text/html; charset=utf-8",
        ),
        "/api/index.json" => json(pages.index.clone()),
        "/favicon.ico" => {
            let mut r = Response::new(Full::new(Bytes::new()));
            *r.status_mut() = StatusCode::NO_CONTENT;
            r
        }
        _ => match path
            .strip_prefix("/api/sample/")
            .and_then(|s| s.strip_suffix(".json"))
        {
            Some(k) => match k.parse::<usize>().ok().and_then(|k| pages.samples.get(k)) {
                Some(body) => json(body.clone()),
                None => text(
                    StatusCode::NOT_FOUND,
                    format!(
                        "no sample {k:?}: this viewer has samples 0 to {}",
                        pages.samples.len().saturating_sub(1)
                    ),
                ),
            },
            None => text(StatusCode::NOT_FOUND, format!("{path}: not found")),
        },
    }
}

fn with_type(body: Bytes, status: StatusCode, kind: &'static str) -> Response<Full<Bytes>> {
    let mut r = Response::new(Full::new(body));
    *r.status_mut() = status;
    let h = r.headers_mut();
    h.insert(CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

fn json(body: Bytes) -> Response<Full<Bytes>> {
    with_type(body, StatusCode::OK, "application/json")
}

fn text(status: StatusCode, message: String) -> Response<Full<Bytes>> {
    with_type(Bytes::from(message), status, "text/plain; charset=utf-8")
}

#[cfg(test)]
mod tests {
    use super::host_is_ours;

    #[test]
    fn only_this_servers_address_is_its_host() {
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "[::1]:8080",
            "192.168.1.5:8080",
        ] {
            assert!(host_is_ours(ok, 8080), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.1:8081",
            "127.0.0.1",
            "",
            "localhost",
        ] {
            assert!(!host_is_ours(bad, 8080), "{bad}");
        }
    }
}
