//! Dataset speed: generating episodes to Parquet, and loading steps back into
//! contiguous f32 buffers for the trainers.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mpeds::data::filter::write_subset;
use mpeds::data::generate::{generate, GenerateConfig};
use mpeds::data::manifest::LineageStep;
use mpeds::data::returns::top_episodes;
use mpeds::data::tensor::load_steps;
use mpeds::data::{Dataset, STEPS_FILE};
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
        shard: None,
    }
}

fn data(c: &mut Criterion) {
    let tmp = tempfile::tempdir().unwrap();
    let spec = EnvKind::Spread.scenario().spec().clone();
    // One dataset for the read benches, whichever benches are selected.
    let gen = tmp.path().join("gen");
    generate(&gen, &config(1), &mut RandomPolicy::new(&spec), &mut |_| {}).unwrap();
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
    // What every verb pays to check that a table is the manifest's bytes (blake3 of
    // steps.parquet, 46 MB here): compare with the filter below, which includes it.
    group.bench_function("check_steps_table_spread_9600_episodes", |b| {
        b.iter(|| {
            Dataset::open(&tmp.path().join("gen"))
                .unwrap()
                .check_table(STEPS_FILE)
                .unwrap()
        })
    });
    // filter --ratio 0.6, ranked by true_return here: the same query and semi-join
    // as by pred_return; opened each time, as the verb does (so the checks count).
    group.bench_function("filter_0.6_spread_9600_episodes", |b| {
        let out = tmp.path().join("filtered");
        b.iter(|| {
            let ds = Dataset::open(&tmp.path().join("gen")).unwrap();
            let top = top_episodes(&ds, "true_return", 5760).unwrap();
            let keep: std::collections::HashSet<u32> = top.into_iter().collect();
            let step = LineageStep::new("filter", &[], None, vec![]);
            write_subset(&ds, &keep, &out, step, true).unwrap()
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = data
}
criterion_main!(benches);
