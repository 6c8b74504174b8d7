//! `actionspot bench --live`: live extraction (`extract::live`) measured on `evaluate`'s
//! open-world observation (the held-out recordings of every task end to end,
//! `evaluate::mixed::observation`), replayed as a stream, per method a stream can run:
//!
//! - **decision latency**: for each true occurrence found (an accepted final detection of the
//!   occurrence's model, matched one to one at IoU >= 0.5), `decided_s - end_s` of the
//!   detection: observation time from the detection's last sample to the sample that made it
//!   final;
//! - **provisional latency**: for the same detections, from `end_s` to the first poll (every
//!   `every_s` of observation time) at which the current guess (`LiveExtractor::provisional`)
//!   or the final answer held a window of the same model at IoU >= 0.5 with it;
//! - **guess precision** ([`guess_precision`]): of the guessed segments (maximal runs of
//!   polls whose guess holds an accepted window of one model, each poll's window at IoU >= 0.5
//!   with the previous poll's), those none of whose windows overlaps an accepted final
//!   detection of that model at IoU >= 0.5: their share, and per minute of observation;
//! - **throughput**: samples per second of wall time for one stream pushed in chunks of
//!   `chunk` samples, cut where a poll is due (the polls of the guesses not counted), and so how many 30 Hz streams the
//!   machine keeps up with; and per CPU second with the polls counted (a stream whose guesses
//!   are read);
//! - **streamed equals offline**: the final detections against `Extractor::run` of the whole
//!   observation with the stream's two settings (`psm_per_block`, the period), detection by
//!   detection;
//! - **memory per stream** ([`memory`]): one joint stream over a long synthetic observation
//!   (the mixed observation repeated with shifted times, generated chunk by chunk so the input
//!   is not held), peak resident memory (`/proc/self/status` `VmHWM`) beyond the baseline
//!   after the models are loaded, read at several lengths.
//!
//! Measuring only: nothing here changes what is extracted.

use actionspot::backend::Backend;
use actionspot::data::dataset::Task;
use actionspot::data::mixed;
use actionspot::data::recording::Recording;
use actionspot::error::{Error, Result};
use actionspot::evaluate::{self, EvalConfig};
use actionspot::extract::live::LiveExtractor;
use actionspot::extract::pool::PoolConfig;
use actionspot::extract::{Detection, Extractor, Method};
use actionspot::model::ActionModel;
use serde::Serialize;
use std::collections::HashMap;
use std::time::Instant;

/// What to measure and with which stream settings.
#[derive(Clone, Debug)]
pub struct LiveBenchConfig {
    /// Seconds per sample of joint decoding's gap cost (`watch --period`).
    pub period: f64,
    /// PSM proposals per block (`watch --psm-per-block`).
    pub psm_per_block: usize,
    /// Samples per push.
    pub chunk: usize,
    /// Observation seconds between polls of the current guess.
    pub every_s: f64,
    /// Joint decoding's guess credit (`LiveExtractor::set_guess_credit`); None: the
    /// library's (`decode::GUESS_CREDIT`).
    pub guess_credit: Option<f64>,
}

impl Default for LiveBenchConfig {
    fn default() -> Self {
        LiveBenchConfig {
            period: 1.0 / 30.0,
            psm_per_block: actionspot::extract::pool::PSM_PER_BLOCK,
            chunk: 30,
            every_s: 0.5,
            guess_credit: None,
        }
    }
}

/// The observation and the models of the benchmark.
pub struct Workload {
    pub obs: Recording,
    pub models: Vec<ActionModel>,
    /// Whether the models were trained here (as `evaluate` trains them) or given.
    pub trained: bool,
}

/// `evaluate`'s mixed observation of `tasks` (its seeded split's test recordings, one pass),
/// with `models` or, without them, models trained as `evaluate` trains them: each task on its
/// split's training recordings (`evaluate::evaluate_task_trained`), then calibrated together
/// with negatives (`open_calibrate::calibrate`), the calibration stored in each model as
/// `train` stores it.
pub fn workload(
    backend: &dyn Backend,
    tasks: &[Task],
    eval: &EvalConfig,
    models: Option<Vec<ActionModel>>,
    warn: &mut dyn FnMut(String),
) -> Result<Workload> {
    let tests: Vec<Vec<usize>> = tasks
        .iter()
        .map(|t| evaluate::split(t.recordings.len(), eval.seed, &t.name).map(|s| s.1))
        .collect::<Result<_>>()?;
    let (obs, _) = evaluate::mixed::observation(tasks, &tests, 1, eval.seed)?;
    if let Some(models) = models {
        return Ok(Workload {
            obs,
            models,
            trained: false,
        });
    }
    let trained: Vec<evaluate::Trained> = tasks
        .iter()
        .map(|t| evaluate::evaluate_task_trained(backend, t, eval, &Default::default(), warn))
        .collect::<Result<_>>()?;
    let fitted = {
        let training: Vec<actionspot::extract::open_calibrate::TaskTraining> = tasks
            .iter()
            .zip(&trained)
            .map(
                |(task, t)| actionspot::extract::open_calibrate::TaskTraining {
                    task,
                    train: &t.train,
                    models: &t.models,
                    cv: &t.cv,
                },
            )
            .collect();
        actionspot::extract::open_calibrate::calibrate(
            backend,
            &training,
            &eval.pool,
            eval.train.grammar_search,
            eval.seed,
            &Default::default(),
        )?
    };
    let mut models = Vec::new();
    for (t, per_model) in trained.into_iter().zip(fitted) {
        for (mut m, [open, _]) in t.models.into_iter().zip(per_model) {
            if let Some(c) = m.calibration.as_mut() {
                c.open_world = Some(open);
            }
            models.push(m);
        }
    }
    Ok(Workload {
        obs,
        models,
        trained: true,
    })
}

/// The methods a stream runs: `all`, `open`, `joint`, and `decode` of each task.
pub fn methods(models: &[ActionModel]) -> Vec<Method> {
    let mut tasks: Vec<&str> = models.iter().map(|m| m.task.as_str()).collect();
    tasks.sort();
    tasks.dedup();
    let mut out = vec![Method::Joint, Method::All, Method::Open];
    out.extend(tasks.into_iter().map(|t| Method::Decode { task: t.into() }));
    out
}

/// p50, p95 and the maximum (nearest rank) of some seconds.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Quantiles {
    pub n: usize,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

fn quantiles(mut v: Vec<f64>) -> Option<Quantiles> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    Some(Quantiles {
        n: v.len(),
        p50: rank(0.5),
        p95: rank(0.95),
        max: v[v.len() - 1],
    })
}

/// One method's stream over the observation.
#[derive(Clone, Debug, Serialize)]
pub struct MethodRow {
    pub method: String,
    pub samples: usize,
    /// Final detections (accepted or not) and those final before the last sample.
    pub detections: usize,
    pub final_before_end: usize,
    /// True occurrences of the stream's models, and those found (accepted, IoU >= 0.5).
    pub occurrences: usize,
    pub found: usize,
    /// `decided_s - end_s` over the occurrences found.
    pub latency_s: Option<Quantiles>,
    /// First guess or decision holding the window, minus `end_s`, over the same.
    pub provisional_latency_s: Option<Quantiles>,
    /// Joint decoding's guess credit the stream ran with (None: the library's).
    pub guess_credit: Option<f64>,
    /// Guessed segments over the stream and the false ones (`guess_precision`), their share
    /// (None without guesses) and per minute of observation.
    pub guessed_segments: usize,
    pub false_guesses: usize,
    pub false_share: Option<f64>,
    pub false_per_min: f64,
    /// Wall seconds of the pushes and the finish (the guesses' polls not counted).
    pub wall_s: f64,
    pub samples_per_s: f64,
    /// `samples_per_s / 30`: 30 Hz streams one such process keeps up with.
    pub streams_30hz: f64,
    /// CPU seconds of the process (all threads) over the same pushes and finish, and the
    /// samples per CPU second: what a shared machine's load does not change much.
    pub cpu_s: Option<f64>,
    pub samples_per_cpu_s: Option<f64>,
    /// `samples_per_cpu_s * 2 / 30`: 30 Hz streams two fully used cores keep up with.
    pub streams_30hz_2_cores: Option<f64>,
    /// Polls of the guess, their wall and CPU seconds, and the samples per CPU second of
    /// pushes, finish and polls together (a stream whose guesses are read).
    pub polls: usize,
    pub poll_wall_s: f64,
    pub poll_cpu_s: Option<f64>,
    pub samples_per_cpu_s_polled: Option<f64>,
    /// The final detections are `Extractor::run`'s of the whole observation, one by one.
    pub equals_offline: bool,
}

/// IoU of two inclusive sample ranges.
fn iou(a: (usize, usize), b: (usize, usize)) -> f64 {
    let inter = (a.1.min(b.1) + 1).saturating_sub(a.0.max(b.0));
    let union = (a.1.max(b.1) + 1) - a.0.min(b.0);
    inter as f64 / union as f64
}

/// The pool settings and period of a stream, for the offline twin too.
fn stream_pool(pool: &PoolConfig, cfg: &LiveBenchConfig) -> PoolConfig {
    PoolConfig {
        psm_per_block: Some(cfg.psm_per_block),
        ..pool.clone()
    }
}

/// Stream `method` over `obs` and measure it (`obs` labelled with `task.action` names).
pub fn run_method(
    backend: &dyn Backend,
    obs: &Recording,
    models: &[ActionModel],
    pool: &PoolConfig,
    method: &Method,
    cfg: &LiveBenchConfig,
) -> Result<MethodRow> {
    let pool = stream_pool(pool, cfg);
    let ex = Extractor::new(models, backend, pool.clone())?;
    let order: Vec<&ActionModel> = ex.models().to_vec();
    let mut live = LiveExtractor::new(ex, method.clone(), cfg.period)?;
    if let Some(c) = cfg.guess_credit {
        live.set_guess_credit(c)?;
    }
    let chunk = cfg.chunk.max(1);
    let mut finals = Vec::new();
    // Per poll, the accepted windows its guess held (model, start, end).
    let mut guessed: Vec<Vec<(usize, usize, usize)>> = Vec::new();
    // Per window guessed: the first poll time it was guessed.
    let mut first_guess: HashMap<(usize, usize, usize), f64> = HashMap::new();
    let mut next_poll = obs.t[0];
    let mut wall = 0.0;
    let mut cpu = Some(0.0);
    let (mut polls, mut poll_wall, mut poll_cpu) = (0, 0.0, Some(0.0));
    let mut a = 0;
    while a < obs.len() {
        let mut b = (a + chunk).min(obs.len());
        // A push ends at the sample a poll is due, so the guess is read every `every_s`.
        if let Some(k) = (a..b).find(|&k| obs.t[k] >= next_poll) {
            b = k + 1;
        }
        let (clock, c0) = (Instant::now(), cpu_s());
        finals.extend(live.push(&obs.t[a..b], &obs.event[a..b], &obs.xyz[a..b])?);
        wall += clock.elapsed().as_secs_f64();
        cpu = cpu.zip(c0.zip(cpu_s())).map(|(c, (x, y))| c + y - x);
        let now = obs.t[b - 1];
        if now >= next_poll {
            next_poll = now + cfg.every_s;
            let (clock, c0) = (Instant::now(), cpu_s());
            let guess = live.provisional()?;
            poll_wall += clock.elapsed().as_secs_f64();
            poll_cpu = poll_cpu.zip(c0.zip(cpu_s())).map(|(c, (x, y))| c + y - x);
            polls += 1;
            guessed.push(
                guess
                    .iter()
                    .filter(|d| d.accepted)
                    .map(|d| (d.model, d.start, d.end))
                    .collect(),
            );
            for d in guess {
                first_guess.entry((d.model, d.start, d.end)).or_insert(now);
            }
        }
        a = b;
    }
    let (clock, c0) = (Instant::now(), cpu_s());
    finals.extend(live.finish()?);
    wall += clock.elapsed().as_secs_f64();
    cpu = cpu.zip(c0.zip(cpu_s())).map(|(c, (x, y))| c + y - x);
    let last = obs.len() - 1;

    // Occurrences found: per model, truth runs matched one to one to accepted detections.
    let mut latency = Vec::new();
    let mut provisional = Vec::new();
    let mut occurrences = 0;
    let scope: Vec<usize> = match method {
        Method::Decode { task } => (0..order.len())
            .filter(|&i| &order[i].task == task)
            .collect(),
        _ => (0..order.len()).collect(),
    };
    for &i in &scope {
        let m = order[i];
        let runs = obs.runs_of(&mixed::label(&m.task, &m.action));
        occurrences += runs.len();
        let mut used = vec![false; finals.len()];
        for r in runs {
            let best = finals
                .iter()
                .enumerate()
                .filter(|(k, f)| !used[*k] && f.detection.model == i && f.detection.accepted)
                .map(|(k, f)| {
                    (
                        k,
                        iou((r.start, r.end), (f.detection.start, f.detection.end)),
                    )
                })
                .filter(|&(_, v)| v >= 0.5)
                .max_by(|x, y| x.1.total_cmp(&y.1));
            let Some((k, _)) = best else { continue };
            used[k] = true;
            let f = &finals[k];
            let d = &f.detection;
            latency.push(f.decided_s - d.end_s);
            let guessed = first_guess
                .iter()
                .filter(|((mi, s, e), _)| *mi == i && iou((*s, *e), (d.start, d.end)) >= 0.5)
                .map(|(_, &t)| t)
                .fold(f.decided_s, f64::min);
            provisional.push(guessed - d.end_s);
        }
    }
    let found = latency.len();
    let accepted: Vec<(usize, usize, usize)> = finals
        .iter()
        .map(|f| &f.detection)
        .filter(|d| d.accepted)
        .map(|d| (d.model, d.start, d.end))
        .collect();
    let precision = guess_precision(&guessed, &accepted);
    let minutes = (obs.t[last] - obs.t[0]) / 60.0;

    // The offline twin, detection by detection (time order per model on both sides).
    let offline = Extractor::new(models, backend, pool)?
        .with_period(Some(cfg.period))
        .run(obs, method)?;
    let key = |d: &Detection| (d.model, d.start, d.end);
    let mut streamed: Vec<&Detection> = finals.iter().map(|f| &f.detection).collect();
    streamed.sort_by_key(|d| key(d));
    let mut off: Vec<&Detection> = offline.iter().collect();
    off.sort_by_key(|d| key(d));

    Ok(MethodRow {
        method: match (method, cfg.guess_credit) {
            (Method::Decode { task }, _) => format!("decode:{task}"),
            (m, Some(c)) => format!("{} credit {c}", m.name()),
            (m, None) => m.name().to_string(),
        },
        samples: obs.len(),
        detections: finals.len(),
        final_before_end: finals.iter().filter(|f| f.decided < last).count(),
        occurrences,
        found,
        latency_s: quantiles(latency),
        provisional_latency_s: quantiles(provisional),
        guess_credit: cfg.guess_credit,
        guessed_segments: precision.segments,
        false_guesses: precision.false_segments,
        false_share: (precision.segments > 0)
            .then(|| precision.false_segments as f64 / precision.segments as f64),
        false_per_min: precision.false_segments as f64 / minutes.max(1e-9),
        wall_s: wall,
        samples_per_s: obs.len() as f64 / wall.max(1e-9),
        streams_30hz: obs.len() as f64 / wall.max(1e-9) / 30.0,
        cpu_s: cpu,
        samples_per_cpu_s: cpu.map(|c| obs.len() as f64 / c.max(1e-9)),
        streams_30hz_2_cores: cpu.map(|c| obs.len() as f64 / c.max(1e-9) * 2.0 / 30.0),
        polls,
        poll_wall_s: poll_wall,
        poll_cpu_s: poll_cpu,
        samples_per_cpu_s_polled: cpu
            .zip(poll_cpu)
            .map(|(c, p)| obs.len() as f64 / (c + p).max(1e-9)),
        equals_offline: streamed == off,
    })
}

/// Guessed segments and the false ones among them ([`guess_precision`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GuessPrecision {
    pub segments: usize,
    pub false_segments: usize,
}

/// The guessed segments of a stream and the false ones, from the accepted windows
/// `(model, start, end)` each poll's guess held, in poll order, and the accepted final
/// detections. A guessed segment is a maximal run of consecutive polls holding a window of one
/// model, each poll's window at IoU >= 0.5 with the segment's window at the poll before (a
/// window continues the segment of the previous poll it overlaps most, one window per
/// segment; otherwise it starts one), so a guess whose window moves as it is refined counts
/// once and one that drops out and comes back counts twice. It is false when none of its
/// windows overlaps a final detection of that model at IoU >= 0.5.
pub fn guess_precision(
    polls: &[Vec<(usize, usize, usize)>],
    finals: &[(usize, usize, usize)],
) -> GuessPrecision {
    let true_window = |&(m, s, e): &(usize, usize, usize)| {
        finals
            .iter()
            .any(|&(fm, fs, fe)| fm == m && iou((s, e), (fs, fe)) >= 0.5)
    };
    // The segments open at the previous poll: (window there, whether any window was true).
    let mut open: Vec<((usize, usize, usize), bool)> = Vec::new();
    let (mut segments, mut false_segments) = (0, 0);
    for poll in polls {
        let mut windows = poll.clone();
        windows.sort_unstable();
        windows.dedup();
        let mut taken = vec![false; open.len()];
        let mut now = Vec::with_capacity(windows.len());
        for w in windows {
            let link = open
                .iter()
                .enumerate()
                .filter(|(k, (o, _))| !taken[*k] && o.0 == w.0)
                .map(|(k, (o, _))| (k, iou((o.1, o.2), (w.1, w.2))))
                .filter(|&(_, v)| v >= 0.5)
                .max_by(|x, y| x.1.total_cmp(&y.1).then(y.0.cmp(&x.0)));
            let was_true = match link {
                Some((k, _)) => {
                    taken[k] = true;
                    open[k].1
                }
                None => false,
            };
            now.push((w, was_true || true_window(&w)));
        }
        for (k, (_, t)) in open.iter().enumerate() {
            if !taken[k] {
                segments += 1;
                false_segments += usize::from(!t);
            }
        }
        open = now;
    }
    segments += open.len();
    false_segments += open.iter().filter(|(_, t)| !t).count();
    GuessPrecision {
        segments,
        false_segments,
    }
}

/// CPU seconds (user and system, all threads) this process has used, from `/proc/self/stat`
/// (clock ticks of 1/100 s, Linux's `USER_HZ`); None where the file is not there.
pub fn cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name (which may hold spaces, so after its `)`).
    let mut f = s.get(s.rfind(')')? + 2..)?.split_whitespace();
    let utime: f64 = f.nth(11)?.parse().ok()?;
    let stime: f64 = f.next()?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Resident memory of this process, from `/proc/self/status` (kB): the current (`VmRSS`) and
/// the peak (`VmHWM`). None where the file is not there (not Linux).
pub fn resident_kb() -> Option<(u64, u64)> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let field = |name: &str| -> Option<u64> {
        s.lines()
            .find(|l| l.starts_with(name))?
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// Reset the peak resident memory to the current (`/proc/self/clear_refs`, Linux 4.0+), so
/// the peak of what follows is read without the setup's (training, loading); whether it
/// could.
pub fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// One reading of [`memory`].
#[derive(Clone, Debug, Serialize)]
pub struct MemoryPoint {
    pub hours: f64,
    pub samples: usize,
    /// Peak resident memory beyond the baseline, MB.
    pub peak_mb: f64,
    /// Current resident memory beyond the baseline, MB.
    pub rss_mb: f64,
    pub open_hypotheses: usize,
    /// Wall seconds so far, and the rate over the whole stream so far.
    pub wall_s: f64,
    pub samples_per_s: f64,
    /// Samples per CPU second so far (all threads).
    pub samples_per_cpu_s: Option<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct MemoryReport {
    pub method: String,
    /// Resident memory after the models were loaded (the baseline), MB.
    pub baseline_mb: f64,
    /// Whether the peak was reset to the baseline (else it includes the setup's peak, and
    /// only growth beyond it shows).
    pub peak_reset: bool,
    pub points: Vec<MemoryPoint>,
}

/// One `method` stream over the observation repeated end to end (times shifted by the
/// observation's length plus `cfg.period` per pass) up to the longest of `hours`, reading the
/// memory at each of `hours` (ascending). The input is generated per chunk, not held.
pub fn memory(
    backend: &dyn Backend,
    obs: &Recording,
    models: &[ActionModel],
    pool: &PoolConfig,
    method: &Method,
    hours: &[f64],
    cfg: &LiveBenchConfig,
) -> Result<MemoryReport> {
    if hours.is_empty() || hours.iter().any(|h| !(h.is_finite() && *h > 0.0)) {
        return Err(Error::usage("memory lengths must be positive hours"));
    }
    let mut hours = hours.to_vec();
    hours.sort_by(f64::total_cmp);
    let ex = Extractor::new(models, backend, stream_pool(pool, cfg))?;
    let mut live = LiveExtractor::new(ex, method.clone(), cfg.period)?;
    let peak_reset = reset_peak();
    let (base_rss, base_hwm) = resident_kb().unwrap_or((0, 0));
    let base = if peak_reset { base_rss } else { base_hwm };
    let mb = |kb: u64| kb.saturating_sub(base) as f64 / 1024.0;
    let span = obs.t[obs.len() - 1] - obs.t[0] + cfg.period;
    let n = obs.len();
    let chunk = cfg.chunk.max(1);
    let (mut t, mut ev, mut xyz) = (Vec::new(), Vec::new(), Vec::new());
    let mut points = Vec::new();
    let mut done = 0usize;
    let mut wall = 0.0;
    let cpu0 = cpu_s();
    for &h in &hours {
        let target = (h * 3600.0 / cfg.period).round() as usize;
        while done < target {
            let b = (done + chunk).min(target);
            t.clear();
            ev.clear();
            xyz.clear();
            for k in done..b {
                let (pass, i) = (k / n, k % n);
                t.push(obs.t[i] + pass as f64 * span);
                ev.push(obs.event[i]);
                xyz.push(obs.xyz[i]);
            }
            let clock = Instant::now();
            live.push(&t, &ev, &xyz)?;
            wall += clock.elapsed().as_secs_f64();
            done = b;
        }
        let (rss, hwm) = resident_kb().unwrap_or((0, 0));
        points.push(MemoryPoint {
            hours: h,
            samples: done,
            peak_mb: mb(hwm),
            rss_mb: mb(rss),
            open_hypotheses: live.open_hypotheses(),
            wall_s: wall,
            samples_per_s: done as f64 / wall.max(1e-9),
            samples_per_cpu_s: cpu0
                .zip(cpu_s())
                .map(|(a, b)| done as f64 / (b - a).max(1e-9)),
        });
    }
    live.finish()?;
    Ok(MemoryReport {
        method: method.name().to_string(),
        baseline_mb: base as f64 / 1024.0,
        peak_reset,
        points,
    })
}

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct LiveReport {
    pub backend: String,
    pub models: usize,
    pub models_trained_here: bool,
    pub samples: usize,
    pub seconds: f64,
    pub chunk: usize,
    pub every_s: f64,
    pub period: f64,
    pub psm_per_block: usize,
    pub methods: Vec<MethodRow>,
    pub memory: Option<MemoryReport>,
    /// Per model (task/action), the proven upper bound on its verifier margin
    /// (`openworld::margin_bound`) that joint decoding's finality reads.
    pub margin_bounds: Vec<(String, f64)>,
}

fn q(v: &Option<Quantiles>) -> String {
    v.map_or_else(
        || format!("{:>22}", "-"),
        |q| format!("{:>6.1} {:>6.1} {:>8.1}", q.p50, q.p95, q.max),
    )
}

/// The report as a text table.
pub fn table(r: &LiveReport) -> String {
    let mut s = format!(
        "live extraction: {} samples ({:.1} min), {} models{}, backend {}; pushes of {} \
         samples, guesses polled every {} s\n\n",
        r.samples,
        r.seconds / 60.0,
        r.models,
        if r.models_trained_here {
            " (trained as evaluate trains them)"
        } else {
            ""
        },
        r.backend,
        r.chunk,
        r.every_s
    );
    s += &format!(
        "{:<24} {:>6} {:>6} {:>11}  {:>22}  {:>22}  {:>7} {:>6} {:>6}  {:>9} {:>7} {:>9} {:>8} {:>9}  {}\n",
        "method",
        "dets",
        "early",
        "found/true",
        "latency p50 p95 max s",
        "guess p50 p95 max s",
        "guesses",
        "false%",
        "f/min",
        "samples/s",
        "streams",
        "per cpu s",
        "2 cores",
        "polled/cpu",
        "= offline"
    );
    for m in &r.methods {
        s += &format!(
            "{:<24} {:>6} {:>6} {:>11}  {}  {}  {:>7} {:>6} {:>6.2}  {:>9.0} {:>7.0} {:>9} {:>8} {:>9}  {}\n",
            m.method,
            m.detections,
            m.final_before_end,
            format!("{}/{}", m.found, m.occurrences),
            q(&m.latency_s),
            q(&m.provisional_latency_s),
            m.guessed_segments,
            m.false_share
                .map_or("-".into(), |v| format!("{:.1}", v * 100.0)),
            m.false_per_min,
            m.samples_per_s,
            m.streams_30hz,
            m.samples_per_cpu_s
                .map_or("-".into(), |v| format!("{v:.0}")),
            m.streams_30hz_2_cores
                .map_or("-".into(), |v| format!("{v:.0}")),
            m.samples_per_cpu_s_polled
                .map_or("-".into(), |v| format!("{v:.0}")),
            if m.equals_offline { "yes" } else { "NO" }
        );
    }
    if let Some(mem) = &r.memory {
        s += &format!(
            "\nmemory of one {} stream beyond the models (baseline {:.1} MB resident{}):\n",
            mem.method,
            mem.baseline_mb,
            if mem.peak_reset {
                ", peak reset there"
            } else {
                "; the peak includes the setup's"
            }
        );
        s += &format!(
            "{:>7} {:>10} {:>9} {:>9} {:>6} {:>9}\n",
            "hours", "samples", "peak MB", "rss MB", "open", "samples/s"
        );
        for p in &mem.points {
            s += &format!(
                "{:>7.2} {:>10} {:>9.1} {:>9.1} {:>6} {:>9.0}\n",
                p.hours, p.samples, p.peak_mb, p.rss_mb, p.open_hypotheses, p.samples_per_s
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank() {
        let q = quantiles((1..=20).map(f64::from).collect()).unwrap();
        assert_eq!((q.n, q.p50, q.p95, q.max), (20, 10.0, 19.0, 20.0));
        assert!(quantiles(Vec::new()).is_none());
        assert_eq!(iou((0, 9), (5, 14)), 5.0 / 15.0);
        assert_eq!(iou((0, 4), (5, 9)), 0.0);
    }

    /// Polls built so the count is known: a true guess whose window moves as it is refined
    /// (one segment), the same model's false guess beside it, a guess that drops out and
    /// comes back (two segments, both false), one that jumps to a window not overlapping its
    /// last (two), and another model's window over a final detection of the first (false).
    #[test]
    fn guessed_segments_count_runs_of_polls() {
        let finals = [(0, 100, 199), (1, 500, 599)];
        let polls = vec![
            vec![(0, 90, 180), (0, 300, 350), (1, 100, 199)],
            vec![(0, 95, 190), (0, 300, 350), (2, 700, 750)],
            // The true one refined; the false one at (0, 300, 350) dropped out.
            vec![(0, 100, 199), (2, 700, 750), (1, 500, 560)],
            vec![(0, 300, 350), (0, 100, 199), (1, 560, 700)],
            vec![],
            vec![(2, 700, 750)],
        ];
        // Model 0: [90..180 -> 100..199] true, 300..350 twice, both false. Model 1:
        // 100..199 (model 0's final) false; 500..560 true (IoU 0.61), then 560..700 (IoU
        // 0.36 with 500..560) a new one, false (IoU 0.2 with 500..599). Model 2: twice, false.
        let p = guess_precision(&polls, &finals);
        assert_eq!(
            p,
            GuessPrecision {
                segments: 8,
                false_segments: 6
            }
        );
        assert_eq!(guess_precision(&[], &finals).segments, 0);
        // A window held at every poll is one segment, however many polls.
        let same = vec![vec![(1, 500, 599)]; 5];
        assert_eq!(
            guess_precision(&same, &finals),
            GuessPrecision {
                segments: 1,
                false_segments: 0
            }
        );
    }
}
