//! Criterion benchmarks of the batched step and of the nearest-colliding-pursuer query.
//!
//! `cargo bench -p encircle-core` prints time per batched step; agent-steps/s = E n / time.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use encircle_core::batch::{BatchConfig, BatchSim};
use encircle_core::guidance::GuidanceParams;
use encircle_core::scenario::Scenario;

fn batch(num_envs: usize, n: usize, threads: usize) -> BatchSim {
    let scenario = Scenario::builtin("random-annulus")
        .unwrap()
        .with_num_pursuers(n)
        .unwrap();
    let config = BatchConfig {
        threads,
        ..BatchConfig::analytic(num_envs, n, GuidanceParams::default())
    };
    let mut sim = BatchSim::new(config).unwrap();
    for e in 0..num_envs {
        sim.reset_env_from(e, &scenario).unwrap();
    }
    sim
}

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("batched_step");
    for &(envs, n, threads) in &[
        (1, 6, 1),
        (64, 6, 1),
        (1024, 6, 1),
        (1024, 6, 0),
        (256, 20, 0),
        (1, 1000, 1),
    ] {
        let mut sim = batch(envs, n, threads);
        group.throughput(Throughput::Elements((envs * n) as u64));
        let id = BenchmarkId::from_parameter(format!("E{envs}xn{n}_threads{threads}"));
        group.bench_function(id, |b| b.iter(|| sim.step(None, 1).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
