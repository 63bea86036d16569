//! The BC trainer's real training step (`mpeds::train::bc::Learner::step`): 256 episodes
//! × 3 agents = 768 sequences of 26 steps, Linear 21→64 ReLU → GRU 64 → Linear 5,
//! cross-entropy, clip, Adam; 2 fixed shards on the global rayon pool. This is the shape
//! the JAX and PyTorch comparison scripts used. Medians are what to quote.
//!
//! Beside it, `fma_ceiling`: independent fused multiply-adds on the widest vectors the CPU
//! has (AVX-512 or AVX2), one chain set per rayon thread, so nothing but the FMA units
//! bounds it. Both report their throughput in FLOP, so criterion's `thrpt` lines give the
//! BC step's share of what this machine can do at all (docs/measurements.md, "The cost of the
//! paper-scale protocol", uses it to bound `make paper`).
//!
//!     cargo bench --bench bc

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mpeds::env::EPISODE_LEN;
use mpeds::rng::Rng;
use mpeds::train::bc::{Config, Learner};

const EPISODES: usize = 256;
const AGENTS: usize = 3;
const OBS: usize = 18;
const ACTIONS: usize = 5;
const HIDDEN: usize = 64;

/// FLOP of one step: per sequence-step, a multiply-add per weight forward (encoder, three
/// input and three recurrent GRU gates, logits), one for its gradient, and one for the
/// gradient of its input except the encoder's (the observations need none); 2 FLOP each.
fn step_flop() -> u64 {
    let enc = (OBS + AGENTS) * HIDDEN;
    let gru = 3 * HIDDEN * HIDDEN * 2;
    let logits = HIDDEN * ACTIONS;
    let macs = 2 * (enc + gru + logits) + (gru + logits);
    (2 * macs * EPISODES * AGENTS * EPISODE_LEN) as u64
}

fn bc_train_step(c: &mut Criterion) {
    // The comparison shape: 256 episodes × 3 agents = 768 sequences, Linear 21→64,
    // GRU 64, Linear 5 (no head layer), whatever the trainer's defaults are.
    let cfg = Config {
        batch_episodes: EPISODES,
        hidden: HIDDEN,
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
        .measurement_time(Duration::from_secs(6))
        .throughput(Throughput::Elements(step_flop()));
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

fn fma_ceiling(c: &mut Criterion) {
    let Some(chains) = fma::Chains::widest() else {
        eprintln!("fma_ceiling: no AVX2+FMA or AVX-512 on this CPU, skipped");
        return;
    };
    let threads = rayon::current_num_threads();
    let rounds = 4_000_000;
    let mut group = c.benchmark_group("bc");
    group.sample_size(20).throughput(Throughput::Elements(
        chains.flop_per_round() * rounds * threads as u64,
    ));
    group.bench_function("fma_ceiling", |b| {
        b.iter(|| {
            rayon::broadcast(|_| black_box(chains.run(black_box(rounds))));
        })
    });
    group.finish();
}

/// Twelve independent FMA chains in registers, more than the units' latency × width needs.
mod fma {
    #[derive(Clone, Copy)]
    pub enum Chains {
        #[cfg(target_arch = "x86_64")]
        Avx512,
        #[cfg(target_arch = "x86_64")]
        Avx2,
    }

    const CHAINS: u64 = 12;

    impl Chains {
        pub fn widest() -> Option<Chains> {
            #[cfg(target_arch = "x86_64")]
            {
                if std::is_x86_feature_detected!("avx512f") {
                    return Some(Chains::Avx512);
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    return Some(Chains::Avx2);
                }
            }
            None
        }

        pub fn flop_per_round(self) -> u64 {
            let lanes = match self {
                #[cfg(target_arch = "x86_64")]
                Chains::Avx512 => 16,
                #[cfg(target_arch = "x86_64")]
                Chains::Avx2 => 8,
            };
            2 * lanes * CHAINS
        }

        /// A value depending on every chain, so none is optimised away.
        pub fn run(self, rounds: u64) -> f32 {
            match self {
                // SAFETY: `widest` returned this variant only where the CPU has the features.
                #[cfg(target_arch = "x86_64")]
                Chains::Avx512 => unsafe { x86::avx512(rounds) },
                #[cfg(target_arch = "x86_64")]
                Chains::Avx2 => unsafe { x86::avx2(rounds) },
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    mod x86 {
        use std::arch::x86_64::*;

        #[target_feature(enable = "avx2,fma")]
        pub unsafe fn avx2(rounds: u64) -> f32 {
            let (b, c) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
            let mut acc = [_mm256_setzero_ps(); super::CHAINS as usize];
            for (i, a) in acc.iter_mut().enumerate() {
                *a = _mm256_set1_ps(i as f32);
            }
            for _ in 0..rounds {
                for a in acc.iter_mut() {
                    *a = _mm256_fmadd_ps(*a, b, c);
                }
            }
            let mut sum = _mm256_setzero_ps();
            for a in acc {
                sum = _mm256_add_ps(sum, a);
            }
            _mm256_cvtss_f32(sum)
        }

        #[target_feature(enable = "avx512f")]
        pub unsafe fn avx512(rounds: u64) -> f32 {
            let (b, c) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-7));
            let mut acc = [_mm512_setzero_ps(); super::CHAINS as usize];
            for (i, a) in acc.iter_mut().enumerate() {
                *a = _mm512_set1_ps(i as f32);
            }
            for _ in 0..rounds {
                for a in acc.iter_mut() {
                    *a = _mm512_fmadd_ps(*a, b, c);
                }
            }
            _mm512_reduce_add_ps(
                acc.iter()
                    .fold(_mm512_setzero_ps(), |s, &a| _mm512_add_ps(s, a)),
            )
        }
    }
}

criterion_group!(benches, bc_train_step, fma_ceiling);
criterion_main!(benches);
