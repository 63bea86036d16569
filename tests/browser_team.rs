//! Team mode in a real headless Chromium (see tests/browser.rs for the tools and
//! why these tests are #[ignore]d where Chromium is missing): two people at once
//! through the name page, and the status page.
//!
//! `MPEDS_SCREENSHOT=1 cargo test --release --test browser_team -- --ignored` also
//! writes docs/annotate-status.png.

use std::path::Path;
use std::time::{Duration, Instant};

use mpeds::annotate::{draw_queries, now_ms};
use mpeds::data::annotations::{Answer, Choice, Journal};
use mpeds::data::gold::GoldSet;
use mpeds::data::label::true_returns;
use mpeds::data::Dataset;
use serde_json::json;

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{generate, Annotate};
#[path = "common/browser.rs"]
mod browser;
use browser::{browser_tools, Browser};
#[path = "common/team.rs"]
mod team_api;
use team_api::{journal, next, pair};

/// Both people answer (by key) until both pages are done; the tickets each saw.
fn label_together(people: &[(&Browser, &str)]) -> Vec<Vec<u64>> {
    let mut shown = vec![Vec::new(); people.len()];
    let mut last: Vec<Option<u64>> = vec![None; people.len()];
    let mut done = vec![false; people.len()];
    let deadline = Instant::now() + Duration::from_secs(120);
    while done.iter().any(|d| !d) {
        assert!(
            Instant::now() < deadline,
            "the pages never got done: {shown:?}"
        );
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
        let rows = journal(ds, who);
        assert!(rows.iter().all(|r| r.annotator == who));
        rows.iter().map(pair).collect()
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
    let args = [
        ds.to_str().unwrap(),
        "--pairs",
        "60",
        "--overlap",
        "2",
        "--gold",
        "0.1",
    ];
    // The first start picks the gold pairs; then a session as four people left it
    // goes straight into their journals, so the page shows careful and careless
    // people: ana and ben answer by the true returns, chloe ties a lot, dev guesses.
    drop(Annotate::start(&args));
    write_session(&ds);
    let server = Annotate::start(&args);
    let p = server.port;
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
    for needle in ["ana", "dev", "Fleiss", "of them gold"] {
        assert!(text.contains(needle), "{needle} not on the page: {text}");
    }
    if std::env::var_os("MPEDS_SCREENSHOT").is_some() {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/annotate-status.png");
        std::fs::write(&out, browser.screenshot_png()).unwrap();
        println!("screenshot written to {}", out.display());
    }
}

/// Journals of a session on `ds` (60 pairs drawn with seed 0, overlap 2, its
/// gold.json): ana and ben share the first 30 pairs, chloe and dev the next ones;
/// about one pair in ten is gold.
fn write_session(ds: &Path) {
    let dataset = Dataset::open(ds).unwrap();
    let ids = dataset.episode_ids().unwrap();
    let (rid, ret, _) = true_returns(&dataset).unwrap();
    let value = |e: u32| ret[rid.iter().position(|&i| i == e).unwrap()];
    let queries = draw_queries(&ids, 60, 0).unwrap();
    let gold = GoldSet::read(ds).unwrap().expect("gold.json");
    let start = now_ms() - 5 * 60 * 1000;
    // (name, the list's pairs, seconds per answer)
    let people = [
        ("ana", 0..30, 6.5),
        ("ben", 0..26, 4.0),
        ("chloe", 30..52, 2.5),
        ("dev", 30..44, 1.2),
    ];
    for (who, range, secs) in people {
        let mut journal = Journal::open(ds, who).unwrap();
        let mut t = start;
        let mut n = 0u64;
        let mut shown = Vec::new();
        for (k, i) in range.enumerate() {
            if k % 9 == 4 && (k / 9) < gold.pairs.len() {
                let g = gold.pairs[k / 9];
                shown.push((g.id, g.a, g.b, true));
            }
            let q = queries[i];
            shown.push((q.id, q.a, q.b, false));
        }
        for (id, a, b, is_gold) in shown {
            n += 1;
            let better = if value(a) >= value(b) {
                Choice::A
            } else {
                Choice::B
            };
            let worse = if better == Choice::A {
                Choice::B
            } else {
                Choice::A
            };
            let choice = match who {
                // Gold: dev misses every other one; the others are careful there.
                "dev" if is_gold && n % 2 == 1 => worse,
                _ if is_gold => better,
                "chloe" if n % 5 < 2 => Choice::Tie,
                "dev" if n % 6 == 0 => Choice::Skip,
                "dev" if n % 2 == 0 => worse,
                "ben" if n % 7 == 3 => worse,
                _ => better,
            };
            let took = (secs * 1000.0 * (0.6 + 0.8 * ((n * 37 % 11) as f64 / 10.0))) as i64;
            journal
                .append(&Answer {
                    query: id,
                    a,
                    b,
                    choice,
                    annotator: who.to_string(),
                    shown_at_ms: t,
                    answered_at_ms: t + took,
                    gold: is_gold,
                })
                .unwrap();
            t += took + 400;
        }
    }
}
