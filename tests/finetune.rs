//! `mpeds vdn finetune`: offline VDN on a learned reward with a BC reference. It
//! learns (beats random on the true return), its model is a policy, its card traces
//! the data, reward model and reference, it is deterministic whatever the thread
//! count, and bad input gives one line.

mod common;
use common::*;

use std::path::{Path, PathBuf};

/// Heuristic (ε 0.3) and random spread episodes, labelled, a reward model and a BC
/// reference on the top half: the inputs of a fine-tune.
fn setup(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    for (name, policy, eps, seed) in [("h", "heuristic", "0.3", "1"), ("r", "random", "0", "2")] {
        ok(mpeds()
            .args([
                "generate",
                "--env",
                "spread",
                "--policy",
                policy,
                "--epsilon",
                eps,
            ])
            .args(["--episodes", "150", "--seed", seed, "-o"])
            .arg(dir.join(name)));
    }
    let ds = dir.join("mix");
    ok(mpeds()
        .args(["mix", "--ratios", "h=1,r=1", "--total", "300", "-o"])
        .arg(&ds)
        .arg(format!("h={}", dir.join("h").display()))
        .arg(format!("r={}", dir.join("r").display())));
    ok(mpeds().arg("label").arg(&ds).args(["--seed", "0"]));
    let rm = dir.join("rm");
    ok(mpeds()
        .args([
            "reward",
            "train",
            "--epochs",
            "8",
            "--batch-episodes",
            "32",
            "--hidden",
            "32",
        ])
        .arg(&ds)
        .arg("-o")
        .arg(&rm));
    ok(mpeds().arg("score").arg("--reward-model").arg(&rm).arg(&ds));
    ok(mpeds()
        .args(["filter", "--ratio", "0.5"])
        .arg(&ds)
        .arg("-o")
        .arg(dir.join("top")));
    let bc = dir.join("bc");
    ok(mpeds()
        .args([
            "bc",
            "train",
            "--epochs",
            "15",
            "--batch-episodes",
            "32",
            "--lr",
            "0.01",
        ])
        .arg(dir.join("top"))
        .arg("-o")
        .arg(&bc));
    (ds, rm, bc)
}

fn finetune(
    ds: &Path,
    rm: &Path,
    bc: &Path,
    out: &Path,
    threads: &str,
    extra: &[&str],
) -> serde_json::Value {
    let stdout = ok(mpeds()
        .env("RAYON_NUM_THREADS", threads)
        .args(["vdn", "finetune", "--json"])
        .arg(ds)
        .arg("--reward-model")
        .arg(rm)
        .arg("--reference")
        .arg(bc)
        .arg("-o")
        .arg(out)
        .args(extra));
    serde_json::from_str(&stdout).unwrap()
}

#[test]
fn finetune_learns_from_the_learned_reward_and_is_a_policy() {
    let tmp = tempfile::tempdir().unwrap();
    let (ds, rm, bc) = setup(tmp.path());
    let out = tmp.path().join("vdn");
    let summary = finetune(&ds, &rm, &bc, &out, "2", &["--updates", "1500"]);
    assert_eq!(summary["episodes"], 300);
    assert_eq!(summary["updates"], 1500);
    // The reward was standardised; the KL term is inside its clip range.
    let r = &summary["reward"];
    assert!(r["pred_std"].as_f64().unwrap() > 0.0, "{r}");
    let kl = r["kl_mean"].as_f64().unwrap();
    assert!((-10.0..=1.0).contains(&kl), "{r}");
    // Random spread scores about −27.6; learning from half-heuristic data with the
    // learned reward must do clearly better.
    let ret = eval_return(&out, &[]);
    assert!(ret > -24.0, "fine-tuned VDN return {ret}");
    // Its card is a vdn-q checkpoint tracing all three inputs.
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["kind"], "vdn-q");
    assert_eq!(card["config"]["beta"], 1.0);
    assert_eq!(card["config"]["target_update_interval"], 200);
    assert_eq!(card["config"]["cql_alpha"], 3.0);
    // It acts within its reference's support, so it carries a copy of that reference.
    let tau = card["support"]["threshold"].as_f64().unwrap();
    assert!((tau - 0.6).abs() < 1e-6, "{}", card["support"]);
    assert_eq!(
        std::fs::read(out.join("support/model.safetensors")).unwrap(),
        std::fs::read(bc.join("model.safetensors")).unwrap()
    );
    let parents = card["parents"].as_array().unwrap();
    let names: Vec<&str> = parents
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["dataset", "reward_model", "reference"]);
    let hash = mpeds::data::manifest::sha256_file;
    assert_eq!(
        parents[0]["sha256"],
        hash(&ds.join("manifest.json")).unwrap().as_str()
    );
    assert_eq!(
        parents[1]["sha256"],
        hash(&rm.join("model.safetensors")).unwrap().as_str()
    );
    assert_eq!(
        parents[2]["sha256"],
        hash(&bc.join("model.safetensors")).unwrap().as_str()
    );
    assert_eq!(card["metrics"]["episodes"], 300);
    // It is a policy for generate too.
    ok(mpeds()
        .args(["generate", "--env", "spread", "--policy"])
        .arg(&out)
        .args(["--episodes", "8", "-o"])
        .arg(tmp.path().join("gen")));

    // τ = 1 leaves only the reference's own argmax: the fine-tuned policy then acts
    // exactly as the greedy BC on the same episodes. τ = 0 stores no support.
    let only_bc = tmp.path().join("only-bc");
    finetune(
        &ds,
        &rm,
        &bc,
        &only_bc,
        "2",
        &["--updates", "40", "--support-threshold", "1"],
    );
    let bc_return = eval_return(&bc, &[]);
    assert_eq!(eval_return(&only_bc, &[]), bc_return);
    let free = tmp.path().join("free");
    finetune(
        &ds,
        &rm,
        &bc,
        &free,
        "2",
        &["--updates", "40", "--support-threshold", "0"],
    );
    assert!(!free.join("support").exists());
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(free.join("card.json")).unwrap()).unwrap();
    assert!(card["support"].is_null());
    assert!(card["config"].get("act_threshold").is_none());

    // --act-threshold changes how the checkpoint acts, not how it trains: trained
    // without a support and acting at τ 1, it has the free run's weights and acts as
    // the greedy BC.
    let act_only = tmp.path().join("act-only");
    finetune(
        &ds,
        &rm,
        &bc,
        &act_only,
        "2",
        &[
            "--updates",
            "40",
            "--support-threshold",
            "0",
            "--act-threshold",
            "1",
        ],
    );
    assert_eq!(
        std::fs::read(act_only.join("model.safetensors")).unwrap(),
        std::fs::read(free.join("model.safetensors")).unwrap()
    );
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(act_only.join("card.json")).unwrap()).unwrap();
    assert_eq!(card["support"]["threshold"], 1.0);
    assert_eq!(card["config"]["act_threshold"], 1.0);
    // Unconstrained, the same weights act differently from BC; at τ 1, exactly as BC.
    assert_ne!(eval_return(&free, &[]), bc_return);
    assert_eq!(eval_return(&act_only, &[]), bc_return);
    // And the other way: trained within the support, acting unconstrained.
    let act_free = tmp.path().join("act-free");
    finetune(
        &ds,
        &rm,
        &bc,
        &act_free,
        "2",
        &["--updates", "40", "--act-threshold", "0"],
    );
    assert!(!act_free.join("support").exists());

    // Same seed, same weights, with one thread or two.
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    finetune(&ds, &rm, &bc, &a, "1", &["--updates", "40"]);
    finetune(&ds, &rm, &bc, &b, "2", &["--updates", "40"]);
    assert_eq!(
        std::fs::read(a.join("model.safetensors")).unwrap(),
        std::fs::read(b.join("model.safetensors")).unwrap()
    );

    // Bad input: one line naming the problem, nothing written.
    let bad = tmp.path().join("bad");
    let base = |cmd: &mut Command, ds: &Path, rm: &Path, bc: &Path| {
        cmd.args(["vdn", "finetune"])
            .arg(ds)
            .arg("--reward-model")
            .arg(rm)
            .arg("--reference")
            .arg(bc)
            .arg("-o")
            .arg(&bad);
    };
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &rm);
    fails(&mut cmd, &["card.json"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &bc, &bc);
    fails(&mut cmd, &["not a reward-model card"]);
    let mut cmd = mpeds();
    base(&mut cmd, &tmp.path().join("nowhere"), &rm, &bc);
    fails(&mut cmd, &["nowhere"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    cmd.arg("--beta=-1");
    fails(&mut cmd, &["--beta"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    cmd.args(["--updates", "0"]);
    fails(&mut cmd, &["--updates"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    cmd.args(["--support-threshold", "2"]);
    fails(&mut cmd, &["--support-threshold"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    cmd.args(["--act-threshold=-0.5"]);
    fails(&mut cmd, &["--act-threshold"]);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &tmp.path().join("vdn"));
    fails(&mut cmd, &["not a BC checkpoint"]);
    assert!(!bad.exists());
    // An existing output needs --force.
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    cmd.arg("--updates").arg("5");
    ok(&mut cmd);
    let mut cmd = mpeds();
    base(&mut cmd, &ds, &rm, &bc);
    fails(&mut cmd, &["--force"]);
}
