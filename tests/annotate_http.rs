//! The annotation server's HTTP bounds, over raw sockets: keep-alive, refused
//! framings, oversized requests whose refusal must still reach the client, slow
//! clients and idle keep-alive connections cut at the deadline, and the connection
//! cap. (The routes' own rules are in tests/browser.rs,
//! `the_server_refuses_what_it_should`.)

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use mpeds::data::annotations::{journal_path, read_journal};

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{generate, raw, Annotate};

/// One connection kept open across requests; replies framed by Content-Length.
struct Client {
    s: TcpStream,
    buf: Vec<u8>,
}

impl Client {
    fn connect(port: u16) -> Client {
        let s = TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        Client { s, buf: Vec::new() }
    }

    fn send(&mut self, req: &str) {
        self.s.write_all(req.as_bytes()).unwrap();
    }

    /// (status, head in lower case, body), or None when the server closed first.
    fn reply(&mut self) -> Option<(u16, String, String)> {
        let mut chunk = [0u8; 8192];
        let end = loop {
            if let Some(i) = self.buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i;
            }
            match self.s.read(&mut chunk) {
                Ok(0) | Err(_) => return None,
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
            }
        };
        let head = String::from_utf8_lossy(&self.buf[..end]).to_ascii_lowercase();
        let status = head.split(' ').nth(1)?.parse().ok()?;
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length:"))
            .map_or(0, |v| v.trim().parse().unwrap());
        while self.buf.len() < end + 4 + length {
            match self.s.read(&mut chunk) {
                Ok(0) | Err(_) => return None,
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
            }
        }
        let body = String::from_utf8_lossy(&self.buf[end + 4..end + 4 + length]).to_string();
        self.buf.drain(..end + 4 + length);
        Some((status, head, body))
    }
}

fn server(tmp: &std::path::Path, annotator: &str) -> (Annotate, std::path::PathBuf) {
    let ds = generate(tmp, "tag", "random", &[]);
    let server = Annotate::start(&[
        ds.to_str().unwrap(),
        "--annotator",
        annotator,
        "--pairs",
        "4",
    ]);
    (server, ds)
}

fn get(port: u16, path: &str) -> String {
    format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n")
}

fn post(port: u16, body: &str) -> String {
    format!(
        "POST /api/answer HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n{body}",
        body.len()
    )
}

#[test]
fn requests_share_one_keep_alive_connection() {
    let tmp = tempfile::tempdir().unwrap();
    let (server, ds) = server(tmp.path(), "kim");
    let port = server.port;
    let mut c = Client::connect(port);
    c.send(&get(port, "/api/next"));
    let (status, head, body) = c.reply().unwrap();
    assert_eq!(status, 200);
    assert!(!head.contains("connection: close"), "{head}");
    // The security headers are on every response, as before.
    for h in [
        "cache-control: no-store",
        "x-content-type-options: nosniff",
        "x-frame-options: deny",
        "referrer-policy: no-referrer",
        "content-security-policy: default-src 'none'",
    ] {
        assert!(head.contains(h), "{h} missing from {head}");
    }
    let next: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(next["query"], 0);
    c.send(&post(port, r#"{"query":0,"choice":"b","shown_at_ms":1}"#));
    assert_eq!(c.reply().unwrap().0, 200);
    // Two requests sent at once (pipelined) are answered in order.
    c.send(&(get(port, "/api/next") + &get(port, "/nowhere")));
    let (status, _, body) = c.reply().unwrap();
    assert_eq!(status, 200);
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&body).unwrap()["query"],
        1
    );
    assert_eq!(c.reply().unwrap().0, 404);
    drop(server);
    let (answers, _) = read_journal(&journal_path(&ds, "kim")).unwrap();
    assert_eq!(answers.len(), 1);
}

#[test]
fn refused_framings_and_sizes_still_get_their_answer() {
    let tmp = tempfile::tempdir().unwrap();
    let (server, ds) = server(tmp.path(), "lee");
    let port = server.port;
    let chunked = format!(
        "POST /api/answer HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n\
         Transfer-Encoding: chunked\r\n\r\n29\r\n{}\r\n0\r\n\r\n",
        r#"{"query":0,"choice":"a","shown_at_ms":11}"#
    );
    let (status, body) = raw(port, chunked.as_bytes()).unwrap();
    assert_eq!(status, 400);
    assert!(body.contains("chunked"), "{body}");
    // Refused before the body is read: the refusal must not be lost to a reset of a
    // socket closed with the client's bytes unread. Several times, as it is a race.
    let big = post(port, &"x".repeat(70_000));
    let head = format!(
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Pad: {}\r\n\r\n",
        "y".repeat(20_000)
    );
    for _ in 0..5 {
        let (status, body) = raw(port, big.as_bytes()).unwrap();
        assert_eq!(status, 400);
        assert!(body.contains("64 KB"), "{body}");
        assert_eq!(raw(port, head.as_bytes()).map(|r| r.0), Some(431));
    }
    // Absolute URLs are not ours to serve.
    let absolute =
        format!("GET http://127.0.0.1:{port}/ HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n");
    assert_eq!(raw(port, absolute.as_bytes()).map(|r| r.0), Some(400));
    drop(server);
    // Nothing of it reached the journal.
    let (answers, _) = read_journal(&journal_path(&ds, "lee")).unwrap();
    assert!(answers.is_empty());
}

/// Sends `start`, then one byte of `trickle` every 300 ms; how long until the server
/// closed the connection, and the reply it sent first, if any.
fn trickle(port: u16, start: &str, trickle: &[u8]) -> (Duration, Option<u16>) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let t0 = Instant::now();
    s.write_all(start.as_bytes()).unwrap();
    let mut got = Vec::new();
    let mut bytes = trickle.iter().cycle();
    let mut chunk = [0u8; 4096];
    while t0.elapsed() < Duration::from_secs(40) {
        match s.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => got.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // Still open: one more byte (it may fail once the server is gone).
                let _ = s.write_all(&[*bytes.next().unwrap()]);
            }
            Err(_) => break,
        }
    }
    let status = String::from_utf8_lossy(&got)
        .split(' ')
        .nth(1)
        .and_then(|s| s.parse().ok());
    (t0.elapsed(), status)
}

#[test]
fn a_trickled_request_is_cut_at_the_deadline() {
    let tmp = tempfile::tempdir().unwrap();
    let (server, _ds) = server(tmp.path(), "max");
    let port = server.port;
    // A header that never ends, and a body that never completes, side by side.
    let head = std::thread::spawn(move || {
        trickle(
            port,
            &format!("GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Slow: "),
            b"a",
        )
    });
    let body = std::thread::spawn(move || {
        let start = format!(
            "POST /api/answer HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: application/json\r\n\
             Content-Length: 1000\r\n\r\n{{"
        );
        trickle(port, &start, b" ")
    });
    // A keep-alive connection left idle after a request: closed at the same deadline,
    // so idle holders do not keep connection slots.
    let idle = std::thread::spawn(move || {
        let mut c = Client::connect(port);
        c.send(&get(port, "/api/next"));
        assert_eq!(c.reply().unwrap().0, 200);
        let t0 = Instant::now();
        assert!(c.reply().is_none(), "no second reply without a request");
        t0.elapsed()
    });
    // Meanwhile others are served.
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        raw(port, get(port, "/api/next").as_bytes()).map(|r| r.0),
        Some(200)
    );
    let (took, status) = head.join().unwrap();
    assert!(
        took >= Duration::from_secs(9) && took < Duration::from_secs(20),
        "header trickle cut after {took:?}"
    );
    assert_eq!(status, None, "hyper closes a late header without a reply");
    let (took, status) = body.join().unwrap();
    assert!(
        took >= Duration::from_secs(9) && took < Duration::from_secs(20),
        "body trickle cut after {took:?}"
    );
    assert_eq!(status, Some(408));
    let took = idle.join().unwrap();
    assert!(
        took >= Duration::from_secs(9) && took < Duration::from_secs(20),
        "idle keep-alive connection closed after {took:?}"
    );
}

#[test]
fn connections_over_the_cap_get_503_and_slots_come_back() {
    let tmp = tempfile::tempdir().unwrap();
    let (server, _ds) = server(tmp.path(), "ned");
    let port = server.port;
    let idle: Vec<TcpStream> = (0..256)
        .map(|_| TcpStream::connect(("127.0.0.1", port)).unwrap())
        .collect();
    // Let the server accept them all before the one too many.
    std::thread::sleep(Duration::from_millis(500));
    let (status, body) = raw(port, get(port, "/api/next").as_bytes()).unwrap();
    assert_eq!(status, 503, "{body}");
    drop(idle);
    // Closed by their clients, the connections give their slots back at once.
    let t0 = Instant::now();
    loop {
        match raw(port, get(port, "/api/next").as_bytes()).map(|r| r.0) {
            Some(200) => break,
            other => assert!(
                t0.elapsed() < Duration::from_secs(5),
                "slots did not come back: {other:?}"
            ),
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A client that shuts its sending side after its request (nc -N, a script) still
/// gets the reply, and the answer it sent is stored once.
#[test]
fn a_half_closed_client_still_gets_its_reply() {
    let tmp = tempfile::tempdir().unwrap();
    let (server, ds) = server(tmp.path(), "max");
    let port = server.port;
    let mut c = Client::connect(port);
    c.send(&post(port, r#"{"query":0,"choice":"a","shown_at_ms":1}"#));
    c.s.shutdown(std::net::Shutdown::Write).unwrap();
    let (status, _, body) = c.reply().expect("a reply after the half-close");
    assert_eq!(status, 200, "{body}");
    drop(server);
    let (answers, _) = read_journal(&journal_path(&ds, "max")).unwrap();
    assert_eq!(answers.len(), 1);
}

/// A request refused for its token (or its Host) closes the connection, so clients
/// without access cannot hold connection slots by asking again and again.
#[test]
fn a_refused_token_closes_its_connection() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "tag", "random", &[]);
    let server = Annotate::start(&[
        ds.to_str().unwrap(),
        "--annotator",
        "ola",
        "--pairs",
        "2",
        "--token",
        "a-long-enough-secret",
    ]);
    let port = server.port;
    let mut c = Client::connect(port);
    c.send(&get(port, "/api/next"));
    let (status, head, _) = c.reply().unwrap();
    assert_eq!(status, 401);
    assert!(head.contains("connection: close"), "{head}");
    c.send(&get(port, "/api/next"));
    assert!(c.reply().is_none(), "the connection should be closed");
    // with the token, served as before
    let mut ok = Client::connect(port);
    ok.send(&get(port, "/api/next?token=a-long-enough-secret"));
    assert_eq!(ok.reply().unwrap().0, 200);
}
