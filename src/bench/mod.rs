//! `actionspot bench`: PSM search and PHMM forward throughput per backend on seeded testkit
//! inputs, the GPU compared with the CPU on the same inputs.
//!
//! For the GPU, device + pipeline creation is measured once (`setup_s`) and every run is split
//! into upload, kernel and readback by timing the phases separately (each phase is submitted
//! and waited for on its own), so the kernel throughput is not hidden behind transfers.
//! Every GPU result is also checked against the CPU's (identical PSM lists, PHMM within 1e-4).

pub mod extraction;
pub mod live;

use actionspot::backend::cpu::Cpu;
use actionspot::backend::gpu::{AdapterInfo, Gpu, GpuRequest, Phases};
use actionspot::backend::search::{count_subsequences, Candidate, SearchSpec};
use actionspot::backend::{Backend, BackendKind, Window};
use actionspot::error::Result;
use actionspot::model::phmm::Phmm;
use actionspot::model::psm::Psm;
use actionspot::testkit;
use serde::Serialize;
use std::time::{Duration, Instant};

/// How much to measure: `small` takes seconds on a CPU; `full` is the grid
/// (T up to 10^6, lengths up to 5,000, 15 models, 10^5 windows) and is meant for a GPU host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BenchSize {
    Small,
    Full,
}

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub size: BenchSize,
    pub seed: u64,
    /// Runs per case (the fastest is reported); large cases run once.
    pub reps: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            size: BenchSize::Small,
            seed: 1,
            reps: 3,
        }
    }
}

/// A backend to measure. The CPU is always measured too: it is the baseline of every ratio.
pub enum Target<'a> {
    Cpu,
    Gpu(&'a Gpu),
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub size: BenchSize,
    pub cpu: String,
    pub gpu: Option<GpuInfo>,
    pub rows: Vec<BenchRow>,
}

#[derive(Clone, Debug, Serialize)]
pub struct GpuInfo {
    pub adapter: AdapterInfo,
    /// Instance, adapter, device and pipeline creation, once.
    pub setup_s: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    /// `psm_search` or `phmm_forward`.
    pub kernel: String,
    pub case: String,
    /// Subsequences (PSM) or state-sample updates (PHMM) per run.
    pub elements: u64,
    pub backend: String,
    /// Fastest wall time of one call, transfers included.
    pub seconds: f64,
    /// Elements per second of `seconds`.
    pub throughput: f64,
    /// GPU only: phases of the fastest run.
    pub upload_s: Option<f64>,
    pub kernel_s: Option<f64>,
    pub readback_s: Option<f64>,
    /// Elements per second of the kernel phase alone.
    pub kernel_throughput: Option<f64>,
    /// This backend's throughput over the CPU's on the same case (wall time, transfers in).
    pub ratio_vs_cpu: Option<f64>,
    /// GPU only: PSM lists identical to the CPU's / largest PHMM relative difference.
    pub matches_cpu: Option<bool>,
    pub max_rel_err: Option<f64>,
}

struct PsmCase {
    t: usize,
    max_len: usize,
    models: usize,
}

fn psm_cases(size: BenchSize) -> Vec<PsmCase> {
    let c = |t, max_len, models| PsmCase { t, max_len, models };
    match size {
        BenchSize::Small => vec![c(10_000, 600, 1), c(10_000, 600, 15), c(100_000, 600, 1)],
        BenchSize::Full => {
            let mut v = Vec::new();
            for t in [10_000, 100_000, 1_000_000] {
                for max_len in [600, 5_000] {
                    for models in [1, 15] {
                        v.push(c(t, max_len, models));
                    }
                }
            }
            v
        }
    }
}

fn phmm_cases(size: BenchSize) -> Vec<usize> {
    match size {
        BenchSize::Small => vec![30, 1_000],
        BenchSize::Full => vec![30, 1_000, 100_000],
    }
}

/// The GPU `kind` asks for: `None` for `cpu` (and for `auto` without a hardware adapter).
pub fn gpu_for(kind: BackendKind) -> Result<Option<Gpu>> {
    if kind != BackendKind::Cpu {
        actionspot::backend::quiet_mesa();
    }
    match kind {
        BackendKind::Cpu => Ok(None),
        BackendKind::Gpu => Gpu::new(GpuRequest::Hardware).map(Some),
        BackendKind::Software => Gpu::new(GpuRequest::Software).map(Some),
        BackendKind::Auto => Ok(Gpu::new(GpuRequest::Hardware).ok()),
    }
}

/// Measure every target on the same seeded inputs.
pub fn bench(targets: &[Target], opts: &BenchOptions) -> Result<BenchReport> {
    let gpus: Vec<&Gpu> = targets
        .iter()
        .filter_map(|t| match t {
            Target::Gpu(g) => Some(*g),
            Target::Cpu => None,
        })
        .collect();
    let mut rows = Vec::new();
    let reps = opts.reps.max(1);
    for case in psm_cases(opts.size) {
        let ev = testkit::events(case.t, 0.03, opts.seed);
        let psms: Vec<Psm> = (0..case.models)
            .map(|m| testkit::psm(10, opts.seed + m as u64))
            .collect();
        let specs: Vec<SearchSpec> = psms
            .iter()
            .map(|psm| SearchSpec {
                psm,
                min_len: 20,
                max_len: case.max_len,
                k: 30,
            })
            .collect();
        let elements = count_subsequences(case.t, 20, case.max_len) * case.models as u64;
        let name = format!(
            "T={} len=20..{} Ns=10 models={}",
            case.t, case.max_len, case.models
        );
        let r = if elements > 2_000_000_000 { 1 } else { reps };
        let (cpu_s, want) = fastest(r, || {
            Cpu.psm_search(&ev, &specs).map(|v| (v, Phases::default()))
        })?;
        rows.push(row(
            "psm_search",
            &name,
            elements,
            Cpu.name(),
            cpu_s,
            None,
            None,
        ));
        for g in &gpus {
            let (s, got) = fastest(r, || g.psm_search_timed(&ev, &specs))?;
            let same = key(&got.0) == key(&want.0);
            let mut rw = row(
                "psm_search",
                &name,
                elements,
                g.name(),
                s,
                Some(got.1),
                Some(cpu_s),
            );
            rw.matches_cpu = Some(same);
            rows.push(rw);
        }
    }
    let xyz = testkit::trajectory(20_000, opts.seed + 100);
    let model: Phmm = testkit::phmm(50, opts.seed + 101);
    for n in phmm_cases(opts.size) {
        let windows: Vec<Window> = testkit::windows(&xyz, n, 100, 300, 1, opts.seed + 102);
        let elements: u64 = windows
            .iter()
            .map(|w| (w.len * model.states()) as u64)
            .sum();
        let name = format!("{n} windows of 100..300, 50 states");
        let r = if n > 10_000 { 1 } else { reps };
        let (cpu_s, want) = fastest(r, || {
            Cpu.phmm_forward(&xyz, &[&model], &windows)
                .map(|v| (v, Phases::default()))
        })?;
        rows.push(row(
            "phmm_forward",
            &name,
            elements,
            Cpu.name(),
            cpu_s,
            None,
            None,
        ));
        for g in &gpus {
            let (s, got) = fastest(r, || g.phmm_forward_timed(&xyz, &[&model], &windows))?;
            let err = got
                .0
                .iter()
                .zip(&want.0)
                .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
                .fold(0.0, f64::max);
            let mut rw = row(
                "phmm_forward",
                &name,
                elements,
                g.name(),
                s,
                Some(got.1),
                Some(cpu_s),
            );
            rw.max_rel_err = Some(err);
            rw.matches_cpu = Some(err <= 1e-4);
            rows.push(rw);
        }
    }
    Ok(BenchReport {
        size: opts.size,
        cpu: Cpu.name(),
        gpu: gpus.first().map(|g| GpuInfo {
            adapter: g.adapter().clone(),
            setup_s: g.setup_time().as_secs_f64(),
        }),
        rows,
    })
}

fn key(v: &[Vec<Candidate>]) -> Vec<Vec<(usize, usize, u64)>> {
    v.iter()
        .map(|l| {
            l.iter()
                .map(|c| (c.start, c.end, c.score.to_bits()))
                .collect()
        })
        .collect()
}

/// Run `f` `reps` times; the fastest wall time and its result.
fn fastest<T>(
    reps: usize,
    mut f: impl FnMut() -> Result<(T, Phases)>,
) -> Result<(f64, (T, Phases))> {
    let mut best: Option<(Duration, (T, Phases))> = None;
    for _ in 0..reps {
        let t0 = Instant::now();
        let r = f()?;
        let d = t0.elapsed();
        if best.as_ref().is_none_or(|b| d < b.0) {
            best = Some((d, r));
        }
    }
    let (d, r) =
        best.ok_or_else(|| actionspot::error::Error::usage("bench needs at least one run"))?;
    Ok((d.as_secs_f64(), r))
}

fn row(
    kernel: &str,
    case: &str,
    elements: u64,
    backend: String,
    seconds: f64,
    phases: Option<Phases>,
    cpu_seconds: Option<f64>,
) -> BenchRow {
    let per = |s: f64| elements as f64 / s.max(1e-12);
    BenchRow {
        kernel: kernel.into(),
        case: case.into(),
        elements,
        backend,
        seconds,
        throughput: per(seconds),
        upload_s: phases.map(|p| p.upload.as_secs_f64()),
        kernel_s: phases.map(|p| p.kernel.as_secs_f64()),
        readback_s: phases.map(|p| p.readback.as_secs_f64()),
        kernel_throughput: phases.map(|p| per(p.kernel.as_secs_f64())),
        ratio_vs_cpu: cpu_seconds.map(|c| c / seconds.max(1e-12)),
        matches_cpu: None,
        max_rel_err: None,
    }
}

impl BenchReport {
    /// A plain-text table, one line per (case, backend).
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("cpu: {}\n", self.cpu));
        match &self.gpu {
            Some(g) => s.push_str(&format!(
                "gpu: {} ({}, {}, driver {}), device + pipelines {:.1} ms\n",
                g.adapter.name,
                g.adapter.backend,
                g.adapter.device_type,
                g.adapter.driver,
                g.setup_s * 1e3
            )),
            None => s.push_str("gpu: none (CPU only)\n"),
        }
        s.push_str(&format!(
            "{:<13} {:<42} {:<5} {:>10} {:>10} {:>10} {:>26} {:>8} {:>6}\n",
            "kernel",
            "case",
            "dev",
            "elements",
            "wall s",
            "elem/s",
            "upload/kernel/readback s",
            "gpu/cpu",
            "check"
        ));
        for r in &self.rows {
            let dev = if r.backend.starts_with("gpu") {
                "gpu"
            } else {
                "cpu"
            };
            let phases = match (r.upload_s, r.kernel_s, r.readback_s) {
                (Some(u), Some(k), Some(b)) => format!("{u:.4}/{k:.4}/{b:.4}"),
                _ => "-".into(),
            };
            let ratio = r.ratio_vs_cpu.map_or("-".into(), |x| format!("{x:.2}x"));
            let check = match (r.matches_cpu, r.max_rel_err) {
                (Some(true), _) => "ok".to_string(),
                (Some(false), _) => "DIFF".to_string(),
                _ => "-".to_string(),
            };
            s.push_str(&format!(
                "{:<13} {:<42} {:<5} {:>10.3e} {:>10.4} {:>10.3e} {:>26} {:>8} {:>6}\n",
                r.kernel,
                r.case,
                dev,
                r.elements as f64,
                r.seconds,
                r.throughput,
                phases,
                ratio,
                check
            ));
        }
        s
    }
}
