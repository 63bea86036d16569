//! The paper's learned tag prey: the flax import, the port's conformance to recordings
//! of the same architecture in flax (random weights: the paper's are not ours to ship),
//! its sampler, and `tag-paper` end to end. None of it needs the paper's file.

mod common;
use common::*;

use std::path::{Path, PathBuf};

use mpeds::env::prey::{sample_categorical, PREY_HIDDEN, PREY_INPUT};
use mpeds::policy::prey::import_flax;
use mpeds::rng::Rng;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/prey")
        .join(name)
}

fn floats(v: &serde_json::Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn recording() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(fixture("steps.json")).unwrap()).unwrap()
}

#[test]
fn the_port_follows_flax_step_by_step() {
    let net = import_flax(&fixture("random_prey.msgpack"), true)
        .unwrap()
        .net;
    let rec = recording();
    let mut worst = (0.0f32, 0.0f32);
    let mut steps = 0;
    for ep in rec["episodes"].as_array().unwrap() {
        let mut hidden = [0.0f32; PREY_HIDDEN];
        for step in ep["steps"].as_array().unwrap() {
            let input: [f32; PREY_INPUT] = floats(&step["input"]).try_into().unwrap();
            let logits = net.step(&mut hidden, &input);
            for (a, b) in logits.iter().zip(floats(&step["logits"])) {
                worst.0 = worst.0.max((a - b).abs());
            }
            for (a, b) in hidden.iter().zip(floats(&step["hidden"])) {
                worst.1 = worst.1.max((a - b).abs());
            }
            steps += 1;
        }
    }
    assert_eq!(steps, 3 * 26);
    assert!(
        worst.0 < 1e-5 && worst.1 < 1e-5,
        "largest differences: logits {}, hidden {}",
        worst.0,
        worst.1
    );
}

#[test]
fn the_sampler_matches_the_softmax_of_recorded_logits() {
    let net = import_flax(&fixture("random_prey.msgpack"), true)
        .unwrap()
        .net;
    let rec = recording();
    let steps = rec["episodes"][0]["steps"].as_array().unwrap();
    // A few recorded states, their logits recomputed by the port.
    let mut hidden = [0.0f32; PREY_HIDDEN];
    let mut checked = 0;
    for (t, step) in steps.iter().enumerate() {
        let input: [f32; PREY_INPUT] = floats(&step["input"]).try_into().unwrap();
        let logits = net.step(&mut hidden, &input);
        if t % 8 != 0 {
            continue;
        }
        let max = logits.iter().copied().fold(f32::MIN, f32::max) as f64;
        let w: Vec<f64> = logits.iter().map(|&l| (l as f64 - max).exp()).collect();
        let total: f64 = w.iter().sum();
        let n = 100_000;
        let mut counts = [0usize; 5];
        let mut rng = Rng::new(t as u64);
        for _ in 0..n {
            counts[sample_categorical(&logits, &mut rng) as usize] += 1;
        }
        for i in 0..5 {
            let p = w[i] / total;
            let sd = (p * (1.0 - p) / n as f64).sqrt().max(1e-4);
            let f = counts[i] as f64 / n as f64;
            assert!(
                (f - p).abs() < 4.5 * sd,
                "step {t} action {i}: frequency {f:.4}, softmax {p:.4}"
            );
        }
        checked += 1;
    }
    assert!(checked >= 3);
}

#[test]
fn import_checks_the_papers_sha256_unless_any() {
    let err = import_flax(&fixture("random_prey.msgpack"), false)
        .err()
        .unwrap();
    assert!(
        err.contains("not the paper's prey") && err.contains("--any"),
        "{err}"
    );
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.msgpack");
    let mut bytes = std::fs::read(fixture("random_prey.msgpack")).unwrap();
    bytes.truncate(1000);
    std::fs::write(&bad, bytes).unwrap();
    let err = import_flax(&bad, true).err().unwrap();
    assert!(
        err.contains("bad.msgpack") && err.contains("truncated"),
        "{err}"
    );
}

/// Imports the fixture prey into `dir` with the CLI.
fn import_into(dir: &Path) {
    mpeds()
        .args(["prey", "import"])
        .arg(fixture("random_prey.msgpack"))
        .arg("--any")
        .arg("-o")
        .arg(dir)
        .assert()
        .success();
}

#[test]
fn tag_paper_without_a_prey_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    fails(
        mpeds()
            .current_dir(dir.path())
            .env_remove("MPEDS_PREY")
            .args([
                "eval",
                "--env",
                "tag-paper",
                "--policy",
                "random",
                "--episodes",
                "4",
            ]),
        &["mpeds prey import"],
    );
}

#[test]
fn tag_paper_runs_against_an_imported_prey_the_same_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let prey = dir.path().join("prey");
    import_into(&prey);
    // A second import into the same place is refused without --force.
    mpeds()
        .args(["prey", "import"])
        .arg(fixture("random_prey.msgpack"))
        .args(["--any", "-o"])
        .arg(&prey)
        .assert()
        .failure();
    let mut tables = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("ds-{threads}"));
        // 300 envs: the batch stepper splits them across threads.
        mpeds()
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "generate",
                "--env",
                "tag-paper",
                "--policy",
                "random",
                "--prey",
            ])
            .arg(&prey)
            .args(["--episodes", "300", "--seed", "5", "-o"])
            .arg(&out)
            .assert()
            .success();
        tables.push(std::fs::read(out.join("steps.parquet")).unwrap());
    }
    assert_eq!(tables[0], tables[1], "steps differ between 1 and 2 threads");
    // MPEDS_PREY does what --prey does, and the eval is reproducible.
    let eval = || {
        let out = mpeds()
            .env("MPEDS_PREY", &prey)
            .args([
                "eval",
                "--env",
                "tag-paper",
                "--policy",
                "random",
                "--episodes",
                "64",
                "--json",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let first = eval();
    assert_eq!(first, eval());
    let v: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert_eq!(v["env"], "tag-paper");
}
