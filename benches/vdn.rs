//! The VDN trainer's real hot paths: one update ([`Learner::update`]) on 32 episodes ×
//! 26 steps × 3 agents of spread (Q MLP 21-64-64-5, double-Q, γ 0.9, Adam, clip 25), and
//! the rollout's greedy Q inference ([`QPolicy::act`]) for 64 envs × 3 agents. These are
//! the shapes the JAX and PyTorch comparison scripts used, so the medians compare
//! directly. The update is timed in one shard (the default, single-threaded as the
//! anchors) and in two shards on the rayon pool (`--shards 2`); the inference is
//! single-threaded.
//!
//!     cargo bench --bench vdn

use criterion::{criterion_group, criterion_main, Criterion};
use mpeds::env::{EnvKind, EPISODE_LEN};
use mpeds::policy::q::QPolicy;
use mpeds::policy::rollout::rollout;
use mpeds::policy::{Policy, RandomPolicy};
use mpeds::rng::Rng;
use mpeds::train::vdn::{Config, Learner, Replay, UpdateConfig};

fn vdn(c: &mut Criterion) {
    let kind = EnvKind::Spread;
    let spec = kind.scenario().spec().clone();
    let (n, d) = (spec.num_agents(), spec.max_obs_dim());
    let cfg = Config::default();
    let mut replay = Replay::new(512, n, d, EPISODE_LEN);
    let block = rollout(kind, &mut RandomPolicy::new(&spec), 0, 0, 512);
    for k in 0..512 {
        let per = EPISODE_LEN * n * d;
        let team: Vec<f32> = block.rewards[k * EPISODE_LEN * n..(k + 1) * EPISODE_LEN * n]
            .chunks_exact(n)
            .map(|r| spec.team_return(r))
            .collect();
        replay.push(
            &block.obs[k * per..(k + 1) * per],
            &block.actions[k * EPISODE_LEN * n..(k + 1) * EPISODE_LEN * n],
            &team,
        );
    }
    let mut rng = Rng::new(2);
    let mut picks = vec![0usize; 32];
    for (name, shards) in [("vdn/update_32x26x3", 1), ("vdn/update_32x26x3_2shards", 2)] {
        let learner_cfg = UpdateConfig {
            shards,
            ..cfg.learner.clone()
        };
        let mut learner = Learner::new(
            &learner_cfg,
            n,
            d,
            spec.num_actions(),
            EPISODE_LEN,
            &mut Rng::new(1),
        );
        c.bench_function(name, |b| {
            b.iter(|| {
                for p in picks.iter_mut() {
                    *p = rng.below(512) as usize;
                }
                learner.update(&replay, &picks, 0.005)
            })
        });
    }
    let learner = Learner::new(
        &cfg.learner,
        n,
        d,
        spec.num_actions(),
        EPISODE_LEN,
        &mut Rng::new(1),
    );
    let mut policy = QPolicy::new(learner.online.clone(), n, d, "bench");
    let obs = &block.obs[..64 * n * d];
    let mut rngs: Vec<Rng> = (0..64).map(Rng::new).collect();
    let starts = vec![false; 64];
    let mut out = vec![0u8; 64 * n];
    c.bench_function("vdn/q_inference_64x3", |b| {
        b.iter(|| policy.act(obs, &starts, &mut rngs, &mut out))
    });
}

criterion_group!(benches, vdn);
criterion_main!(benches);
