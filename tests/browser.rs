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
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use mpeds::data::annotations::{journal_path, read_journal, Choice};

mod common;
use common::{mpeds, ok};

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{generate, http, raw, Annotate, BIN};
#[path = "common/browser.rs"]
mod browser;
use browser::{browser_tools, Browser};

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
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the answer never reached the journal"
        );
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
    assert_eq!(shown, (0..6).collect::<Vec<u64>>());

    // Merged, the pairs hold exactly those answers (the skip is counted, not a row).
    ok(mpeds().args(["annotate", "--merge"]).arg(&ds));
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
