//! A team server's API as its page calls it, over raw HTTP on the loopback.
#![allow(dead_code)] // each test crate uses its own share of these

use std::path::Path;

use mpeds::data::annotations::{journal_path, read_journal, Answer};
use serde_json::{json, Value};

use crate::annotate::{raw, Annotate};

/// A team server on `ds` with `extra` flags, on any free port.
pub fn team(ds: &Path, extra: &[&str]) -> Annotate {
    let mut args = vec![ds.to_str().unwrap()];
    args.extend_from_slice(extra);
    Annotate::start(&args)
}

/// A request as a team page sends it: the name header and/or a token.
pub fn call(
    port: u16,
    method: &str,
    path: &str,
    name: Option<&str>,
    token: Option<&str>,
    body: Option<&Value>,
) -> (u16, Value) {
    call_host(
        port,
        &format!("127.0.0.1:{port}"),
        method,
        path,
        name,
        token,
        body,
    )
}

pub fn call_host(
    port: u16,
    host: &str,
    method: &str,
    path: &str,
    name: Option<&str>,
    token: Option<&str>,
    body: Option<&Value>,
) -> (u16, Value) {
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n");
    if let Some(n) = name {
        head += &format!("X-Mpeds-Annotator: {n}\r\n");
    }
    if let Some(t) = token {
        head += &format!("X-Mpeds-Token: {t}\r\n");
    }
    if method == "POST" {
        head += &format!(
            "Content-Type: application/json\r\nContent-Length: {}\r\n",
            body.len()
        );
    }
    let req = format!("{head}\r\n{body}");
    let (status, text) = raw(port, req.as_bytes()).expect("a reply");
    (status, serde_json::from_str(&text).unwrap_or(Value::Null))
}

pub fn next(port: u16, name: &str) -> Value {
    let (status, v) = call(port, "GET", "/api/next", Some(name), None, None);
    assert_eq!(status, 200, "{v}");
    v
}

pub fn answer(port: u16, name: &str, ticket: &Value, choice: &str) -> (u16, Value) {
    let body = json!({ "query": ticket, "choice": choice, "elapsed_ms": 1500 });
    call(port, "POST", "/api/answer", Some(name), None, Some(&body))
}

pub fn journal(ds: &Path, name: &str) -> Vec<Answer> {
    let path = journal_path(ds, name);
    if !path.exists() {
        return Vec::new();
    }
    read_journal(&path).unwrap().0
}

pub fn pair(a: &Answer) -> (u32, u32) {
    (a.a.min(a.b), a.a.max(a.b))
}
