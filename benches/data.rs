//! Dataset speed: generating episodes to Parquet, and loading steps back into
//! contiguous f32 buffers for the trainers.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mpeds::data::generate::{generate, GenerateConfig};
use mpeds::data::tensor::load_steps;
use mpeds::data::Dataset;
use mpeds::env::EnvKind;
use mpeds::policy::RandomPolicy;

const EPISODES: u64 = 9600; // a quarter of the paper's 38,400: 249,600 steps

fn config(seed: u64) -> GenerateConfig {
    GenerateConfig {
        env: EnvKind::Spread,
        episodes: EPISODES,
        seed,
        source: "random".into(),
        deviator: None,
        args: vec![],
        force: true,
    }
}

fn data(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let spec = EnvKind::Spread.scenario().spec().clone();
    let mut group = c.benchmark_group("data");
    group.throughput(Throughput::Elements(EPISODES * 26));
    group.bench_function("generate_spread_random_9600_episodes", |b| {
        let out = tmp.path().join("gen");
        b.iter(|| {
            let mut policy = RandomPolicy::new(&spec);
            generate(&out, &config(1), &mut policy, &mut |_| {}).unwrap()
        })
    });
    let ds = Dataset::open(&tmp.path().join("gen")).unwrap();
    group.bench_function("load_steps_spread_9600_episodes", |b| {
        b.iter(|| load_steps(&ds, false).unwrap())
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = data
}
criterion_main!(benches);
