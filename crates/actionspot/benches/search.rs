//! PSM search throughput (subsequences per second), CPU and GPU on the same inputs.
//! Kept CPU cases: T = 2,000, 10,000, 100,000, lengths 20..600, Ns = 10, K = 30, one model.
//! Grid on every backend: T = 10^4, 10^5, 10^6 x lengths 20..600 and 20..5,000 x 1 and 15
//! models (Ns = 10, K = 30). The GPU runs when a hardware adapter exists, or on the software
//! adapter with ACTIONSPOT_BENCH_SOFTWARE=1 (lavapipe is slow: expect a long run).

mod common;

use actionspot::backend::search::{count_subsequences, SearchSpec};
use actionspot::backend::{cpu::Cpu, Backend};
use actionspot::model::psm::Psm;
use actionspot::testkit;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::time::Duration;

fn search(c: &mut Criterion) {
    let cpu = Cpu;
    let gpu = common::criterion_gpu();
    let mut backends: Vec<&dyn Backend> = vec![&cpu];
    if let Some(g) = &gpu {
        backends.push(g);
    }
    let psm = testkit::psm(10, 1);
    let mut g = c.benchmark_group("psm_search");
    g.sample_size(10);
    for t in [2_000usize, 10_000, 100_000] {
        let ev = testkit::events(t, 0.03, 7);
        let spec = SearchSpec {
            psm: &psm,
            min_len: 20,
            max_len: 600,
            k: 30,
        };
        g.throughput(Throughput::Elements(count_subsequences(t, 20, 600)));
        g.bench_with_input(BenchmarkId::new(cpu.name(), t), &ev, |b, ev| {
            b.iter(|| cpu.psm_search(ev, &[spec]).unwrap())
        });
    }
    g.finish();

    let psms: Vec<Psm> = (0..15).map(|m| testkit::psm(10, 100 + m)).collect();
    let mut g = c.benchmark_group("psm_search_grid");
    g.sample_size(10);
    for t in [10_000usize, 100_000, 1_000_000] {
        let ev = testkit::events(t, 0.03, 8);
        for max_len in [600usize, 5_000] {
            for models in [1usize, 15] {
                let specs: Vec<SearchSpec> = psms[..models]
                    .iter()
                    .map(|psm| SearchSpec {
                        psm,
                        min_len: 20,
                        max_len,
                        k: 30,
                    })
                    .collect();
                let n = count_subsequences(t, 20, max_len) * models as u64;
                g.throughput(Throughput::Elements(n));
                // Large cases: few samples, short warm-up (criterion's minimum is 10).
                if n > 1_000_000_000 {
                    g.warm_up_time(Duration::from_millis(1));
                    g.measurement_time(Duration::from_secs(1));
                } else {
                    g.warm_up_time(Duration::from_secs(1));
                    g.measurement_time(Duration::from_secs(3));
                }
                let id = format!("T={t}/len=20..{max_len}/models={models}");
                for b in &backends {
                    g.bench_with_input(BenchmarkId::new(b.name(), &id), &ev, |bch, ev| {
                        bch.iter(|| b.psm_search(ev, &specs).unwrap())
                    });
                }
            }
        }
    }
    g.finish();
}

criterion_group!(benches, search);
criterion_main!(benches);
