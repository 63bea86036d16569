//! Env-steps/s with random actions and auto-reset, at the batch sizes of the
//! JaxMARL comparison: one iteration = one batched step of B envs.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mpeds::env::EnvKind;

fn env_step(c: &mut Criterion) {
    for kind in [
        EnvKind::Spread,
        EnvKind::Tag,
        EnvKind::TagRaw,
        EnvKind::Reference,
    ] {
        let mut group = c.benchmark_group(format!("env_step/{kind}"));
        for batch in [1usize, 64, 1024, 8192] {
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::from_parameter(batch), &batch, |b, &batch| {
                let mut env = kind.vec_env(batch, 0);
                let mut actions = vec![0u8; batch * env.spec().num_agents()];
                b.iter(|| {
                    env.random_actions(&mut actions);
                    env.step(&actions).unwrap();
                })
            });
        }
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = env_step
}
criterion_main!(benches);
