//! Files that pyarrow, polars and DuckDB really wrote (tests/fixtures/interop/, made
//! by tools/interop_fixtures.py): every rewritten dataset is refused with a pointer
//! to `mpeds import --from` and becomes a working dataset through it; trajectories
//! from other code become datasets through `import --env --steps`.

mod common;
use common::*;

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{AsArray, RecordBatch};
use arrow::datatypes::{Float32Type, UInt32Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// `mpeds ARGS`, which must succeed: its stdout.
fn run_ok(args: &[&str]) -> String {
    ok(mpeds().args(args))
}

/// `mpeds ARGS`, which must fail with one line naming `needle`.
fn fails_with(args: &[&str], needle: &str) {
    fails(mpeds().args(args), &[needle]);
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/interop")
}

fn read(path: &Path) -> Vec<RecordBatch> {
    ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn u32s(batches: &[RecordBatch], name: &str) -> Vec<u32> {
    batches
        .iter()
        .flat_map(|b| {
            b.column_by_name(name)
                .unwrap()
                .as_primitive::<UInt32Type>()
                .values()
                .to_vec()
        })
        .collect()
}

fn f32s(batches: &[RecordBatch], name: &str) -> Vec<f32> {
    batches
        .iter()
        .flat_map(|b| {
            b.column_by_name(name)
                .unwrap()
                .as_primitive::<Float32Type>()
                .values()
                .to_vec()
        })
        .collect()
}

fn obs(batches: &[RecordBatch], name: &str) -> Vec<f32> {
    batches
        .iter()
        .flat_map(|b| {
            b.column_by_name(name)
                .unwrap()
                .as_fixed_size_list()
                .values()
                .as_primitive::<Float32Type>()
                .values()
                .to_vec()
        })
        .collect()
}

/// A copy, so that nothing a verb does can touch the committed fixtures.
fn copy(dir: &Path, to: &Path) -> PathBuf {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
    to.to_path_buf()
}

#[test]
fn every_rewritten_dataset_is_refused_then_adopted_by_import() {
    let tmp = tempfile::tempdir().unwrap();
    let base = fixtures().join("base");
    let base_steps = read(&base.join("steps.parquet"));
    let base_pairs = read(&base.join("pairs.parquet"));
    let (a, b) = (u32s(&base_pairs, "a"), u32s(&base_pairs, "b"));
    for name in [
        "pyarrow-snappy",
        "duckdb",
        "pyarrow-large-string",
        "polars-head",
        "polars-roundtrip",
    ] {
        let ds = copy(
            &fixtures().join("rewritten").join(name),
            &tmp.path().join(name),
        );
        let out = tmp.path().join(format!("{name}-out"));
        fails_with(&["verify", s(&ds)], "mpeds import --from");
        fails_with(
            &[
                "filter",
                "--ratio",
                "0.5",
                "--by",
                "true_return",
                s(&ds),
                "-o",
                s(&out),
            ],
            "mpeds import --from",
        );
        fails_with(
            &["bc", "train", s(&ds), "-o", s(&out), "--epochs", "1"],
            "mpeds import --from",
        );
        assert!(!out.exists());
        let shown = run_ok(&["inspect", s(&ds)]);
        assert!(shown.contains("EDITED"), "{name}: {shown}");

        let adopted = tmp.path().join(format!("{name}-adopted"));
        let summary = json(&run_ok(&[
            "import",
            "--from",
            s(&ds),
            "-o",
            s(&adopted),
            "--json",
        ]));
        run_ok(&["verify", s(&adopted)]);
        let steps = read(&adopted.join("steps.parquet"));
        if name == "polars-head" {
            let surviving = (0..a.len()).filter(|&i| a[i] < 6 && b[i] < 6).count();
            assert_eq!(summary["episodes"], 6, "{name}");
            assert_eq!(summary["pairs"], surviving, "{name}");
            assert_eq!(summary["dropped_pairs"], a.len() - surviving, "{name}");
            assert_eq!(
                obs(&steps, "obs"),
                obs(&base_steps, "obs")[..6 * 26 * 54].to_vec()
            );
            let shown = json(&run_ok(&["inspect", "--json", s(&adopted)]));
            assert_eq!(shown["counts"]["episodes"], 6);
        } else {
            assert_eq!(summary["episodes"], 12, "{name}");
            assert_eq!(summary["pairs"], 120, "{name}");
            assert_eq!(obs(&steps, "obs"), obs(&base_steps, "obs"), "{name}");
            assert_eq!(
                f32s(&steps, "true_reward"),
                f32s(&base_steps, "true_reward"),
                "{name}"
            );
        }
        run_ok(&[
            "reward",
            "train",
            s(&adopted),
            "-o",
            s(&tmp.path().join(format!("{name}-rm"))),
            "--epochs",
            "1",
        ]);
        run_ok(&[
            "bc",
            "train",
            s(&adopted),
            "-o",
            s(&tmp.path().join(format!("{name}-bc"))),
            "--epochs",
            "1",
        ]);
    }
}

#[test]
fn trajectories_written_by_pyarrow_polars_and_duckdb_import() {
    let tmp = tempfile::tempdir().unwrap();
    let foreign = fixtures().join("foreign");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(foreign.join("expected.json")).unwrap())
            .unwrap();
    let cases: [(&str, Vec<&str>); 3] = [
        (
            "pyarrow",
            vec!["--episodes", "episodes.parquet", "--pairs", "pairs.parquet"],
        ),
        ("polars", vec![]),
        ("duckdb", vec!["--episodes", "episodes.parquet"]),
    ];
    for (name, extra) in cases {
        let dir = foreign.join(name);
        let out = tmp.path().join(name);
        let mut args = vec![
            "import".to_string(),
            "--env".into(),
            "spread".into(),
            "--steps".into(),
        ];
        args.push(s(&dir.join("steps.parquet")).into());
        for pair in extra.chunks(2) {
            args.push(pair[0].into());
            args.push(s(&dir.join(pair[1])).into());
        }
        args.extend([
            "--source".into(),
            name.into(),
            "-o".into(),
            s(&out).into(),
            "--json".into(),
        ]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let summary = json(&run_ok(&args));
        assert_eq!(summary["episodes"], 12, "{name}");
        run_ok(&["verify", s(&out)]);

        let episodes = read(&out.join("episodes.parquet"));
        let ids = u32s(&episodes, "episode");
        let returns = f32s(&episodes, "true_return");
        let agent_returns = obs(&episodes, "true_agent_return");
        let want = &expected[name]["episodes"];
        for (k, id) in ids.iter().enumerate() {
            let w = &want[id.to_string()];
            let r = w["true_return"].as_f64().unwrap() as f32;
            assert!(
                (returns[k] - r).abs() <= 1e-4 * r.abs().max(1.0),
                "{name} episode {id}: {} vs {r}",
                returns[k]
            );
            if name != "duckdb" {
                // duckdb gives the team reward only: every agent gets it as its own
                for (x, y) in agent_returns[k * 3..k * 3 + 3]
                    .iter()
                    .zip(w["true_agent_return"].as_array().unwrap())
                {
                    assert!(
                        (x - y.as_f64().unwrap() as f32).abs() < 1e-3,
                        "{name} episode {id}"
                    );
                }
            }
        }
        let shown = json(&run_ok(&["inspect", "--json", s(&out)]));
        let sources: HashMap<String, u64> = shown["sources"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["source"] != "(all)")
            .map(|r| {
                (
                    r["source"].as_str().unwrap().to_string(),
                    r["episodes"].as_u64().unwrap(),
                )
            })
            .collect();
        if name == "pyarrow" {
            // the episodes file's own source column wins over --source
            assert_eq!(sources.get("alpha"), Some(&6));
            assert_eq!(sources.get("beta"), Some(&6));
            assert_eq!(summary["pairs"], 120);
            run_ok(&[
                "reward",
                "train",
                s(&out),
                "-o",
                s(&tmp.path().join("rm")),
                "--epochs",
                "1",
            ]);
        } else {
            assert_eq!(sources.get(name), Some(&12), "{name}");
        }
    }
    let bad = &expected["bad-length"];
    fails_with(
        &[
            "import",
            "--env",
            "spread",
            "--steps",
            s(&foreign.join("bad-length/steps.parquet")),
            "-o",
            s(&tmp.path().join("bad")),
        ],
        &format!(
            "column 'obs' row {} holds {} values, expected 54",
            bad["row"], bad["obs_len"]
        ),
    );
    assert!(!tmp.path().join("bad").exists());
}
