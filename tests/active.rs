//! Ensembles (`reward train --ensemble K`), their scores, and `mpeds query`.

mod common;
use common::*;

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{Float32Type, UInt32Type};
use mpeds::active::{candidate_pool, criterion, Strategy};
use mpeds::data::tensor::load_steps;
use mpeds::data::{Dataset, EPISODES_FILE, PAIRS_FILE, STEPS_FILE};
use mpeds::env::EPISODE_LEN;
use mpeds::reward::RewardModel;

/// Heuristic and random spread episodes, half and half, labelled (10 pairs each).
fn labelled_spread(dir: &Path, episodes: u32) -> PathBuf {
    for (name, policy, epsilon, seed) in [("h", "heuristic", "0.3", "1"), ("r", "random", "0", "2")]
    {
        ok(mpeds()
            .args([
                "generate",
                "--env",
                "spread",
                "--policy",
                policy,
                "--epsilon",
                epsilon,
            ])
            .args([
                "--episodes",
                &(episodes / 2).to_string(),
                "--seed",
                seed,
                "-o",
            ])
            .arg(dir.join(name)));
    }
    let out = dir.join("mix");
    ok(mpeds()
        .args([
            "mix",
            "--ratios",
            "h=1,r=1",
            "--total",
            &episodes.to_string(),
            "-o",
        ])
        .arg(&out)
        .arg(format!("h={}", dir.join("h").display()))
        .arg(format!("r={}", dir.join("r").display())));
    ok(mpeds().arg("label").arg(&out).args([
        "--pairs-per-episode",
        "10",
        "--steepness",
        "5",
        "--seed",
        "0",
    ]));
    out
}

/// A few small steps of training: seconds, not minutes.
const QUICK: &[&str] = &["--epochs", "4", "--batch-episodes", "32", "--hidden", "32"];

fn train(ds: &Path, out: &Path, extra: &[&str]) {
    ok(mpeds()
        .args(["reward", "train"])
        .arg(ds)
        .arg("-o")
        .arg(out)
        .args(QUICK)
        .args(extra));
}

fn card(model: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(model.join("card.json")).unwrap()).unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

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

fn score(
    model: &Path,
    ds: &Path,
) -> (
    Vec<Option<f32>>,
    Vec<Option<f32>>,
    Vec<Option<f32>>,
    Vec<Option<f32>>,
) {
    ok(mpeds()
        .arg("score")
        .arg("--reward-model")
        .arg(model)
        .arg(ds));
    let d = Dataset::open(ds).unwrap();
    let steps = d.read_all(STEPS_FILE).unwrap();
    let episodes = d.read_all(EPISODES_FILE).unwrap();
    (
        f32_column(&steps, "pred_reward"),
        f32_column(&steps, "pred_reward_std"),
        f32_column(&episodes, "pred_return"),
        f32_column(&episodes, "pred_return_std"),
    )
}

#[test]
fn one_member_is_the_single_model_and_an_ensemble_scores_its_spread() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 120);
    let (single, one) = (tmp.path().join("single"), tmp.path().join("one"));
    train(&ds, &single, &[]);
    train(&ds, &one, &["--ensemble", "1"]);
    for file in ["model.safetensors", "card.json"] {
        assert_eq!(
            std::fs::read(single.join(file)).unwrap(),
            std::fs::read(one.join(file)).unwrap(),
            "{file}"
        );
    }
    let c = card(&one);
    assert!(c.get("ensemble").is_none() && c["config"].get("ensemble").is_none());
    assert!(c.get("members").is_none() && c["training"]["history"].is_array());

    // Scores of a single model: its own predictions, no spread.
    let single_ds = tmp.path().join("single-ds");
    copy_dir(&ds, &single_ds);
    let (reward, reward_std, ret, ret_std) = score(&one, &single_ds);
    assert_eq!(reward.len(), 120 * EPISODE_LEN);
    assert!(reward.iter().all(Option::is_some) && ret.iter().all(Option::is_some));
    assert!(reward_std.iter().all(Option::is_none) && ret_std.iter().all(Option::is_none));
    let model = RewardModel::load(&one).unwrap();
    assert_eq!(model.ensemble(), 1);
    let data = load_steps(&Dataset::open(&single_ds).unwrap(), false).unwrap();
    let (per_step, returns) = model.score(&data).unwrap();
    assert_eq!(
        reward.iter().map(|r| r.unwrap()).collect::<Vec<_>>(),
        per_step
    );
    assert_eq!(ret.iter().map(|r| r.unwrap()).collect::<Vec<_>>(), returns);

    // An ensemble of three: the same on one thread and on two.
    let (three, three_1) = (tmp.path().join("three"), tmp.path().join("three-1"));
    train(&ds, &three, &["--ensemble", "3"]);
    ok(mpeds()
        .env("RAYON_NUM_THREADS", "1")
        .args(["reward", "train"])
        .arg(&ds)
        .arg("-o")
        .arg(&three_1)
        .args(QUICK)
        .args(["--ensemble", "3"]));
    for file in ["model.safetensors", "card.json"] {
        assert_eq!(
            std::fs::read(three.join(file)).unwrap(),
            std::fs::read(three_1.join(file)).unwrap(),
            "{file} with 1 thread"
        );
    }
    let c = card(&three);
    assert_eq!(
        (c["ensemble"].as_u64(), c["config"]["ensemble"].as_u64()),
        (Some(3), Some(3))
    );
    let members = c["members"].as_array().unwrap();
    assert_eq!(members.len(), 3);
    let seeds: HashSet<u64> = members
        .iter()
        .map(|m| m["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds.len(), 3);
    for m in members {
        assert_eq!(m["train_pairs"], c["data"]["train_pairs"]);
        assert!(m["unique_train_pairs"].as_u64() < m["train_pairs"].as_u64());
        assert!(m["metrics"]["val_spearman"].is_number());
    }
    assert!(c["metrics"]["val_spearman"].is_number() && c.get("training").is_none());
    let model = RewardModel::load(&three).unwrap();
    assert_eq!(model.ensemble(), 3);
    assert_ne!(model.members[0], model.members[1]);

    // Its scores: the members' mean, with their spread; pred_return = Σ_t pred_reward.
    let three_ds = tmp.path().join("three-ds");
    copy_dir(&ds, &three_ds);
    let (reward, reward_std, ret, ret_std) = score(&three, &three_ds);
    mpeds().arg("verify").arg(&three_ds).assert().success();
    let reward: Vec<f32> = reward.into_iter().map(Option::unwrap).collect();
    let ret: Vec<f32> = ret.into_iter().map(Option::unwrap).collect();
    for (r, steps) in ret.iter().zip(reward.chunks_exact(EPISODE_LEN)) {
        assert_eq!(*r, steps.iter().sum::<f32>());
    }
    let reward_std: Vec<f32> = reward_std.into_iter().map(Option::unwrap).collect();
    let ret_std: Vec<f32> = ret_std.into_iter().map(Option::unwrap).collect();
    assert!(reward_std.iter().all(|&s| s >= 0.0) && reward_std.iter().any(|&s| s > 0.0));
    assert!(ret_std.iter().all(|&s| s > 0.0));
    let member_returns = model.member_returns(&data).unwrap();
    for e in [0, 57, 119] {
        let values: Vec<f64> = member_returns.iter().map(|r| r[e] as f64).collect();
        let mean = values.iter().sum::<f64>() / 3.0;
        let std = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
        assert!(
            (ret[e] as f64 - mean).abs() < 1e-3 * (1.0 + mean.abs()),
            "mean of episode {e}"
        );
        assert!(
            (ret_std[e] as f64 - std).abs() < 1e-4 * (1.0 + std),
            "std of episode {e}"
        );
    }
}

/// The dataset's labelled pairs as unordered keys of episode ids.
fn labelled(ds: &Path) -> HashSet<(u32, u32)> {
    let d = Dataset::open(ds).unwrap();
    let mut keys = HashSet::new();
    for b in d.read_all(PAIRS_FILE).unwrap() {
        let a = b.column_by_name("a").unwrap().as_primitive::<UInt32Type>();
        let bb = b.column_by_name("b").unwrap().as_primitive::<UInt32Type>();
        for i in 0..b.num_rows() {
            keys.insert((a.value(i).min(bb.value(i)), a.value(i).max(bb.value(i))));
        }
    }
    keys
}

#[test]
fn query_chooses_unlabelled_pairs_where_the_members_disagree() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = labelled_spread(tmp.path(), 120);
    let (single, three) = (tmp.path().join("single"), tmp.path().join("three"));
    train(&ds, &single, &[]);
    train(&ds, &three, &["--ensemble", "3"]);
    let q = tmp.path().join("q/queries.parquet");
    let query = |extra: &[&str]| {
        let mut cmd = mpeds();
        cmd.arg("query").arg(&ds).arg("-o").arg(&q).args(extra);
        cmd
    };
    let before = std::fs::read(ds.join(PAIRS_FILE)).unwrap();
    let args = [
        "--strategy",
        "disagreement",
        "--n",
        "20",
        "--pool",
        "100",
        "--seed",
        "1",
    ];
    let summary: serde_json::Value = serde_json::from_str(&ok(query(&args)
        .arg("--reward-model")
        .arg(&three)
        .arg("--json")))
    .unwrap();
    assert_eq!(summary["queries"], 20);
    assert!(summary["mean_score"].as_f64() > summary["pool_mean_score"].as_f64());
    let chosen = read_queries(&q).unwrap();
    let bytes = std::fs::read(&q).unwrap();
    assert_eq!(chosen.len(), 20);
    // Unlabelled, distinct, best first.
    let labelled = labelled(&ds);
    let keys: HashSet<(u32, u32)> = chosen
        .iter()
        .map(|c| (c.a.min(c.b), c.a.max(c.b)))
        .collect();
    assert_eq!(keys.len(), 20, "no pair twice");
    assert!(keys.is_disjoint(&labelled), "no labelled pair");
    assert!(chosen.iter().all(|c| c.a != c.b && c.a < 120 && c.b < 120));
    assert!(chosen.windows(2).all(|w| w[0].score >= w[1].score));
    // pair is 0..N-1.
    let file = std::fs::File::open(&q).unwrap();
    let builder =
        parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
    let record: serde_json::Value =
        serde_json::from_str(&builder.schema().metadata()["mpeds.query"]).unwrap();
    assert_eq!(record["strategy"], "disagreement");
    assert_eq!(
        (record["pool"].as_u64(), record["ensemble"].as_u64()),
        (Some(100), Some(3))
    );
    let batch = builder.build().unwrap().next().unwrap().unwrap();
    let pair = batch
        .column_by_name("pair")
        .unwrap()
        .as_primitive::<UInt32Type>();
    assert_eq!(pair.values().to_vec(), (0..20).collect::<Vec<u32>>());
    assert_eq!(pair.null_count(), 0);

    // They are the pool's 20 highest disagreements, recomputed here.
    let d = Dataset::open(&ds).unwrap();
    let ids: Vec<u32> = d.read_all(EPISODES_FILE).unwrap()[0]
        .column_by_name("episode")
        .unwrap()
        .as_primitive::<UInt32Type>()
        .values()
        .to_vec();
    let at = |id: u32| ids.iter().position(|&x| x == id).unwrap() as u32;
    let exclude: HashSet<(u32, u32)> = labelled
        .iter()
        .map(|&(a, b)| (at(a).min(at(b)), at(a).max(at(b))))
        .collect();
    let pool = candidate_pool(120, 100, &exclude, 1).unwrap();
    let model = RewardModel::load(&three).unwrap();
    let data = load_steps(&d, false).unwrap();
    assert_eq!(data.ids, ids);
    let returns = model.member_returns(&data).unwrap();
    let mut scores: Vec<f64> = pool
        .iter()
        .map(|&(a, b)| criterion(Strategy::Disagreement, &returns, a as usize, b as usize))
        .collect();
    scores.sort_by(|a, b| b.total_cmp(a));
    assert_eq!(
        chosen.iter().map(|c| c.score).collect::<Vec<_>>(),
        scores[..20]
    );

    // The same command gives the same bytes; the dataset is untouched.
    ok(query(&args)
        .arg("--reward-model")
        .arg(&three)
        .arg("--force"));
    assert_eq!(std::fs::read(&q).unwrap(), bytes);
    assert_eq!(std::fs::read(ds.join(PAIRS_FILE)).unwrap(), before);

    // Uniform needs no model; entropy works with one member.
    ok(&mut query(&[
        "--strategy",
        "uniform",
        "--n",
        "30",
        "--seed",
        "2",
        "--force",
    ]));
    let uniform = read_queries(&q).unwrap();
    assert_eq!(uniform.len(), 30);
    assert!(uniform.iter().all(|c| c.score == 0.0));
    ok(query(&[
        "--strategy",
        "entropy",
        "--n",
        "5",
        "--force",
        "--reward-model",
    ])
    .arg(&single));
    assert_eq!(read_queries(&q).unwrap().len(), 5);

    // Bad input: one line each, no output.
    let bad = tmp.path().join("bad.parquet");
    let refuse = |extra: &[&str], model: Option<&Path>, needles: &[&str]| {
        let mut cmd = mpeds();
        cmd.arg("query").arg(&ds).arg("-o").arg(&bad).args(extra);
        if let Some(m) = model {
            cmd.arg("--reward-model").arg(m);
        }
        fails(&mut cmd, needles);
        assert!(!bad.exists());
    };
    refuse(
        &["--strategy", "disagreement", "--n", "5"],
        Some(single.as_path()),
        &["--ensemble", "one member"],
    );
    refuse(
        &["--strategy", "disagreement", "--n", "5"],
        None,
        &["--reward-model"],
    );
    refuse(
        &["--strategy", "uniform", "--n", "50", "--pool", "10"],
        None,
        &["--pool"],
    );
    refuse(&["--strategy", "uniform", "--n", "0"], None, &["--n"]);
    refuse(
        &["--strategy", "uniform", "--n", "8000", "--pool", "8000"],
        None,
        &["unlabelled pairs"],
    );
    refuse(
        &["--strategy", "entropy", "--n", "5"],
        Some(tmp.path().join("nowhere").as_path()),
        &["nowhere"],
    );
    fails(
        &mut query(&["--strategy", "uniform", "--n", "5"]),
        &["already exists", "--force"],
    );
}

/// A queries file's rows as written (`a`, `b`, `score`), read back with parquet.
struct Written {
    a: u32,
    b: u32,
    score: f64,
}

fn read_queries(path: &Path) -> Result<Vec<Written>, String> {
    use arrow::array::AsArray;
    use arrow::datatypes::{Float64Type, UInt32Type};
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| e.to_string())?;
        let c = |n: &str| batch.column_by_name(n).unwrap().clone();
        let (a, b, s) = (c("a"), c("b"), c("score"));
        for i in 0..batch.num_rows() {
            out.push(Written {
                a: a.as_primitive::<UInt32Type>().value(i),
                b: b.as_primitive::<UInt32Type>().value(i),
                score: s.as_primitive::<Float64Type>().value(i),
            });
        }
    }
    Ok(out)
}
