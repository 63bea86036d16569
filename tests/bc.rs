//! Behaviour cloning: it imitates a scripted policy, its model plugs into eval and
//! generate (greedy and sampled), it is deterministic, and bad input gives one line.

mod common;
use common::*;

use std::path::Path;

use predicates::prelude::*;

fn heuristic_dataset(dir: &Path) {
    mpeds()
        .args([
            "generate",
            "--env",
            "spread",
            "--policy",
            "heuristic",
            "--episodes",
            "400",
            "-o",
        ])
        .arg(dir)
        .assert()
        .success();
}

/// A short, fast schedule: small batches and a high learning rate.
fn train(ds: &Path, out: &Path, threads: &str) -> serde_json::Value {
    let o = mpeds()
        .env("RAYON_NUM_THREADS", threads)
        .args(["bc", "train"])
        .arg(ds)
        .arg("-o")
        .arg(out)
        .args([
            "--epochs",
            "30",
            "--batch-episodes",
            "32",
            "--lr",
            "0.01",
            "--seed",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn bc_imitates_the_heuristic_and_its_model_is_a_policy() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    heuristic_dataset(&ds);
    let model = tmp.path().join("bc");
    let summary = train(&ds, &model, "2");
    assert_eq!(summary["val_episodes"], 40);
    assert!(summary["val_accuracy"].as_f64().unwrap() > 0.9, "{summary}");
    for f in ["model.safetensors", "card.json", "curve.csv"] {
        assert!(model.join(f).is_file(), "missing {f}");
    }
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["kind"], "bc-gru");
    assert_eq!(card["env"], "spread");
    assert_eq!(card["sizes"], serde_json::json!([21, 64, 64, 128, 5]));
    let manifest_hash = mpeds::data::manifest::sha256_file(&ds.join("manifest.json")).unwrap();
    let parent = &card["parents"][0];
    assert_eq!(parent["name"], "dataset");
    assert_eq!(parent["sha256"], manifest_hash.as_str());
    assert!(card["metrics"]["train_accuracy"].as_f64().unwrap() > 0.9);

    // Heuristic ≈ −11.8, uniform random ≈ −27.5 on spread.
    let greedy = eval_return(&model, &[]);
    assert!(greedy > -16.0, "greedy BC return {greedy}");
    let sampled = eval_return(&model, &["--sample"]);
    assert!(sampled > -18.0, "sampled BC return {sampled}");

    // The model drives generate, sampled too.
    let gen = tmp.path().join("gen");
    mpeds()
        .args([
            "generate",
            "--env",
            "spread",
            "--episodes",
            "32",
            "--sample",
            "--policy",
        ])
        .arg(&model)
        .arg("-o")
        .arg(&gen)
        .assert()
        .success();
    mpeds().arg("verify").arg(&gen).assert().success();

    // Determinism: one thread gives byte-identical weights.
    let again = tmp.path().join("bc1");
    let summary_1 = train(&ds, &again, "1");
    assert_eq!(summary["val_loss"], summary_1["val_loss"]);
    assert_eq!(
        std::fs::read(model.join("model.safetensors")).unwrap(),
        std::fs::read(again.join("model.safetensors")).unwrap()
    );

    // A model for spread is refused on another env, with one line.
    fails(
        mpeds()
            .args(["eval", "--env", "tag", "--policy"])
            .arg(&model),
        &["trained for env \"spread\", not tag"],
    );
    // A checkpoint is not a dataset.
    fails(
        mpeds()
            .args(["bc", "train"])
            .arg(&model)
            .arg("-o")
            .arg(tmp.path().join("x")),
        &["manifest.json"],
    );
    assert!(!tmp.path().join("x").exists());
}

#[test]
fn bad_inputs_give_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    fails(
        mpeds()
            .args(["bc", "train"])
            .arg(tmp.path().join("missing"))
            .arg("-o")
            .arg(tmp.path().join("out")),
        &["not a dataset directory"],
    );
    assert!(!tmp.path().join("out").exists());
    // A Q-network checkpoint is picked by its card's kind; it cannot sample.
    let vdn = tmp.path().join("vdn");
    mpeds()
        .args([
            "vdn",
            "train",
            "--env",
            "spread",
            "--timesteps",
            "8000",
            "--test-interval",
            "10",
            "-o",
        ])
        .arg(&vdn)
        .assert()
        .success();
    mpeds()
        .args(["eval", "--env", "spread", "--episodes", "8", "--policy"])
        .arg(vdn.join("last"))
        .assert()
        .success()
        .stdout(predicate::str::contains("return"));
    fails(
        mpeds()
            .args(["eval", "--env", "spread", "--sample", "--policy"])
            .arg(vdn.join("last")),
        &["acts greedily"],
    );
    // A card of an unknown kind.
    let odd = tmp.path().join("odd");
    std::fs::create_dir(&odd).unwrap();
    std::fs::write(odd.join("card.json"), r#"{"kind": "mystery"}"#).unwrap();
    fails(
        mpeds()
            .args(["eval", "--env", "spread", "--policy"])
            .arg(&odd),
        &["unknown checkpoint kind \"mystery\""],
    );
    // The policy is a flag, as in generate.
    fails(
        mpeds().args(["eval", "--env", "spread", "random"]),
        &["--policy"],
    );
}

#[test]
fn deep_heads_train_and_act() {
    // More layers than the kernels' packed set held inline (9 head widths: 13
    // weight matrices) used to panic in src/nn/kernels.rs.
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    mpeds()
        .args(["generate", "--env", "spread", "--episodes", "8", "-o"])
        .arg(&ds)
        .assert()
        .success();
    let model = tmp.path().join("bc");
    mpeds()
        .args(["bc", "train"])
        .arg(&ds)
        .arg("-o")
        .arg(&model)
        .args([
            "--epochs",
            "2",
            "--hidden",
            "4",
            "--head",
            "3,3,3,3,3,3,3,3,3",
        ])
        .assert()
        .success();
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("card.json")).unwrap()).unwrap();
    assert_eq!(
        card["sizes"],
        serde_json::json!([21, 4, 4, 3, 3, 3, 3, 3, 3, 3, 3, 3, 5])
    );
    mpeds()
        .args(["eval", "--env", "spread", "--episodes", "4", "--policy"])
        .arg(&model)
        .assert()
        .success();
}

#[test]
fn an_update_budget_sets_the_epochs_from_the_data() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    mpeds()
        .args(["generate", "--env", "spread", "--episodes", "20", "-o"])
        .arg(&ds)
        .assert()
        .success();
    // 18 training episodes in batches of 4: 5 updates an epoch, so 12 updates take 3.
    let o = mpeds()
        .args(["bc", "train"])
        .arg(&ds)
        .arg("-o")
        .arg(tmp.path().join("bc"))
        .args([
            "--update-budget",
            "12",
            "--batch-episodes",
            "4",
            "--hidden",
            "4",
        ])
        .args(["--patience", "0", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (summary["epochs"].as_u64(), summary["updates"].as_u64()),
        (Some(3), Some(15))
    );
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("bc/card.json")).unwrap())
            .unwrap();
    assert_eq!(card["config"]["updates"], 12);

    fails(
        mpeds()
            .args(["bc", "train"])
            .arg(&ds)
            .arg("-o")
            .arg(tmp.path().join("zero"))
            .args(["--update-budget", "0"]),
        &["--update-budget must be at least 1"],
    );
    assert!(!tmp.path().join("zero").exists());
    // A budget in updates and one in epochs exclude each other.
    mpeds()
        .args(["bc", "train"])
        .arg(&ds)
        .arg("-o")
        .arg(tmp.path().join("both"))
        .args(["--update-budget", "12", "--epochs", "3"])
        .assert()
        .failure()
        .stderr(predicate::str::contains("cannot be used with"));
}
