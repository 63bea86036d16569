//! The rounds of people in the active loop (`mpeds::annotate::rounds`): each one a
//! snapshot of the journals merged, an ensemble trained on it and the next pairs
//! chosen by disagreement, in `annotations/rounds/k/`; the served dataset untouched,
//! the same bytes at any thread count, a crash's half-built round removed.

mod common;
use common::*;

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use arrow::array::AsArray;
use arrow::datatypes::UInt32Type;
use mpeds::annotate::rounds::{completed, round_dir, run_round, RoundConfig, Runner};
use mpeds::data::annotations::{Answer, Choice, Journal};
use mpeds::data::gold::{Better, GoldPair, GoldSet};
use mpeds::data::label::true_returns;
use mpeds::data::Dataset;

fn dataset(dir: &Path) -> PathBuf {
    let out = dir.join("d");
    mpeds()
        .args(["generate", "--env", "spread", "--policy", "heuristic"])
        .args(["--epsilon", "0.6", "--episodes", "60", "--seed", "3", "-o"])
        .arg(&out)
        .assert()
        .success();
    out
}

/// alice and bob answer up to 40 pairs each by the true returns (bob wrong on every
/// fifth), some of them the same pairs: the unordered pairs and the answers given.
fn label(dir: &Path) -> (HashSet<(u32, u32)>, u64) {
    let (ids, team, _) = true_returns(&Dataset::open(dir).unwrap()).unwrap();
    let n = ids.len();
    let mut answered = HashSet::new();
    let mut count = 0;
    for (who, offset) in [("alice", 0usize), ("bob", 30)] {
        let mut j = Journal::open(dir, who).unwrap();
        for q in 0..40usize {
            let (i, k) = ((offset + q) % n, (offset + q * 7 + 1) % n);
            if i == k {
                continue;
            }
            let right = if team[i] > team[k] {
                Choice::A
            } else {
                Choice::B
            };
            let choice = match (who, q % 5) {
                ("bob", 0) if right == Choice::A => Choice::B,
                ("bob", 0) => Choice::A,
                _ => right,
            };
            answered.insert((ids[i].min(ids[k]), ids[i].max(ids[k])));
            count += 1;
            j.append(&Answer {
                query: q as u32,
                a: ids[i],
                b: ids[k],
                choice,
                annotator: who.into(),
                shown_at_ms: 1_766_000_000_000 + q as i64 * 3000,
                answered_at_ms: 1_766_000_002_000 + q as i64 * 3000,
                gold: false,
            })
            .unwrap();
        }
    }
    (answered, count)
}

fn config() -> RoundConfig {
    RoundConfig {
        ensemble: 2,
        pairs: 20,
        seed: 5,
        max_updates: 40,
        min_gold: None,
    }
}

#[test]
fn a_round_trains_on_the_journals_and_asks_new_pairs_without_touching_the_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path());
    let (mut answered, count) = label(&dir);
    answered.insert((1, 2)); // the gold pair below: never asked either
    GoldSet {
        seed: 0,
        margin: 1.0,
        pairs: vec![GoldPair {
            id: 0,
            a: 1,
            b: 2,
            better: Better::A,
        }],
    }
    .write(&dir)
    .unwrap();
    let mut alice = Journal::open(&dir, "alice").unwrap();
    alice
        .append(&Answer {
            query: 0,
            a: 1,
            b: 2,
            choice: Choice::A,
            annotator: "alice".into(),
            shown_at_ms: 1_766_000_200_000,
            answered_at_ms: 1_766_000_201_000,
            gold: true,
        })
        .unwrap();
    let twin = tmp.path().join("twin");
    std::fs::create_dir(&twin).unwrap();
    copy_dir(&dir, &twin.join("d"));
    let manifest = std::fs::read(dir.join("manifest.json")).unwrap();

    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let r = three.install(|| run_round(&dir, 1, 0, &config())).unwrap();
    let k1 = round_dir(&dir, 1);
    for f in [
        "data/manifest.json",
        "data/pairs.parquet",
        "model/card.json",
        "queries.parquet",
        "round.json",
    ] {
        assert!(k1.join(f).exists(), "{f}");
    }
    assert_eq!(r.labels, count, "every answer a label, the gold one not");
    assert_eq!((r.queries, r.journals.len()), (20, 2));
    assert_eq!(
        std::fs::read(dir.join("manifest.json")).unwrap(),
        manifest,
        "the dataset is untouched"
    );
    assert!(!dir.join("pairs.parquet").exists());
    // the next pairs are new ones
    let asked = queries(&k1.join("queries.parquet"));
    assert_eq!(asked.len(), 20);
    for &(a, b) in &asked {
        assert!(
            !answered.contains(&(a.min(b), a.max(b))),
            "asked again: {a}, {b}"
        );
    }

    // the same journals on one thread: the same model and queries
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let again = one
        .install(|| run_round(&twin.join("d"), 1, 0, &config()))
        .unwrap();
    assert_eq!(again.model_sha256, r.model_sha256);
    // (the queries file's metadata names its dataset's path, so compare the pairs)
    assert_eq!(
        queries(&round_dir(&twin.join("d"), 1).join("queries.parquet")),
        asked
    );

    // a crash's half-built round is removed; a done round is not built twice
    std::fs::create_dir_all(dir.join("annotations/rounds/2.tmp/data")).unwrap();
    let done = completed(&dir).unwrap();
    assert_eq!(done.len(), 1);
    assert_eq!(done[0].queries_sha256, r.queries_sha256);
    assert!(!dir.join("annotations/rounds/2.tmp").exists());
    let err = run_round(&dir, 1, 0, &config()).unwrap_err().to_string();
    assert!(
        err.contains("rounds/1") && err.contains("exists already"),
        "{err}"
    );
}

/// The (a, b) of a queries file, best first.
fn queries(path: &Path) -> Vec<(u32, u32)> {
    let file = std::fs::File::open(path).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut out = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let col = |n: &str| {
            b.column_by_name(n)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .clone()
        };
        let (a, bb) = (col("a"), col("b"));
        out.extend((0..b.num_rows()).map(|i| (a.value(i), bb.value(i))));
    }
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// The runner starts a round once `every` answers are in, one at a time, in the
/// background; a new runner continues after the rounds on disk.
#[test]
fn the_runner_trains_rounds_in_the_background_when_answers_are_due() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path());
    let (_, count) = label(&dir);
    let wait = |r: &mut Runner| {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
        loop {
            if let Some(done) = r.finished() {
                break done;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "no round finished in 300 s"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    };
    let mut runner =
        Runner::spawn(dir.clone(), &completed(&dir).unwrap(), config(), 30, 1).unwrap();
    assert_eq!(runner.answered(29), None, "not yet due");
    assert_eq!(runner.answered(count), Some(1));
    assert_eq!(runner.training(), Some(1));
    assert_eq!(runner.answered(count + 100), None, "one round at a time");
    let first = wait(&mut runner).unwrap();
    assert_eq!((first.record.k, runner.training()), (1, None));
    // The round's queries come with it, as written in its directory.
    assert_eq!(first.queries.len(), first.record.queries);
    let sent: Vec<(u32, u32)> = first.queries.iter().map(|q| (q.a, q.b)).collect();
    assert_eq!(sent, queries(&round_dir(&dir, 1).join("queries.parquet")));
    assert_eq!(runner.answered(count + 29), None);
    assert_eq!(runner.answered(count + 30), Some(2));
    assert_eq!(wait(&mut runner).unwrap().record.k, 2);
    drop(runner);

    // after a restart: round 3 next, due 30 answers after round 2's start
    let mut again = Runner::spawn(dir.clone(), &completed(&dir).unwrap(), config(), 30, 1).unwrap();
    assert_eq!(again.answered(count + 30 + 29), None);
    assert_eq!(again.answered(count + 60), Some(3));
    assert_eq!(wait(&mut again).unwrap().record.k, 3);
    assert_eq!(completed(&dir).unwrap().len(), 3);
}
