//! Limits on clients: per-key budgets (robots with their own), wrong keys per address,
//! the request head deadline, the request time limit and the request id's length.

use std::time::{Duration, Instant};

use cpmem::domain::Role;
use reqwest::{Method, Response};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::helpers::{TestApp, error_of, spawn_app, spawn_app_with};

/// A 429 in the API's error shape, with a `Retry-After` of whole seconds.
async fn assert_rate_limited(response: Response) {
    let retry_after: u64 = response
        .headers()
        .get("retry-after")
        .expect("Retry-After on a 429")
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    assert!((1..=60).contains(&retry_after), "Retry-After {retry_after}");
    let (status, code, _) = error_of(response).await;
    assert_eq!((status, code.as_str()), (429, "rate_limited"));
}

async fn tick(app: &TestApp) -> Response {
    app.post_json("/v1/match", Role::Robot, &json!({"facts": []}))
        .await
}

#[tokio::test]
async fn a_key_past_its_budget_gets_429_and_robots_have_a_budget_of_their_own() {
    let app = spawn_app_with(&[
        ("limits.key_rate", "1"),
        ("limits.key_burst", "3"),
        ("limits.robot_rate", "1"),
        ("limits.robot_burst", "6"),
    ])
    .await;
    for _ in 0..3 {
        assert_eq!(app.get("/v1/cps", Role::Operator).await.status(), 200);
    }
    assert_rate_limited(app.get("/v1/cps", Role::Operator).await).await;
    // Budgets are per key: the admin key and the robot key are untouched.
    assert_eq!(app.get("/v1/cps", Role::Admin).await.status(), 200);
    for _ in 0..6 {
        assert_eq!(tick(&app).await.status(), 200);
    }
    assert_rate_limited(tick(&app).await).await;
}

#[tokio::test]
async fn the_default_budgets_let_a_robot_tick_a_thousand_times_at_once() {
    let app = spawn_app().await;
    for _ in 0..1000 {
        let response = tick(&app).await;
        assert_eq!(response.status(), 200);
    }
}

#[tokio::test]
async fn wrong_keys_from_one_address_get_429_but_a_key_verified_moments_ago_still_works() {
    let app = spawn_app_with(&[("limits.auth_failures_per_min", "3")]).await;
    assert_eq!(
        tick(&app).await.status(),
        200,
        "the robot's key is verified"
    );
    let wrong = |n: usize| {
        app.client
            .get(format!("{}/v1/cps", app.base))
            .bearer_auth(format!("cpmem_{}", "x".repeat(40 + n)))
            .send()
    };
    for n in 0..3 {
        assert_eq!(error_of(wrong(n).await.unwrap()).await.0, 401);
    }
    assert_rate_limited(wrong(3).await.unwrap()).await;
    // The robot whose key was verified moments ago is not locked out with the guesser...
    assert_eq!(tick(&app).await.status(), 200);
    // ...but a key not seen lately is not looked up until the address has budget again.
    assert_rate_limited(app.get("/v1/cps", Role::Operator).await).await;
    // A missing key costs the store nothing and is not counted.
    let (status, _, _) = error_of(
        app.request(Method::GET, "/v1/cps", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(status, 401);
}

fn addr(app: &TestApp) -> String {
    app.base.trim_start_matches("http://").to_owned()
}

/// Reads until the server closes the connection, or panics after `within`.
async fn read_until_closed(stream: &mut TcpStream, within: Duration) -> String {
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = Instant::now() + within;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, stream.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return String::from_utf8_lossy(&seen).into_owned(),
            Ok(Ok(n)) => seen.extend_from_slice(&buf[..n]),
            Err(_) => panic!(
                "connection still open after {within:?}; read so far: {:?}",
                String::from_utf8_lossy(&seen)
            ),
        }
    }
}

#[tokio::test]
async fn a_half_sent_head_and_an_idle_keep_alive_connection_are_closed() {
    let app = spawn_app_with(&[("limits.header_timeout_secs", "1")]).await;
    let mut half = TcpStream::connect(addr(&app)).await.unwrap();
    half.write_all(b"GET /health HTTP/1.1\r\nHost: cpmem\r\nX-Slow: ")
        .await
        .unwrap();
    read_until_closed(&mut half, Duration::from_secs(10)).await;

    let mut idle = TcpStream::connect(addr(&app)).await.unwrap();
    idle.write_all(b"GET /health HTTP/1.1\r\nHost: cpmem\r\n\r\n")
        .await
        .unwrap();
    let answer = read_until_closed(&mut idle, Duration::from_secs(10)).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
}

#[tokio::test]
async fn a_request_past_the_time_limit_answers_503_in_the_error_shape_with_retry_after() {
    let app = spawn_app_with(&[("request_timeout_secs", "1")]).await;
    let mut stream = TcpStream::connect(addr(&app)).await.unwrap();
    // A body announced and never sent: the handler waits for it past the limit.
    let head = format!(
        "POST /v1/cps HTTP/1.1\r\nHost: cpmem\r\nAuthorization: Bearer {}\r\n\
         Content-Type: application/json\r\nContent-Length: 100\r\nConnection: close\r\n\r\n{{",
        app.keys.robot
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    let answer = read_until_closed(&mut stream, Duration::from_secs(10)).await;
    let (head, body) = answer.split_once("\r\n\r\n").expect("a complete answer");
    assert!(head.starts_with("HTTP/1.1 503"), "{head}");
    assert!(
        head.to_ascii_lowercase().contains("\r\nretry-after: 5"),
        "{head}"
    );
    let body: Value = serde_json::from_str(body).expect("a JSON body");
    assert_eq!(body["error"]["code"], "timeout", "{body}");
    assert_eq!(app.cp_count().await, 0);
}

#[tokio::test]
async fn a_clients_request_id_is_capped_at_128_characters() {
    let app = spawn_app().await;
    let long = "r".repeat(8000);
    let response = app
        .request(Method::GET, "/health", None)
        .header("x-request-id", &long)
        .send()
        .await
        .unwrap();
    assert_eq!(response.headers()["x-request-id"], &long[..128]);
    // Not printable: replaced by one of the service's own.
    let response = app
        .request(Method::GET, "/health", None)
        .header("x-request-id", "two words")
        .send()
        .await
        .unwrap();
    let id = response.headers()["x-request-id"].to_str().unwrap();
    assert!(uuid::Uuid::parse_str(id).is_ok(), "{id}");
}
