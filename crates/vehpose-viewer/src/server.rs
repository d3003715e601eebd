//! The localhost server of `vehpose view`: the page at `/`, the set's index at
//! `/api/index.json` and each sample at `/api/sample/K.json`, where `K` is the sample's
//! position in the index (0-based).

use crate::{Error, Result, ViewerSet, script_json, served_page};
use std::sync::Arc;
use tiny_http::{Header, Method, Request, Response, Server};

/// A bound viewer server; [`ViewerServer::serve`] answers requests until stopped.
pub struct ViewerServer {
    server: Arc<Server>,
    url: String,
}

/// Stops a running [`ViewerServer::serve`] from another thread.
#[derive(Clone)]
pub struct ServerStopper(Arc<Server>);

impl ServerStopper {
    /// Makes `serve` return after the request it is answering, if any.
    pub fn stop(&self) {
        self.0.unblock();
    }
}

impl ViewerServer {
    /// Listens on `addr` (`host:port`; port 0 picks a free one).
    pub fn bind(addr: &str) -> Result<Self> {
        let server = Server::http(addr).map_err(|e| Error::Bind {
            addr: addr.to_string(),
            message: e.to_string(),
        })?;
        let url = match server.server_addr() {
            tiny_http::ListenAddr::IP(a) => format!("http://{a}/"),
            #[allow(unreachable_patterns)]
            other => format!("http://{other}/"),
        };
        Ok(Self {
            server: Arc::new(server),
            url,
        })
    }

    /// The page's address, e.g. `http://127.0.0.1:8080/`.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// A handle that stops [`ViewerServer::serve`].
    pub fn stopper(&self) -> ServerStopper {
        ServerStopper(Arc::clone(&self.server))
    }

    /// Answers requests for `set` until [`ServerStopper::stop`] is called.
    pub fn serve(&self, set: &ViewerSet) -> Result<()> {
        let page = served_page();
        let index = script_json(&set.meta)?;
        for request in self.server.incoming_requests() {
            let reply = route(&request, set, &page, &index);
            // A client that went away is not the server's failure.
            let _ = request.respond(reply);
        }
        Ok(())
    }
}

fn route(
    request: &Request,
    set: &ViewerSet,
    page: &str,
    index: &str,
) -> Response<std::io::Cursor<Vec<u8>>> {
    if *request.method() != Method::Get && *request.method() != Method::Head {
        return text(405, format!("{} is not served; use GET", request.method()));
    }
    let path = request.url().split(['?', '#']).next().unwrap_or("/");
    match path {
        "/" | "/index.html" => with_type(page.as_bytes().to_vec(), 200, "text/html; charset=utf-8"),
        "/api/index.json" => json(index.as_bytes().to_vec()),
        "/favicon.ico" => Response::from_data(Vec::new()).with_status_code(204),
        _ => match path
            .strip_prefix("/api/sample/")
            .and_then(|s| s.strip_suffix(".json"))
        {
            Some(k) => match k.parse::<usize>().ok().and_then(|k| set.samples.get(k)) {
                Some(sample) => match serde_json::to_vec(sample) {
                    Ok(body) => json(body),
                    Err(e) => text(500, format!("sample {k}: {e}")),
                },
                None => text(
                    404,
                    format!(
                        "no sample {k:?}: this viewer has samples 0 to {}",
                        set.samples.len().saturating_sub(1)
                    ),
                ),
            },
            None => text(404, format!("{path}: not found")),
        },
    }
}

fn header(name: &str, value: &str) -> Header {
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("a valid header")
}

fn with_type(body: Vec<u8>, status: u16, kind: &str) -> Response<std::io::Cursor<Vec<u8>>> {
    Response::from_data(body)
        .with_status_code(status)
        .with_header(header("Content-Type", kind))
        .with_header(header("Cache-Control", "no-store"))
}

fn json(body: Vec<u8>) -> Response<std::io::Cursor<Vec<u8>>> {
    with_type(body, 200, "application/json")
}

fn text(status: u16, message: String) -> Response<std::io::Cursor<Vec<u8>>> {
    with_type(message.into_bytes(), status, "text/plain; charset=utf-8")
}
