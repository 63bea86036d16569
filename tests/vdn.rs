//! Online VDN: it learns, its checkpoints plug into eval and generate, and it is
//! deterministic.

mod common;
use common::*;

use std::path::Path;

use predicates::prelude::*;

fn train(out: &Path, threads: &str) {
    mpeds()
        .env("RAYON_NUM_THREADS", threads)
        .args([
            "vdn",
            "train",
            "--env",
            "spread",
            "--timesteps",
            "150000",
            "--test-interval",
            "300",
            "--save-at=-40,-26",
            "-o",
        ])
        .arg(out)
        .assert()
        .success()
        .stdout(predicate::str::contains("trained VDN on spread"));
}

fn eval_return(policy: &str) -> f64 {
    let out = mpeds()
        .args([
            "eval",
            "--env",
            "spread",
            "--policy",
            policy,
            "--episodes",
            "500",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["return_mean"].as_f64().unwrap()
}

#[test]
fn vdn_learns_and_its_checkpoints_are_policies() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("vdn");
    train(&out, "2");
    for f in [
        "curve.csv",
        "summary.json",
        "last/model.safetensors",
        "last/card.json",
        "best/card.json",
        "ret-40/card.json",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    // The learning curve is plotted too: one point per test.
    let svg = std::fs::read_to_string(out.join("curve.svg")).unwrap();
    let tests = std::fs::read_to_string(out.join("curve.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(svg.starts_with("<svg") && svg.contains("test return per agent"));
    assert!(svg.matches("<circle").count() >= tests, "{tests} points");
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("last/card.json")).unwrap())
            .unwrap();
    assert_eq!(card["kind"], "vdn-q");
    assert_eq!(card["sizes"], serde_json::json!([21, 64, 64, 5]));
    // Collection and learning take turns by default, and the card says so.
    assert_eq!(card["config"]["overlap"], false, "{card}");
    // Even a short run beats uniform random (−27.5) clearly.
    let best = eval_return(out.join("best").to_str().unwrap());
    let random = eval_return("random");
    assert!(best > random + 2.0, "best {best} vs random {random}");
    // The checkpoint drives generate, also as the deviating agent.
    let ds = tmp.path().join("ds");
    mpeds()
        .args([
            "generate",
            "--env",
            "spread",
            "--episodes",
            "64",
            "--policy",
        ])
        .arg(out.join("best"))
        .arg("--deviate")
        .arg(format!("1={}", out.join("ret-40").display()))
        .arg("-o")
        .arg(&ds)
        .assert()
        .success();
    mpeds().arg("verify").arg(&ds).assert().success();
    // A checkpoint for another env is refused with one line.
    let err = mpeds()
        .args(["eval", "--env", "tag", "--policy"])
        .arg(out.join("last"))
        .output()
        .unwrap();
    assert!(!err.status.success());
    assert!(String::from_utf8_lossy(&err.stderr).contains("trained for env \"spread\", not tag"));
    // Determinism: the same seed with one thread gives the same weights.
    let again = tmp.path().join("vdn1");
    train(&again, "1");
    assert_eq!(
        std::fs::read(out.join("last/model.safetensors")).unwrap(),
        std::fs::read(again.join("last/model.safetensors")).unwrap()
    );
}

#[test]
fn a_guide_collects_part_of_the_replay_and_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |out: &Path, guide: &[&str]| {
        mpeds()
            .args(["vdn", "train", "--env", "reference", "--timesteps", "40000"])
            .args(["--test-interval", "100"])
            .args(guide)
            .arg("-o")
            .arg(out)
            .assert()
            .success();
        std::fs::read(out.join("last/model.safetensors")).unwrap()
    };
    let guided = run(&tmp.path().join("g"), &["--guide", "heuristic"]);
    let own = run(&tmp.path().join("o"), &[]);
    assert_ne!(guided, own, "the guide's episodes change what is learned");
    // Half of the collection iterations (32 episodes each) went to the guide: ⌊K/2⌋ of K.
    let summary = |dir: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(tmp.path().join(dir).join("summary.json")).unwrap())
            .unwrap()
    };
    let (g, o) = (summary("g"), summary("o"));
    let iterations = g["episodes"].as_u64().unwrap() / 32;
    assert_eq!(iterations, 40000u64.div_ceil(32 * 26), "{g}");
    assert_eq!(
        g["guided_episodes"].as_u64().unwrap(),
        iterations / 2 * 32,
        "{g}"
    );
    assert_eq!(o["guided_episodes"], 0, "{o}");
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.path().join("g/last/card.json")).unwrap())
            .unwrap();
    assert_eq!(card["config"]["guide"], "heuristic");
    assert_eq!(card["config"]["guide_steps"], 40000);
    assert_eq!(card["config"]["guide_fraction"], 0.5);
    // Misuse: one line naming the problem.
    for (args, message) in [
        (vec!["--guide-steps", "10"], "--guide-steps needs --guide"),
        (vec!["--guide", "nonsense"], "unknown policy 'nonsense'"),
        (
            vec!["--guide", "heuristic", "--guide-fraction", "2"],
            "--guide-fraction must be in [0, 1]",
        ),
    ] {
        mpeds()
            .args([
                "vdn",
                "train",
                "--env",
                "reference",
                "--timesteps",
                "1000",
                "-o",
            ])
            .arg(tmp.path().join("bad"))
            .args(&args)
            .assert()
            .failure()
            .stderr(predicate::str::contains(message));
    }
}

#[test]
fn init_continues_from_a_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let train = |out: &Path, extra: &[&str]| -> f64 {
        mpeds()
            .args(["vdn", "train", "--env", "spread", "--test-interval", "100"])
            .args(extra)
            .arg("-o")
            .arg(out)
            .assert()
            .success();
        // the first greedy test of the run
        let curve = std::fs::read_to_string(out.join("curve.csv")).unwrap();
        let first = curve.lines().nth(1).unwrap().split(',').nth(4).unwrap();
        first.parse().unwrap()
    };
    let card = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join("last/card.json")).unwrap()).unwrap()
    };
    let start = tmp.path().join("start");
    train(&start, &["--timesteps", "100000", "--hidden", "32,32"]);
    let trained = card(&start)["metrics"]["test_return"].as_f64().unwrap();
    let init = start.join("last");
    let init = init.to_str().unwrap();
    // With a negligible learning rate the continued run tests like its start from the
    // first test on; a fresh run starts near uniform random (−27.5).
    let cont = tmp.path().join("cont");
    let tiny = ["--timesteps", "20000", "--lr", "1e-9", "--lr-end", "1e-9"];
    let first = train(&cont, &[&tiny[..], &["--init", init]].concat());
    let fresh = train(&tmp.path().join("fresh"), &tiny);
    assert!(
        (first - trained).abs() < 0.5,
        "continued {first} vs its start {trained}"
    );
    assert!(trained > fresh + 2.0, "trained {trained} vs fresh {fresh}");
    // The start's widths win over --hidden; the card names the start and ε stays low.
    let c = card(&cont);
    assert_eq!(c["sizes"], serde_json::json!([21, 32, 32, 5]));
    assert_eq!(c["config"]["init"], init);
    assert_eq!(c["config"]["epsilon_start"], 0.05);
    // A checkpoint of another env is refused with one line naming it.
    mpeds()
        .args([
            "vdn",
            "train",
            "--env",
            "tag",
            "--timesteps",
            "1000",
            "--init",
            init,
            "-o",
        ])
        .arg(tmp.path().join("bad"))
        .assert()
        .failure()
        .stderr(predicate::str::contains(
            "trained for env \"spread\", not tag",
        ));
}

#[test]
fn deep_q_networks_train_and_act() {
    // 9 hidden widths (10 weight matrices): more layers than the kernels' packed set
    // held inline used to panic in src/nn/kernels.rs.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("deep");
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
            "--hidden",
            "4,4,4,4,4,4,4,4,4",
            "-o",
        ])
        .arg(&out)
        .assert()
        .success();
    let card: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("last/card.json")).unwrap()).unwrap();
    assert_eq!(
        card["sizes"],
        serde_json::json!([21, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5])
    );
    mpeds()
        .args(["eval", "--env", "spread", "--episodes", "4", "--policy"])
        .arg(out.join("last"))
        .assert()
        .success();
}

#[test]
fn sharded_updates_give_the_same_weights_on_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let train = |name: &str, threads: &str, shards: &str| -> (Vec<u8>, serde_json::Value) {
        let out = tmp.path().join(name);
        mpeds()
            .env("RAYON_NUM_THREADS", threads)
            .args(["vdn", "train", "--env", "spread", "--timesteps", "30000"])
            .args(["--test-interval", "100", "--shards", shards, "-o"])
            .arg(&out)
            .assert()
            .success();
        let card = std::fs::read(out.join("last/card.json")).unwrap();
        (
            std::fs::read(out.join("last/model.safetensors")).unwrap(),
            serde_json::from_slice(&card).unwrap(),
        )
    };
    let (two, card) = train("two", "2", "2");
    let (one_thread, _) = train("one-thread", "1", "2");
    assert_eq!(
        two, one_thread,
        "2 shards: 1 thread and 2 give other weights"
    );
    assert_eq!(card["config"]["shards"], 2, "{card}");
    // One shard is the unsharded update: a card without the field, other weights.
    let (unsharded, card) = train("unsharded", "2", "1");
    assert!(card["config"].get("shards").is_none(), "{card}");
    assert_ne!(unsharded, two);
    mpeds()
        .args(["vdn", "train", "--env", "spread", "--shards", "0", "-o"])
        .arg(tmp.path().join("bad"))
        .assert()
        .failure()
        .stderr(predicate::str::contains("--shards must be between 1"));
}
