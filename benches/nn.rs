//! The nn workloads of shared/docs/perf-anchors.md (same shapes as the JAX / PyTorch
//! scripts in shared/tools/train_bench_*.py). Medians are what to quote.
//!
//!     cargo bench --bench nn
//!
//! The BC and reward-model steps split their batch into 2 fixed shards on the global
//! rayon pool (both cores); the Q inference and VDN update are single-threaded.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use mpeds::nn::workloads::{BcStep, QInference, RewardModelStep, VdnUpdate};

fn q_inference(c: &mut Criterion) {
    let mut work = QInference::new(64, 1);
    c.bench_function("q_inference_64x3_rows", |b| {
        b.iter(|| black_box(work.act()[0]))
    });
}

fn vdn_update(c: &mut Criterion) {
    let mut work = VdnUpdate::new(32, 2);
    c.bench_function("vdn_update_32x26x3", |b| b.iter(|| black_box(work.step())));
}

fn bc_step(c: &mut Criterion) {
    let mut work = BcStep::new(768, 2, 3);
    let mut group = c.benchmark_group("bc");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(6));
    group.bench_function("bc_step_768x26", |b| b.iter(|| black_box(work.step())));
    group.finish();
}

fn reward_model_step(c: &mut Criterion) {
    let mut work = RewardModelStep::new(256, 2560, 2, 4);
    let mut group = c.benchmark_group("rm");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(5));
    group.bench_function("rm_step_256x26x3_2560_pairs", |b| {
        b.iter(|| black_box(work.step()))
    });
    group.finish();
}

criterion_group!(benches, q_inference, vdn_update, bc_step, reward_model_step);
criterion_main!(benches);
