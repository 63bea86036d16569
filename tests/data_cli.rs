//! The dataset verbs end to end through the binary: generate, verify, mix,
//! inspect, export — and the bad-input catalogue.

mod common;
use common::*;

use std::path::{Path, PathBuf};

use predicates::prelude::*;

fn generate(
    dir: &Path,
    env: &str,
    policy: &str,
    episodes: u32,
    seed: u32,
    extra: &[&str],
) -> PathBuf {
    let out = dir.join(format!("{env}-{policy}-{episodes}-{seed}"));
    mpeds()
        .args([
            "generate",
            "--env",
            env,
            "--policy",
            policy,
            "--episodes",
            &episodes.to_string(),
            "--seed",
            &seed.to_string(),
            "-o",
        ])
        .arg(&out)
        .args(extra)
        .assert()
        .success();
    out
}

fn no_temp_left(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(
            !name.contains(".tmp-"),
            "temporary output left behind: {name}"
        );
    }
}

#[test]
fn generate_verify_inspect_export() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(
        tmp.path(),
        "spread",
        "heuristic",
        300,
        4,
        &["--epsilon", "0.05", "--source", "expert"],
    );
    mpeds()
        .arg("verify")
        .arg(&ds)
        .assert()
        .success()
        .stdout(predicate::str::contains("300 episodes, 7800 steps"));

    let out = mpeds()
        .args(["inspect", "--json"])
        .arg(&ds)
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = v["sources"].as_array().unwrap();
    assert_eq!(rows[0]["source"], "expert");
    assert_eq!(rows[0]["episodes"], 300);
    assert_eq!(rows[0]["steps"], 7800);
    let mean = rows[0]["mean"].as_f64().unwrap();
    assert!(
        mean > -16.0 && mean < -8.0,
        "heuristic spread return {mean}"
    );
    mpeds()
        .arg("inspect")
        .arg(&ds)
        .arg("--histogram")
        .assert()
        .success()
        .stdout(predicate::str::contains("histogram"));

    for fmt in ["csv", "jsonl", "arrow"] {
        let out = tmp.path().join(format!("export-{fmt}"));
        mpeds()
            .args(["export", "--format", fmt])
            .arg(&ds)
            .arg("-o")
            .arg(&out)
            .assert()
            .success();
        assert!(out.join(format!("steps.{fmt}")).is_file());
        assert!(out.join(format!("episodes.{fmt}")).is_file());
    }
    let csv = std::fs::read_to_string(tmp.path().join("export-csv/steps.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("episode,t,obs_0_0,"), "{header}");
    assert!(
        header.contains("obs_2_17,action_0,action_1,action_2,true_reward"),
        "{header}"
    );
    assert_eq!(csv.lines().count(), 7801);
    let jsonl = std::fs::read_to_string(tmp.path().join("export-jsonl/episodes.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(jsonl.lines().next().unwrap()).unwrap();
    assert_eq!(first["source"], "expert");
    assert_eq!(first["final_obs"].as_array().unwrap().len(), 54);
    no_temp_left(tmp.path());
}

#[test]
fn a_labelled_dataset_exports_its_pairs_utc_timestamp_column_and_all() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "spread", "random", 40, 5, &[]);
    mpeds()
        .arg("label")
        .arg(&ds)
        .args(["--pairs-per-episode", "2", "--seed", "3"])
        .assert()
        .success();
    for fmt in ["csv", "jsonl"] {
        let out = tmp.path().join(format!("pairs-{fmt}"));
        mpeds()
            .args(["export", "--format", fmt])
            .arg(&ds)
            .arg("-o")
            .arg(&out)
            .assert()
            .success();
        let text = std::fs::read_to_string(out.join(format!("pairs.{fmt}"))).unwrap();
        assert_eq!(
            text.lines().count(),
            80 + usize::from(fmt == "csv"),
            "{fmt}"
        );
        // labelled_at (null for simulated labels) no longer stops the writers
        assert!(
            fmt == "jsonl" || text.lines().next().unwrap().contains("labelled_at"),
            "{fmt}"
        );
    }
}

#[test]
fn same_seed_gives_byte_identical_tables_with_one_or_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for threads in ["1", "2"] {
        let out = tmp.path().join(format!("t{threads}"));
        mpeds()
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "generate",
                "--env",
                "tag",
                "--policy",
                "random",
                "--episodes",
                "1500",
                "--seed",
                "7",
                "--epsilon",
                "0.1",
                "-o",
            ])
            .arg(&out)
            .assert()
            .success();
        files.push(out);
    }
    for f in ["episodes.parquet", "steps.parquet"] {
        assert_eq!(
            std::fs::read(files[0].join(f)).unwrap(),
            std::fs::read(files[1].join(f)).unwrap(),
            "{f} differs"
        );
    }
    let other = generate(tmp.path(), "tag", "random", 1500, 8, &["--epsilon", "0.1"]);
    assert_ne!(
        std::fs::read(files[0].join("steps.parquet")).unwrap(),
        std::fs::read(other.join("steps.parquet")).unwrap()
    );
}

#[test]
fn mix_takes_exact_counts_and_keeps_origins() {
    let tmp = tempfile::tempdir().unwrap();
    let expert = generate(
        tmp.path(),
        "spread",
        "heuristic",
        200,
        1,
        &["--source", "expert"],
    );
    let uni = generate(
        tmp.path(),
        "spread",
        "heuristic",
        200,
        2,
        &["--deviate", "0=random"],
    );
    let rookie = generate(
        tmp.path(),
        "spread",
        "heuristic",
        200,
        3,
        &["--epsilon", "0.5", "--source", "rookie"],
    );
    let trivial = generate(
        tmp.path(),
        "spread",
        "random",
        200,
        4,
        &["--source", "trivial"],
    );
    let out = tmp.path().join("div");
    let mix = |out: &Path, total: &str| {
        let mut c = mpeds();
        c.args([
            "mix",
            "--recipe",
            "diversified",
            "--total",
            total,
            "--seed",
            "5",
            "-o",
        ])
        .arg(out)
        .arg(format!("expert={}", expert.display()))
        .arg(format!("unilateral={}", uni.display()))
        .arg(format!("rookie={}", rookie.display()))
        .arg(format!("trivial={}", trivial.display()));
        c
    };
    mix(&out, "301")
        .assert()
        .success()
        .stdout(predicate::str::contains("mixed 301 episodes"));
    mpeds().arg("verify").arg(&out).assert().success();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    // 301 / 4 = 75.25 each: largest remainder gives one source 76 (the first by name on ties)
    assert_eq!(
        m["composition"],
        serde_json::json!({"expert": 76, "rookie": 75, "trivial": 75, "unilateral": 75})
    );
    assert_eq!(m["lineage"][0]["verb"], "mix");
    assert_eq!(m["lineage"][0]["parents"].as_array().unwrap().len(), 4);
    // Deterministic: the same mix again is byte-identical.
    let again = tmp.path().join("div2");
    mix(&again, "301").assert().success();
    for f in ["episodes.parquet", "steps.parquet"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap()
        );
    }
    // Unilateral episodes record their deviating agent.
    let ds = mpeds::data::Dataset::open(&out).unwrap();
    let eps = ds.read_all("episodes.parquet").unwrap();
    use arrow::array::{Array, AsArray};
    let b = &eps[0];
    let src = b.column_by_name("source").unwrap().as_string::<i32>();
    let dev = b
        .column_by_name("deviator")
        .unwrap()
        .as_primitive::<arrow::datatypes::UInt8Type>();
    let origin = b
        .column_by_name("origin_episode")
        .unwrap()
        .as_primitive::<arrow::datatypes::UInt32Type>();
    for i in 0..b.num_rows() {
        assert_eq!(
            src.value(i) == "unilateral",
            dev.is_valid(i) && dev.value(i) == 0
        );
        assert!(origin.value(i) < 200);
    }
    // Too few episodes in a source.
    fails(
        &mut mix(&tmp.path().join("big"), "1000"),
        &["has 200 episodes, the mix needs 250"],
    );
    no_temp_left(tmp.path());
}

#[test]
fn mix_rejects_bad_requests() {
    let tmp = tempfile::tempdir().unwrap();
    let spread = generate(tmp.path(), "spread", "random", 50, 1, &[]);
    let tag = generate(tmp.path(), "tag", "random", 50, 1, &[]);
    let out = tmp.path().join("m");
    fails(
        mpeds()
            .args([
                "mix",
                "--ratios",
                "expert=1,trivial=1",
                "--total",
                "10",
                "-o",
            ])
            .arg(&out)
            .arg(format!("expert={}", spread.display()))
            .arg(format!("trivial={}", tag.display())),
        &["env mismatch"],
    );
    fails(
        mpeds()
            .args(["mix", "--recipe", "best-of", "--total", "10", "-o"])
            .arg(&out)
            .arg(format!("expert={}", spread.display())),
        &["invalid value 'best-of'", "mix-unilateral"],
    );
    fails(
        mpeds()
            .args(["mix", "--recipe", "mix-expert", "--total", "10", "-o"])
            .arg(&out)
            .arg(format!("expert={}", spread.display())),
        &["needs source 'trivial'"],
    );
    fails(
        mpeds()
            .args(["mix", "--recipe", "pure-expert", "--total", "0", "-o"])
            .arg(&out)
            .arg(format!("expert={}", spread.display())),
        &["--total must be at least 1"],
    );
    fails(
        mpeds()
            .args(["mix", "--ratios", "expert=x", "--total", "5", "-o"])
            .arg(&out)
            .arg(format!("expert={}", spread.display())),
        &["not a number"],
    );
    assert!(!out.exists());
}

#[test]
fn bad_datasets_get_one_line_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "reference", "random", 100, 1, &[]);
    let copy = |name: &str| {
        let d = tmp.path().join(name);
        std::fs::create_dir(&d).unwrap();
        for f in ["episodes.parquet", "steps.parquet", "manifest.json"] {
            std::fs::copy(ds.join(f), d.join(f)).unwrap();
        }
        d
    };
    // zero episodes requested
    fails(
        mpeds()
            .args(["generate", "--env", "spread", "--episodes", "0", "-o"])
            .arg(tmp.path().join("zero")),
        &["--episodes must be at least 1"],
    );
    // output exists without --force; inputs untouched
    let before = std::fs::read(ds.join("steps.parquet")).unwrap();
    fails(
        mpeds()
            .args(["generate", "--env", "reference", "--episodes", "5", "-o"])
            .arg(&ds),
        &["already exists (use --force"],
    );
    assert_eq!(std::fs::read(ds.join("steps.parquet")).unwrap(), before);
    // missing table
    let d = copy("missing");
    std::fs::remove_file(d.join("steps.parquet")).unwrap();
    fails(
        mpeds().arg("verify").arg(&d),
        &["steps.parquet: missing table"],
    );
    // wrong schema version
    let d = copy("version");
    let m = std::fs::read_to_string(d.join("manifest.json"))
        .unwrap()
        .replace("\"schema_version\": 2", "\"schema_version\": 99");
    std::fs::write(d.join("manifest.json"), m).unwrap();
    fails(
        mpeds().arg("inspect").arg(&d),
        &["schema version 99 is not supported"],
    );
    // truncated Parquet: verify names the hash mismatch, inspect the unreadable file
    let d = copy("truncated");
    let bytes = std::fs::read(d.join("steps.parquet")).unwrap();
    std::fs::write(d.join("steps.parquet"), &bytes[..bytes.len() / 2]).unwrap();
    fails(mpeds().arg("verify").arg(&d), &["steps.parquet: sha256"]);
    fails(
        mpeds()
            .args(["export", "--format", "csv"])
            .arg(&d)
            .arg("-o")
            .arg(tmp.path().join("x")),
        &["steps.parquet: not a readable Parquet file"],
    );
    assert!(!tmp.path().join("x").exists(), "no partial export");
    // corrupt episodes table (bytes flipped in the middle)
    let d = copy("corrupt");
    let mut bytes = std::fs::read(d.join("episodes.parquet")).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0xFF;
    }
    std::fs::write(d.join("episodes.parquet"), &bytes).unwrap();
    fails(mpeds().arg("verify").arg(&d), &["episodes.parquet: sha256"]);
    // not a dataset at all
    fails(
        mpeds().arg("inspect").arg(tmp.path().join("nothing")),
        &["not a dataset directory"],
    );
    // a checkpoint that does not exist
    fails(
        mpeds()
            .args([
                "generate",
                "--env",
                "spread",
                "--policy",
                "nope/ckpt",
                "--episodes",
                "5",
                "-o",
            ])
            .arg(tmp.path().join("p")),
        &["unknown policy 'nope/ckpt'"],
    );
    fails(
        mpeds()
            .args([
                "generate",
                "--env",
                "spread",
                "--deviate",
                "7=random",
                "--episodes",
                "5",
                "-o",
            ])
            .arg(tmp.path().join("p")),
        &["has agents 0..2"],
    );
    no_temp_left(tmp.path());
}

#[test]
fn polars_reads_the_tables_with_plain_types() {
    use polars::prelude::*;
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), "tag-raw", "random", 40, 3, &[]);
    let steps = ds.join("steps.parquet");
    let df = LazyFrame::scan_parquet(
        PlRefPath::new(steps.to_str().unwrap()),
        ScanArgsParquet::default(),
    )
    .unwrap()
    .collect()
    .unwrap();
    assert_eq!(df.height(), 40 * 26);
    let schema = df.schema();
    assert_eq!(schema.get("episode"), Some(&DataType::UInt32));
    assert_eq!(schema.get("t"), Some(&DataType::UInt16));
    assert_eq!(
        schema.get("obs"),
        Some(&DataType::Array(Box::new(DataType::Float32), 4 * 16))
    );
    assert_eq!(
        schema.get("action"),
        Some(&DataType::Array(Box::new(DataType::UInt8), 4))
    );
    assert_eq!(schema.get("true_reward"), Some(&DataType::Float32));
    let eps = ds.join("episodes.parquet");
    let df = LazyFrame::scan_parquet(
        PlRefPath::new(eps.to_str().unwrap()),
        ScanArgsParquet::default(),
    )
    .unwrap()
    .collect()
    .unwrap();
    assert_eq!(df.schema().get("source"), Some(&DataType::String));
    // Σ true_reward per episode (polars) = true_return (arrow-rs writer)
    let sums = LazyFrame::scan_parquet(
        PlRefPath::new(steps.to_str().unwrap()),
        ScanArgsParquet::default(),
    )
    .unwrap()
    .group_by([col("episode")])
    .agg([col("true_reward").sum()])
    .sort(["episode"], Default::default())
    .collect()
    .unwrap();
    let got: Vec<f32> = sums
        .column("true_reward")
        .unwrap()
        .f32()
        .unwrap()
        .into_no_null_iter()
        .collect();
    let want: Vec<f32> = df
        .column("true_return")
        .unwrap()
        .f32()
        .unwrap()
        .into_no_null_iter()
        .collect();
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-3, "{g} vs {w}");
    }
}

/// speaker-listener's agents act in their own ranges: the speaker's 3 words, the
/// listener's 5 moves, under the random and the heuristic policy; the heuristic's
/// speaker says what its colour names, every word in turn.
#[test]
fn generate_speaker_listener_acts_within_each_agents_actions() {
    use mpeds::data::tensor::load_steps;
    use mpeds::data::Dataset;
    let tmp = tempfile::tempdir().unwrap();
    for policy in ["random", "heuristic"] {
        let ds = generate(tmp.path(), "speaker-listener", policy, 64, 3, &[]);
        mpeds().arg("verify").arg(&ds).assert().success();
        let d = Dataset::open(&ds).unwrap();
        assert_eq!(d.spec().actions, vec![3, 5]);
        let data = load_steps(&d, false).unwrap();
        let (speaker, listener): (Vec<u8>, Vec<u8>) =
            data.actions.chunks_exact(2).map(|a| (a[0], a[1])).unzip();
        assert!(speaker.iter().all(|&w| w < 3), "{policy}: a 4th word");
        assert!(listener.iter().all(|&m| m < 5), "{policy}");
        for w in 0..3 {
            assert!(speaker.contains(&w), "{policy}: word {w} never said");
        }
        if policy == "random" {
            assert!(listener.contains(&4));
        }
    }
}
