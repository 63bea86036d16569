//! The BC trainer's real training step (`mpeds::train::bc::Learner::step`): 256 episodes
//! × 3 agents = 768 sequences of 26 steps, Linear 21→64 ReLU → GRU 64 → Linear 5,
//! cross-entropy, clip, Adam; 2 fixed shards on the global rayon pool. This is the shape
//! the JAX and PyTorch comparison scripts used. Medians are what to quote.
//!
//!     cargo bench --bench bc

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use mpeds::env::EPISODE_LEN;
use mpeds::rng::Rng;
use mpeds::train::bc::{Config, Learner};

const EPISODES: usize = 256;
const AGENTS: usize = 3;
const OBS: usize = 18;
const ACTIONS: usize = 5;

fn bc_train_step(c: &mut Criterion) {
    // The comparison shape: 256 episodes × 3 agents = 768 sequences, Linear 21→64,
    // GRU 64, Linear 5 (no head layer), whatever the trainer's defaults are.
    let cfg = Config {
        batch_episodes: EPISODES,
        hidden: 64,
        head: Vec::new(),
        ..Config::default()
    };
    let mut rng = Rng::new(3);
    let obs: Vec<f32> = (0..EPISODES * EPISODE_LEN * AGENTS * OBS)
        .map(|_| rng.uniform_f32(-1.0, 1.0))
        .collect();
    let actions: Vec<u8> = (0..EPISODES * EPISODE_LEN * AGENTS)
        .map(|_| rng.below(ACTIONS as u32) as u8)
        .collect();
    let picks: Vec<usize> = (0..cfg.batch_episodes).collect();
    let mut learner = Learner::new(&cfg, AGENTS, OBS, ACTIONS);
    let mut group = c.benchmark_group("bc");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(6));
    group.bench_function("bc_train_step_768x26", |b| {
        b.iter(|| {
            black_box(
                learner
                    .step(&obs, &actions, &picks, cfg.lr, cfg.max_grad_norm)
                    .loss,
            )
        })
    });
    group.finish();
}

criterion_group!(benches, bc_train_step);
criterion_main!(benches);
