//! `make active`'s measures: `inspect --precision` (the kept share's precision against
//! the true top) on a toy dataset whose answer is known, and `report --active`'s
//! intervals, CSV and target on a small synthetic results tree.

mod common;
use common::*;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, AsArray, Float32Array, RecordBatch};
use arrow::datatypes::{Float32Type, UInt32Type};
use mpeds::stats::t_975;

/// A 10-episode spread dataset whose `pred_return` is `pred(true_return)`, adopted by
/// `import --from` (so every verb reads it as a dataset); its (episode, true_return).
fn toy(dir: &Path, name: &str, pred: fn(f32) -> f32) -> (PathBuf, Vec<(u32, f32)>) {
    let raw = dir.join(format!("{name}-raw"));
    ok(mpeds().args([
        "generate",
        "--env",
        "spread",
        "--policy",
        "heuristic",
        "--epsilon",
        "0.5",
        "--episodes",
        "10",
        "--seed",
        "3",
        "-o",
        s(&raw),
    ]));
    let path = raw.join("episodes.parquet");
    let file = std::fs::File::open(&path).unwrap();
    let batches: Vec<RecordBatch> =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap()
            .map(|b| b.unwrap())
            .collect();
    assert_eq!(batches.len(), 1);
    let b = &batches[0];
    let ids = b
        .column_by_name("episode")
        .unwrap()
        .as_primitive::<UInt32Type>()
        .clone();
    let truth = b
        .column_by_name("true_return")
        .unwrap()
        .as_primitive::<Float32Type>()
        .clone();
    let returns: Vec<(u32, f32)> = (0..b.num_rows())
        .map(|i| (ids.value(i), truth.value(i)))
        .collect();
    let predicted: ArrayRef = Arc::new(Float32Array::from_iter_values(
        (0..b.num_rows()).map(|i| pred(truth.value(i))),
    ));
    let at = b.schema().index_of("pred_return").unwrap();
    let mut columns = b.columns().to_vec();
    columns[at] = predicted;
    let fields: Vec<arrow::datatypes::Field> = b
        .schema()
        .fields()
        .iter()
        .map(|f| f.as_ref().clone().with_nullable(true))
        .collect();
    let schema = Arc::new(arrow::datatypes::Schema::new(fields));
    let edited = RecordBatch::try_new(schema.clone(), columns).unwrap();
    let out = std::fs::File::create(&path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(out, schema, None).unwrap();
    w.write(&edited).unwrap();
    w.close().unwrap();
    let adopted = dir.join(name);
    ok(mpeds().args(["import", "--from", s(&raw), "-o", s(&adopted)]));
    (adopted, returns)
}

/// `inspect --precision R --json` of `ds`.
fn precision(ds: &Path, ratio: &str) -> serde_json::Value {
    json(&ok(mpeds().args([
        "inspect",
        s(ds),
        "--precision",
        ratio,
        "--json",
    ])))
}

/// The ids of the `k` best by true return (ties: lower id).
fn true_top(returns: &[(u32, f32)], k: usize) -> HashSet<u32> {
    let mut r = returns.to_vec();
    r.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    r[..k].iter().map(|x| x.0).collect()
}

#[test]
fn precision_of_the_kept_share_against_the_true_top() {
    let tmp = tempfile::tempdir().unwrap();
    // A perfect model keeps exactly the true top.
    let (same, _) = toy(tmp.path(), "same", |r| r);
    let p = precision(&same, "0.6");
    assert_eq!(p["episodes"], 10);
    assert_eq!(p["kept"], 6);
    assert_eq!(p["in_true_top"], 6);
    assert_eq!(p["precision"], 1.0);
    // A model that ranks backwards keeps the bottom 6: of them, 2 are in the top 6.
    let (backwards, returns) = toy(tmp.path(), "backwards", |r| -r);
    let p = precision(&backwards, "0.6");
    assert_eq!(
        (p["kept"].as_u64(), p["in_true_top"].as_u64()),
        (Some(6), Some(2))
    );
    assert!((p["precision"].as_f64().unwrap() - 2.0 / 6.0).abs() < 1e-12);
    // round(0.25 · 10) = 3: the bottom 3 and the top 3 share none.
    let p = precision(&backwards, "0.25");
    assert_eq!(
        (p["kept"].as_u64(), p["in_true_top"].as_u64()),
        (Some(3), Some(0))
    );
    // "kept" is what `filter --ratio` keeps.
    let kept_dir = tmp.path().join("kept");
    ok(mpeds().args([
        "filter",
        s(&backwards),
        "--ratio",
        "0.6",
        "-o",
        s(&kept_dir),
    ]));
    let kept = json(&ok(mpeds().args(["inspect", s(&kept_dir), "--json"])));
    assert_eq!(kept["counts"]["episodes"], 6);
    let bottom: HashSet<u32> = {
        let mut r = returns.clone();
        r.sort_by(|x, y| x.1.total_cmp(&y.1).then(y.0.cmp(&x.0)));
        r[..6].iter().map(|x| x.0).collect()
    };
    assert_eq!(bottom.intersection(&true_top(&returns, 6)).count(), 2);
    // Text for people; one-line errors.
    let text = ok(mpeds().args(["inspect", s(&backwards), "--precision", "0.6"]));
    assert!(text.contains("precision 0.3333"), "{text}");
    fails(
        mpeds().args(["inspect", s(&backwards), "--precision", "1.5"]),
        &["--precision must be in (0, 1]"],
    );
    let raw = tmp.path().join("unscored");
    ok(mpeds().args([
        "generate",
        "--env",
        "spread",
        "--policy",
        "random",
        "--episodes",
        "4",
        "--seed",
        "1",
        "-o",
        s(&raw),
    ]));
    fails(
        mpeds().args(["inspect", s(&raw), "--precision", "0.6"]),
        &["episodes.parquet", "mpeds score"],
    );
}

fn put(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// One seed's three files of a round.
fn round(results: &Path, at: &str, seed: u64, precision: f64, spearman: f64, bc: f64) {
    let d = results.join(at).join(format!("seed-{seed}"));
    put(
        &d.join("precision.json"),
        &format!(
            r#"{{"ratio":0.6,"episodes":10,"kept":6,"in_true_top":3,"precision":{precision}}}"#
        ),
    );
    put(
        &d.join("rm.json"),
        &format!(r#"{{"metrics":{{"val_spearman":{spearman}}},"data":{{"pairs":500}}}}"#),
    );
    put(&d.join("bc.json"), &format!(r#"{{"return_mean":{bc}}}"#));
}

/// The CSV's rows as maps from column to text.
fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (
        header,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

#[test]
fn report_active_intervals_csv_and_target() {
    let tmp = tempfile::tempdir().unwrap();
    let r = tmp.path().join("results");
    for env in ["spread", "tag"] {
        put(
            &r.join(env).join("anchors/random.json"),
            r#"{"return_mean":-30}"#,
        );
        put(
            &r.join(env).join("anchors/expert.json"),
            r#"{"return_mean":-10}"#,
        );
        for teacher in ["exact", "mistake-0.1"] {
            let at = |s: &str, b: u64| format!("{env}/{teacher}/{s}/{b}");
            for k in 0..3u64 {
                let x = k as f64;
                // uniform: 0.80, 0.81, 0.82 at 8000, 0.05 below at 4000; cut at 4000
                // level with uniform's 8000, seed by seed.
                round(&r, &at("uniform", 500), k, 0.5, 0.5, -25.0);
                round(&r, &at("uniform", 4000), k, 0.75 + 0.01 * x, 0.6, -22.0);
                round(
                    &r,
                    &at("uniform", 8000),
                    k,
                    0.8 + 0.01 * x,
                    0.7 + 0.05 * x,
                    -20.0 + 5.0 * x - 5.0 * x * x / 2.0,
                );
                round(&r, &at("cut", 500), k, 0.5, 0.5, -25.0);
                round(&r, &at("cut", 4000), k, 0.8 + 0.01 * x + 0.001, 0.6, -22.0);
            }
        }
    }
    let written = json(&ok(mpeds().args([
        "report",
        "--active",
        s(&r),
        "--json",
        "--note",
        "synthetic",
    ])));
    let (header, rows) = csv_rows(&r.join("active.csv"));
    assert_eq!(
        header.join(","),
        "env,strategy,teacher,labels,precision_mean,precision_ci_low,precision_ci_high,\
         spearman_mean,spearman_ci_low,spearman_ci_high,bc_normalised_mean,bc_normalised_ci_low,\
         bc_normalised_ci_high,seeds"
    );
    assert_eq!(rows.len(), 2 * 2 * 5);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let row = |env: &str, strategy: &str, teacher: &str, labels: &str| {
        rows.iter()
            .find(|r| r[0] == env && r[1] == strategy && r[2] == teacher && r[3] == labels)
            .unwrap_or_else(|| panic!("no row {env} {strategy} {teacher} {labels}"))
            .clone()
    };
    let num = |r: &[String], c: &str| r[col(c)].parse::<f64>().unwrap();
    let u = row("spread", "uniform", "exact", "8000");
    // precision 0.80, 0.81, 0.82: mean 0.81, s = 0.01, half-width t(2) · 0.01 / √3
    let h = t_975(2) * 0.01 / 3f64.sqrt();
    assert!((num(&u, "precision_mean") - 0.81).abs() < 1e-12);
    assert!((num(&u, "precision_ci_low") - (0.81 - h)).abs() < 1e-12);
    assert!((num(&u, "precision_ci_high") - (0.81 + h)).abs() < 1e-12);
    // Spearman 0.7, 0.75, 0.8: s = 0.05
    assert!((num(&u, "spearman_ci_high") - (0.75 + t_975(2) * 0.05 / 3f64.sqrt())).abs() < 1e-12);
    // BC −20, −17.5, −20 normalised by (−30, −10): 0.5, 0.625, 0.5
    let norm = [0.5, 0.625, 0.5];
    let m = norm.iter().sum::<f64>() / 3.0;
    let sd = (norm.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / 2.0).sqrt();
    assert!((num(&u, "bc_normalised_mean") - m).abs() < 1e-12);
    assert!((num(&u, "bc_normalised_ci_low") - (m - t_975(2) * sd / 3f64.sqrt())).abs() < 1e-12);
    assert_eq!(u[col("seeds")], "3");
    // Constant seeds: a zero-width interval.
    let c = row("tag", "cut", "mistake-0.1", "500");
    assert_eq!(
        (num(&c, "precision_ci_low"), num(&c, "precision_ci_high")),
        (0.5, 0.5)
    );
    // Rows in order: env, teacher, strategy, labels.
    let order: Vec<String> = rows
        .iter()
        .take(5)
        .map(|r| format!("{}/{}/{}", r[2], r[1], r[3]))
        .collect();
    assert_eq!(
        order,
        [
            "exact/uniform/500",
            "exact/uniform/4000",
            "exact/uniform/8000",
            "exact/cut/500",
            "exact/cut/4000"
        ]
    );
    let md = std::fs::read_to_string(r.join("active.md")).unwrap();
    assert!(md.contains("synthetic"), "{md}");
    assert!(md.contains("**Target met** by cut"), "{md}");
    assert!(
        md.contains("| cut | **4000** of 8000 (Δ 0.001 [0.001, 0.001])"),
        "{md}"
    );
    assert!(
        md.contains("| uniform | no (Δ -0.050 [-0.050, -0.050])"),
        "{md}"
    );
    let plots = written["plots"].as_array().unwrap();
    assert_eq!(plots.len(), 2 * 2 * 3);
    for p in plots {
        let svg = std::fs::read_to_string(p.as_str().unwrap()).unwrap();
        assert!(svg.contains("<svg"), "{p}");
    }
    assert!(r.join("spread-exact-precision.svg").is_file());
    // The same bytes again.
    let before = std::fs::read(r.join("active.csv")).unwrap();
    let md_before = std::fs::read(r.join("active.md")).unwrap();
    ok(mpeds().args(["report", "--active", s(&r), "--note", "synthetic"]));
    assert_eq!(std::fs::read(r.join("active.csv")).unwrap(), before);
    assert_eq!(std::fs::read(r.join("active.md")).unwrap(), md_before);

    // Cut falls short by 0.1 on tag: no longer two envs at the mistaken teacher.
    for k in 0..3u64 {
        round(
            &r,
            "tag/mistake-0.1/cut/4000",
            k,
            0.7 + 0.01 * k as f64,
            0.6,
            -22.0,
        );
    }
    ok(mpeds().args(["report", "--active", s(&r)]));
    let md = std::fs::read_to_string(r.join("active.md")).unwrap();
    assert!(md.contains("**Target not met**"), "{md}");

    // The old one-seed layout (no teacher level) is named, in one line.
    put(&r.join("spread/uniform/500/rm.json"), "{}");
    fails(
        mpeds().args(["report", "--active", s(&r)]),
        &["spread/uniform", "not a teacher"],
    );
    std::fs::remove_dir_all(r.join("spread/uniform")).unwrap();
    put(
        &r.join("spread/exact/uniform/500/seed-0/precision.json"),
        "[1]",
    );
    fails(
        mpeds().args(["report", "--active", s(&r)]),
        &[
            "precision.json",
            "not `mpeds inspect --precision R --json` output",
        ],
    );
}
