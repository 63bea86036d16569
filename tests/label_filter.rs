//! label (simulated preferences) and filter (top episodes by a score).

mod common;
use common::*;

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray};
use arrow::datatypes::{Float32Type, UInt32Type};
use mpeds::data::Dataset;

fn dataset(dir: &Path, name: &str, episodes: u32) -> PathBuf {
    let out = dir.join(name);
    mpeds()
        .args([
            "generate",
            "--env",
            "spread",
            "--policy",
            "heuristic",
            "--epsilon",
            "0.5",
            "--episodes",
            &episodes.to_string(),
            "--seed",
            "3",
            "-o",
        ])
        .arg(&out)
        .assert()
        .success();
    out
}

fn returns(ds: &Dataset) -> Vec<(u32, f32)> {
    let b = &ds.read_all("episodes.parquet").unwrap()[0];
    let ids = b
        .column_by_name("episode")
        .unwrap()
        .as_primitive::<UInt32Type>();
    let r = b
        .column_by_name("true_return")
        .unwrap()
        .as_primitive::<Float32Type>();
    (0..b.num_rows())
        .map(|i| (ids.value(i), r.value(i)))
        .collect()
}

#[test]
fn label_draws_bradley_terry_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), "d", 400);
    mpeds()
        .arg("label")
        .arg(&dir)
        .args([
            "--pairs-per-episode",
            "10",
            "--steepness",
            "5",
            "--seed",
            "1",
        ])
        .assert()
        .success();
    mpeds().arg("verify").arg(&dir).assert().success();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.counts.pairs, Some(4000));
    assert_eq!(ds.manifest.lineage.last().unwrap().verb, "label");
    let rets: std::collections::HashMap<u32, f32> = returns(&ds).into_iter().collect();
    let rv: Vec<f64> = rets.values().map(|&r| r as f64).collect();
    let mean = rv.iter().sum::<f64>() / rv.len() as f64;
    let std = (rv.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rv.len() as f64).sqrt();
    let pairs = &ds.read_all("pairs.parquet").unwrap()[0];
    let a = pairs
        .column_by_name("a")
        .unwrap()
        .as_primitive::<UInt32Type>();
    let b = pairs
        .column_by_name("b")
        .unwrap()
        .as_primitive::<UInt32Type>();
    let y = pairs
        .column_by_name("y")
        .unwrap()
        .as_primitive::<Float32Type>();
    let p = pairs
        .column_by_name("p")
        .unwrap()
        .as_primitive::<Float32Type>();
    assert_eq!(pairs.column_by_name("agent").unwrap().null_count(), 4000);
    let (mut expected_ones, mut ones) = (0.0, 0.0);
    for i in 0..pairs.num_rows() {
        assert_ne!(a.value(i), b.value(i));
        let z = (rets[&a.value(i)] as f64 - rets[&b.value(i)] as f64) / std;
        let want = 1.0 / (1.0 + (-5.0 * z).exp());
        assert!(
            (p.value(i) as f64 - want).abs() < 1e-4,
            "p {} vs {want}",
            p.value(i)
        );
        expected_ones += want;
        ones += y.value(i) as f64;
    }
    // y ~ Bernoulli(p): the label count matches Σp within a few standard deviations
    assert!(
        (ones - expected_ones).abs() < 4.0 * (expected_ones * 0.25).sqrt().max(1.0),
        "{ones} vs {expected_ones}"
    );
    // Labelled once already: a second run needs --force; --per-agent writes one row per agent.
    fails(
        mpeds().arg("label").arg(&dir),
        &["already labelled (--force draws new pairs, --append adds to them)"],
    );
    mpeds()
        .arg("label")
        .arg(&dir)
        .args(["--per-agent", "--force", "--pairs-per-episode", "2"])
        .assert()
        .success();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.counts.pairs, Some(400 * 2 * 3));
    let pairs = &ds.read_all("pairs.parquet").unwrap()[0];
    assert_eq!(pairs.column_by_name("agent").unwrap().null_count(), 0);
    mpeds().arg("verify").arg(&dir).assert().success();
}

#[test]
fn steeper_preferences_agree_more_with_the_true_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), "d", 300);
    let agreement = |steepness: &str| {
        let out = mpeds()
            .arg("label")
            .arg(&dir)
            .args(["--force", "--json", "--steepness", steepness])
            .output()
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["agreement_with_true_order"].as_f64().unwrap()
    };
    let (soft, sharp) = (agreement("0.5"), agreement("20"));
    assert!(soft < 0.7 && sharp > 0.9, "{soft} {sharp}");
}

#[test]
fn filter_keeps_exactly_the_top_round_ratio_n() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), "d", 501);
    mpeds().arg("label").arg(&dir).assert().success();
    let out = tmp.path().join("top");
    mpeds()
        .args(["filter", "--ratio", "0.4", "--by", "true_return"])
        .arg(&dir)
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    mpeds().arg("verify").arg(&out).assert().success();
    let mut all = returns(&Dataset::open(&dir).unwrap());
    all.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    let want: HashSet<u32> = all[..200].iter().map(|x| x.0).collect(); // round(0.4 * 501) = 200
    let kept = Dataset::open(&out).unwrap();
    let got: HashSet<u32> = returns(&kept).into_iter().map(|x| x.0).collect();
    assert_eq!(got, want);
    assert_eq!(kept.manifest.counts.steps, 200 * 26);
    let pairs = &kept.read_all("pairs.parquet").unwrap()[0];
    let a = pairs
        .column_by_name("a")
        .unwrap()
        .as_primitive::<UInt32Type>();
    let b = pairs
        .column_by_name("b")
        .unwrap()
        .as_primitive::<UInt32Type>();
    assert!((0..pairs.num_rows()).all(|i| want.contains(&a.value(i)) && want.contains(&b.value(i))));
    assert!(pairs.num_rows() > 0);
    assert_eq!(kept.manifest.lineage.last().unwrap().verb, "filter");
}

#[test]
fn filter_rejects_bad_ratios_and_unscored_data() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), "d", 20);
    let out = tmp.path().join("o");
    for r in ["0", "1.5", "-0.2", "NaN"] {
        fails(
            mpeds()
                .arg("filter")
                .arg(format!("--ratio={r}"))
                .arg(&dir)
                .arg("-o")
                .arg(&out),
            &["--ratio must be in (0, 1]"],
        );
    }
    fails(
        mpeds()
            .args(["filter", "--ratio", "0.5"])
            .arg(&dir)
            .arg("-o")
            .arg(&out),
        &["run `mpeds score"],
    );
    fails(
        mpeds()
            .args(["filter", "--ratio", "0.5", "--by", "nope"])
            .arg(&dir)
            .arg("-o")
            .arg(&out),
        &["no episode column 'nope'"],
    );
    assert!(!out.exists());
}

/// The pairs table's (pair, a, b, y) rows.
fn pair_rows(dir: &Path) -> Vec<(u32, u32, u32, f32)> {
    let ds = Dataset::open(dir).unwrap();
    let mut out = Vec::new();
    for b in ds.read_all("pairs.parquet").unwrap() {
        let col = |n: &str| b.column_by_name(n).unwrap().clone();
        let (pair, a, bb) = (col("pair"), col("a"), col("b"));
        let y = col("y");
        let (pair, a, bb, y) = (
            pair.as_primitive::<UInt32Type>(),
            a.as_primitive::<UInt32Type>(),
            bb.as_primitive::<UInt32Type>(),
            y.as_primitive::<Float32Type>(),
        );
        for i in 0..b.num_rows() {
            out.push((pair.value(i), a.value(i), bb.value(i), y.value(i)));
        }
    }
    out
}

fn write_queries(path: &Path, a: &[u32], b: &[u32]) {
    use arrow::array::{Float64Array, RecordBatch, UInt32Array};
    use std::sync::Arc;
    let n = a.len() as u32;
    let batch = RecordBatch::try_from_iter([
        (
            "pair",
            Arc::new(UInt32Array::from_iter_values(0..n)) as arrow::array::ArrayRef,
        ),
        ("a", Arc::new(UInt32Array::from(a.to_vec()))),
        ("b", Arc::new(UInt32Array::from(b.to_vec()))),
        ("score", Arc::new(Float64Array::from(vec![0.5; a.len()]))),
    ])
    .unwrap();
    let f = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(f, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

#[test]
fn label_queries_append_and_imperfect_teachers() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = dataset(tmp.path(), "d", 60);
    let q = tmp.path().join("q.parquet");
    write_queries(&q, &[3, 7, 11], &[4, 8, 2]);
    mpeds()
        .arg("label")
        .arg(&dir)
        .arg("--queries")
        .arg(&q)
        .assert()
        .success();
    let rows = pair_rows(&dir);
    let asked: Vec<(u32, u32, u32)> = rows.iter().map(|r| (r.0, r.1, r.2)).collect();
    assert_eq!(asked, vec![(0, 3, 4), (1, 7, 8), (2, 11, 2)]);
    assert!(rows.iter().all(|r| r.3 == 0.0 || r.3 == 1.0));
    // A second round is appended: ids continue, the first round's rows stay.
    write_queries(&q, &[5, 6], &[9, 1]);
    mpeds()
        .arg("label")
        .arg(&dir)
        .arg("--queries")
        .arg(&q)
        .args(["--append", "--seed", "4"])
        .assert()
        .success();
    let after = pair_rows(&dir);
    assert_eq!(&after[..3], &rows[..]);
    assert_eq!(
        after[3..]
            .iter()
            .map(|r| (r.0, r.1, r.2))
            .collect::<Vec<_>>(),
        vec![(3, 5, 9), (4, 6, 1)]
    );
    mpeds().arg("verify").arg(&dir).assert().success();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.counts.pairs, Some(5));
    assert_eq!(ds.manifest.schema_version, 2);
    // Queries naming unknown episodes, or an episode against itself, are refused.
    write_queries(&q, &[5, 999], &[9, 1]);
    fails(
        mpeds()
            .arg("label")
            .arg(&dir)
            .arg("--queries")
            .arg(&q)
            .arg("--append"),
        &["row 1: episode 999 is not in the dataset"],
    );
    write_queries(&q, &[5], &[5]);
    fails(
        mpeds()
            .arg("label")
            .arg(&dir)
            .arg("--queries")
            .arg(&q)
            .arg("--append"),
        &["compares episode 5 with itself"],
    );
    fails(
        mpeds().arg("label").arg(&dir).args(["--force", "--append"]),
        &["cannot be used with"],
    );

    // B-Pref teachers: a tie margin makes ties, a skip margin drops labels (counted),
    // --mistake 1 flips every decided label.
    let clean = pair_rows(&{
        mpeds()
            .arg("label")
            .arg(&dir)
            .args(["--force", "--pairs-per-episode", "20", "--seed", "9"])
            .assert()
            .success();
        dir.clone()
    });
    mpeds()
        .arg("label")
        .arg(&dir)
        .args([
            "--force",
            "--pairs-per-episode",
            "20",
            "--seed",
            "9",
            "--mistake",
            "1",
        ])
        .assert()
        .success();
    let flipped = pair_rows(&dir);
    assert_eq!(clean.len(), flipped.len());
    assert!(clean.iter().zip(&flipped).all(|(c, f)| c.3 == 1.0 - f.3));
    let out = mpeds()
        .arg("label")
        .arg(&dir)
        .args(["--force", "--pairs-per-episode", "20", "--seed", "9"])
        .args(["--equal-margin", "0.5", "--skip-margin", "0.1", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (ties, skipped) = (s["ties"].as_u64().unwrap(), s["skipped"].as_u64().unwrap());
    assert!(ties > 0 && skipped > 0, "{s}");
    let rows = pair_rows(&dir);
    assert_eq!(rows.len() as u64 + skipped, 1200);
    assert_eq!(rows.iter().filter(|r| r.3 == 0.5).count() as u64, ties);
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.manifest.counts.skipped, Some(skipped));
    mpeds().arg("verify").arg(&dir).assert().success();
    // A tied dataset trains (ties are the soft target 0.5).
    mpeds()
        .args(["reward", "train"])
        .arg(&dir)
        .arg("-o")
        .arg(tmp.path().join("rm"))
        .args(["--epochs", "2"])
        .assert()
        .success();
}
