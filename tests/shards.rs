//! `generate --shard I/N` and `concat`: N workers make one dataset, byte for byte.

mod common;
use common::*;

use std::path::Path;

fn generate(out: &Path, env: &str, episodes: &str, seed: &str, shard: Option<&str>) {
    let mut c = mpeds();
    c.args([
        "generate",
        "--env",
        env,
        "--policy",
        "random",
        "--epsilon",
        "0.1",
    ])
    .args(["--episodes", episodes, "--seed", seed, "-o"])
    .arg(out);
    if let Some(s) = shard {
        c.args(["--shard", s]);
    }
    c.assert().success();
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn shards_joined_are_the_unsharded_dataset_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = tmp.path().join("whole");
    // 2,500 episodes: more than one 1,024-episode block, shards not block-aligned.
    generate(&whole, "spread", "2500", "3", None);
    let mut shards = Vec::new();
    for i in 0..3 {
        let dir = tmp.path().join(format!("shard-{i}"));
        generate(&dir, "spread", "2500", "3", Some(&format!("{i}/3")));
        shards.push(dir);
    }
    assert_eq!(manifest(&shards[0])["counts"]["episodes"], 833);
    assert_eq!(manifest(&shards[2])["counts"]["episodes"], 834);
    let joined = tmp.path().join("joined");
    mpeds()
        .arg("concat")
        .args(&shards)
        .arg("-o")
        .arg(&joined)
        .assert()
        .success()
        .stdout(predicates::str::contains("episode ids kept"));
    for table in ["steps.parquet", "episodes.parquet"] {
        assert!(
            std::fs::read(whole.join(table)).unwrap() == std::fs::read(joined.join(table)).unwrap(),
            "{table} differs from the unsharded run"
        );
    }
    let m = manifest(&joined);
    assert_eq!(m["counts"], manifest(&whole)["counts"]);
    let step = &m["lineage"][0];
    assert_eq!(step["verb"], "concat");
    assert_eq!(step["parents"].as_array().unwrap().len(), 3);
    mpeds().arg("verify").arg(&joined).assert().success();
}

#[test]
fn datasets_whose_ids_overlap_are_renumbered_in_order() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate(&a, "tag", "40", "1", None);
    generate(&b, "tag", "30", "2", None);
    let joined = tmp.path().join("ab");
    mpeds()
        .args(["concat", "--json"])
        .arg(&a)
        .arg(&b)
        .arg("-o")
        .arg(&joined)
        .assert()
        .success()
        .stdout(predicates::str::contains("\"ids_kept\":false"));
    let m = manifest(&joined);
    assert_eq!(m["counts"]["episodes"], 70);
    assert_eq!(m["composition"]["random"], 70);
    // verify checks ids 0..n and t = 0..25 per episode.
    mpeds().arg("verify").arg(&joined).assert().success();
}

#[test]
fn mismatched_or_labelled_inputs_and_bad_shards_are_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    generate(&a, "tag", "20", "1", None);
    generate(&b, "spread", "20", "1", None);
    let err = |c: &mut Command| {
        let out = c.output().unwrap();
        assert!(!out.status.success());
        let e = String::from_utf8(out.stderr).unwrap();
        assert!(!e.contains("panicked"), "{e}");
        e
    };
    let e = err(mpeds()
        .arg("concat")
        .arg(&a)
        .arg(&b)
        .arg("-o")
        .arg(tmp.path().join("x")));
    assert!(e.contains("env mismatch") && e.lines().count() == 1, "{e}");
    assert!(!tmp.path().join("x").exists(), "nothing written on error");
    mpeds()
        .args(["label", "--pairs-per-episode", "2", "--seed", "1"])
        .arg(&a)
        .assert()
        .success();
    let e = err(mpeds()
        .arg("concat")
        .arg(&a)
        .arg("-o")
        .arg(tmp.path().join("y")));
    assert!(e.contains("preference pairs"), "{e}");
    let e = err(mpeds()
        .args([
            "generate",
            "--env",
            "tag",
            "--episodes",
            "10",
            "--shard",
            "3/3",
            "-o",
        ])
        .arg(tmp.path().join("z")));
    assert!(e.contains("0 ≤ I < N"), "{e}");
}
