//! `bench`: kernel throughput and the staged extraction benchmark.

use super::*;
use actionspot::backend::cpu::Cpu;
use actionspot::backend::{self, Backend, BackendKind};
use actionspot::error::{Error, Result};
use actionspot::train::TrainConfig;
use serde_json::json;

pub(super) fn cmd_bench_extraction(
    kind: BackendKind,
    samples: usize,
    no_cpu: bool,
    json: bool,
) -> Result<()> {
    use crate::bench::extraction as be;
    if samples < 1_000 {
        return Err(Error::usage("--samples must be at least 1000"));
    }
    let (tasks, rec) = be::workload(samples);
    let models = be::models(&tasks, &TrainConfig::default())?;
    let cfg = actionspot::extract::pool::PoolConfig::default();
    let other = backend::select(kind)?;
    let mut rows = Vec::new();
    if !no_cpu || other.name() == Cpu.name() {
        rows.push(be::run(&Cpu, &rec, &models, &cfg)?);
    }
    if other.name() != Cpu.name() {
        rows.push(be::run(&*other, &rec, &models, &cfg)?);
    }
    if json {
        print_json(&json!({ "extraction": rows }));
    } else {
        print!("{}", be::table(&rows));
    }
    Ok(())
}

pub(super) fn cmd_bench(
    kind: BackendKind,
    size: crate::bench::BenchSize,
    json: bool,
) -> Result<()> {
    let gpu = crate::bench::gpu_for(kind)?;
    let mut targets = vec![crate::bench::Target::Cpu];
    if let Some(g) = &gpu {
        targets.push(crate::bench::Target::Gpu(g));
    }
    let opts = crate::bench::BenchOptions {
        size,
        ..Default::default()
    };
    let report = crate::bench::bench(&targets, &opts)?;
    if json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
    } else {
        print!("{}", report.table());
    }
    Ok(())
}
