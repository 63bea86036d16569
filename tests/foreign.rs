//! Data from an env mpeds does not simulate: MPE2's simple_speaker_listener_v4
//! (tools/mpe2_fixture.py recorded it; its agents differ in observation width and
//! action count) goes through import --spec → label → reward train → score → filter →
//! bc train and vdn finetune, and the trained policies act within each agent's own
//! actions. The Python half (record, and evaluate in the env itself) is
//! python/tests/test_record.py.

mod common;

use std::path::{Path, PathBuf};

use common::{fails, json, mpeds, ok, repo, s};
use mpeds::data::Dataset;
use mpeds::policy::{checkpoint_spec, load};
use mpeds::rng::Rng;

fn fixture(file: &str) -> PathBuf {
    repo("tests/fixtures/foreign/speaker_listener").join(file)
}

fn import(spec: &Path, out: &Path) -> common::Command {
    let mut cmd = mpeds();
    cmd.args(["import", "--spec", s(spec), "--steps"])
        .arg(fixture("steps.parquet"))
        .arg("--episodes")
        .arg(fixture("episodes.parquet"))
        .args(["-o", s(out), "--json"]);
    cmd
}

/// The fixture's spec with one field replaced.
fn spec_with(dir: &Path, field: &str, value: serde_json::Value) -> PathBuf {
    let mut spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("spec.json")).unwrap()).unwrap();
    spec[field] = value;
    let path = dir.join(format!("spec-{field}.json"));
    std::fs::write(&path, spec.to_string()).unwrap();
    path
}

#[test]
fn a_foreign_env_goes_through_the_whole_loop() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |p: &str| tmp.path().join(p);
    let summary = json(&ok(&mut import(&fixture("spec.json"), &d("ds"))));
    assert_eq!(summary["episodes"], 120);
    assert_eq!(summary["env"], "simple_speaker_listener_v4");

    // The manifest is the spec, and every reader gets it back.
    let ds = Dataset::open(&d("ds")).unwrap();
    let spec = ds.spec();
    assert_eq!(spec.kind, None, "no simulator");
    assert_eq!(spec.actions, vec![3, 5]);
    assert_eq!(spec.obs_dims, vec![3, 11]);
    assert_eq!(spec.horizon, 25);
    assert_eq!(ds.manifest.counts.steps, 120 * 25);
    ok(mpeds().args(["verify", s(&d("ds"))]));

    ok(mpeds().args([
        "label",
        s(&d("ds")),
        "--pairs-per-episode",
        "10",
        "--seed",
        "0",
    ]));
    ok(mpeds().args([
        "reward",
        "train",
        s(&d("ds")),
        "--max-updates",
        "300",
        "-o",
        s(&d("rm")),
    ]));
    ok(mpeds().args(["score", "--reward-model", s(&d("rm")), s(&d("ds"))]));
    ok(mpeds().args(["filter", s(&d("ds")), "--ratio", "0.5", "-o", s(&d("best"))]));
    ok(mpeds().args([
        "bc",
        "train",
        s(&d("best")),
        "--epochs",
        "5",
        "-o",
        s(&d("bc")),
    ]));
    ok(mpeds().args([
        "vdn",
        "finetune",
        s(&d("best")),
        "--reward-model",
        s(&d("rm")),
        "--reference",
        s(&d("bc")),
        "--updates",
        "100",
        "-o",
        s(&d("q")),
    ]));
    for verb in [&["inspect"][..], &["card"], &["export", "--format", "csv"]] {
        let mut cmd = mpeds();
        cmd.args(verb).arg(d("best"));
        if verb[0] == "export" {
            cmd.args(["-o", s(&d("csv"))]);
        }
        ok(&mut cmd);
    }
    // The card says where the env comes from and each agent's own actions.
    let card = std::fs::read_to_string(d("best").join("README.md")).unwrap();
    assert!(card.contains("an env mpeds does not simulate"), "{card}");
    assert!(card.contains("`Discrete(3)`, `Discrete(5)`"), "{card}");

    // The filter kept better episodes than it dropped (the data mixes a scripted pair
    // with noisier ones): the learned reward carries the true one's order.
    let (all, kept) = (
        Dataset::open(&d("ds")).unwrap(),
        Dataset::open(&d("best")).unwrap(),
    );
    let mean_return = |ds: &Dataset| {
        let returns = mpeds::data::returns::episode_column(ds, "true_return").unwrap();
        returns.iter().map(|&r| r as f64).sum::<f64>() / returns.len() as f64
    };
    assert!(
        mean_return(&kept) > mean_return(&all) + 2.0,
        "kept {} vs all {}",
        mean_return(&kept),
        mean_return(&all)
    );

    // Both checkpoints carry the spec, and act within each agent's own actions: the
    // speaker (3 actions) never says a 4th or 5th word, even though the networks
    // have 5 outputs.
    for dir in [d("bc"), d("q")] {
        let spec = checkpoint_spec(&dir).unwrap();
        assert_eq!(spec.actions, vec![3, 5]);
        let mut policy = load(s(&dir), &spec).unwrap();
        let mut rng = Rng::new(1);
        let batch = 256;
        let obs: Vec<f32> = (0..batch * 2 * 11)
            .map(|_| rng.uniform_f32(-3.0, 3.0))
            .collect();
        let mut rngs: Vec<Rng> = (0..batch as u64).map(Rng::new).collect();
        let mut actions = vec![0u8; batch * 2];
        policy.act(&obs, &vec![true; batch], &mut rngs, &mut actions);
        assert!(actions.chunks(2).all(|a| a[0] < 3 && a[1] < 5), "{dir:?}");
    }
}

#[test]
fn foreign_specs_are_checked_where_they_come_in() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    // Episodes of another length than the spec's horizon: the episode and its length.
    let long = spec_with(tmp.path(), "horizon", 26.into());
    fails(
        &mut import(&long, &out),
        &["episode 0", "(25 rows)", "horizon: 26 steps"],
    );
    // Recorded actions past an agent's own count.
    let fewer = spec_with(tmp.path(), "actions", serde_json::json!([2, 5]));
    fails(
        &mut import(&fewer, &out),
        &["action 2 of agent speaker_0 is out of range 0..2"],
    );
    // A built-in env's name, an inconsistent spec, an unknown field.
    let named = spec_with(tmp.path(), "name", "spread".into());
    fails(
        &mut import(&named, &out),
        &["built-in env spread", "--env spread"],
    );
    let short = spec_with(tmp.path(), "obs_dims", serde_json::json!([3]));
    fails(&mut import(&short, &out), &["2 agents but 1 obs_dims"]);
    let extra = spec_with(tmp.path(), "colour", "blue".into());
    fails(
        &mut import(&extra, &out),
        &["spec-colour.json", "unknown field"],
    );
    assert!(!out.exists(), "nothing written");

    // A foreign record damaged in the manifest: refused where it is read, naming it.
    ok(&mut import(&fixture("spec.json"), &out));
    let manifest = out.join("manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(
        &manifest,
        text.replace("\"actions\": [\n      3,", "\"actions\": [\n      0,"),
    )
    .unwrap();
    fails(
        mpeds().args(["inspect", s(&out)]),
        &["manifest.json", "agent speaker_0 has 0 actions"],
    );

    // The verbs that simulate name the envs they have and point to Python.
    let err = fails(
        mpeds().args([
            "eval",
            "--env",
            "simple_speaker_listener_v4",
            "--policy",
            "random",
        ]),
        &["simple_speaker_listener_v4", "mpeds.evaluate"],
    );
    assert!(err.contains("spread"), "{err}");
}
