//! PSM search throughput (subsequences per second): T = 2,000, 10,000, 100,000, lengths
//! 20..600, Ns = 10, K = 30.

use actionspot::backend::{cpu::Cpu, Backend};
use actionspot::search::{count_subsequences, SearchSpec};
use actionspot::testkit;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn search(c: &mut Criterion) {
    let backend = Cpu;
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
        g.bench_with_input(BenchmarkId::new(backend.name(), t), &ev, |b, ev| {
            b.iter(|| backend.psm_search(ev, &[spec]).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, search);
criterion_main!(benches);
