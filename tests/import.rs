//! Open data: tables rewritten by other tools are refused until `mpeds import --from`
//! adopts them, and trajectories from other code enter through `import --steps`.
//! The rewrites here are made with arrow-rs the way pyarrow, polars and DuckDB write
//! (List instead of FixedSizeList, i64 ids, LargeUtf8, snappy or gzip);
//! tests/interop.rs reads files those tools really wrote.

mod common;
use common::*;

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, Int64Array, LargeStringArray, ListArray, RecordBatch,
};
use arrow::compute::cast;
use arrow::datatypes::{DataType, Field, Float32Type, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, GzipLevel};
use parquet::file::properties::WriterProperties;

/// `mpeds ARGS`, which must succeed: its stdout.
fn run_ok(args: &[&str]) -> String {
    ok(mpeds().args(args))
}

/// `mpeds ARGS`, which must fail with one line naming `needle`.
fn fails_with(args: &[&str], needle: &str) {
    fails(mpeds().args(args), &[needle]);
}

/// A labelled spread dataset of `episodes` episodes.
fn labelled(dir: &Path, episodes: u32) -> PathBuf {
    let out = dir.join("base");
    run_ok(&[
        "generate",
        "--env",
        "spread",
        "--policy",
        "heuristic",
        "--epsilon",
        "0.1",
        "--episodes",
        &episodes.to_string(),
        "--seed",
        "5",
        "-o",
        s(&out),
    ]);
    run_ok(&["label", s(&out), "--pairs-per-episode", "4", "--seed", "1"]);
    out
}

fn read(path: &Path) -> Vec<RecordBatch> {
    ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn write(path: &Path, batches: &[RecordBatch], compression: Compression) {
    let props = WriterProperties::builder()
        .set_compression(compression)
        .build();
    let tmp = path.with_extension("new");
    let mut w = ArrowWriter::try_new(
        File::create(&tmp).unwrap(),
        batches[0].schema(),
        Some(props),
    )
    .unwrap();
    for b in batches {
        w.write(b).unwrap();
    }
    w.close().unwrap();
    std::fs::rename(tmp, path).unwrap();
}

/// What pyarrow/DuckDB users get: variable lists, i64 integers, large strings.
fn loosen(batch: &RecordBatch) -> RecordBatch {
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (f, c) in batch.schema().fields().iter().zip(batch.columns()) {
        let (dt, array): (DataType, ArrayRef) = match c.data_type() {
            DataType::FixedSizeList(item, _) => {
                let to = DataType::List(Arc::new(Field::new(
                    "element",
                    item.data_type().clone(),
                    true,
                )));
                (to.clone(), cast(c, &to).unwrap())
            }
            DataType::UInt8 | DataType::UInt16 | DataType::UInt32 | DataType::UInt64 => {
                (DataType::Int64, cast(c, &DataType::Int64).unwrap())
            }
            DataType::Utf8 => (DataType::LargeUtf8, cast(c, &DataType::LargeUtf8).unwrap()),
            other => (other.clone(), c.clone()),
        };
        fields.push(Field::new(f.name(), dt, true));
        columns.push(array);
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).unwrap()
}

fn rewrite(
    dir: &Path,
    table: &str,
    compression: Compression,
    edit: impl Fn(&RecordBatch) -> RecordBatch,
) {
    let path = dir.join(table);
    let batches: Vec<RecordBatch> = read(&path).iter().map(edit).collect();
    write(&path, &batches, compression);
}

fn f32_values(batches: &[RecordBatch], name: &str) -> Vec<f32> {
    batches
        .iter()
        .flat_map(|b| {
            let c = cast(b.column_by_name(name).unwrap(), &DataType::Float32).unwrap();
            c.as_primitive::<Float32Type>().values().to_vec()
        })
        .collect()
}

#[test]
fn a_table_rewritten_outside_mpeds_is_refused_until_imported() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled(tmp.path(), 12);
    // the same rows, rewritten the way pyarrow does by default
    rewrite(&ds, "steps.parquet", Compression::SNAPPY, loosen);
    let out = tmp.path().join("out");
    for args in [
        vec![
            "filter",
            "--ratio",
            "0.5",
            "--by",
            "true_return",
            s(&ds),
            "-o",
            s(&out),
        ],
        vec!["reward", "train", s(&ds), "-o", s(&out), "--epochs", "1"],
        vec!["bc", "train", s(&ds), "-o", s(&out), "--epochs", "1"],
        vec!["verify", s(&ds)],
    ] {
        fails_with(&args, "mpeds import --from");
        assert!(!out.exists());
    }
    let shown = run_ok(&["inspect", s(&ds)]);
    assert!(
        shown.contains("warning: steps.parquet changed since the manifest"),
        "{shown}"
    );
    assert!(shown.contains("EDITED"), "{shown}");
    let states = json(&run_ok(&["inspect", "--json", s(&ds)]));
    assert_eq!(states["table_states"]["steps.parquet"], "differs");
    assert_eq!(states["table_states"]["episodes.parquet"], "matches");

    // adopted, it is a dataset again: the same steps, canonical bytes
    let adopted = tmp.path().join("adopted");
    let summary = json(&run_ok(&[
        "import",
        "--from",
        s(&ds),
        "-o",
        s(&adopted),
        "--json",
    ]));
    assert_eq!(summary["episodes"], 12);
    assert_eq!(summary["dropped_pairs"], 0);
    run_ok(&["verify", s(&adopted)]);
    assert_eq!(
        f32_values(&read(&adopted.join("steps.parquet")), "true_reward"),
        f32_values(&read(&ds.join("steps.parquet")), "true_reward")
    );
    run_ok(&[
        "filter",
        "--ratio",
        "0.5",
        "--by",
        "true_return",
        s(&adopted),
        "-o",
        s(&out),
    ]);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(adopted.join("manifest.json")).unwrap())
            .unwrap();
    let step = m["lineage"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(step["verb"], "import");
    let parents: Vec<String> = step["parents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        parents,
        [
            "episodes.parquet",
            "steps.parquet",
            "pairs.parquet",
            "manifest"
        ]
    );
    let steps_hash = step["parents"][1]["sha256"].as_str().unwrap();
    let bytes = std::fs::read(ds.join("steps.parquet")).unwrap();
    use sha2::Digest;
    let h: String = sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(steps_hash, h, "the lineage names the bytes that were read");
    // the same import twice gives the same bytes
    let again = tmp.path().join("again");
    run_ok(&["import", "--from", s(&ds), "-o", s(&again)]);
    for t in ["episodes.parquet", "steps.parquet", "pairs.parquet"] {
        assert_eq!(
            std::fs::read(adopted.join(t)).unwrap(),
            std::fs::read(again.join(t)).unwrap()
        );
    }
}

#[test]
fn an_edited_dataset_keeps_the_episodes_of_both_tables_and_their_pairs() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled(tmp.path(), 12);
    // keep the first 6 episodes in episodes.parquet only (as a polars user would),
    // with an extra column; steps rewritten as gzip with loose types
    rewrite(&ds, "episodes.parquet", Compression::SNAPPY, |b| {
        let kept = loosen(&b.slice(0, 6));
        let mut fields: Vec<Field> = kept
            .schema()
            .fields()
            .iter()
            .map(|f| f.as_ref().clone())
            .collect();
        fields.push(Field::new("note", DataType::LargeUtf8, true));
        let mut columns = kept.columns().to_vec();
        columns.push(Arc::new(LargeStringArray::from(vec!["kept"; 6])));
        RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).unwrap()
    });
    rewrite(
        &ds,
        "steps.parquet",
        Compression::GZIP(GzipLevel::default()),
        loosen,
    );
    let pairs = read(&ds.join("pairs.parquet"));
    let (a, b) = (
        &pairs[0].column_by_name("a").unwrap(),
        &pairs[0].column_by_name("b").unwrap(),
    );
    let (a, b) = (
        a.as_primitive::<arrow::datatypes::UInt32Type>(),
        b.as_primitive::<arrow::datatypes::UInt32Type>(),
    );
    let surviving = (0..a.len())
        .filter(|&i| a.value(i) < 6 && b.value(i) < 6)
        .count();

    fails_with(
        &["bc", "train", s(&ds), "-o", s(&tmp.path().join("p"))],
        "import --from",
    );
    let adopted = tmp.path().join("adopted");
    let summary = json(&run_ok(&[
        "import",
        "--from",
        s(&ds),
        "-o",
        s(&adopted),
        "--json",
    ]));
    assert_eq!(summary["episodes"], 6);
    assert_eq!(summary["steps"], 6 * 26);
    assert_eq!(summary["dropped_step_rows"], 6 * 26);
    assert_eq!(summary["pairs"], surviving);
    assert_eq!(summary["dropped_pairs"], a.len() - surviving);
    assert_eq!(summary["dropped_columns"][0], "episodes.parquet: note");
    run_ok(&["verify", s(&adopted)]);
    let shown = json(&run_ok(&["inspect", "--json", s(&adopted)]));
    assert_eq!(shown["counts"]["episodes"], 6);
    assert_eq!(shown["sources"][0]["episodes"], 6);
    let model = tmp.path().join("rm");
    run_ok(&[
        "reward",
        "train",
        s(&adopted),
        "-o",
        s(&model),
        "--epochs",
        "1",
    ]);
    run_ok(&[
        "bc",
        "train",
        s(&adopted),
        "-o",
        s(&tmp.path().join("bc")),
        "--epochs",
        "1",
    ]);
}

/// Steps in the minimal import format, from a generated dataset (i64 ids, List
/// columns, per-agent rewards only), and the episode ids' final observations.
fn minimal_steps(ds: &Path, path: &Path, with_next_obs: bool, team_only: bool) {
    let steps = read(&ds.join("steps.parquet"));
    let batches: Vec<RecordBatch> = steps
        .iter()
        .map(|b| {
            let l = loosen(b);
            let mut fields = Vec::new();
            let mut columns = Vec::new();
            let mut names = vec!["episode", "t", "obs", "action"];
            names.push(if team_only {
                "true_reward"
            } else {
                "true_agent_reward"
            });
            for n in names {
                let i = l.schema().index_of(n).unwrap();
                fields.push(l.schema().field(i).clone());
                columns.push(l.column(i).clone());
            }
            if with_next_obs {
                // row t+1's obs, or the episode's final obs for t = 25: here simply
                // the obs shifted by one row within the episode (the last one repeated)
                let obs = l.column_by_name("obs").unwrap().as_list::<i32>();
                let t = l
                    .column_by_name("t")
                    .unwrap()
                    .as_primitive::<arrow::datatypes::Int64Type>();
                let rows: Vec<Option<Vec<Option<f32>>>> = (0..l.num_rows())
                    .map(|i| {
                        let j = if t.value(i) == 25 { i } else { i + 1 };
                        let v = obs.value(j);
                        Some(v.as_primitive::<Float32Type>().iter().collect())
                    })
                    .collect();
                let next: ArrayRef =
                    Arc::new(ListArray::from_iter_primitive::<Float32Type, _, _>(rows));
                fields.push(Field::new("next_obs", next.data_type().clone(), true));
                columns.push(next);
            }
            RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).unwrap()
        })
        .collect();
    write(path, &batches, Compression::SNAPPY);
}

#[test]
fn trajectories_from_other_code_become_a_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled(tmp.path(), 6);
    let steps = tmp.path().join("rollouts.parquet");
    minimal_steps(&ds, &steps, true, false);
    let out = tmp.path().join("imported");
    let summary = json(&run_ok(&[
        "import",
        "--env",
        "spread",
        "--steps",
        s(&steps),
        "--source",
        "mine",
        "-o",
        s(&out),
        "--json",
    ]));
    assert_eq!(summary["episodes"], 6);
    run_ok(&["verify", s(&out)]);
    let original = read(&ds.join("episodes.parquet"));
    let imported = read(&out.join("episodes.parquet"));
    assert_eq!(
        f32_values(&imported, "true_return"),
        f32_values(&original, "true_return")
    );
    assert_eq!(
        imported[0]
            .column_by_name("source")
            .unwrap()
            .as_string::<i32>()
            .value(0),
        "mine"
    );

    // an episodes file with final_obs, and pairs in the user's ids
    let episodes = tmp.path().join("episodes.parquet");
    let e = loosen(&original[0]);
    let keep = ["episode", "final_obs"];
    let idx: Vec<usize> = keep
        .iter()
        .map(|n| e.schema().index_of(n).unwrap())
        .collect();
    write(
        &episodes,
        &[e.project(&idx).unwrap()],
        Compression::UNCOMPRESSED,
    );
    let pairs = tmp.path().join("pairs.parquet");
    let p = RecordBatch::try_from_iter([
        ("a", Arc::new(Int64Array::from(vec![0, 2])) as ArrayRef),
        ("b", Arc::new(Int64Array::from(vec![1, 3])) as ArrayRef),
        ("y", Arc::new(Int64Array::from(vec![1, 0])) as ArrayRef),
    ])
    .unwrap();
    write(&pairs, &[p], Compression::SNAPPY);
    let team_steps = tmp.path().join("team.parquet");
    minimal_steps(&ds, &team_steps, false, true);
    let out2 = tmp.path().join("imported2");
    let summary = json(&run_ok(&[
        "import",
        "--env",
        "spread",
        "--steps",
        s(&team_steps),
        "--episodes",
        s(&episodes),
        "--pairs",
        s(&pairs),
        "-o",
        s(&out2),
        "--json",
    ]));
    assert_eq!(summary["pairs"], 2);
    run_ok(&["verify", s(&out2)]);
    let final_obs = |b: &[RecordBatch]| {
        f32_values(
            &[RecordBatch::try_from_iter([(
                "v",
                b[0].column_by_name("final_obs")
                    .unwrap()
                    .as_fixed_size_list()
                    .values()
                    .clone(),
            )])
            .unwrap()],
            "v",
        )
    };
    assert_eq!(
        final_obs(&read(&out2.join("episodes.parquet"))),
        final_obs(&original)
    );
    run_ok(&[
        "reward",
        "train",
        s(&out2),
        "-o",
        s(&tmp.path().join("rm")),
        "--epochs",
        "1",
    ]);

    // what is missing or malformed is named
    let out3 = tmp.path().join("bad");
    fails_with(
        &[
            "import",
            "--env",
            "spread",
            "--steps",
            s(&team_steps),
            "-o",
            s(&out3),
        ],
        "final_obs",
    );
    fails_with(
        &[
            "import",
            "--env",
            "tag",
            "--steps",
            s(&steps),
            "-o",
            s(&out3),
        ],
        "column 'obs' row 0 holds 54 values, expected 48",
    );
    fails_with(
        &[
            "import",
            "--env",
            "reference",
            "--steps",
            s(&steps),
            "-o",
            s(&out3),
        ],
        "holds 54 values, expected 42",
    );
    fails_with(
        &[
            "import",
            "--env",
            "spread",
            "--steps",
            s(&tmp.path().join("none.parquet")),
            "-o",
            s(&out3),
        ],
        "no such file",
    );
    fails_with(&["import", "-o", s(&out3)], "give --from DIR");
    assert!(!out3.exists());
    let bad_pairs = tmp.path().join("badpairs.parquet");
    let p = RecordBatch::try_from_iter([
        ("a", Arc::new(Int64Array::from(vec![0])) as ArrayRef),
        ("b", Arc::new(Int64Array::from(vec![99])) as ArrayRef),
        ("y", Arc::new(Int64Array::from(vec![1])) as ArrayRef),
    ])
    .unwrap();
    write(&bad_pairs, &[p], Compression::SNAPPY);
    fails_with(
        &[
            "import",
            "--env",
            "spread",
            "--steps",
            s(&steps),
            "--pairs",
            s(&bad_pairs),
            "-o",
            s(&out3),
        ],
        "row 0 refers to episode 99, which has no steps",
    );
}
