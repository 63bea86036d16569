//! A minimal WebDriver client over std::net: a headless Chromium driven through
//! chromedriver's HTTP API, for the browser tests.
#![allow(dead_code)] // each test crate uses its own share of these

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::annotate::{free_port, http};

pub struct Browser {
    driver: Child,
    port: u16,
    session: String,
    _profile: tempfile::TempDir,
}

impl Browser {
    pub fn start(chromium: &Path, chromedriver: &Path) -> Browser {
        let port = free_port();
        let driver = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            if TcpStream::connect(("127.0.0.1", port)).is_ok() {
                let (_, v) = http(port, "GET", "/status", None);
                if v["value"]["ready"] == true {
                    break;
                }
            }
            assert!(Instant::now() < deadline, "chromedriver did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        let profile = tempfile::tempdir().unwrap();
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                         "--disable-dev-shm-usage", "--window-size=1200,700",
                         "--force-device-scale-factor=1",
                         format!("--user-data-dir={}", profile.path().display())],
            }
        }}});
        let (status, v) = http(port, "POST", "/session", Some(&caps));
        assert_eq!(status, 200, "new session: {v}");
        let session = v["value"]["sessionId"].as_str().unwrap().to_string();
        Browser {
            driver,
            port,
            session,
            _profile: profile,
        }
    }

    pub fn cmd(&self, method: &str, what: &str, body: Option<Value>) -> Value {
        let path = format!("/session/{}/{what}", self.session);
        let (status, v) = http(self.port, method, &path, body.as_ref());
        assert_eq!(status, 200, "{method} {what}: {v}");
        v["value"].clone()
    }

    pub fn goto(&self, url: &str) {
        self.cmd("POST", "url", Some(json!({ "url": url })));
    }

    pub fn refresh(&self) {
        self.cmd("POST", "refresh", Some(json!({})));
    }

    pub fn eval(&self, script: &str) -> Value {
        self.cmd(
            "POST",
            "execute/sync",
            Some(json!({ "script": script, "args": [] })),
        )
    }

    pub fn key(&self, key: &str) {
        let actions = json!({ "actions": [{ "type": "key", "id": "keyboard", "actions": [
            { "type": "keyDown", "value": key }, { "type": "keyUp", "value": key }
        ]}]});
        self.cmd("POST", "actions", Some(actions));
    }

    pub fn screenshot_png(&self) -> Vec<u8> {
        let b64 = self.cmd("GET", "screenshot", None);
        base64_decode(b64.as_str().unwrap())
    }

    /// The page's state (`data-state` of the body) and the query on show.
    pub fn state(&self) -> (String, Option<u64>) {
        let v = self.eval(
            "return [document.body.dataset.state, document.body.dataset.query || null, \
             document.getElementById('error').textContent];",
        );
        let err = v[2].as_str().unwrap_or("");
        assert!(
            err.is_empty() || v[0] == "loading",
            "the page shows an error: {err}"
        );
        (
            v[0].as_str().unwrap_or("").to_string(),
            v[1].as_str().and_then(|q| q.parse().ok()),
        )
    }

    /// Wait until the page shows a pair other than `previous`, or is done.
    pub fn wait_for_pair(&self, previous: Option<u64>) -> Option<u64> {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            match self.state() {
                (s, _) if s == "done" => return None,
                (s, q) if s == "ready" && q.is_some() && q != previous => return q,
                _ => {}
            }
            assert!(Instant::now() < deadline, "no new pair on the page");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let path = format!("/session/{}", self.session);
        let _ = http(self.port, "DELETE", &path, None);
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

pub fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| !c.is_ascii_whitespace() && *c != b'=')
        .collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= (val(c) as u32) << (18 - 6 * i);
        }
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

/// Chromium and chromedriver, or why the browser test cannot run.
pub fn browser_tools() -> Result<(PathBuf, PathBuf), String> {
    let find = |names: &[&str]| {
        let path = std::env::var_os("PATH").unwrap_or_default();
        std::env::split_paths(&path)
            .chain([PathBuf::from("/usr/bin")])
            .flat_map(|d| names.iter().map(move |n| d.join(n)))
            .find(|p| p.is_file())
    };
    let chromium = find(&["chromium", "chromium-browser"]);
    let driver = find(&["chromedriver"]);
    match (chromium, driver) {
        (Some(c), Some(d)) => Ok((c, d)),
        (c, d) => Err(format!(
            "the browser test needs {}, not found (Debian: apt-get install chromium chromium-driver)",
            [("chromium", c.is_none()), ("chromedriver", d.is_none())]
                .iter()
                .filter(|(_, missing)| *missing)
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(" and ")
        )),
    }
}

impl Browser {
    /// Type `name` into the team page's name form (waiting for it) and press Enter.
    pub fn sign_in(&self, name: &str) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.state().0 != "name" {
            assert!(Instant::now() < deadline, "no name form on the page");
            std::thread::sleep(Duration::from_millis(10));
        }
        for c in name.chars().map(String::from).chain(["\u{E007}".into()]) {
            self.key(&c);
        }
    }

    /// After an answer: ("ready", a pair other than `previous`), ("waiting", _) or
    /// ("done", _).
    pub fn settle(&self, previous: Option<u64>) -> (String, Option<u64>) {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let (s, q) = self.state();
            if s == "done" || s == "waiting" || (s == "ready" && q.is_some() && q != previous) {
                return (s, q);
            }
            assert!(Instant::now() < deadline, "the page did not move on");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}
