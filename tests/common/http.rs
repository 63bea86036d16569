//! A minimal HTTP/1.1 client over one keep-alive connection, for load tests: many
//! of these run at once, each its own thread, as browsers do.
#![allow(dead_code)] // each test crate uses its own share of these

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

/// One connection to `127.0.0.1:port`, opened on first use and again after an error
/// or a `Connection: close`. A request that fails is never resent here: whether a
/// POST may be resent is the caller's call.
pub struct KeepAlive {
    addr: SocketAddr,
    /// Sent with every request (e.g. the annotator's name).
    headers: String,
    stream: Option<TcpStream>,
    /// Bytes read past the last response (none unless the server misframes).
    buf: Vec<u8>,
    /// Connections opened, the first included.
    pub connects: usize,
}

pub struct Reply {
    pub status: u16,
    pub body: Vec<u8>,
}

fn broken(why: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, why.to_string())
}

impl KeepAlive {
    pub fn new(port: u16, headers: &[(&str, &str)]) -> KeepAlive {
        let headers = headers
            .iter()
            .map(|(n, v)| format!("{n}: {v}\r\n"))
            .collect();
        KeepAlive {
            addr: SocketAddr::from(([127, 0, 0, 1], port)),
            headers,
            stream: None,
            buf: Vec::new(),
            connects: 0,
        }
    }

    /// Drop the connection (the next request opens a new one).
    pub fn close(&mut self) {
        self.stream = None;
        self.buf.clear();
    }

    /// One request and its reply. On any error the connection is dropped.
    pub fn request(&mut self, method: &str, path: &str, json: Option<&[u8]>) -> io::Result<Reply> {
        let r = self.exchange(method, path, json);
        if r.is_err() {
            self.close();
        }
        r
    }

    fn exchange(&mut self, method: &str, path: &str, json: Option<&[u8]>) -> io::Result<Reply> {
        if self.stream.is_none() {
            let s = TcpStream::connect_timeout(&self.addr, Duration::from_secs(2))?;
            // Longer than any reply takes, shorter than a test's patience.
            s.set_read_timeout(Some(Duration::from_secs(20)))?;
            s.set_write_timeout(Some(Duration::from_secs(20)))?;
            s.set_nodelay(true)?;
            self.stream = Some(s);
            self.buf.clear();
            self.connects += 1;
        }
        let body = json.unwrap_or_default();
        let mut req = format!(
            "{method} {path} HTTP/1.1\r\nHost: {}\r\n{}",
            self.addr, self.headers
        );
        if json.is_some() {
            req += &format!(
                "Content-Type: application/json\r\nContent-Length: {}\r\n",
                body.len()
            );
        }
        req += "\r\n";
        let mut bytes = req.into_bytes();
        bytes.extend_from_slice(body);
        let stream = self.stream.as_mut().expect("connected above");
        stream.write_all(&bytes)?;

        let mut chunk = [0u8; 16 * 1024];
        let head_end = loop {
            if let Some(i) = self.buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i;
            }
            match stream.read(&mut chunk)? {
                // A keep-alive connection the server had closed (idle, or gone).
                0 => return Err(io::ErrorKind::UnexpectedEof.into()),
                n => self.buf.extend_from_slice(&chunk[..n]),
            }
        };
        let head = String::from_utf8_lossy(&self.buf[..head_end]).to_ascii_lowercase();
        let status = head
            .split(' ')
            .nth(1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| broken("no status line"))?;
        let mut length = None;
        let mut close = false;
        for line in head.lines().skip(1) {
            let Some((name, value)) = line.split_once(':') else {
                continue;
            };
            match (name.trim(), value.trim()) {
                ("content-length", v) => {
                    length = Some(v.parse::<usize>().map_err(|_| broken("content-length"))?)
                }
                ("connection", "close") => close = true,
                ("transfer-encoding", _) => return Err(broken("chunked replies unsupported")),
                _ => {}
            }
        }
        let length = length.ok_or_else(|| broken("no content-length"))?;
        let start = head_end + 4;
        while self.buf.len() < start + length {
            match stream.read(&mut chunk)? {
                0 => return Err(io::ErrorKind::UnexpectedEof.into()),
                n => self.buf.extend_from_slice(&chunk[..n]),
            }
        }
        let body = self.buf[start..start + length].to_vec();
        self.buf.drain(..start + length);
        if close {
            self.close();
        }
        Ok(Reply { status, body })
    }
}
