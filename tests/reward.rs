//! The reward model: its objective's gradient, training, determinism, `score`, bad
//! input, and that ground truth never reaches the model.

mod common;
use common::*;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, AsArray, Float32Array, RecordBatch};
use arrow::datatypes::{DataType, Float32Type};
use mpeds::data::generate::fsl;
use mpeds::data::manifest::{sha256_file, Manifest};
use mpeds::data::mix::replace;
use mpeds::data::schema::{self as col};
use mpeds::data::tensor::StepTensors;
use mpeds::data::{
    Dataset, TableWriter, EPISODES_FILE, EPISODES_ROW_GROUP, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE,
    STEPS_ROW_GROUP,
};
use mpeds::env::EPISODE_LEN;
use mpeds::nn::Params;
use mpeds::reward::train::{
    BatchPairs, Config, InputKind, InputLayout, Learner, ModelKind, Objective, RewardNet,
};
use mpeds::rng::Rng;

fn generate(dir: &Path, name: &str, env: &str, policy: &str, episodes: u32, seed: u32) -> PathBuf {
    let out = dir.join(name);
    mpeds()
        .args(["generate", "--env", env, "--policy", policy, "--epsilon"])
        .arg(if policy == "heuristic" { "0.3" } else { "0" })
        .args([
            "--episodes",
            &episodes.to_string(),
            "--seed",
            &seed.to_string(),
        ])
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    out
}

/// Heuristic and random spread episodes, half and half, labelled: returns that differ a
/// lot between the halves and somewhat within them.
fn labelled_spread(dir: &Path, episodes: u32) -> PathBuf {
    let h = generate(dir, "h", "spread", "heuristic", episodes / 2, 1);
    let r = generate(dir, "r", "spread", "random", episodes / 2, 2);
    let out = dir.join("mix");
    mpeds()
        .args([
            "mix",
            "--ratios",
            "h=1,r=1",
            "--total",
            &episodes.to_string(),
            "-o",
        ])
        .arg(&out)
        .arg(format!("h={}", h.display()))
        .arg(format!("r={}", r.display()))
        .assert()
        .success();
    mpeds()
        .arg("label")
        .arg(&out)
        .args([
            "--pairs-per-episode",
            "10",
            "--steepness",
            "5",
            "--seed",
            "0",
        ])
        .assert()
        .success();
    out
}

fn train(ds: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let output = mpeds()
        .args(["reward", "train", "--json"])
        .arg(ds)
        .arg("-o")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

fn score(model: &Path, ds: &Path) {
    mpeds()
        .arg("score")
        .arg("--reward-model")
        .arg(model)
        .arg(ds)
        .assert()
        .success();
}

fn card(model: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(model.join("card.json")).unwrap()).unwrap()
}

/// A few small steps of training: seconds, not minutes.
const QUICK: &[&str] = &["--epochs", "4", "--batch-episodes", "32", "--hidden", "32"];

// ---------------------------------------------------------------- the objective

fn random_rewards(episodes: usize, k: usize, rng: &mut Rng) -> Vec<f32> {
    (0..episodes * EPISODE_LEN * k)
        .map(|_| rng.uniform_f32(-1.0, 1.0))
        .collect()
}

/// Central differences of `loss` around `x`, each coordinate perturbed by `eps`.
fn numeric_grad(x: &[f32], eps: f32, mut loss: impl FnMut(&[f32]) -> f64) -> Vec<f64> {
    let mut probe = x.to_vec();
    (0..x.len())
        .map(|i| {
            probe[i] = x[i] + eps;
            let up = loss(&probe);
            probe[i] = x[i] - eps;
            let down = loss(&probe);
            probe[i] = x[i];
            (up - down) / (2.0 * eps as f64)
        })
        .collect()
}

#[test]
fn objective_gradient_matches_finite_differences() {
    let mut rng = Rng::new(5);
    for (k, var_scale) in [(3, true), (3, false), (1, true)] {
        let episodes = 3;
        let rewards = random_rewards(episodes, k, &mut rng);
        // Two pairs inside the minibatch, three against cached partners (indices ≥ 3).
        let pairs = BatchPairs {
            pairs: vec![(0, 1), (2, 0), (1, 3), (2, 4), (0, 5)],
            labels: vec![1.0, 0.0, 1.0, 0.0, 1.0],
            constants: vec![0.7, -2.0, 1.5],
            weight: 3.5,
        };
        let alpha = 0.8;
        let mut objective = Objective::default();
        let loss = objective.evaluate(&rewards, (EPISODE_LEN, k), &pairs, alpha, var_scale);
        let analytic = objective.d_rewards.clone();
        // The value is what it says: Σ terms / weight + α (/Var) · smoothness.
        assert!(
            (loss.total - (loss.preference + loss.smooth_scale * loss.smoothness)).abs() < 1e-5
        );
        let numeric = numeric_grad(&rewards, 1e-2, |r| {
            Objective::default()
                .evaluate(r, (EPISODE_LEN, k), &pairs, alpha, var_scale)
                .total as f64
        });
        for (i, (&a, &n)) in analytic.iter().zip(&numeric).enumerate() {
            assert!(
                (a as f64 - n).abs() < 2e-3 + 1e-2 * n.abs(),
                "k {k} var_scale {var_scale}: d/dr[{i}] analytic {a} vs numeric {n}"
            );
        }
    }
}

fn synthetic_steps(
    episodes: usize,
    agents: usize,
    obs_dim: usize,
    actions: u8,
    seed: u64,
) -> StepTensors {
    let mut rng = Rng::new(seed);
    let rows = episodes * EPISODE_LEN;
    StepTensors {
        episodes,
        horizon: EPISODE_LEN,
        agents,
        obs_dim,
        ids: (0..episodes as u32).collect(),
        obs: (0..rows * agents * obs_dim)
            .map(|_| rng.uniform_f32(-1.0, 1.0))
            .collect(),
        actions: (0..rows * agents)
            .map(|_| rng.below(actions as u32) as u8)
            .collect(),
        pred_reward: None,
    }
}

#[test]
fn full_objective_gradient_through_the_network_matches_finite_differences() {
    let data = synthetic_steps(5, 3, 4, 3, 11);
    for (model, input, var_scale) in [
        (ModelKind::Mlp, InputKind::PerAgent, false),
        (ModelKind::Mlp, InputKind::PerAgent, true),
        (ModelKind::Gru, InputKind::Joint, false),
        (ModelKind::Gru, InputKind::Joint, true),
    ] {
        let mut cfg = Config::for_env(mpeds::env::EnvKind::Spread.scenario().spec());
        cfg.var_scale = var_scale;
        cfg.model = model;
        cfg.input = input;
        cfg.hidden = 5;
        let layout = InputLayout::new(&data, 3, input);
        let mut net = RewardNet::new(model, &layout, cfg.hidden, &mut Rng::new(12));
        // A freshly initialised net predicts nearly constant rewards (Var(r̂) ~ 1e-4), where
        // S/Var(r̂) curves too sharply for finite differences; widen the output layer.
        let mut tensors = net.params_mut();
        let n = tensors.len();
        for t in &mut tensors[n - 2..] {
            t.data.iter_mut().for_each(|w| *w *= 20.0);
        }
        drop(tensors);
        let mut learner = Learner::new(&cfg.update(), layout, net);
        let batch = [4u32, 1, 3];
        let pairs = BatchPairs {
            pairs: vec![(0, 1), (2, 3), (1, 4)],
            labels: vec![1.0, 0.0, 1.0],
            constants: vec![0.3, -0.4],
            weight: 2.0,
        };
        learner.compute_grads(&data, &batch, &pairs);
        let analytic: Vec<f32> = learner
            .grads
            .params()
            .iter()
            .flat_map(|t| t.data.to_vec())
            .collect();
        let point: Vec<f32> = learner
            .net
            .params()
            .iter()
            .flat_map(|t| t.data.to_vec())
            .collect();
        let numeric = numeric_grad(&point, 1e-3, |theta| {
            let mut offset = 0;
            for t in learner.net.params_mut() {
                t.data
                    .copy_from_slice(&theta[offset..offset + t.data.len()]);
                offset += t.data.len();
            }
            learner.compute_grads(&data, &batch, &pairs).total as f64
        });
        // Norm-wise: f32 rounding and the odd ReLU kink the probes cross make single
        // entries noisy (without 1/Var(r̂) the match is within 0.3 %).
        let diff: f64 = analytic
            .iter()
            .zip(&numeric)
            .map(|(&a, &n)| (a as f64 - n).powi(2))
            .sum::<f64>()
            .sqrt();
        let norm: f64 = numeric.iter().map(|n| n * n).sum::<f64>().sqrt();
        assert!(norm > 1e-3, "{model:?}: gradient vanishes");
        // Holding Var(r̂) constant in the gradient would miss by more than 100 %.
        assert!(
            diff < 0.03 * norm,
            "{model:?} {input:?} var_scale {var_scale}: ‖analytic − numeric‖ = {diff}, ‖numeric‖ = {norm}"
        );
    }
}

// ---------------------------------------------------------------- training

#[test]
fn training_lifts_held_out_pair_accuracy_well_above_chance() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 400);
    let model = tmp.path().join("rm");
    let summary = train(
        &ds,
        &model,
        &[
            "--epochs",
            "12",
            "--batch-episodes",
            "32",
            "--patience",
            "0",
        ],
    );
    let c = card(&model);
    let m = &c["metrics"];
    let accuracy = m["val_pair_accuracy"].as_f64().unwrap();
    assert!(accuracy > 0.75, "held-out pair accuracy {accuracy}");
    assert!(m["val_spearman"].as_f64().unwrap() > 0.6, "{m}");
    assert!(m["val_true_order_accuracy"].as_f64().unwrap() > 0.75, "{m}");
    // Before training the same numbers sit near chance.
    let start = c["training"]["history"][0]["eval"]["val_pair_accuracy"]
        .as_f64()
        .unwrap();
    assert!(accuracy > start + 0.1, "{start} → {accuracy}");
    // The card carries the config, the split and the dataset's lineage.
    assert_eq!(c["format"], "mpeds-reward-model");
    assert_eq!(c["env"], "spread");
    assert_eq!(c["config"]["model"], "mlp");
    assert_eq!(c["config"]["hidden"], 128);
    assert_eq!(c["data"]["episodes"], 400);
    assert_eq!(c["data"]["val_episodes"], 40);
    assert_eq!(
        c["data"]["dataset"]["sha256"].as_str().unwrap(),
        sha256_file(&ds.join(MANIFEST_FILE)).unwrap()
    );
    assert_eq!(
        c["data"]["lineage"].as_array().unwrap().last().unwrap()["verb"],
        "label"
    );
    assert_eq!(summary["train_episodes"], 360);
    let pairs =
        c["data"]["train_pairs"].as_u64().unwrap() + c["data"]["val_pairs"].as_u64().unwrap();
    assert_eq!(pairs, 4000);
}

#[test]
fn linear_baseline_fits_with_linfa_and_scores_like_any_model() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 400);
    let model = tmp.path().join("linear");
    let summary = train(&ds, &model, &["--arch", "linear"]);
    assert_eq!(summary["model"], "linear");
    let c = card(&model);
    assert_eq!(c["config"]["model"], "linear");
    let m = &c["metrics"];
    // Heuristic against random episodes: a linear function of the summed features
    // ranks held-out pairs well above chance (0.67 here; the MLP reaches 0.75+: spread's
    // reward is a distance, not linear in the observation).
    let accuracy = m["val_pair_accuracy"].as_f64().unwrap();
    assert!(accuracy > 0.62, "held-out pair accuracy {accuracy}: {m}");
    assert!(m["val_spearman"].as_f64().unwrap() > 0.4, "{m}");
    // The fit is deterministic, and the model works in score and filter.
    let again = tmp.path().join("linear2");
    train(&ds, &again, &["--arch", "linear"]);
    assert_eq!(
        std::fs::read(model.join("model.safetensors")).unwrap(),
        std::fs::read(again.join("model.safetensors")).unwrap()
    );
    score(&model, &ds);
    mpeds()
        .args(["filter", "--ratio", "0.5"])
        .arg(&ds)
        .arg("-o")
        .arg(tmp.path().join("top"))
        .assert()
        .success();
}

#[test]
fn distances_are_input_beside_the_observations_and_scoring_reads_them() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 400);
    let (plain, with) = (tmp.path().join("plain"), tmp.path().join("distances"));
    train(&ds, &plain, &["--arch", "linear", "--no-distances"]);
    // The default.
    train(&ds, &with, &["--arch", "linear"]);
    // Spread's relative positions: 3 landmarks and the 2 other agents, from slot 4.
    assert_eq!(
        card(&with)["layout"]["distances"],
        serde_json::json!({"from": 4, "count": 5})
    );
    assert!(card(&plain)["layout"].get("distances").is_none());
    assert!(card(&plain)["config"].get("distances").is_none());
    // Spread's reward is a sum of distances: given their lengths, even a linear model
    // ranks held-out episodes markedly better than on the raw coordinates.
    let spearman = |m: &Path| card(m)["metrics"]["val_spearman"].as_f64().unwrap();
    let (a, b) = (spearman(&plain), spearman(&with));
    assert!(b > a + 0.05, "Spearman {a:.3} raw, {b:.3} with distances");
    score(&with, &ds);
    // Normalised coordinates would make the trainer's distances differ from score's.
    fails(
        mpeds()
            .args(["reward", "train"])
            .arg(&ds)
            .arg("-o")
            .arg(tmp.path().join("refused"))
            .args(["--distances", "--normalize-input"]),
        &["--distances and --normalize-input cannot be combined"],
    );
    assert!(!tmp.path().join("refused").exists());
    // Asked for normalised input alone, the default leaves the distances out.
    let normalised = tmp.path().join("normalised");
    train(
        &ds,
        &normalised,
        &["--hidden", "8", "--max-updates", "2", "--normalize-input"],
    );
    assert!(card(&normalised)["layout"].get("distances").is_none());
}

#[test]
fn same_seed_gives_identical_weights_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 120);
    let run = |threads: &str, name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let status = mpeds()
            .env("RAYON_NUM_THREADS", threads)
            .args(["reward", "train"])
            .arg(&ds)
            .arg("-o")
            .arg(&out)
            .args(QUICK)
            .args(extra)
            .output()
            .unwrap();
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        std::fs::read(out.join("model.safetensors")).unwrap()
    };
    for extra in [&[][..], &["--arch", "gru", "--input", "joint"][..]] {
        let tag = extra.len();
        let one = run("1", &format!("one{tag}"), extra);
        let two = run("2", &format!("two{tag}"), extra);
        assert_eq!(one, two, "{extra:?}");
        let other_seed = run(
            "2",
            &format!("seed{tag}"),
            &[extra, &["--seed", "1"]].concat(),
        );
        assert_ne!(one, other_seed);
    }
}

// ---------------------------------------------------------------- score

fn f32_column(batches: &[RecordBatch], name: &str) -> Vec<Option<f32>> {
    batches
        .iter()
        .flat_map(|b| {
            b.column_by_name(name)
                .unwrap()
                .as_primitive::<Float32Type>()
                .iter()
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn score_fills_pred_columns_and_the_lineage_then_filter_works() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 120);
    let model = tmp.path().join("rm");
    train(&ds, &model, QUICK);
    score(&model, &ds);
    mpeds().arg("verify").arg(&ds).assert().success();
    let d = Dataset::open(&ds).unwrap();
    let steps = d.read_all(STEPS_FILE).unwrap();
    let episodes = d.read_all(EPISODES_FILE).unwrap();
    let rewards: Vec<f32> = f32_column(&steps, col::PRED_REWARD)
        .into_iter()
        .map(Option::unwrap)
        .collect();
    let returns: Vec<f32> = f32_column(&episodes, col::PRED_RETURN)
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(rewards.len(), 120 * EPISODE_LEN);
    assert_eq!(returns.len(), 120);
    // pred_return = Σ_t pred_reward, exactly (the same summation order).
    for (ret, steps) in returns.iter().zip(rewards.chunks_exact(EPISODE_LEN)) {
        assert_eq!(*ret, steps.iter().sum::<f32>());
    }
    assert!(rewards.iter().any(|&r| r != rewards[0]), "rewards vary");
    let step = d.manifest.lineage.last().unwrap();
    assert_eq!(step.verb, "score");
    assert_eq!(step.parents.len(), 1);
    assert_eq!(
        step.parents[0].sha256,
        sha256_file(&model.join("model.safetensors")).unwrap()
    );
    // No temporary files are left in the dataset.
    let mut names: Vec<String> = std::fs::read_dir(&ds)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [EPISODES_FILE, MANIFEST_FILE, PAIRS_FILE, STEPS_FILE]
    );

    let top = tmp.path().join("top");
    mpeds()
        .args(["filter", "--ratio", "0.6"])
        .arg(&ds)
        .arg("-o")
        .arg(&top)
        .assert()
        .success();
    let kept = Dataset::open(&top).unwrap();
    assert_eq!(kept.manifest.counts.episodes, 72);
    // The kept episodes are those with the highest predicted return.
    let mut sorted = returns.clone();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let kept_returns = f32_column(&kept.read_all(EPISODES_FILE).unwrap(), col::PRED_RETURN);
    assert!(kept_returns.iter().all(|r| r.unwrap() >= sorted[71]));
}

/// `score` works through the steps a block of episodes at a time (its memory does not
/// grow with the dataset); the columns it writes are the bits of scoring the whole
/// table in one pass, an ensemble's spread included.
#[test]
fn score_block_by_block_gives_the_scores_of_one_pass() {
    let tmp = tempfile::tempdir().unwrap();
    let labelled = labelled_spread(tmp.path(), 120);
    let model = tmp.path().join("rm");
    let mut args = QUICK.to_vec();
    args.extend(["--ensemble", "2"]);
    train(&labelled, &model, &args);
    let episodes = (mpeds::data::score::SCORE_BLOCK + 404) as u32;
    let ds = generate(tmp.path(), "big", "spread", "random", episodes, 5);
    score(&model, &ds);
    let d = Dataset::open(&ds).unwrap();
    let one_pass = mpeds::reward::RewardModel::load(&model)
        .unwrap()
        .scores(&mpeds::data::tensor::load_steps(&d, false).unwrap())
        .unwrap();
    let steps = d.read_all(STEPS_FILE).unwrap();
    let column = |batches: &[RecordBatch], name| -> Vec<f32> {
        f32_column(batches, name)
            .into_iter()
            .map(Option::unwrap)
            .collect()
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(one_pass.per_step.len(), episodes as usize * EPISODE_LEN);
    assert_eq!(
        bits(&column(&steps, col::PRED_REWARD)),
        bits(&one_pass.per_step)
    );
    assert_eq!(
        bits(&column(&steps, col::PRED_REWARD_STD)),
        bits(one_pass.per_step_std.as_deref().unwrap())
    );
    let eps = d.read_all(EPISODES_FILE).unwrap();
    assert_eq!(
        bits(&column(&eps, col::PRED_RETURN)),
        bits(&one_pass.returns)
    );
    assert_eq!(
        bits(&column(&eps, col::PRED_RETURN_STD)),
        bits(one_pass.returns_std.as_deref().unwrap())
    );
    mpeds().arg("verify").arg(&ds).assert().success();
}

// ---------------------------------------------------------------- bad input

#[test]
fn bad_input_gives_one_line_naming_the_file_and_no_output() {
    let tmp = tempfile::tempdir().unwrap();
    let unlabelled = generate(tmp.path(), "u", "spread", "random", 20, 1);
    let out = tmp.path().join("out").join("rm");
    fails(
        mpeds()
            .args(["reward", "train"])
            .arg(&unlabelled)
            .arg("-o")
            .arg(&out),
        &["u/pairs.parquet", "run `mpeds label"],
    );
    assert!(
        !out.exists() && !out.parent().unwrap().exists(),
        "no partial output"
    );
    fails(
        mpeds()
            .args(["reward", "train", "--val-fraction", "1.5"])
            .arg(&unlabelled)
            .arg("-o")
            .arg(&out),
        &["--val-fraction must be in [0, 1)"],
    );

    // A model for spread refuses a reference dataset, which stays untouched.
    let ds = labelled_spread(tmp.path(), 60);
    let model = tmp.path().join("rm");
    train(
        &ds,
        &model,
        &["--epochs", "1", "--hidden", "8", "--val-fraction", "0"],
    );
    fails(
        mpeds()
            .args(["reward", "train"])
            .arg(&ds)
            .arg("-o")
            .arg(&model),
        &["rm", "already exists"],
    );
    let reference = generate(tmp.path(), "ref", "reference", "random", 10, 3);
    let before = std::fs::read(reference.join(MANIFEST_FILE)).unwrap();
    fails(
        mpeds()
            .arg("score")
            .arg("--reward-model")
            .arg(&model)
            .arg(&reference),
        &["rm/card.json", "trained for env 'spread'", "'reference'"],
    );
    assert_eq!(
        std::fs::read(reference.join(MANIFEST_FILE)).unwrap(),
        before
    );
    mpeds().arg("verify").arg(&reference).assert().success();

    // Missing or broken model directories.
    fails(
        mpeds()
            .arg("score")
            .arg("--reward-model")
            .arg(tmp.path().join("nope"))
            .arg(&ds),
        &["nope", "no model directory"],
    );
    fails(
        mpeds()
            .arg("score")
            .arg("--reward-model")
            .arg(&unlabelled)
            .arg(&ds),
        &["u/card.json", "missing model card"],
    );
    let broken = tmp.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::copy(model.join("card.json"), broken.join("card.json")).unwrap();
    std::fs::write(broken.join("model.safetensors"), b"not weights").unwrap();
    fails(
        mpeds()
            .arg("score")
            .arg("--reward-model")
            .arg(&broken)
            .arg(&ds),
        &["broken/model.safetensors"],
    );
    // None of that touched the dataset.
    mpeds().arg("verify").arg(&ds).assert().success();
    assert!(Dataset::open(&ds)
        .unwrap()
        .manifest
        .lineage
        .iter()
        .all(|s| s.verb != "score"));
}

// ---------------------------------------------------------------- ground truth stays out

/// Rewrites every true_* column of `dir` to NaN (types and schema unchanged) and
/// updates the manifest's hashes.
fn blind(dir: &Path) {
    let ds = Dataset::open(dir).unwrap();
    let agents = ds.dims().agents;
    let nan_list = |rows: usize| -> ArrayRef {
        Arc::new(fsl(
            Arc::new(Float32Array::from(vec![f32::NAN; rows * agents])),
            DataType::Float32,
            agents,
        ))
    };
    let mut manifest = Manifest::read(&dir.join(MANIFEST_FILE)).unwrap();
    for (table, columns, row_group, scalar, list) in [
        (
            EPISODES_FILE,
            col::EPISODES,
            EPISODES_ROW_GROUP,
            col::TRUE_RETURN,
            col::TRUE_AGENT_RETURN,
        ),
        (
            STEPS_FILE,
            col::STEPS,
            STEPS_ROW_GROUP,
            col::TRUE_REWARD,
            col::TRUE_AGENT_REWARD,
        ),
    ] {
        let tmp = dir.join(format!("{table}.blind"));
        let schema = col::arrow_schema(columns, ds.dims());
        let mut w = TableWriter::create(&tmp, schema.clone(), row_group).unwrap();
        for batch in ds.batches(table, None).unwrap() {
            let batch = batch.unwrap();
            let rows = batch.num_rows();
            let blinded = replace(
                &batch,
                &[
                    (
                        scalar,
                        Arc::new(Float32Array::from(vec![f32::NAN; rows])) as ArrayRef,
                    ),
                    (list, nan_list(rows)),
                ],
            );
            w.write(&RecordBatch::try_new(schema.clone(), blinded.columns().to_vec()).unwrap())
                .unwrap();
        }
        let rows = w.finish().unwrap();
        std::fs::rename(&tmp, dir.join(table)).unwrap();
        manifest.record_table(dir, table, rows).unwrap();
    }
    manifest.write(&dir.join(MANIFEST_FILE)).unwrap();
    // Nothing true is left.
    let ds = Dataset::open(dir).unwrap();
    let returns = f32_column(&ds.read_all(EPISODES_FILE).unwrap(), col::TRUE_RETURN);
    assert!(returns.iter().all(|r| r.unwrap().is_nan()));
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn table_bytes(dir: &Path, tables: &[&str]) -> Vec<Vec<u8>> {
    tables
        .iter()
        .map(|t| std::fs::read(dir.join(t)).unwrap())
        .collect()
}

#[test]
fn ground_truth_never_reaches_the_model_scores_or_filter() {
    let tmp = tempfile::tempdir().unwrap();
    let seen = labelled_spread(tmp.path(), 120);
    let blinded = tmp.path().join("blinded");
    copy_dir(&seen, &blinded);
    blind(&blinded);

    for (ds, name) in [(&seen, "rm-seen"), (&blinded, "rm-blind")] {
        train(ds, &tmp.path().join(name), QUICK);
        train(
            ds,
            &tmp.path().join(format!("{name}-linear")),
            &["--arch", "linear"],
        );
        mpeds()
            .arg("score")
            .arg("--reward-model")
            .arg(tmp.path().join(name))
            .arg(ds)
            .assert()
            .success();
        mpeds()
            .args(["filter", "--ratio", "0.6"])
            .arg(ds)
            .arg("-o")
            .arg(tmp.path().join(format!("{name}-top")))
            .assert()
            .success();
        mpeds()
            .args(["bc", "train", "--epochs", "2", "--batch-episodes", "32"])
            .arg(tmp.path().join(format!("{name}-top")))
            .arg("-o")
            .arg(tmp.path().join(format!("{name}-bc")))
            .assert()
            .success();
        mpeds()
            .args(["vdn", "finetune", "--updates", "30"])
            .arg(ds)
            .arg("--reward-model")
            .arg(tmp.path().join(name))
            .arg("--reference")
            .arg(tmp.path().join(format!("{name}-bc")))
            .arg("-o")
            .arg(tmp.path().join(format!("{name}-vdn")))
            .assert()
            .success();
    }
    for model in ["", "-linear", "-bc", "-vdn"] {
        assert_eq!(
            std::fs::read(tmp.path().join(format!("rm-seen{model}/model.safetensors"))).unwrap(),
            std::fs::read(
                tmp.path()
                    .join(format!("rm-blind{model}/model.safetensors"))
            )
            .unwrap(),
            "weights of rm{model}"
        );
    }
    // The blinded model's card cannot report true-return metrics; the other can.
    assert!(card(&tmp.path().join("rm-blind"))["metrics"]["val_spearman"].is_null());
    assert!(card(&tmp.path().join("rm-seen"))["metrics"]["val_spearman"].is_number());

    // Scores and filter output: byte-identical once the truth is blinded on both sides.
    let seen_top = tmp.path().join("rm-seen-top");
    let blind_top = tmp.path().join("rm-blind-top");
    for dir in [&seen, &seen_top, &blind_top] {
        blind(dir);
    }
    let tables = [EPISODES_FILE, STEPS_FILE];
    assert_eq!(
        table_bytes(&seen, &tables),
        table_bytes(&blinded, &tables),
        "scores"
    );
    let tables = [EPISODES_FILE, STEPS_FILE, PAIRS_FILE];
    assert_eq!(
        table_bytes(&seen_top, &tables),
        table_bytes(&blind_top, &tables),
        "filter"
    );
    let kept = f32_column(
        &Dataset::open(&blind_top)
            .unwrap()
            .read_all(EPISODES_FILE)
            .unwrap(),
        col::PRED_RETURN,
    );
    assert_eq!(kept.len(), 72);
    assert!(kept.iter().all(|r| r.is_some()));
}
