//! The reward-model trainer's speed.
//!
//!     cargo bench --bench reward
//!
//! `rm_step_256x26x3_2560_pairs` is one update of the trainer ([`Learner::step`]) at the
//! shape the JAX and PyTorch comparison scripts used: 256 episodes × 26 steps × 3
//! agents, 2,560 pairs among them, per-agent MLP 23-128-128-1, Bradley–Terry +
//! α/Var(r̂) smoothness, AdamW, clip 0.5, 2 fixed batch shards on the global rayon pool.
//! `rm_step_…_joint` is the same update with the trainer's default joint input.
//! `rm_epoch_*` is `Trainer::fit` with one epoch as its update budget (pair terms,
//! minibatches, cache updates, and the held-out evaluations before and after) on a small
//! generated and labelled spread dataset. Medians are what to quote.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use mpeds::data::generate::{generate, GenerateConfig};
use mpeds::data::label::{label, LabelConfig, Teacher};
use mpeds::data::pairs::load_pairs;
use mpeds::data::tensor::{load_steps, StepTensors};
use mpeds::data::Dataset;
use mpeds::env::{EnvKind, EPISODE_LEN};
use mpeds::prefs::Normalize;
use mpeds::reward::train::{
    BatchPairs, Config, InputKind, InputLayout, Learner, RewardNet, Trainer,
};
use mpeds::rng::Rng;

const EPISODES: usize = 256;
const PAIRS: usize = 2560;
const AGENTS: usize = 3;
const OBS: usize = 18;
const ACTIONS: usize = 5;

fn synthetic_steps(rng: &mut Rng) -> StepTensors {
    let rows = EPISODES * EPISODE_LEN;
    StepTensors {
        episodes: EPISODES,
        horizon: EPISODE_LEN,
        agents: AGENTS,
        obs_dim: OBS,
        ids: (0..EPISODES as u32).collect(),
        obs: (0..rows * AGENTS * OBS)
            .map(|_| rng.uniform_f32(-1.0, 1.0) + rng.uniform_f32(-1.0, 1.0))
            .collect(),
        actions: (0..rows * AGENTS)
            .map(|_| rng.below(ACTIONS as u32) as u8)
            .collect(),
        pred_reward: None,
    }
}

fn rm_step(c: &mut Criterion) {
    let mut rng = Rng::new(4);
    let data = synthetic_steps(&mut rng);
    let pairs = BatchPairs::within(
        (0..PAIRS)
            .map(|_| {
                (
                    rng.below(EPISODES as u32) as usize,
                    rng.below(EPISODES as u32) as usize,
                )
            })
            .collect(),
        (0..PAIRS)
            .map(|_| f32::from(rng.unit_f32() < 0.5))
            .collect(),
    );
    let batch: Vec<u32> = (0..EPISODES as u32).collect();
    let mut group = c.benchmark_group("rm");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(5));
    // The comparison shape is the per-agent MLP 23-128-128-1; the trainer's default input
    // is joint (69-128-128-1 on a third of the rows).
    for (input, width, name) in [
        (InputKind::PerAgent, 23, "rm_step_256x26x3_2560_pairs"),
        (InputKind::Joint, 69, "rm_step_256x26x3_2560_pairs_joint"),
    ] {
        let mut cfg = Config::for_env(EnvKind::Spread.scenario().spec());
        cfg.input = input;
        let layout = InputLayout::new(&data, ACTIONS, cfg.input);
        assert_eq!(layout.input_width(), width);
        let net = RewardNet::new(cfg.model, &layout, cfg.hidden, &mut Rng::new(5));
        let mut learner = Learner::new(&cfg.update(), layout, net);
        group.bench_function(name, |b| {
            b.iter(|| black_box(learner.step(&data, &batch, &pairs).total))
        });
    }
    group.finish();
}

fn rm_epoch(c: &mut Criterion) {
    const EPOCH_EPISODES: u64 = 2048;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("spread");
    let mut policy = mpeds::policy::load("heuristic", EnvKind::Spread.scenario().spec()).unwrap();
    let gen = GenerateConfig {
        env: EnvKind::Spread,
        episodes: EPOCH_EPISODES,
        seed: 1,
        source: "heuristic".into(),
        deviator: None,
        args: vec![],
        force: true,
        shard: None,
    };
    generate(&dir, &gen, policy.as_mut(), &mut |_| {}).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    label(
        &ds,
        &LabelConfig {
            pairs_per_episode: 10,
            steepness: 5.0,
            normalize: Normalize::Zscore,
            seed: 0,
            per_agent: false,
            args: vec![],
            force: false,
            queries: None,
            teacher: Teacher::default(),
            append: false,
        },
    )
    .unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let data = load_steps(&ds, false).unwrap();
    let pairs = load_pairs(&ds, &data.ids).unwrap();
    let mut group = c.benchmark_group("rm");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    for input in ["per-agent", "joint"] {
        let mut cfg = Config::for_env(EnvKind::Spread.scenario().spec());
        cfg.input = input.parse().unwrap();
        // One epoch's worth of updates as the whole budget: `fit` evaluates before the
        // first update (filling the partner cache) and after the last.
        let per_epoch = Trainer::new(cfg.clone(), &data, &pairs, ACTIONS)
            .unwrap()
            .updates_per_epoch();
        cfg.updates = per_epoch;
        cfg.eval_every = per_epoch;
        cfg.epochs = None;
        let name = format!("rm_epoch_spread_2048_episodes_20480_pairs_{input}");
        group.bench_function(name, |b| {
            b.iter_batched(
                || Trainer::new(cfg.clone(), &data, &pairs, ACTIONS).unwrap(),
                |trainer| black_box(trainer.fit(&mut |_| {}).updates),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, rm_step, rm_epoch);
criterion_main!(benches);
