//! `mpeds annotate` end to end: a real headless Chromium labels pairs on the page by
//! keyboard, through chromedriver's WebDriver HTTP API (a tiny client below, over
//! std::net); the server is killed and restarted mid-way, and the journal must hold
//! exactly the answers given. Skipped, with the reason printed, when Chromium or
//! chromedriver is not installed (`.ci/run` installs them where it can).
//!
//! The second test checks the server's security rules with raw sockets, no browser.
//!
//! `MPEDS_SCREENSHOT=1 cargo test --release --test browser` also writes
//! docs/annotate.png, the page mid-animation on a reference dataset.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use mpeds::data::annotations::{journal_path, read_journal, Choice};

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{free_port, generate, http, raw, Annotate, BIN};

// ---- a minimal WebDriver client ----

struct Browser {
    driver: Child,
    port: u16,
    session: String,
    _profile: tempfile::TempDir,
}

impl Browser {
    fn start(chromium: &Path, chromedriver: &Path) -> Browser {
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

    fn cmd(&self, method: &str, what: &str, body: Option<Value>) -> Value {
        let path = format!("/session/{}/{what}", self.session);
        let (status, v) = http(self.port, method, &path, body.as_ref());
        assert_eq!(status, 200, "{method} {what}: {v}");
        v["value"].clone()
    }

    fn goto(&self, url: &str) {
        self.cmd("POST", "url", Some(json!({ "url": url })));
    }

    fn refresh(&self) {
        self.cmd("POST", "refresh", Some(json!({})));
    }

    fn eval(&self, script: &str) -> Value {
        self.cmd(
            "POST",
            "execute/sync",
            Some(json!({ "script": script, "args": [] })),
        )
    }

    fn key(&self, key: &str) {
        let actions = json!({ "actions": [{ "type": "key", "id": "keyboard", "actions": [
            { "type": "keyDown", "value": key }, { "type": "keyUp", "value": key }
        ]}]});
        self.cmd("POST", "actions", Some(actions));
    }

    fn screenshot_png(&self) -> Vec<u8> {
        let b64 = self.cmd("GET", "screenshot", None);
        base64_decode(b64.as_str().unwrap())
    }

    /// The page's state (`data-state` of the body) and the query on show.
    fn state(&self) -> (String, Option<u32>) {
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
    fn wait_for_pair(&self, previous: Option<u32>) -> Option<u32> {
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

fn base64_decode(s: &str) -> Vec<u8> {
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
fn browser_tools() -> Result<(PathBuf, PathBuf), String> {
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

/// The pairs `--pairs N --seed S` must ask, drawn here independently of the server.
fn expected_pairs(ds: &Path, n: usize, seed: u64) -> Vec<(u32, u32)> {
    let ds = mpeds::data::Dataset::open(ds).unwrap();
    let mut ids = Vec::new();
    for b in ds.read_all(mpeds::data::EPISODES_FILE).unwrap() {
        use arrow::array::AsArray;
        let col = b.column_by_name("episode").unwrap();
        ids.extend_from_slice(col.as_primitive::<arrow::datatypes::UInt32Type>().values());
    }
    let mut rng = mpeds::rng::Rng::stream(seed, 0);
    let mut out: Vec<(u32, u32)> = Vec::new();
    while out.len() < n {
        let (i, j) = mpeds::prefs::draw_pairs(ids.len(), 1, &mut rng)[0];
        let (a, b) = (ids[i as usize], ids[j as usize]);
        if !out.contains(&(a, b)) && !out.contains(&(b, a)) {
            out.push((a, b));
        }
    }
    out
}

#[test]
#[ignore = "needs chromium and chromedriver (apt-get install chromium chromium-driver); .ci/run installs them and runs it"]
fn label_by_keyboard_survive_a_kill_and_resume() {
    let (chromium, chromedriver) = browser_tools().unwrap_or_else(|why| panic!("{why}"));
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", &[]);
    let args = [
        ds.to_str().unwrap(),
        "--annotator",
        "alice",
        "--pairs",
        "6",
        "--seed",
        "3",
    ];
    let browser = Browser::start(&chromium, &chromedriver);
    let journal = journal_path(&ds, "alice");
    let lines = || {
        std::fs::read_to_string(&journal)
            .map(|s| s.lines().count())
            .unwrap_or(0)
    };

    let server = Annotate::start(&args);
    let mut shown = Vec::new();
    // The first answer, timed: page load → pair on show → key → answer on disk.
    let t0 = Instant::now();
    browser.goto(&server.url);
    let t_loaded = t0.elapsed();
    let mut q = browser.wait_for_pair(None);
    let t_shown = t0.elapsed();
    shown.push(q.unwrap());
    browser.key("1");
    while lines() < 1 {
        std::thread::sleep(Duration::from_millis(2));
    }
    let t_stored = t0.elapsed();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "page load to stored answer: {:.0} ms (page loaded {:.0} ms, pair on show {:.0} ms, \
         key to answer on disk {:.0} ms)",
        ms(t_stored),
        ms(t_loaded),
        ms(t_shown),
        ms(t_stored - t_shown)
    );
    for key in ["2", "0"] {
        q = browser.wait_for_pair(q);
        shown.push(q.unwrap());
        browser.key(key);
    }
    // Wait until the third answer is stored and the page has moved on, then kill.
    browser.wait_for_pair(q);
    assert_eq!(lines(), 3);
    server.kill();

    let server = Annotate::start(&args);
    browser.goto(&server.url);
    let mut previous = None;
    for key in ["s", "1", "2"] {
        q = browser.wait_for_pair(previous);
        shown.push(q.unwrap());
        browser.key(key);
        previous = q;
    }
    assert_eq!(
        browser.wait_for_pair(previous),
        None,
        "the page should be done"
    );
    // A reload after the end still asks nothing.
    browser.refresh();
    assert_eq!(browser.wait_for_pair(None), None);
    drop(server);

    let (answers, partial) = read_journal(&journal).unwrap();
    assert!(!partial);
    let want = expected_pairs(&ds, 6, 3);
    let choices = [
        Choice::A,
        Choice::B,
        Choice::Tie,
        Choice::Skip,
        Choice::A,
        Choice::B,
    ];
    assert_eq!(answers.len(), 6, "{answers:?}");
    for (i, a) in answers.iter().enumerate() {
        assert_eq!(a.query, i as u32);
        assert_eq!((a.a, a.b), want[i], "answer {i}");
        assert_eq!(a.choice, choices[i], "answer {i}");
        assert_eq!(a.annotator, "alice");
        assert!(a.shown_at_ms <= a.answered_at_ms, "{a:?}");
    }
    // Every pair shown once, in the journal's order.
    assert_eq!(shown, (0..6).collect::<Vec<u32>>());

    // Merged, the pairs hold exactly those answers (the skip is counted, not a row).
    let out = Command::new(BIN)
        .args(["annotate", "--merge"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let merged = mpeds::data::Dataset::open(&ds).unwrap();
    assert_eq!(merged.manifest.annotators["alice"].skips, 1);
    let mut got = Vec::new();
    for b in merged.read_all("pairs.parquet").unwrap() {
        use arrow::array::{Array, AsArray};
        use arrow::datatypes::{Float32Type, UInt32Type};
        let c = |n: &str| b.column_by_name(n).unwrap().clone();
        let (a, bb, y, who) = (c("a"), c("b"), c("y"), c("annotator"));
        for i in 0..b.num_rows() {
            got.push((
                a.as_primitive::<UInt32Type>().value(i),
                bb.as_primitive::<UInt32Type>().value(i),
                y.as_primitive::<Float32Type>().value(i),
                who.as_string::<i32>().value(i).to_string(),
                who.is_valid(i),
            ));
        }
    }
    let targets = [1.0, 0.0, 0.5, 1.0, 0.0];
    let answered = [0usize, 1, 2, 4, 5];
    assert_eq!(got.len(), 5, "{got:?}");
    for (row, (&q, &y)) in got.iter().zip(answered.iter().zip(&targets)) {
        assert_eq!((row.0, row.1, row.2), (want[q].0, want[q].1, y));
        assert!(row.4 && row.3 == "alice");
    }
    foreign_env_is_labelled_from_strips(&browser, tmp.path());
    if std::env::var_os("MPEDS_SCREENSHOT").is_some() {
        screenshot(&browser, tmp.path());
    }
}

/// The foreign-spec fixture (MPE2's speaker-listener) as a dataset.
fn import_foreign(dir: &Path) -> PathBuf {
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/foreign/speaker_listener");
    let out = dir.join("foreign");
    let status = Command::new(BIN)
        .arg("import")
        .arg("--spec")
        .arg(fixture.join("spec.json"))
        .arg("--steps")
        .arg(fixture.join("steps.parquet"))
        .arg("--episodes")
        .arg(fixture.join("episodes.parquet"))
        .arg("-o")
        .arg(&out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    out
}

/// A dataset of an env mpeds cannot draw: the page shows action strips and
/// sparklines, and labels by keyboard as for any other.
fn foreign_env_is_labelled_from_strips(browser: &Browser, tmp: &Path) {
    let ds = import_foreign(tmp);
    let server = Annotate::start(&[ds.to_str().unwrap(), "--annotator", "erin", "--pairs", "2"]);
    browser.goto(&server.url);
    let first = browser.wait_for_pair(None);
    let legend = browser.eval("return document.getElementById('legend').textContent;");
    assert!(
        legend.as_str().unwrap().contains("Each band is one agent"),
        "{legend}"
    );
    browser.eval("frame = 12; playing = false; document.getElementById('play').textContent = 'Play'; draw();");
    if std::env::var_os("MPEDS_SCREENSHOT").is_some() {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/annotate-foreign.png");
        std::fs::write(&out, browser.screenshot_png()).unwrap();
    }
    browser.key("1");
    assert_ne!(
        browser.wait_for_pair(first),
        first,
        "moved on to the next pair"
    );
    drop(server);
    let (answers, _) = read_journal(&journal_path(&ds, "erin")).unwrap();
    assert_eq!(answers.len(), 1);
}

#[test]
fn a_foreign_env_is_sent_as_actions_and_observations() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = import_foreign(tmp.path());
    let server = Annotate::start(&[ds.to_str().unwrap(), "--annotator", "fay", "--pairs", "1"]);
    let (status, next) = http(server.port, "GET", "/api/next", None);
    assert_eq!(status, 200);
    assert_eq!(next["env"], "simple_speaker_listener_v4");
    assert_eq!(next["agents"], json!(["speaker_0", "listener_0"]));
    assert_eq!(next["actions"], json!([3, 5]));
    assert_eq!(next["entities"], json!([]), "no scene to draw");
    for side in ["left", "right"] {
        let actions = next[side]["actions"].as_array().unwrap();
        let obs = next[side]["obs"].as_array().unwrap();
        assert_eq!(actions.len(), 25);
        assert!(actions
            .iter()
            .all(|a| a[0].as_u64() < Some(3) && a[1].as_u64() < Some(5)));
        // Every step's observations and the final one, unpadded: 3 + 11 values.
        assert_eq!(obs.len(), 26);
        assert!(obs.iter().all(|o| o.as_array().unwrap().len() == 14));
    }
}

/// docs/annotate.png: a reference pair (the expert, with some noise) mid-animation.
fn screenshot(browser: &Browser, tmp: &Path) {
    let expert = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/policies/reference/expert");
    let ds = generate(
        tmp,
        "reference",
        expert.to_str().unwrap(),
        &["--epsilon", "0.3"],
    );
    let server = Annotate::start(&[
        ds.to_str().unwrap(),
        "--annotator",
        "screenshot",
        "--pairs",
        "3",
    ]);
    // A viewport of about 1200 x 700 (the window's frame takes the rest).
    browser.cmd(
        "POST",
        "window/rect",
        Some(json!({ "width": 1200, "height": 843 })),
    );
    browser.goto(&server.url);
    browser.wait_for_pair(None);
    // Halfway through the episode, paused, so the picture shows paths and words.
    browser.eval(
        "frame = 14; playing = false; document.getElementById('play').textContent = 'Play'; draw();",
    );
    let png = browser.screenshot_png();
    assert_eq!(&png[1..4], b"PNG");
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/annotate.png");
    std::fs::write(&out, png).unwrap();
    println!("screenshot written to {}", out.display());
}

#[test]
fn the_server_refuses_what_it_should() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "tag", "random", &[]);
    let dir = ds.to_str().unwrap();

    // Another address than the loopback without a token: refused at start, one line.
    let out = Command::new(BIN)
        .args([
            "annotate",
            dir,
            "--annotator",
            "bob",
            "--host",
            "0.0.0.0",
            "--port",
            "0",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success());
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("--token"), "{err}");

    let token = "s3cret-token";
    let server = Annotate::start(&[
        dir,
        "--annotator",
        "bob",
        "--pairs",
        "4",
        "--host",
        "0.0.0.0",
        "--token",
        token,
    ]);
    assert!(
        server.url.ends_with(&format!("?token={token}")),
        "{}",
        server.url
    );
    // One server per annotator: a second one for bob is refused while the first runs.
    let out = Command::new(BIN)
        .args([
            "annotate",
            dir,
            "--annotator",
            "bob",
            "--pairs",
            "4",
            "--port",
            "0",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success());
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("another `mpeds annotate`"), "{err}");
    let port = server.port;
    let get = |path: &str, extra: &str| {
        let req = format!("GET {path} HTTP/1.1\r\nHost: 10.1.2.3:{port}\r\n{extra}\r\n");
        raw(port, req.as_bytes()).map(|(s, _)| s)
    };
    let with_token = format!("X-Mpeds-Token: {token}\r\n");
    assert_eq!(get("/", ""), Some(401), "no token");
    assert_eq!(get("/?token=wrong-token", ""), Some(401), "wrong token");
    assert_eq!(
        get("/api/next", "X-Mpeds-Token: s3cret-tokeN\r\n"),
        Some(401)
    );
    assert_eq!(get(&format!("/?token={token}"), ""), Some(200));
    assert_eq!(get("/api/next", &with_token), Some(200));
    for path in [
        "/../../etc/passwd",
        "/%2e%2e/%2e%2e/etc/passwd",
        "/page.html",
        "/api",
    ] {
        assert_eq!(get(path, &with_token), Some(404), "{path}");
    }
    // Garbage and oversize bodies: 400; an oversize header section: hyper's 431.
    assert_eq!(raw(port, b"hello\r\n\r\n").map(|r| r.0), Some(400));
    assert_eq!(
        raw(port, b"GET / HTTP/1.1\r\nno colon here\r\n\r\n").map(|r| r.0),
        Some(400)
    );
    let big = format!(
        "POST /api/answer HTTP/1.1\r\nHost: x\r\n{with_token}Content-Type: application/json\r\n\
         Content-Length: {}\r\n\r\n{}",
        70_000,
        "x".repeat(70_000)
    );
    assert_eq!(
        raw(port, big.as_bytes()).map(|r| r.0),
        Some(400),
        "body over 64 KB"
    );
    let head = format!("GET / HTTP/1.1\r\nX-Pad: {}\r\n\r\n", "y".repeat(20_000));
    assert_eq!(
        raw(port, head.as_bytes()).map(|r| r.0),
        Some(431),
        "header over 16 KB"
    );
    // Answers: JSON only, known queries only, once.
    let post = |body: &str, ctype: &str| {
        let req = format!(
            "POST /api/answer HTTP/1.1\r\nHost: x\r\n{with_token}Content-Type: {ctype}\r\n\
             Content-Length: {}\r\n\r\n{body}",
            body.len()
        );
        raw(port, req.as_bytes()).unwrap()
    };
    let ok = r#"{"query":0,"choice":"a","shown_at_ms":1}"#;
    assert_eq!(post(ok, "text/plain").0, 415);
    assert_eq!(
        post(
            r#"{"query":99,"choice":"a","shown_at_ms":1}"#,
            "application/json"
        )
        .0,
        400
    );
    assert_eq!(
        post(
            r#"{"query":0,"choice":"maybe","shown_at_ms":1}"#,
            "application/json"
        )
        .0,
        400
    );
    assert_eq!(post("{", "application/json").0, 400);
    assert_eq!(post(ok, "application/json").0, 200);
    assert_eq!(post(ok, "application/json").0, 409, "answered twice");
    // What the page is sent: positions and looks, no reward, return or episode id.
    let (status, next) = {
        let req = format!("GET /api/next HTTP/1.1\r\nHost: x\r\n{with_token}\r\n");
        let (s, body) = raw(port, req.as_bytes()).unwrap();
        (s, serde_json::from_str::<Value>(&body).unwrap())
    };
    assert_eq!(status, 200);
    assert_eq!(next["query"], 1);
    assert_eq!(next["left"]["pos"].as_array().unwrap().len(), 27);
    let keys: Vec<&String> = next.as_object().unwrap().keys().collect();
    for k in keys {
        assert!(
            !["a", "b", "reward", "return", "true_return"].contains(&k.as_str()),
            "{k}"
        );
    }
    drop(server);

    // On the loopback without a token, the Host header must name the loopback.
    let server = Annotate::start(&[dir, "--annotator", "carol", "--pairs", "2"]);
    let port = server.port;
    let get = |host: &str| {
        let req = format!("GET /api/next HTTP/1.1\r\nHost: {host}\r\n\r\n");
        raw(port, req.as_bytes()).map(|(s, _)| s)
    };
    assert_eq!(get(&format!("127.0.0.1:{port}")), Some(200));
    assert_eq!(get(&format!("localhost:{port}")), Some(200));
    assert_eq!(get("attacker.example"), Some(403), "DNS rebinding");
    // A slow client does not hold the server: others are served meanwhile.
    let _slow = TcpStream::connect(("127.0.0.1", port)).unwrap();
    assert_eq!(get(&format!("127.0.0.1:{port}")), Some(200));
}

/// A queries file as `mpeds query` writes it: pair, a, b (u32) and score (f64).
fn write_queries(path: &Path, rows: &[(u32, u32, u32)]) {
    use arrow::array::{ArrayRef, Float64Array, RecordBatch, UInt32Array};
    use std::sync::Arc;
    let col = |f: fn(&(u32, u32, u32)) -> u32| -> ArrayRef {
        Arc::new(UInt32Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let batch = RecordBatch::try_from_iter([
        ("pair", col(|r| r.0)),
        ("a", col(|r| r.1)),
        ("b", col(|r| r.2)),
        (
            "score",
            Arc::new(Float64Array::from(vec![0.5; rows.len()])) as ArrayRef,
        ),
    ])
    .unwrap();
    let file = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

#[test]
fn a_queries_file_is_asked_exactly_in_its_order() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "reference", "random", &[]);
    let dir = ds.to_str().unwrap();
    let queries = tmp.path().join("q.parquet");
    write_queries(&queries, &[(7, 3, 5), (2, 19, 0)]);
    let server = Annotate::start(&[
        dir,
        "--annotator",
        "dan",
        "--queries",
        queries.to_str().unwrap(),
    ]);
    let port = server.port;
    let (status, next) = http(port, "GET", "/api/next", None);
    assert_eq!(status, 200);
    assert_eq!(next["query"], 7);
    assert_eq!(next["progress"], json!({ "answered": 0, "total": 2 }));
    // reference sends each frame's words and the goals too.
    assert_eq!(next["left"]["words"].as_array().unwrap().len(), 27);
    assert_eq!(next["left"]["goals"].as_array().unwrap().len(), 2);
    let answer = json!({ "query": 7, "choice": "tie", "shown_at_ms": 5 });
    assert_eq!(http(port, "POST", "/api/answer", Some(&answer)).0, 200);
    assert_eq!(http(port, "GET", "/api/next", None).1["query"], 2);
    drop(server);
    let (answers, _) = read_journal(&journal_path(&ds, "dan")).unwrap();
    assert_eq!(answers.len(), 1);
    assert_eq!((answers[0].query, answers[0].a, answers[0].b), (7, 3, 5));
    assert_eq!(answers[0].choice, Choice::Tie);
    assert_eq!(answers[0].shown_at_ms, 5);

    // An episode the dataset does not have: one line naming the file.
    write_queries(&queries, &[(0, 1, 2), (1, 3, 20)]);
    let out = Command::new(BIN)
        .args([
            "annotate",
            dir,
            "--annotator",
            "dan",
            "--port",
            "0",
            "--queries",
        ])
        .arg(&queries)
        .output()
        .unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(!out.status.success());
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("q.parquet") && err.contains("episode 20 is not in the dataset"),
        "{err}"
    );
}

impl Browser {
    /// Type `name` into the team page's name form (waiting for it) and press Enter.
    fn sign_in(&self, name: &str) {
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
    fn settle(&self, previous: Option<u32>) -> (String, Option<u32>) {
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

/// Both people answer (by key) until both pages are done; the tickets each saw.
fn label_together(people: &[(&Browser, &str)]) -> Vec<Vec<u32>> {
    let mut shown = vec![Vec::new(); people.len()];
    let mut last: Vec<Option<u32>> = vec![None; people.len()];
    let mut done = vec![false; people.len()];
    while done.iter().any(|d| !d) {
        for (i, (browser, key)) in people.iter().enumerate() {
            if done[i] {
                continue;
            }
            match browser.settle(last[i]) {
                (s, _) if s == "done" => done[i] = true,
                (s, q) if s == "ready" => {
                    shown[i].push(q.unwrap());
                    browser.key(key);
                    last[i] = q;
                }
                _ => std::thread::sleep(Duration::from_millis(50)), // pairs held by others
            }
        }
    }
    shown
}

#[test]
#[ignore = "needs chromium and chromedriver (apt-get install chromium chromium-driver); .ci/run installs them and runs it"]
fn two_annotators_through_the_name_page() {
    let (chromium, chromedriver) = browser_tools().unwrap_or_else(|why| panic!("{why}"));
    // Two sessions, two profiles: each its own localStorage, so its own name.
    let alice = Browser::start(&chromium, &chromedriver);
    let bob = Browser::start(&chromium, &chromedriver);
    let pairs_of = |ds: &Path, who: &str| -> Vec<(u32, u32)> {
        let (rows, _) = read_journal(&journal_path(ds, who)).unwrap();
        assert!(rows.iter().all(|r| r.annotator == who));
        rows.iter().map(|r| (r.a.min(r.b), r.a.max(r.b))).collect()
    };
    for overlap in [1usize, 2] {
        let tmp = tempfile::tempdir().unwrap();
        let ds = generate(tmp.path(), "spread", "random", &[]);
        let k = overlap.to_string();
        let server = Annotate::start(&[ds.to_str().unwrap(), "--pairs", "4", "--overlap", &k]);
        alice.goto(&server.url);
        alice.sign_in("alice");
        let held = alice.wait_for_pair(None);
        // A reload keeps the name and the leased pair.
        alice.refresh();
        assert_eq!(
            alice.wait_for_pair(None),
            held,
            "the lease survives a reload"
        );
        bob.goto(&server.url);
        bob.sign_in("bob");
        let shown = label_together(&[(&alice, "1"), (&bob, "2")]);
        let (pa, pb) = (pairs_of(&ds, "alice"), pairs_of(&ds, "bob"));
        let distinct = |p: &[(u32, u32)]| p.iter().collect::<std::collections::HashSet<_>>().len();
        assert_eq!(
            (distinct(&pa), distinct(&pb)),
            (pa.len(), pb.len()),
            "never twice"
        );
        if overlap == 1 {
            assert_eq!((pa.len(), pb.len()), (2, 2), "{shown:?}");
            assert!(
                pa.iter().all(|p| !pb.contains(p)),
                "disjoint: {pa:?} {pb:?}"
            );
            assert!(shown[0].iter().all(|t| !shown[1].contains(t)));
        } else {
            assert_eq!((pa.len(), pb.len()), (4, 4), "{shown:?}");
            assert!(pa.iter().all(|p| pb.contains(p)), "the same pairs");
        }
    }
}
