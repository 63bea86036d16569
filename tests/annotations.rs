//! People's labels: journals merged into pairs.parquet (schema version 2), what
//! inspect says about them, and version-1 datasets still read.

mod common;
use common::*;

use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray};
use arrow::datatypes::{Float32Type, TimestampMillisecondType, UInt32Type};
use mpeds::data::annotations::{merge, Answer, Choice, Journal};
use mpeds::data::Dataset;

fn dataset(dir: &Path, episodes: u32) -> PathBuf {
    let out = dir.join("d");
    mpeds()
        .args(["generate", "--env", "spread", "--policy", "heuristic"])
        .args(["--epsilon", "0.5", "--episodes", &episodes.to_string()])
        .args(["--seed", "5", "-o"])
        .arg(&out)
        .assert()
        .success();
    out
}

fn answer(who: &str, query: u32, a: u32, b: u32, choice: Choice) -> Answer {
    Answer {
        query,
        a,
        b,
        choice,
        annotator: who.into(),
        shown_at_ms: 1_765_000_000_000 + query as i64 * 1000,
        answered_at_ms: 1_765_000_000_500 + query as i64 * 1000,
        gold: false,
    }
}

/// (pair, a, b, y, annotator, labelled_at) of every row.
type Row = (u32, u32, u32, f32, Option<String>, Option<i64>);

fn rows(dir: &Path) -> Vec<Row> {
    let ds = Dataset::open(dir).unwrap();
    let mut out = Vec::new();
    for b in ds.read_all("pairs.parquet").unwrap() {
        let c = |n: &str| b.column_by_name(n).unwrap().clone();
        let (pair, a, bb, y, who, at) = (
            c("pair"),
            c("a"),
            c("b"),
            c("y"),
            c("annotator"),
            c("labelled_at"),
        );
        let (pair, a, bb) = (
            pair.as_primitive::<UInt32Type>(),
            a.as_primitive::<UInt32Type>(),
            bb.as_primitive::<UInt32Type>(),
        );
        let y = y.as_primitive::<Float32Type>();
        let who = who.as_string::<i32>();
        let at = at.as_primitive::<TimestampMillisecondType>();
        for i in 0..b.num_rows() {
            out.push((
                pair.value(i),
                a.value(i),
                bb.value(i),
                y.value(i),
                who.is_valid(i).then(|| who.value(i).to_string()),
                at.is_valid(i).then(|| at.value(i)),
            ));
        }
    }
    out
}

#[test]
fn journals_merge_once_beside_simulated_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), 40);
    mpeds()
        .arg("label")
        .arg(&dir)
        .args(["--pairs-per-episode", "2", "--seed", "1"])
        .assert()
        .success();
    let simulated = rows(&dir);
    assert_eq!(simulated.len(), 80);

    let mut alice = Journal::open(&dir, "alice").unwrap();
    for a in [
        answer("alice", 0, 1, 2, Choice::A),
        answer("alice", 1, 3, 4, Choice::B),
        answer("alice", 2, 5, 6, Choice::Tie),
        answer("alice", 3, 7, 8, Choice::Skip),
    ] {
        alice.append(&a).unwrap();
    }
    let mut bob = Journal::open(&dir, "bob").unwrap();
    // bob sees (1, 2) the other way round and agrees with alice; disagrees on (3, 4).
    bob.append(&answer("bob", 0, 2, 1, Choice::B)).unwrap();
    bob.append(&answer("bob", 1, 3, 4, Choice::A)).unwrap();

    let ds = Dataset::open(&dir).unwrap();
    let s = merge(&ds, &["annotate".into(), "--merge".into()], None).unwrap();
    assert_eq!((s.added, s.skips, s.journals), (5, 1, 2));
    let merged = rows(&dir);
    assert_eq!(&merged[..80], &simulated[..], "simulated pairs stay");
    let people: Vec<(u32, u32, f32, &str)> = merged[80..]
        .iter()
        .map(|r| (r.1, r.2, r.3, r.4.as_deref().unwrap()))
        .collect();
    assert_eq!(
        people,
        vec![
            (1, 2, 1.0, "alice"),
            (3, 4, 0.0, "alice"),
            (5, 6, 0.5, "alice"),
            (2, 1, 0.0, "bob"),
            (3, 4, 1.0, "bob"),
        ]
    );
    assert_eq!(merged[80].5, Some(1_765_000_000_500));
    // Pair ids continue after the simulated ones; simulated rows have no annotator.
    assert_eq!(merged[80].0, 80);
    assert!(simulated.iter().all(|r| r.4.is_none() && r.5.is_none()));
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.counts.pairs, Some(85));
    assert_eq!(ds.manifest.annotators["alice"].skips, 1);
    assert_eq!(ds.manifest.annotators["alice"].ties, 1);
    assert_eq!(ds.manifest.lineage.last().unwrap().parents.len(), 2);

    // Merging again adds nothing and leaves every byte as it was.
    let before: Vec<Vec<u8>> = ["pairs.parquet", "manifest.json"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    let again = merge(&ds, &[], None).unwrap();
    assert_eq!((again.added, again.already_merged), (0, 5));
    for (f, b) in ["pairs.parquet", "manifest.json"].iter().zip(&before) {
        assert_eq!(&std::fs::read(dir.join(f)).unwrap(), b, "{f}");
    }
    // A new answer later merges alone.
    alice.append(&answer("alice", 4, 9, 10, Choice::A)).unwrap();
    let third = merge(&Dataset::open(&dir).unwrap(), &[], None).unwrap();
    assert_eq!((third.added, third.already_merged), (1, 5));
    mpeds().arg("verify").arg(&dir).assert().success();

    // inspect: labels per annotator, ties, skips, agreement.
    let out = mpeds()
        .arg("inspect")
        .arg(&dir)
        .arg("--json")
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let labels = &v["labels"];
    let by = |name: &str| {
        labels["annotators"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["annotator"] == name)
            .unwrap()
            .clone()
    };
    assert_eq!(by("alice")["labels"], 4);
    assert_eq!(by("alice")["ties"], 1);
    assert_eq!(by("alice")["skips"], 1);
    assert_eq!(by("simulated")["labels"], 80);
    let g = labels["agreement"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["first"] == "alice" && g["second"] == "bob")
        .unwrap()
        .clone();
    assert_eq!(g["shared_pairs"], 2);
    assert_eq!(g["agreement"], 0.5);
    let text = mpeds().arg("inspect").arg(&dir).output().unwrap();
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("alice and bob agree on 50.0% of the 2 pairs"),
        "{text}"
    );

    // The merged labels train a reward model (a tie is the soft target 0.5).
    mpeds()
        .args(["reward", "train"])
        .arg(&dir)
        .arg("-o")
        .arg(tmp.path().join("rm"))
        .args(["--epochs", "1"])
        .assert()
        .success();
}

#[test]
fn bad_journals_are_refused_with_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), 10);
    let mut j = Journal::open(&dir, "carol").unwrap();
    j.append(&answer("carol", 0, 1, 2, Choice::A)).unwrap();
    j.append(&answer("carol", 1, 3, 99, Choice::A)).unwrap();
    let err = merge(&Dataset::open(&dir).unwrap(), &[], None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("carol.jsonl") && err.contains("answer 2: episode 99 is not in the dataset"),
        "{err}"
    );
    // Nothing was written.
    assert!(!dir.join("pairs.parquet").exists());
    let empty = tempfile::tempdir().unwrap();
    let dir = dataset(empty.path(), 10);
    let err = merge(&Dataset::open(&dir).unwrap(), &[], None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no journals to merge"), "{err}");
}

/// The committed interop base dataset was written with schema version 1 (`y` u8,
/// no annotator columns): it is still read, trained on, and a new label round
/// makes it version 2.
#[test]
fn version_one_datasets_are_read_and_upgraded_by_a_new_label() {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/interop/base");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(base.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["schema_version"], 1, "the fixture is a version-1 dataset");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("v1");
    std::fs::create_dir_all(&dir).unwrap();
    for e in std::fs::read_dir(&base).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    mpeds().arg("verify").arg(&dir).assert().success();
    let before = rows(&dir);
    assert!(before
        .iter()
        .all(|r| (r.3 == 0.0 || r.3 == 1.0) && r.4.is_none()));
    mpeds()
        .args(["reward", "train"])
        .arg(&dir)
        .arg("-o")
        .arg(tmp.path().join("rm"))
        .args(["--epochs", "1"])
        .assert()
        .success();
    mpeds()
        .arg("label")
        .arg(&dir)
        .args(["--append", "--pairs-per-episode", "1", "--seed", "3"])
        .assert()
        .success();
    let after = rows(&dir);
    assert_eq!(&after[..before.len()], &before[..]);
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.schema_version, 2);
    // And a version this mpeds does not know is refused by name.
    let text = std::fs::read_to_string(dir.join("manifest.json"))
        .unwrap()
        .replace("\"schema_version\": 2", "\"schema_version\": 3");
    std::fs::write(dir.join("manifest.json"), text).unwrap();
    let out = mpeds().arg("verify").arg(&dir).output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("schema version 3 is not supported") && err.contains("a newer mpeds"),
        "{err}"
    );
}

#[test]
fn inspect_reports_the_journals_quality() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), 30);
    // Ten pairs both answered (bob sees the odd ones the other way round), as
    // (alice, bob) categories first/second/tie of the smaller id: 4× (0,0),
    // 2× (1,1), (2,2), 2× (0,1), (1,0): agreement 0.7, Cohen's κ 0.27/0.57.
    let plan: [(usize, usize); 10] = [
        (0, 0),
        (0, 0),
        (0, 0),
        (0, 0),
        (1, 1),
        (1, 1),
        (2, 2),
        (0, 1),
        (0, 1),
        (1, 0),
    ];
    let pick = |c: usize, flipped: bool| match (c, flipped) {
        (0, false) | (1, true) => Choice::A,
        (1, false) | (0, true) => Choice::B,
        _ => Choice::Tie,
    };
    let mut alice = Journal::open(&dir, "alice").unwrap();
    let mut bob = Journal::open(&dir, "bob").unwrap();
    for (i, &(ca, cb)) in plan.iter().enumerate() {
        let (x, y) = (2 * i as u32, 2 * i as u32 + 1);
        let mut a = answer("alice", i as u32, x, y, pick(ca, false));
        // alice takes 1, 2, ... 10 s; bob 3 s each.
        a.answered_at_ms = a.shown_at_ms + 1000 * (i as i64 + 1);
        alice.append(&a).unwrap();
        let mut b = if i % 2 == 0 {
            answer("bob", i as u32, x, y, pick(cb, false))
        } else {
            answer("bob", i as u32, y, x, pick(cb, true))
        };
        b.answered_at_ms = b.shown_at_ms + 3000;
        bob.append(&b).unwrap();
    }
    let mut skip = answer("alice", 10, 20, 21, Choice::Skip);
    skip.answered_at_ms = skip.shown_at_ms + 20_000;
    alice.append(&skip).unwrap();
    // Old journals are read and written as they were: no `gold` unless true.
    let line = std::fs::read_to_string(dir.join("annotations/alice.jsonl")).unwrap();
    assert!(!line.contains("gold"), "{line}");

    let v = json(&ok(mpeds().arg("inspect").arg(&dir).arg("--json")));
    let q = &v["journals"];
    let kappa = 0.27 / 0.57;
    let pair = &q["pairwise"][0];
    assert_eq!(
        (pair["first"].as_str(), pair["shared"].as_u64()),
        (Some("alice"), Some(10))
    );
    assert!((pair["agreement"].as_f64().unwrap() - 0.7).abs() < 1e-12);
    assert!((pair["cohen_kappa"].as_f64().unwrap() - kappa).abs() < 1e-12);
    let (a, b) = (&q["annotators"][0], &q["annotators"][1]);
    assert_eq!(a["annotator"], "alice");
    assert_eq!(
        (
            a["answers"].as_u64(),
            a["ties"].as_u64(),
            a["skips"].as_u64()
        ),
        (Some(11), Some(1), Some(1))
    );
    assert!((a["tie_rate"].as_f64().unwrap() - 1.0 / 11.0).abs() < 1e-12);
    assert!((a["skip_rate"].as_f64().unwrap() - 1.0 / 11.0).abs() < 1e-12);
    // 1..10 s and 20 s: the median of eleven is 6 s.
    assert_eq!(a["median_answer_ms"], 6000.0);
    assert_eq!(b["median_answer_ms"], 3000.0);
    assert!((a["kappa"].as_f64().unwrap() - kappa).abs() < 1e-12);
    assert_eq!(a["gold_accuracy"], serde_json::Value::Null, "no gold set");
    assert_eq!(q["team"]["pairs_rated_twice"], 10);
    let text = ok(mpeds().arg("inspect").arg(&dir));
    assert!(text.contains("Fleiss' kappa"), "{text}");
    let row = text.lines().find(|l| l.starts_with("alice ")).unwrap();
    let fields: Vec<&str> = row.split_whitespace().collect();
    assert!(
        ["0.474", "70.0%", "6.0"].iter().all(|f| fields.contains(f)),
        "{row}"
    );

    // Gold answers are scored against gold.json and kept out of κ.
    let mut g = answer("bob", 99, 25, 26, Choice::B);
    g.gold = true;
    bob.append(&g).unwrap();
    let mut g = answer("bob", 98, 27, 28, Choice::B);
    g.gold = true;
    bob.append(&g).unwrap();
    let bob_line = std::fs::read_to_string(dir.join("annotations/bob.jsonl")).unwrap();
    assert!(
        bob_line.trim_end().ends_with(r#""gold":true}"#),
        "{bob_line}"
    );
    std::fs::write(
        dir.join("annotations/gold.json"),
        r#"{"seed":0,"margin":1.0,"pairs":[{"id":99,"a":25,"b":26,"better":"b"},{"id":98,"a":27,"b":28,"better":"a"}]}"#,
    )
    .unwrap();
    let v = json(&ok(mpeds().arg("inspect").arg(&dir).arg("--json")));
    let b = &v["journals"]["annotators"][1];
    assert_eq!(
        (b["gold_answered"].as_u64(), b["gold_correct"].as_u64()),
        (Some(2), Some(1))
    );
    assert_eq!(b["gold_accuracy"], 0.5);
    assert!(
        (v["journals"]["pairwise"][0]["cohen_kappa"]
            .as_f64()
            .unwrap()
            - kappa)
            .abs()
            < 1e-12
    );
    // Nor are they labels: the merge takes the 20 decided answers, not the gold ones.
    let s = merge(&Dataset::open(&dir).unwrap(), &[], None).unwrap();
    assert_eq!((s.added, s.skips), (20, 1));
    // A gold set that repeats a pair: one line naming the file.
    std::fs::write(
        dir.join("annotations/gold.json"),
        r#"{"seed":0,"margin":1.0,"pairs":[{"id":0,"a":25,"b":26,"better":"a"},{"id":1,"a":26,"b":25,"better":"a"}]}"#,
    )
    .unwrap();
    fails(
        mpeds().arg("inspect").arg(&dir),
        &["gold.json", "repeats a pair"],
    );
}

/// `--merge --min-gold`: annotators below the gold bar, or with too few gold answers,
/// are left out with the reason; gold answers are never labels; an earlier merge's
/// rows of a left-out annotator stay and are counted.
#[test]
fn merge_leaves_out_annotators_below_the_gold_bar_and_says_why() {
    use mpeds::data::gold::{Better, GoldPair, GoldSet};
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), 40);
    let merge_cmd = |extra: &[&str]| {
        let mut c = mpeds();
        c.arg("annotate").arg(&dir).arg("--merge").args(extra);
        c
    };
    let mut alice = Journal::open(&dir, "alice").unwrap();
    alice.append(&answer("alice", 0, 1, 2, Choice::A)).unwrap();
    fails(
        &mut merge_cmd(&["--min-gold", "0.7"]),
        &["gold.json", "no gold set"],
    );
    // bob's first label is merged before any gold exists
    let mut bob = Journal::open(&dir, "bob").unwrap();
    bob.append(&answer("bob", 0, 1, 2, Choice::B)).unwrap();
    ok(&mut merge_cmd(&[]));
    assert_eq!(rows(&dir).len(), 2);

    let gold = GoldSet {
        seed: 0,
        margin: 1.0,
        pairs: (0..5)
            .map(|k| GoldPair {
                id: k,
                a: 20 + 2 * k,
                b: 21 + 2 * k,
                better: Better::A,
            })
            .collect(),
    };
    gold.write(&dir).unwrap();
    let gold_answer = |who: &str, k: u32, choice| Answer {
        gold: true,
        ..answer(who, 100 + k, 20 + 2 * k, 21 + 2 * k, choice)
    };
    // alice: 5 of 5 right; bob: 2 of 5 (a tie is wrong); carol: right on the 3 she gave
    for k in 0..5 {
        alice.append(&gold_answer("alice", k, Choice::A)).unwrap();
        let bobs = [Choice::A, Choice::B, Choice::Tie, Choice::A, Choice::B][k as usize];
        bob.append(&gold_answer("bob", k, bobs)).unwrap();
    }
    alice.append(&answer("alice", 1, 3, 4, Choice::B)).unwrap();
    bob.append(&answer("bob", 1, 3, 4, Choice::A)).unwrap();
    let mut carol = Journal::open(&dir, "carol").unwrap();
    for k in 0..3 {
        carol.append(&gold_answer("carol", k, Choice::A)).unwrap();
    }
    carol.append(&answer("carol", 2, 5, 6, Choice::A)).unwrap();

    fails(&mut merge_cmd(&["--min-gold", "1.5"]), &["within 0 and 1"]);
    fails(
        &mut merge_cmd(&["--min-gold", "0.7", "--min-gold-answers", "0"]),
        &["--min-gold-answers", "not in 1.."],
    );
    let out = merge_cmd(&["--min-gold", "0.7", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(
        err.lines().collect::<Vec<_>>(),
        [
            "left out bob: gold accuracy 0.40 (2 of 5) below 0.7 (1 of their labels were merged before and stay)",
            "left out carol: answered 3 gold pairs, fewer than 5",
        ]
    );
    let s = json(&String::from_utf8(out.stdout).unwrap());
    assert_eq!(s["added"], 1, "alice's one new label, no gold: {s}");
    assert_eq!(s["left_out"][0]["annotator"], "bob");
    assert_eq!(s["left_out"][0]["gold_correct"], 2);
    assert_eq!(s["left_out"][1]["gold_answered"], 3);
    let people: Vec<(u32, u32, String)> = rows(&dir)
        .into_iter()
        .map(|r| (r.1, r.2, r.4.unwrap()))
        .collect();
    assert_eq!(
        people,
        [
            (1, 2, "alice".to_string()),
            (1, 2, "bob".to_string()),
            (3, 4, "alice".to_string())
        ]
    );
    let m = Dataset::open(&dir).unwrap().manifest;
    assert_eq!(
        m.annotators["bob"].labels, 1,
        "bob's counts stay the first merge's"
    );
    assert!(!m.annotators.contains_key("carol"));
    // a lower bar takes carol in too
    ok(&mut merge_cmd(&[
        "--min-gold",
        "0.7",
        "--min-gold-answers",
        "3",
    ]));
    assert_eq!(rows(&dir).len(), 4);
}
