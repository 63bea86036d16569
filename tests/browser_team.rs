//! Team mode in a real headless Chromium (see tests/browser.rs for the tools and
//! why these tests are #[ignore]d where Chromium is missing): two people at once
//! through the name page, and the status page.
//!
//! `MPEDS_SCREENSHOT=1 cargo test --release --test browser_team -- --ignored` also
//! writes docs/annotate-status.png.

use std::path::Path;
use std::time::{Duration, Instant};

use mpeds::data::annotations::{journal_path, read_journal};
use serde_json::json;

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{generate, Annotate};
#[path = "common/browser.rs"]
mod browser;
use browser::{browser_tools, Browser};
#[path = "common/team.rs"]
mod team_api;
use team_api::{answer, next};

/// Both people answer (by key) until both pages are done; the tickets each saw.
fn label_together(people: &[(&Browser, &str)]) -> Vec<Vec<u64>> {
    let mut shown = vec![Vec::new(); people.len()];
    let mut last: Vec<Option<u64>> = vec![None; people.len()];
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
            // Split between them: who gets more depends on whose page asks first.
            assert_eq!(pa.len() + pb.len(), 4, "{shown:?}");
            assert!(!pa.is_empty() && !pb.is_empty(), "{shown:?}");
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

#[test]
#[ignore = "needs chromium and chromedriver (apt-get install chromium chromium-driver); .ci/run installs them and runs it"]
fn the_status_page_shows_each_persons_quality() {
    let (chromium, chromedriver) = browser_tools().unwrap_or_else(|why| panic!("{why}"));
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", &[]);
    let server = Annotate::start(&[
        ds.to_str().unwrap(),
        "--pairs",
        "60",
        "--overlap",
        "2",
        "--gold",
        "0.1",
    ]);
    let p = server.port;
    // Four people, answered through the API: two say "a" mostly, one ties a lot,
    // one skips now and then; all stop part-way.
    let people = [("ana", 30), ("ben", 26), ("chloe", 22), ("dev", 14)];
    let style = |who: &str, n: usize| match (who, n % 5) {
        ("chloe", 0 | 1) => "tie",
        ("dev", 0) => "skip",
        (_, 3) => "b",
        _ => "a",
    };
    for round in 0..30 {
        for (who, stop) in people {
            if round >= stop {
                continue;
            }
            let v = next(p, who);
            if v["done"] == json!(true) || v.get("wait_ms").is_some() {
                continue;
            }
            assert_eq!(answer(p, who, &v["query"], style(who, round)).0, 200);
        }
    }
    // dev holds a pair: the dot on their row.
    assert_eq!(next(p, "dev")["done"], json!(false));
    let browser = Browser::start(&chromium, &chromedriver);
    browser.goto(&format!("{}status", server.url));
    let deadline = Instant::now() + Duration::from_secs(30);
    let rows = loop {
        let v = browser.eval(
            "return [document.body.dataset.state, document.querySelectorAll('#rows tr').length, \
             document.getElementById('error').textContent];",
        );
        assert_eq!(v[2], json!(""), "the status page shows an error");
        if v[0] == json!("ready") {
            break v[1].as_u64().unwrap();
        }
        assert!(Instant::now() < deadline, "the status page did not load");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(rows, 4);
    let text = browser.eval("return document.body.innerText;");
    let text = text.as_str().unwrap();
    for needle in ["ana", "dev", "Fleiss", "gold answers"] {
        assert!(text.contains(needle), "{needle} not on the page: {text}");
    }
    if std::env::var_os("MPEDS_SCREENSHOT").is_some() {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/annotate-status.png");
        std::fs::write(&out, browser.screenshot_png()).unwrap();
        println!("screenshot written to {}", out.display());
    }
}
