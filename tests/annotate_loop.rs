//! A team's quality control and the active loop, over raw HTTP on the loopback:
//! gold pairs in the queues, the status page, `--merge --min-gold` on what a
//! session stored, and rounds of training while people label.

use std::collections::HashSet;
use std::path::Path;
use std::time::{Duration, Instant};

use mpeds::annotate::rounds::round_queries;
use mpeds::data::gold::GoldSet;
use mpeds::data::label::true_returns;
use mpeds::data::Dataset;
use mpeds::prefs::{normalize, Normalize};
use serde_json::{json, Value};

mod common;
use common::{fails, json as last_json, mpeds, ok};

#[path = "common/annotate.rs"]
mod annotate;
#[path = "common/team.rs"]
mod team_api;
use team_api::{answer, call, journal, next, pair, team};

fn dataset(dir: &Path, episodes: u32) -> std::path::PathBuf {
    let out = dir.join("ds");
    ok(mpeds()
        .args(["generate", "--env", "spread", "--policy", "random"])
        .args(["--episodes", &episodes.to_string(), "--seed", "3", "-o"])
        .arg(&out));
    out
}

/// Whether `row` answers one of round k's queries.
fn in_round(ds: &Path, k: u32, row: &mpeds::data::annotations::Answer) -> bool {
    let chosen: HashSet<(u32, u32)> = round_queries(ds, k)
        .unwrap()
        .iter()
        .map(|q| (q.a.min(q.b), q.a.max(q.b)))
        .collect();
    chosen.contains(&pair(row)) && (row.query / 1_000_000 == k || row.query < 1_000_000)
}

fn status(port: u16) -> Value {
    let (code, v) = call(port, "GET", "/api/status", None, None, None);
    assert_eq!(code, 200, "{v}");
    v
}

/// Everything `name` is given, answered with `choose(page)`; the pages.
fn label_all(port: u16, name: &str, choose: &dyn Fn(&Value) -> &'static str) -> Vec<Value> {
    let mut pages = Vec::new();
    loop {
        let v = next(port, name);
        if v["done"] == json!(true) {
            return pages;
        }
        assert!(
            v.get("wait_ms").is_none(),
            "nobody else holds anything: {v}"
        );
        let (code, r) = answer(port, name, &v["query"], choose(&v));
        assert_eq!(code, 200, "{r}");
        pages.push(v);
    }
}

#[test]
fn gold_pairs_ride_in_the_queues_and_judge_people_without_becoming_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), 30);
    let args = [
        "--pairs",
        "40",
        "--overlap",
        "2",
        "--gold",
        "0.1",
        "--gold-pairs",
        "5",
    ];
    let server = team(&ds, &args);
    let p = server.port;

    // The set: 5 pairs whose z-scored true returns differ by a standard deviation
    // or more, none of them one of the session's pairs.
    let gold = GoldSet::read(&ds)
        .unwrap()
        .expect("gold.json written at start");
    assert_eq!((gold.pairs.len(), gold.margin), (5, 1.0));
    let (ids, ret, _) = true_returns(&Dataset::open(&ds).unwrap()).unwrap();
    let z = normalize(&ret, Normalize::Zscore);
    let zof = |e: u32| z[ids.iter().position(|&i| i == e).unwrap()];
    for g in &gold.pairs {
        assert!((zof(g.a) - zof(g.b)).abs() >= 1.0, "{g:?}");
    }

    // alice answers every gold pair right, bob every one wrong; both say "a" on
    // the rest. The page cannot tell a gold pair from another.
    let alice = label_all(p, "alice", &|_| "a");
    let keys = |v: &Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert!(alice.iter().all(|v| keys(v) == keys(&alice[0])));
    let ja = journal(&ds, "alice");
    let gold_rows: Vec<_> = ja.iter().filter(|a| a.gold).collect();
    // 40 pairs + about one gold pair in ten, where depends on the person (and on
    // the dataset's secret key).
    let ga = gold_rows.len();
    assert!((3..=5).contains(&ga) && ja.len() == 40 + ga, "{ja:?}");
    for a in &gold_rows {
        let g = gold.get(a.a, a.b).expect("a gold row is a gold pair");
        assert_eq!(a.query, g.id, "a gold row names its gold id");
    }
    // bob says "tie" to everything: wrong on every gold pair, which differ clearly.
    let mut bob_gold = 0;
    loop {
        let v = next(p, "bob");
        if v["done"] == json!(true) {
            break;
        }
        let (code, r) = answer(p, "bob", &v["query"], "tie");
        assert_eq!(code, 200, "{r}");
        if journal(&ds, "bob").last().unwrap().gold {
            bob_gold += 1;
        }
    }
    assert!(
        (3..=5).contains(&bob_gold),
        "bob gets the same share: {bob_gold}"
    );
    // Each pair has its two answers; gold is not held to the overlap.
    let jb = journal(&ds, "bob");
    let list: HashSet<_> = ja.iter().filter(|a| !a.gold).map(pair).collect();
    assert_eq!(list, jb.iter().filter(|a| !a.gold).map(pair).collect());
    assert_eq!(next(p, "carol")["done"], json!(true));

    // The status page and its JSON: same access rules, everyone's row.
    let (code, _) = call(p, "GET", "/status", None, None, None);
    assert_eq!(code, 200);
    let s = status(p);
    assert_eq!(s["overlap"], json!(2));
    assert_eq!(s["pairs"]["pairs"], json!(40));
    assert_eq!(s["pairs"]["full"], json!(40));
    assert_eq!(s["pairs"]["answers"], json!(80));
    assert_eq!(s["pairs"]["gold_answers"], json!(ga + bob_gold));
    assert_eq!(s["gold"], json!({ "pairs": 5, "share": 0.1 }));
    let row = |name: &str| {
        s["annotators"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["annotator"] == json!(name))
            .unwrap()
            .clone()
    };
    let (ra, rb) = (row("alice"), row("bob"));
    assert_eq!(
        (ra["answers"].clone(), rb["answers"].clone()),
        (json!(40 + ga), json!(40 + bob_gold))
    );
    // alice said "a" on gold: right where the left one is better. A tie is wrong.
    let right = gold_rows
        .iter()
        .filter(|a| gold.get(a.a, a.b).unwrap().correct(a.a, a.b, a.choice) == Some(true))
        .count();
    assert_eq!(ra["gold_correct"], json!(right));
    assert_eq!(
        (rb["gold_correct"].clone(), rb["gold_accuracy"].clone()),
        (json!(0), json!(0.0))
    );
    assert_eq!(rb["tie_rate"], json!(1.0));
    assert_eq!(s["answers_last_5_min"], json!(80 + ga + bob_gold));
    // Asked again with no answer in between: the same reading.
    assert_eq!(status(p), s);
    let (code, _) = call(p, "POST", "/api/status", None, None, Some(&json!({})));
    assert_eq!(code, 405);

    // A restart with other gold settings is refused, naming the file and the
    // settings it was picked with; the same ones are taken.
    drop(server);
    fails(
        mpeds().arg("annotate").arg(&ds).args([
            "--pairs",
            "40",
            "--gold",
            "0.1",
            "--gold-pairs",
            "6",
            "--port",
            "0",
        ]),
        &["gold.json", "--gold-pairs 5"],
    );
    let again = team(&ds, &args);
    assert_eq!(next(again.port, "alice")["done"], json!(true));
    drop(again);

    // Merged: no gold row becomes a label, and whoever is below the bar is left
    // out (bob for sure; alice if "a" was right on fewer than half her gold pairs).
    let merged = last_json(&ok(mpeds()
        .args([
            "annotate",
            "--merge",
            "--min-gold",
            "0.5",
            "--min-gold-answers",
            "3",
        ])
        .arg("--json")
        .arg(&ds)));
    let out: Vec<&str> = merged["left_out"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["annotator"].as_str().unwrap())
        .collect();
    let alice_kept = 2 * right >= gold_rows.len();
    let expect: Vec<&str> = if alice_kept {
        vec!["bob"]
    } else {
        vec!["alice", "bob"]
    };
    assert_eq!(out, expect, "{merged}");
    let added = if alice_kept { 40 } else { 0 };
    assert_eq!(
        merged["added"],
        json!(added),
        "alice's 40 answers, no gold: {merged}"
    );
}

#[test]
fn people_label_while_rounds_train_and_each_round_refills_the_queues() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), 40);
    let args = [
        "--pairs",
        "30",
        "--active",
        "--every",
        "20",
        "--ensemble",
        "2",
        "--max-updates",
        "30",
        "--round-pairs",
        "25",
    ];
    let server = team(&ds, &args);
    let p = server.port;
    let manifest = std::fs::read(ds.join("manifest.json")).unwrap();
    let first: HashSet<u64> = (0..20)
        .map(|_| {
            let v = next(p, "alice");
            assert_eq!(answer(p, "alice", &v["query"], "a").0, 200);
            v["query"].as_u64().unwrap()
        })
        .collect();
    // The 20th answer started round 1; answers are taken meanwhile (a round this
    // small may be over before the next request).
    let s = status(p);
    assert_eq!(s["rounds"]["every"], json!(20));
    let started = s["rounds"]["training"] == json!(1)
        || s["rounds"]["completed"].as_array().unwrap().len() == 1;
    assert!(started, "{s}");
    let mut during = 0;
    let deadline = Instant::now() + Duration::from_secs(300);
    let s = loop {
        let s = status(p);
        if s["rounds"]["completed"].as_array().unwrap().len() == 1 {
            break s;
        }
        assert!(Instant::now() < deadline, "round 1 did not finish: {s}");
        if during < 5 {
            let v = next(p, "bob");
            assert_eq!(answer(p, "bob", &v["query"], "b").0, 200);
            during += 1;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let done = &s["rounds"]["completed"][0];
    assert_eq!(done["k"], json!(1));
    // The labels in when its snapshot was taken (some of bob's may be among them).
    let labels = done["labels"].as_u64().unwrap();
    assert!((20..=20 + during).contains(&labels), "{s}");
    let round = ds.join("annotations/rounds/1");
    for f in [
        "round.json",
        "queries.parquet",
        "model/model.safetensors",
        "data/manifest.json",
    ] {
        assert!(round.join(f).exists(), "{f}");
    }
    assert_eq!(
        std::fs::read(ds.join("manifest.json")).unwrap(),
        manifest,
        "DIR untouched"
    );
    // The refill: its 25 pairs (minus any already listed) joined; the 30 first
    // pairs nobody started were retired.
    let added = done["added"].as_u64().unwrap();
    assert!(added > 0 && added <= 25, "{done}");
    let pairs = &s["pairs"];
    assert_eq!(
        pairs["pairs"].as_u64().unwrap() + pairs["retired"].as_u64().unwrap(),
        30 + added
    );
    // carol now gets round 1's pairs (new ones, named k·1,000,000 + pair, or an
    // earlier pair round 1 chose again).
    let v = next(p, "carol");
    assert!(!first.contains(&v["query"].as_u64().unwrap()));
    assert_eq!(answer(p, "carol", &v["query"], "a").0, 200);
    let row = journal(&ds, "carol").pop().unwrap();
    assert!(in_round(&ds, 1, &row), "{row:?}");

    // A restart rebuilds the same list: the same pairs and rounds, nothing redone.
    let before = status(p)["pairs"].clone();
    server.kill();
    let server = team(&ds, &args);
    let after = status(server.port);
    assert_eq!(
        after["pairs"], before,
        "the same list, retired pairs and all"
    );
    assert!(ds.join("annotations/rounds/1/round.json").exists());
    assert!(!ds.join("annotations/rounds/2").exists());
    drop(server);

    // A list that runs out before --every answers: the round starts at once, the
    // page waits for it instead of being told it is done, then gets its pairs.
    let tmp2 = tempfile::tempdir().unwrap();
    let small = dataset(tmp2.path(), 30);
    let server = team(
        &small,
        &[
            "--pairs",
            "20",
            "--active",
            "--every",
            "100",
            "--ensemble",
            "2",
            "--max-updates",
            "20",
        ],
    );
    let p = server.port;
    for _ in 0..20 {
        let v = next(p, "dana");
        assert_eq!(answer(p, "dana", &v["query"], "a").0, 200);
    }
    let v = next(p, "dana");
    assert_eq!(v["done"], json!(false), "a round is coming: {v}");
    let deadline = Instant::now() + Duration::from_secs(300);
    let v = loop {
        let v = next(p, "dana");
        if v.get("wait_ms").is_none() {
            break v;
        }
        assert!(Instant::now() < deadline, "the early round never came");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(v["done"], json!(false), "round 1's pairs: {v}");
    assert_eq!(answer(p, "dana", &v["query"], "b").0, 200);
    assert!(in_round(&small, 1, &journal(&small, "dana").pop().unwrap()));
    drop(server);

    // Flags that make no sense together are refused in one line.
    fails(
        mpeds()
            .arg("annotate")
            .arg(&ds)
            .args(["--active", "--ensemble", "1", "--port", "0"]),
        &["--ensemble 2"],
    );
    fails(
        mpeds()
            .arg("annotate")
            .arg(&ds)
            .args(["--every", "5", "--port", "0"]),
        &["--active"],
    );
    fails(
        mpeds()
            .arg("annotate")
            .arg(&ds)
            .args(["--min-gold", "0.7", "--port", "0"]),
        &["--merge or --active"],
    );
}
