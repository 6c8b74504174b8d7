//! `bench`: kernel throughput and the staged extraction benchmark.

use super::*;
use actionspot::backend::cpu::Cpu;
use actionspot::backend::{self, Backend, BackendKind};
use actionspot::error::{Error, Result};
use actionspot::train::TrainConfig;
use serde_json::json;

// The arguments of `bench`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    #[arg(long, value_enum, default_value_t = crate::bench::BenchSize::Small, conflicts_with = "extraction")]
    pub size: crate::bench::BenchSize,
    /// Instead of the kernels: the whole extraction of one long observation (15 models),
    /// stage by stage, on the CPU and the chosen backend.
    #[arg(long)]
    pub extraction: bool,
    /// Samples of the observation of `--extraction` (default 30 minutes at 30 Hz).
    #[arg(long, default_value_t = crate::bench::extraction::DEFAULT_SAMPLES, requires = "extraction",
          value_parser = ranges::count::<{ ranges::MIN_BENCH_SAMPLES }, { ranges::MAX_BENCH_SAMPLES }>)]
    pub samples: usize,
    /// With `--extraction`: time the chosen backend only, without the CPU row (a GPU
    /// host's long observations, where the CPU row would take most of the time).
    #[arg(long, requires = "extraction")]
    pub no_cpu: bool,
    /// Instead of the kernels: live extraction (`watch`) replayed on `evaluate`'s
    /// open-world observation: decision latency, throughput and memory per stream, per
    /// method a stream runs (docs/live.md "Figures").
    #[arg(long, conflicts_with_all = ["extraction", "size"])]
    pub live: bool,
    /// With `--live`: the dataset whose `evaluate` split gives the observation.
    #[arg(long, value_name = "DIR", default_value = "data", requires = "live")]
    pub data: PathBuf,
    /// With `--live`: these models instead of training as `evaluate` trains them (they
    /// should not have seen the split's test recordings).
    #[arg(long, value_name = "DIR", requires = "live")]
    pub models: Option<PathBuf>,
    /// With `--live`, without `--models`: also write the models trained here to this
    /// directory (as `train` writes them), so a later run reuses them with `--models`.
    #[arg(long, value_name = "DIR", requires = "live", conflicts_with = "models")]
    pub save_models: Option<PathBuf>,
    /// With `--live`: memory of one joint stream over the observation repeated to these
    /// lengths in hours, read at each (comma-separated; e.g. 1,4,24).
    #[arg(long, value_name = "H,...", value_delimiter = ',', requires = "live")]
    pub hours: Vec<f64>,
    /// With `--live`: also stream joint decoding with its guess crediting a chain in progress
    /// with the bonus of up to C more chained transitions, one row per C (comma-separated;
    /// the library's default is 1; docs/live.md "The guess").
    #[arg(long, value_name = "C,...", value_delimiter = ',', requires = "live")]
    pub guess_credits: Vec<f64>,
    /// With `--live`: samples per push.
    #[arg(long, default_value_t = 30, requires = "live",
          value_parser = ranges::count::<1, 100_000>)]
    pub chunk: usize,
    #[arg(long)]
    pub json: bool,
}

/// `bench`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let Args {
        backend,
        size,
        extraction,
        samples,
        no_cpu,
        live,
        data,
        models,
        save_models,
        hours,
        guess_credits,
        chunk,
        json,
    } = args;
    if live {
        let dirs = (models.as_deref(), save_models.as_deref());
        cmd_bench_live(backend, &data, dirs, &hours, &guess_credits, chunk, json)
    } else if extraction {
        cmd_bench_extraction(backend, samples, no_cpu, json)
    } else {
        cmd_bench(backend, size, json)
    }
}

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
    (models, save): (Option<&Path>, Option<&Path>),
    hours: &[f64],
    credits: &[f64],
    chunk: usize,
    json: bool,
) -> Result<()> {
    use crate::bench::live as bl;
    if let Some(c) = credits.iter().find(|c| !(c.is_finite() && **c >= 0.0)) {
        return Err(Error::usage(format!(
            "--guess-credits must be finite and >= 0, found {c}"
        )));
    }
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
        pool: actionspot::params::ParamGuard::check(
            actionspot::extract::pool::PoolConfig::default(),
        )?,
        adapt: None,
    };
    let w = bl::workload(&*backend, &tasks, &eval, given, &mut |m| warn(m))?;
    if let Some(out) = save {
        let files: Vec<_> = w
            .models
            .iter()
            .map(|m| (m.rel_path(), m.to_json().into_bytes()))
            .collect();
        actionspot::fsutil::write_files_atomic(out, &files)?;
    }
    let cfg = bl::LiveBenchConfig {
        chunk,
        ..Default::default()
    };
    let mut methods = bl::methods(&w.models)
        .iter()
        .map(|m| bl::run_method(&*backend, &w.obs, &w.models, &eval.pool, m, &cfg))
        .collect::<Result<Vec<_>>>()?;
    for &c in credits {
        let cfg = bl::LiveBenchConfig {
            guess_credit: Some(c),
            ..cfg.clone()
        };
        let joint = actionspot::extract::Method::Joint;
        methods.push(bl::run_method(
            &*backend, &w.obs, &w.models, &eval.pool, &joint, &cfg,
        )?);
    }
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
        margin_bounds: w
            .models
            .iter()
            .filter_map(|m| {
                let open = m.calibration.as_ref()?.open_world.as_ref()?;
                let bound = actionspot::extract::openworld::margin_bound(m, open);
                Some((format!("{}/{}", m.task, m.action), bound))
            })
            .collect(),
    };
    if json {
        print_json(&serde_json::to_value(&report).unwrap_or_default());
    } else {
        print!("{}", bl::table(&report));
    }
    Ok(())
}
