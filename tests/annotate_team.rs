//! Team mode of `mpeds annotate` over raw HTTP on the loopback: who gets which
//! pair (overlap, leases, never twice to one person), a SIGKILL and restart, the
//! identity rules (names, personal tokens) and the Host rule.

use std::collections::{HashMap, HashSet};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use serde_json::{json, Value};

mod common;
use common::{fails, mpeds};

#[path = "common/annotate.rs"]
mod annotate;
use annotate::{generate, raw, Annotate, BIN};
#[path = "common/team.rs"]
mod team_api;
use team_api::{answer, call, call_host, journal, next, pair, team};

/// Answer everything `name` is given (ticket by ticket, each answer's receipt its
/// line, after the `before` lines already in the journal); the tickets answered.
fn answer_all(port: u16, name: &str, before: usize) -> Vec<u64> {
    let mut tickets = Vec::new();
    loop {
        let v = next(port, name);
        if v["done"] == json!(true) {
            return tickets;
        }
        assert!(
            v.get("wait_ms").is_none(),
            "nobody else holds anything: {v}"
        );
        let (status, r) = answer(port, name, &v["query"], "a");
        assert_eq!(status, 200, "{r}");
        tickets.push(v["query"].as_u64().unwrap());
        assert_eq!(
            r["line"],
            json!(before + tickets.len()),
            "the receipt is the line"
        );
    }
}

#[test]
fn overlap_one_splits_the_pairs_and_overlap_two_shares_them() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", &[]);
    let server = team(&ds, &["--pairs", "4", "--overlap", "1"]);
    let p = server.port;
    let (a, b) = (next(p, "alice"), next(p, "bob"));
    assert_ne!(a["query"], b["query"], "overlap 1: two people, two pairs");
    assert_eq!(a["annotator"], json!("alice"));
    assert!(
        a.get("a").is_none() && a.get("b").is_none(),
        "episodes stay secret"
    );
    // A reload (or a return within the lease) gives the same pair back.
    assert_eq!(next(p, "alice")["query"], a["query"]);
    // Held by alice, so full at overlap 1: bob cannot take it.
    let (status, r) = answer(p, "bob", &a["query"], "a");
    assert_eq!(status, 409, "{r}");
    assert!(r["error"].as_str().unwrap().contains("someone else"), "{r}");
    // Two pairs are held: carol waits for one to come free, which is not done.
    let (status, r) = call(p, "GET", "/api/next", Some("carol"), None, None);
    assert_eq!(status, 200);
    let c = r.clone();
    assert_eq!(c["done"], json!(false));
    assert!(
        c.get("wait_ms").is_none(),
        "two of four pairs are free: {c}"
    );
    // alice's answer: 200 with its line, then 409 on a repeat.
    let (status, r) = answer(p, "alice", &a["query"], "b");
    assert_eq!((status, &r["line"]), (200, &json!(1)), "{r}");
    let (status, r) = answer(p, "alice", &a["query"], "b");
    assert_eq!(status, 409, "{r}");
    assert!(r["error"].as_str().unwrap().contains("already answered"));
    // The fourth pair to dave; then everything is held or answered: erin waits.
    let d = next(p, "dave");
    let e = next(p, "erin");
    assert_eq!(e["done"], json!(false));
    assert!(e["wait_ms"].as_u64().unwrap() > 0, "{e}");
    for (who, v) in [("bob", &b), ("carol", &c), ("dave", &d)] {
        assert_eq!(answer(p, who, &v["query"], "tie").0, 200);
    }
    for who in ["alice", "bob", "carol", "dave", "erin"] {
        assert_eq!(next(p, who)["done"], json!(true), "{who}");
    }
    let mut all = Vec::new();
    for who in ["alice", "bob", "carol", "dave"] {
        let rows = journal(&ds, who);
        assert_eq!(rows.len(), 1, "{who}");
        assert_eq!(rows[0].annotator, who);
        // elapsed_ms puts both times on the server's clock.
        assert_eq!(rows[0].answered_at_ms - rows[0].shown_at_ms, 1500);
        all.push(pair(&rows[0]));
    }
    assert_eq!(
        all.iter().collect::<HashSet<_>>().len(),
        4,
        "disjoint pairs"
    );
    drop(server);

    // Overlap 2: both see the same pairs, neither any twice.
    let tmp2 = tempfile::tempdir().unwrap();
    let ds2 = generate(tmp2.path(), "spread", "random", &[]);
    let server = team(&ds2, &["--pairs", "4", "--overlap", "2"]);
    let p = server.port;
    let (ta, tb) = (answer_all(p, "alice", 0), answer_all(p, "bob", 0));
    assert_eq!(ta.len(), 4);
    assert_eq!(
        ta.iter().collect::<HashSet<_>>(),
        tb.iter().collect::<HashSet<_>>()
    );
    for t in &ta {
        assert_eq!(answer(p, "alice", &json!(t), "a").0, 409, "never twice");
    }
    // Every pair has its two: a third person has nothing left.
    assert_eq!(next(p, "carol")["done"], json!(true));
    let (ja, jb) = (journal(&ds2, "alice"), journal(&ds2, "bob"));
    let pa: HashSet<_> = ja.iter().map(pair).collect();
    assert_eq!((ja.len(), pa.len()), (4, 4));
    assert_eq!(pa, jb.iter().map(pair).collect::<HashSet<_>>());
}

#[test]
fn a_kill_and_restart_resume_each_queue_with_nothing_lost_or_doubled() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "tag", "random", &[]);
    let args = ["--pairs", "6", "--overlap", "1"];
    let server = team(&ds, &args);
    let p = server.port;
    for _ in 0..2 {
        let v = next(p, "alice");
        assert_eq!(answer(p, "alice", &v["query"], "a").0, 200);
    }
    let v = next(p, "bob");
    assert_eq!(answer(p, "bob", &v["query"], "b").0, 200);
    // Handed out before the kill, answered after it: tickets survive the restart.
    let held = next(p, "bob")["query"].clone();
    server.kill();
    let server = team(&ds, &args);
    let p = server.port;
    let (status, r) = answer(p, "bob", &held, "tie");
    assert_eq!((status, &r["line"]), (200, &json!(2)), "{r}");
    // The rest, each answered once; the journals pick up after their last line.
    let rest_a = answer_all(p, "alice", 2);
    let rest_b = answer_all(p, "bob", 2);
    assert_eq!(rest_a.len() + rest_b.len(), 6 - 4);
    let (ja, jb) = (journal(&ds, "alice"), journal(&ds, "bob"));
    let mut pairs: Vec<_> = ja.iter().chain(&jb).map(pair).collect();
    assert_eq!(pairs.len(), 6, "every pair answered once");
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), 6, "and none twice");
    assert_eq!(next(p, "carol")["done"], json!(true));
}

#[test]
fn names_are_checked_and_the_loopback_rules_still_apply() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", &[]);
    let server = team(&ds, &["--pairs", "3"]);
    let p = server.port;
    // The page itself needs no name; the API does.
    let (status, _) = call(p, "GET", "/", None, None, None);
    assert_eq!(status, 200);
    let (status, r) = call(p, "GET", "/api/next", None, None, None);
    assert_eq!((status, &r["need_name"]), (400, &json!(true)), "{r}");
    let long = "x".repeat(65);
    for bad in ["../x", ".hidden", "a b", long.as_str()] {
        let (status, r) = call(p, "GET", "/api/next", Some(bad), None, None);
        assert_eq!(status, 400, "{bad}: {r}");
        assert!(r["error"].as_str().unwrap().contains("1–64 letters"), "{r}");
    }
    let v = next(p, "alice");
    let (status, _) = call_host(
        p,
        "attacker.example",
        "GET",
        "/api/next",
        Some("alice"),
        None,
        None,
    );
    assert_eq!(status, 403, "DNS rebinding");
    // Not JSON, unknown tickets, bad choices: refused, nothing stored.
    let req = format!(
        "POST /api/answer HTTP/1.1\r\nHost: 127.0.0.1:{p}\r\nX-Mpeds-Annotator: alice\r\n\
         Content-Type: text/plain\r\nContent-Length: 2\r\nConnection: close\r\n\r\n{{}}"
    );
    assert_eq!(raw(p, req.as_bytes()).unwrap().0, 415);
    let bad_ticket = v["query"].as_u64().unwrap() ^ 1;
    // An unknown ticket is a pair no longer asked: 409, so the page moves on.
    assert_eq!(answer(p, "alice", &json!(bad_ticket), "a").0, 409);
    assert_eq!(answer(p, "alice", &v["query"], "maybe").0, 400);
    assert!(journal(&ds, "alice").is_empty());
    // A single-annotator server labelling as bob holds bob's journal.
    let single = Annotate::start(&[ds.to_str().unwrap(), "--annotator", "bob", "--pairs", "3"]);
    let (status, r) = call(p, "GET", "/api/next", Some("bob"), None, None);
    assert_eq!(status, 409, "{r}");
    assert!(
        r["error"].as_str().unwrap().contains("another server"),
        "{r}"
    );
    drop(single);
    // One team server per dataset; off the loopback, a team needs --token or
    // --annotators.
    let annotate = |extra: &[&str]| {
        let mut c = mpeds();
        c.arg("annotate").arg(&ds).args(extra).args(["--port", "0"]);
        c
    };
    fails(
        &mut annotate(&["--pairs", "3"]),
        &["one team server per dataset"],
    );
    fails(&mut annotate(&["--host", "0.0.0.0"]), &["--token"]);
}

#[test]
fn personal_tokens_name_their_owners() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", &[]);
    let file = tmp.path().join("team.tsv");
    let (ta, tb) = ("alice-0123456789abcdef", "bob-fedcba9876543210");
    std::fs::write(&file, format!("# the team\nalice\t{ta}\nbob\t{tb}\n")).unwrap();
    let file = file.to_str().unwrap();
    // --json names each person's URL.
    let mut child = Command::new(BIN)
        .args([
            "annotate",
            ds.to_str().unwrap(),
            "--pairs",
            "4",
            "--annotators",
            file,
        ])
        .args(["--port", "0", "--json"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let line = BufReader::new(child.stdout.take().unwrap())
        .lines()
        .next()
        .unwrap()
        .unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    let v: Value = serde_json::from_str(&line).unwrap();
    let urls: HashMap<String, String> = v["urls"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| {
            (
                u["annotator"].as_str().unwrap().to_string(),
                u["url"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert!(urls["alice"].ends_with(&format!("?token={ta}")), "{v}");
    assert!(urls["bob"].ends_with(&format!("?token={tb}")), "{v}");

    let server = team(&ds, &["--pairs", "4", "--annotators", file]);
    let p = server.port;
    assert!(server.url.contains(ta), "{}", server.url);
    for token in [None, Some("alice-0123456789abcdeX"), Some("")] {
        let (status, _) = call(p, "GET", "/api/next", Some("alice"), token, None);
        assert_eq!(status, 401, "{token:?}");
    }
    let (status, _) = call(p, "GET", &format!("/?token={tb}"), None, None, None);
    assert_eq!(status, 200);
    // The token names the person; the header's name is ignored.
    let (status, v) = call(p, "GET", "/api/next", Some("mallory"), Some(ta), None);
    assert_eq!((status, &v["annotator"]), (200, &json!("alice")), "{v}");
    let body = json!({ "query": v["query"], "choice": "a", "elapsed_ms": 10 });
    let (status, r) = call(p, "POST", "/api/answer", Some("bob"), Some(ta), Some(&body));
    assert_eq!(status, 200, "{r}");
    assert_eq!(journal(&ds, "alice").len(), 1);
    assert!(journal(&ds, "bob").is_empty() && journal(&ds, "mallory").is_empty());
    // The status page takes a personal token, and shows nobody's gold figures to it.
    let (status, s) = call(p, "GET", "/api/status", None, Some(tb), None);
    assert_eq!(status, 200, "{s}");
    assert_eq!(s["annotators"][0]["annotator"], json!("alice"), "{s}");
    assert_eq!(s["annotators"][0]["gold_answered"], Value::Null, "{s}");
    assert_eq!(call(p, "GET", "/api/status", None, None, None).0, 401);
    // A query-string token works too; the Host rule holds on the loopback.
    let (status, v) = call(p, "GET", &format!("/api/next?token={tb}"), None, None, None);
    assert_eq!((status, &v["annotator"]), (200, &json!("bob")), "{v}");
    let (status, _) = call_host(p, "evil.example", "GET", "/api/next", None, Some(tb), None);
    assert_eq!(status, 403);
    // A personal token is not a shared one: --token and --annotators together are
    // refused, as is a team file with --annotator.
    for extra in [["--token", "shared-secret"], ["--annotator", "carol"]] {
        fails(
            mpeds()
                .args(["annotate", ds.to_str().unwrap(), "--annotators", file])
                .args(extra),
            &["cannot be used with"],
        );
    }
}
