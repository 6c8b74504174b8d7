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

pub(super) fn cmd_bench_live(
    kind: BackendKind,
    data: &Path,
    models: Option<&Path>,
    hours: &[f64],
    chunk: usize,
    json: bool,
) -> Result<()> {
    use crate::bench::live as bl;
    if let Some(h) = hours
        .iter()
        .find(|h| !(h.is_finite() && **h > 0.0 && **h <= 240.0))
    {
        return Err(Error::usage(format!(
            "--hours must be in (0, 240], found {h}"
        )));
    }
    let backend = backend::select(kind)?;
    let tasks = actionspot::data::dataset::load(data, None, &mut |w| warn(w))?;
    let given = models.map(actionspot::model::load_all).transpose()?;
    let eval = actionspot::evaluate::EvalConfig {
        seed: DEFAULT_SEED,
        train: TrainConfig::default(),
        k: DEFAULT_TOP_K,
        ranking: actionspot::extract::DEFAULT_RANKING,
        mode: actionspot::evaluate::Scope::Full,
        pool: actionspot::extract::pool::PoolConfig::default(),
        progress: Default::default(),
        adapt: None,
    };
    let w = bl::workload(&*backend, &tasks, &eval, given, &mut |m| warn(m))?;
    let cfg = bl::LiveBenchConfig {
        chunk,
        ..Default::default()
    };
    let methods = bl::methods(&w.models)
        .iter()
        .map(|m| bl::run_method(&*backend, &w.obs, &w.models, &eval.pool, m, &cfg))
        .collect::<Result<Vec<_>>>()?;
    let memory = if hours.is_empty() {
        None
    } else {
        Some(bl::memory(
            &*backend,
            &w.obs,
            &w.models,
            &eval.pool,
            &actionspot::extract::Method::Joint,
            hours,
            &cfg,
        )?)
    };
    let report = bl::LiveReport {
        backend: backend.name(),
        models: w.models.len(),
        models_trained_here: w.trained,
        samples: w.obs.len(),
        seconds: w.obs.t[w.obs.len() - 1] - w.obs.t[0],
        chunk: cfg.chunk,
        every_s: cfg.every_s,
        period: cfg.period,
        psm_per_block: cfg.psm_per_block,
        methods,
        memory,
    };
    if json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
    } else {
        print!("{}", bl::table(&report));
    }
    Ok(())
}
