//! What the annotate tests share: a dataset, a running `mpeds annotate`, and a raw
//! HTTP client over std::net (for the server's own rules and for chromedriver).
#![allow(dead_code)] // each test crate uses its own share of these

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use serde_json::Value;

pub const BIN: &str = env!("CARGO_BIN_EXE_mpeds");

pub fn generate(dir: &Path, env: &str, policy: &str, extra: &[&str]) -> PathBuf {
    generate_n(dir, env, policy, 20, extra)
}

/// [`generate`] with `episodes` episodes (a team of many needs more distinct pairs).
pub fn generate_n(dir: &Path, env: &str, policy: &str, episodes: u32, extra: &[&str]) -> PathBuf {
    let out = dir.join(format!("{env}-ds"));
    let status = Command::new(BIN)
        .args(["generate", "--env", env, "--policy", policy])
        .args(["--episodes", &episodes.to_string(), "--seed", "1", "-o"])
        .arg(&out)
        .args(extra)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    out
}

/// A running `mpeds annotate`, killed (SIGKILL) when dropped.
pub struct Annotate {
    pub child: Child,
    pub url: String,
    pub port: u16,
}

impl Annotate {
    pub fn start(args: &[&str]) -> Annotate {
        Annotate::try_start(args, 0).expect("annotate exited before printing its URL")
    }

    /// On `port` (0: any); `None` if the server exited before listening (e.g. the
    /// port is still taken).
    pub fn try_start(args: &[&str], port: u16) -> Option<Annotate> {
        let mut child = Command::new(BIN)
            .arg("annotate")
            .args(args)
            .args(["--port", &port.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        // The server prints the URL it listens on (port 0: the OS picked it).
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let url = loop {
            let Some(Ok(line)) = lines.next() else {
                let _ = child.wait();
                return None;
            };
            if let Some(rest) = line.strip_prefix("open ") {
                break rest.split_whitespace().next().unwrap().to_string();
            }
        };
        let port = url
            .trim_start_matches("http://")
            .split(['/', '?'])
            .next()
            .unwrap()
            .rsplit(':')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        Some(Annotate { child, url, port })
    }

    /// SIGKILL: no chance to flush or clean anything up.
    pub fn kill(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for Annotate {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

// ---- raw HTTP over std::net (for chromedriver and for the security test) ----

pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Send raw bytes, return (status, body) of the reply (None if the server closed
/// without one). Reads by Content-Length (or chunks): the peer may keep the
/// connection open.
pub fn raw(port: u16, request: &[u8]) -> Option<(u16, String)> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    // The server may answer (and close) before it has read everything we send.
    let _ = s.write_all(request);
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let head_end = loop {
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => return None,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).to_ascii_lowercase();
    let status = head.split(' ').nth(1)?.parse().ok()?;
    let length = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .map(|v| v.trim().parse::<usize>().unwrap());
    let chunked = head.contains("transfer-encoding: chunked");
    let mut body = buf[head_end + 4..].to_vec();
    loop {
        let complete = match length {
            Some(n) => body.len() >= n,
            None if chunked => body.ends_with(b"0\r\n\r\n"),
            None => false,
        };
        if complete {
            break;
        }
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => break,
            Ok(n) => body.extend_from_slice(&chunk[..n]),
        }
    }
    let body = String::from_utf8_lossy(&body).to_string();
    Some((status, if chunked { dechunk(&body) } else { body }))
}

pub fn dechunk(mut body: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = body.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.push_str(&rest[..n]);
        body = &rest[n + 2..];
    }
    out
}

pub fn http(port: u16, method: &str, path: &str, body: Option<&Value>) -> (u16, Value) {
    let body = body.map(|b| b.to_string()).unwrap_or_default();
    let req = format!(
        "{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let (status, text) = raw(port, req.as_bytes()).expect("a reply");
    (status, serde_json::from_str(&text).unwrap_or(Value::Null))
}
