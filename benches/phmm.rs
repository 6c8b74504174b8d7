//! Batched PHMM forward throughput (state-sample updates per second): 30 and 1,000 windows of
//! 100-300 samples, 50 states.

use actionspot::backend::{cpu::Cpu, Backend};
use actionspot::testkit;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn forward(c: &mut Criterion) {
    let backend = Cpu;
    let model = testkit::phmm(50, 3);
    let xyz = testkit::trajectory(20_000, 4);
    let mut g = c.benchmark_group("phmm_forward");
    g.sample_size(10);
    for n in [30usize, 1_000] {
        let windows = testkit::windows(&xyz, n, 100, 300, 1, 5);
        let updates: u64 = windows
            .iter()
            .map(|w| (w.len * model.states()) as u64)
            .sum();
        g.throughput(Throughput::Elements(updates));
        g.bench_with_input(BenchmarkId::new(backend.name(), n), &windows, |b, w| {
            b.iter(|| backend.phmm_forward(&xyz, &[&model], w).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, forward);
criterion_main!(benches);
