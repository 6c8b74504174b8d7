//! Batched PHMM forward throughput (state-sample updates per second), CPU and GPU on the same
//! inputs: 30, 1,000 and 100,000 windows of 100-300 samples, 50 states, band 1 (the trained
//! models' band). `cpu-oracle` is the f64 log-space forward (`Phmm::forward_to`), `cpu-f64` the
//! fast path in f64 throughout, both measured beside what the backend runs (f32 relative to a
//! per-sample maximum for band 1).
//! The GPU runs when a hardware adapter exists, or on the software adapter with
//! ACTIONSPOT_BENCH_SOFTWARE=1.

mod common;

use actionspot::backend::cpu::phmm_fast::Precision;
use actionspot::backend::cpu::phmm_forward::{phmm_forward_oracle, phmm_forward_with};
use actionspot::backend::{cpu::Cpu, Backend};
use actionspot::testkit;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn forward(c: &mut Criterion) {
    let cpu = Cpu;
    let gpu = common::criterion_gpu();
    let mut backends: Vec<&dyn Backend> = vec![&cpu];
    if let Some(g) = &gpu {
        backends.push(g);
    }
    let model = testkit::phmm(50, 3);
    let xyz = testkit::trajectory(20_000, 4);
    let mut g = c.benchmark_group("phmm_forward");
    g.sample_size(10);
    for n in [30usize, 1_000, 100_000] {
        let windows = testkit::windows(&xyz, n, 100, 300, 1, 5);
        let updates: u64 = windows
            .iter()
            .map(|w| (w.len * model.states()) as u64)
            .sum();
        g.throughput(Throughput::Elements(updates));
        g.bench_with_input(BenchmarkId::new("cpu-oracle", n), &windows, |bch, w| {
            bch.iter(|| phmm_forward_oracle(&xyz, &[&model], w).unwrap())
        });
        g.bench_with_input(BenchmarkId::new("cpu-f64", n), &windows, |bch, w| {
            bch.iter(|| phmm_forward_with(Precision::F64, &xyz, &[&model], w).unwrap())
        });
        for b in &backends {
            g.bench_with_input(BenchmarkId::new(b.name(), n), &windows, |bch, w| {
                bch.iter(|| b.phmm_forward(&xyz, &[&model], w).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, forward);
criterion_main!(benches);
