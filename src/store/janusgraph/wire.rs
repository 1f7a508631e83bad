//! Gremlin Server's WebSocket protocol for the one request cpmem makes: `eval` of a script
//! with string bindings, answered by one value (GraphSON v3). A pool of connections, each
//! carrying one request at a time.
//!
//! Why not the gremlin-client crate, which this replaced: its pool checks every connection it
//! hands out with a `g.inject(0)` round trip (mobc's check on checkout, which the crate gives
//! no way to turn off), so every call cost two round trips; and its reader task panics on a
//! frame it does not expect.

use std::time::Duration;

use async_tungstenite::WebSocketStream;
use async_tungstenite::tokio::{ConnectStream, client_async_tls};
use async_tungstenite::tungstenite::{self, Message};
use futures::{FutureExt, SinkExt, StreamExt};
use serde::Deserialize;
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio::sync::{Mutex, Semaphore};

/// GraphSON v3 with JanusGraph's types, which the server installs by default.
const MIME: &str = "application/vnd.gremlin-v3.0+json";
/// Waiting for a free connection, or for a new one to open, gives up after this.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

type Socket = WebSocketStream<ConnectStream>;

/// Why an `eval` failed.
#[derive(Debug)]
pub enum WireError {
    /// The server answered with an error status (597 script error, 598 time-out, ...).
    Server { code: u16, message: String },
    /// No connection: nothing was sent.
    Unreachable(String),
    /// The connection broke after the request went out: the server may have run it.
    Lost(String),
    /// The server answered something that is not a Gremlin response.
    Garbled(String),
}

pub struct Pool {
    url: String,
    host: String,
    port: u16,
    idle: Mutex<Vec<Socket>>,
    slots: Semaphore,
}

#[derive(Deserialize)]
struct Response {
    #[serde(rename = "requestId")]
    request_id: Option<String>,
    status: Status,
    #[serde(default)]
    result: Option<ResultBody>,
}

#[derive(Deserialize)]
struct Status {
    code: u16,
    #[serde(default)]
    message: Option<String>,
}

#[derive(Deserialize)]
struct ResultBody {
    #[serde(default)]
    data: Option<Value>,
}

impl Pool {
    /// No connection is opened here: the first `eval` opens one, and a broken one is replaced.
    pub fn new(host: String, port: u16, ssl: bool, size: u32) -> Self {
        let scheme = if ssl { "wss" } else { "ws" };
        let url = format!("{scheme}://{host}:{port}/gremlin");
        Self {
            url,
            host,
            port,
            idle: Mutex::new(Vec::new()),
            slots: Semaphore::new(size.max(1) as usize),
        }
    }

    /// Runs `script` with `bindings` and answers the first value of its result (`None` for
    /// an empty one).
    pub async fn eval(
        &self,
        script: &str,
        bindings: &[(&str, &str)],
    ) -> Result<Option<Value>, WireError> {
        let _slot = tokio::time::timeout(CONNECT_TIMEOUT, self.slots.acquire())
            .await
            .map_err(|_| {
                WireError::Unreachable(format!(
                    "no free connection to {} within {CONNECT_TIMEOUT:?}",
                    self.url
                ))
            })?
            .map_err(|_| WireError::Unreachable("the connection pool is closed".into()))?;
        let request = encode_request(script, bindings);
        let mut socket = match self.reusable().await {
            Some(socket) => socket,
            None => self.connect().await?,
        };
        let answer = exchange(&mut socket, &request).await;
        // A socket that answered (even with an error status) is in step for the next request.
        if matches!(answer, Ok(_) | Err(WireError::Server { .. })) {
            self.idle.lock().await.push(socket);
        }
        answer
    }

    /// An idle connection that the server has not closed meanwhile (a restarted server
    /// leaves every pooled socket closed: reading one then is the end of the stream).
    async fn reusable(&self) -> Option<Socket> {
        let mut idle = self.idle.lock().await;
        while let Some(mut socket) = idle.pop() {
            match socket.next().now_or_never() {
                // Nothing waiting: the connection is open and quiet.
                None => return Some(socket),
                // A ping between requests (answered on the next write), or a stray frame.
                Some(Some(Ok(Message::Ping(_) | Message::Pong(_)))) => return Some(socket),
                // Closed, failed, or out of step: drop it.
                Some(_) => continue,
            }
        }
        None
    }

    async fn connect(&self) -> Result<Socket, WireError> {
        let unreachable = |e: &dyn std::fmt::Display| {
            WireError::Unreachable(format!("JanusGraph unreachable at {}: {e}", self.url))
        };
        let open = async {
            let tcp = TcpStream::connect((self.host.as_str(), self.port))
                .await
                .map_err(|e| unreachable(&e))?;
            // Requests and answers are single small frames: send each at once.
            tcp.set_nodelay(true).map_err(|e| unreachable(&e))?;
            let (socket, _) = client_async_tls(self.url.as_str(), tcp)
                .await
                .map_err(|e| unreachable(&e))?;
            Ok(socket)
        };
        tokio::time::timeout(CONNECT_TIMEOUT, open)
            .await
            .map_err(|_| unreachable(&format!("no connection within {CONNECT_TIMEOUT:?}")))?
    }
}

/// The request frame: the MIME type's length and name, then the request in GraphSON v3
/// (maps typed as `g:Map`).
fn encode_request(script: &str, bindings: &[(&str, &str)]) -> (String, Vec<u8>) {
    let id = uuid::Uuid::new_v4().to_string();
    let bound: Vec<Value> = bindings
        .iter()
        .flat_map(|(name, value)| [json!(name), json!(value)])
        .collect();
    let message = json!({
        "requestId": id,
        "op": "eval",
        "processor": "",
        "args": {"@type": "g:Map", "@value": [
            "gremlin", script,
            "bindings", {"@type": "g:Map", "@value": bound},
            "language", "gremlin-groovy",
        ]},
    });
    let mut frame = Vec::with_capacity(1 + MIME.len() + script.len() + 256);
    frame.push(MIME.len() as u8);
    frame.extend_from_slice(MIME.as_bytes());
    frame.extend_from_slice(message.to_string().as_bytes());
    (id, frame)
}

/// Sends the request and reads its answer, through partial (206) frames if any.
async fn exchange(
    socket: &mut Socket,
    (id, frame): &(String, Vec<u8>),
) -> Result<Option<Value>, WireError> {
    socket
        .send(Message::Binary(frame.clone()))
        .await
        .map_err(|e| lost("sending", e))?;
    let mut first = None;
    loop {
        let bytes = match socket.next().await {
            Some(Ok(Message::Binary(b))) => b,
            Some(Ok(Message::Text(t))) => t.into_bytes(),
            Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => continue,
            Some(Ok(Message::Close(_))) | None => {
                return Err(WireError::Lost(
                    "JanusGraph closed the connection before answering".into(),
                ));
            }
            Some(Err(e)) => return Err(lost("awaiting the answer", e)),
        };
        let response: Response = serde_json::from_slice(&bytes).map_err(|e| {
            WireError::Garbled(format!(
                "unreadable answer from JanusGraph ({e}): {:.200}",
                String::from_utf8_lossy(&bytes)
            ))
        })?;
        if response.request_id.as_deref() != Some(id.as_str()) {
            return Err(WireError::Garbled(format!(
                "JanusGraph answered request {:?} while {id} was awaited",
                response.request_id
            )));
        }
        match response.status.code {
            200 | 204 | 206 => {
                if first.is_none() {
                    first = response.result.and_then(|r| r.data).and_then(first_value);
                }
                if response.status.code != 206 {
                    return Ok(first);
                }
            }
            code => {
                return Err(WireError::Server {
                    code,
                    message: response.status.message.unwrap_or_default(),
                });
            }
        }
    }
}

/// The first element of a GraphSON v3 list (`{"@type": "g:List", "@value": [...]}`).
fn first_value(data: Value) -> Option<Value> {
    match data {
        Value::Object(mut map) => match map.remove("@value") {
            Some(Value::Array(items)) => items.into_iter().next(),
            _ => None,
        },
        Value::Array(items) => items.into_iter().next(),
        _ => None,
    }
}

fn lost(doing: &str, e: tungstenite::Error) -> WireError {
    WireError::Lost(format!("JanusGraph connection lost {doing}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_one_graphson_v3_eval_frame() {
        let (id, frame) = encode_request("x + 1", &[("p", "{\"a\": null}")]);
        assert_eq!(frame[0] as usize, MIME.len());
        assert_eq!(&frame[1..=MIME.len()], MIME.as_bytes());
        let message: Value = serde_json::from_slice(&frame[1 + MIME.len()..]).unwrap();
        assert_eq!(message["requestId"], id.as_str());
        assert_eq!(message["op"], "eval");
        assert_eq!(
            message["args"]["@value"],
            json!([
                "gremlin", "x + 1",
                "bindings", {"@type": "g:Map", "@value": ["p", "{\"a\": null}"]},
                "language", "gremlin-groovy",
            ])
        );
    }

    #[test]
    fn the_answer_is_the_first_value_of_the_list() {
        let list = json!({"@type": "g:List", "@value": ["{\"ok\":true}", "second"]});
        assert_eq!(first_value(list), Some(json!("{\"ok\":true}")));
        assert_eq!(first_value(json!({"@type": "g:List", "@value": []})), None);
        assert_eq!(first_value(Value::Null), None);
    }
}
