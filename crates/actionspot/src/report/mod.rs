//! `actionspot report`: one self-contained `index.html` (figures inline as SVG, no scripts, no
//! external resources) with the Section 3.1 evaluation, the recognition results of Section 3.2,
//! the model comparison of Section 3.2.1, the models' parameters and the settings used. Every
//! figure is also written as `figures/<name>.svg` and `figures/<name>.png`.

pub mod figures;
mod page;
pub mod timeline;

use crate::analysis::recognize::{Matrix, PhaseMode, Protocol};
use crate::analysis::recognize_run::{distance_matrices, run_recognition, RecognizeArgs};
use crate::backend::cpu::Cpu;
use crate::backend::search::{SearchSpec, DEFAULT_TOP_K};
use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::error::Result;
use crate::evaluate::{self, EvalConfig};
use crate::extract::pool::PoolConfig;
use crate::extract::{self, Extractor, Method};
use crate::model::ActionModel;
use crate::params::ParamGuard;
use crate::train::{self, TrainConfig};
use figures::{Figure, Plot, Segment};
use std::path::Path;

/// HTML-escape text.
pub fn esc(s: &str) -> String {
    let s = s
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;");
    // XML allows no control character but tab and line breaks, not even as a reference: a
    // file name's control characters are shown escaped (`\n`), as errors show them.
    if !s.chars().any(char::is_control) {
        return s;
    }
    s.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Row groups of a matrix: consecutive rows of the same class.
fn groups(m: &Matrix) -> Vec<(String, usize, usize)> {
    let mut out: Vec<(String, usize, usize)> = Vec::new();
    for (r, &c) in m.row_class.iter().enumerate() {
        match out.last_mut() {
            Some(g) if g.0 == m.columns[c] => g.2 = r,
            _ => out.push((m.columns[c].clone(), r, r)),
        }
    }
    out
}

fn heatmap(title: &str, m: &Matrix, q: f64, label: &str) -> Plot {
    Plot::Heatmap {
        title: title.to_string(),
        row_groups: groups(m),
        columns: m.columns.clone(),
        values: m.values.clone(),
        range: figures::robust_range(&m.values, q),
        low_is_warm: false,
        value_label: label.to_string(),
    }
}

/// The task shown in the single-task figures: milk pouring (the paper's) when present.
fn focus(tasks: &[Task]) -> usize {
    tasks
        .iter()
        .position(|t| t.name == "milk_pouring")
        .unwrap_or(0)
}

/// Build the report's files (relative path, bytes): measure (evaluation, recognition, the
/// evaluation's models), draw the paper's figures, then write the page.
pub fn build(
    tasks: &[Task],
    root: &Path,
    seed: u64,
    phmm_states: usize,
    warn: &mut dyn FnMut(String),
    progress: &crate::progress::Progress,
) -> Result<Vec<(String, Vec<u8>)>> {
    // One count for the whole report: the evaluation's steps, then the recognition, each
    // task's models, and the figures.
    let m = measure(tasks, seed, phmm_states, warn, progress)?;
    let figs = paper_figures(tasks, &m)?;
    let (html, timeline) = page::html(root, seed, &m, &figs);
    let mut files = vec![("index.html".to_string(), html.into_bytes())];
    if let Some(svg) = timeline {
        files.push((
            "figures/timeline_open_world.svg".to_string(),
            svg.into_bytes(),
        ));
    }
    for f in figs {
        files.push((format!("figures/{}.svg", f.name), f.svg.into_bytes()));
        files.push((format!("figures/{}.png", f.name), f.png));
    }
    progress.report(m.total, m.total);
    Ok(files)
}

/// What the report shows, measured: the evaluation and the open-world benchmark, the
/// recognition of Section 3.2, and the evaluation's models with each task's split.
struct Measured {
    cfg: TrainConfig,
    eval_cfg: EvalConfig,
    report: evaluate::Report,
    mixed: Vec<evaluate::mixed::MixedReport>,
    recognition: crate::analysis::recognize_run::Recognition,
    models: Vec<ActionModel>,
    splits: Vec<(Vec<usize>, Vec<usize>)>,
    /// The progress count of the whole report.
    total: u64,
}

/// Run everything the report shows (CPU), reporting progress as it goes.
fn measure(
    tasks: &[Task],
    seed: u64,
    phmm_states: usize,
    warn: &mut dyn FnMut(String),
    progress: &crate::progress::Progress,
) -> Result<Measured> {
    let cfg = TrainConfig {
        phmm_states,
        ..Default::default()
    };
    cfg.check_ref()?;
    let backend = Cpu;
    let eval_cfg = EvalConfig {
        seed,
        train: cfg.clone(),
        k: DEFAULT_TOP_K,
        ranking: extract::DEFAULT_RANKING,
        mode: evaluate::Scope::Full,
        pool: crate::extract::pool::PoolConfig::default().check()?,
        adapt: None,
    };
    // One count for the whole report: the evaluation's steps, then the recognition, each
    // task's models, and the figures.
    let eval_steps = evaluate::open_steps(tasks, &eval_cfg, &[1])?;
    let total = eval_steps + 1 + tasks.len() as u64 + 1;
    // The per-recording evaluation and the open-world benchmark (one pass of the held-out set).
    let (report, mixed) = evaluate::evaluate_open(
        &backend,
        tasks,
        &eval_cfg,
        &progress.part(0, total),
        &[1],
        warn,
        &mut |_| {},
    )?;
    let rargs = RecognizeArgs {
        seed,
        protocol: Protocol::Subsets,
        phase: PhaseMode::Uniform,
        states: cfg.psm_states,
        epsilon: cfg.epsilon,
        phmm_states,
        band: crate::analysis::dtw::DEFAULT_BAND,
    };
    let recognition = run_recognition(tasks, &rargs, &mut *warn)?;
    let mut done = eval_steps + 1;
    progress.report(done, total);
    // The evaluation's models: trained on each task's split training part.
    let mut models: Vec<ActionModel> = Vec::new();
    let mut splits = Vec::new();
    for t in tasks {
        let (tr, te) = evaluate::split(t.recordings.len(), seed, &t.name)?;
        let (ms, w) = train::train_task(t, &tr, &cfg)?;
        w.into_iter().for_each(&mut *warn);
        done += 1;
        progress.report(done, total);
        models.extend(ms);
        splits.push((tr, te));
    }
    Ok(Measured {
        cfg,
        eval_cfg,
        report,
        mixed,
        recognition,
        models,
        splits,
        total,
    })
}

/// The paper's figures (Figs. 4-6, 8, 18-20) from what was measured.
fn paper_figures(tasks: &[Task], m: &Measured) -> Result<Vec<Figure>> {
    let backend = Cpu;
    let (models, splits, rec) = (&m.models, &m.splits, &m.recognition);
    let mut figs: Vec<Figure> = Vec::new();
    // Fig. 4: PSM bars per task.
    for t in tasks {
        let panels: Vec<(String, Vec<f64>)> = models
            .iter()
            .filter(|m| m.task == t.name)
            .map(|m| (m.action.clone(), m.psm.p_event().to_vec()))
            .collect();
        figs.push(figures::render(
            &format!("fig4_psm_{}", t.name),
            &Plot::PsmBars {
                title: format!("PSM event probabilities, {} (Fig. 4)", t.name),
                panels,
            },
            (960, 300),
        )?);
    }
    // Fig. 5: event sequences of several recordings of the focus task.
    let fi = focus(tasks);
    let ft = &tasks[fi];
    let actions = ft.actions();
    let rows: Vec<(String, Vec<f64>, Vec<Segment>)> = ft
        .recordings
        .iter()
        .take(8)
        .map(|r| {
            let evs = (0..r.rec.len())
                .filter(|&k| r.rec.event[k])
                .map(|k| r.rec.t[k])
                .collect();
            let segs = actions
                .iter()
                .enumerate()
                .flat_map(|(ai, a)| r.rec.runs_of(a).into_iter().map(move |run| (ai, run)))
                .map(|(ai, run)| Segment {
                    from: r.rec.t[run.start],
                    to: r.rec.t[run.end],
                    kind: ai,
                })
                .collect();
            (r.name.clone(), evs, segs)
        })
        .collect();
    figs.push(figures::render(
        "fig5_events",
        &Plot::Events {
            title: format!(
                "Semantic events (x) and labelled actions, {} (Fig. 5)",
                ft.name
            ),
            x_label: "time (s)".into(),
            legend: actions.clone(),
            rows,
        },
        (960, 420),
    )?);
    // Fig. 6 and Fig. 8 on the focus task's first test recording.
    let test_rec = splits[fi].1[0];
    let r = &ft.recordings[test_rec];
    let task_models: Vec<&ActionModel> = models.iter().filter(|m| m.task == ft.name).collect();
    if let Some(m0) = task_models.first() {
        let spec = SearchSpec {
            psm: &m0.psm,
            min_len: m0.min_len,
            max_len: m0.max_len.min(r.rec.len()),
            k: DEFAULT_TOP_K,
        };
        let cands = backend
            .psm_search(&r.rec.event, &[spec])
            .map_err(|e| e.context(r.path.display().to_string()))?
            .remove(0);
        let truth = r.rec.runs_of(&m0.action).first().map(|x| (x.start, x.end));
        figs.push(figures::render(
            "fig6_hypotheses",
            &Plot::Hypotheses {
                title: format!(
                    "Top {} PSM windows for {}/{} over {} (Fig. 6)",
                    cands.len(),
                    m0.task,
                    m0.action,
                    r.name
                ),
                len: r.rec.len(),
                events: (0..r.rec.len()).filter(|&k| r.rec.event[k]).collect(),
                windows: cands.iter().map(|c| (c.start, c.end)).collect(),
                truth,
            },
            (960, 420),
        )?);
    }
    let method = Method::paper();
    let found = Extractor::new(task_models.iter().copied(), &backend, PoolConfig::default())?
        .run(&r.rec, &method)
        .map_err(|e| e.context(r.path.display().to_string()))?;
    let kind = |a: &str| actions.iter().position(|x| x == a).unwrap_or(0);
    let truth: Vec<Segment> = actions
        .iter()
        .enumerate()
        .flat_map(|(ai, a)| r.rec.runs_of(a).into_iter().map(move |run| (ai, run)))
        .map(|(ai, run)| Segment {
            from: r.rec.t[run.start],
            to: r.rec.t[run.end],
            kind: ai,
        })
        .collect();
    let extracted: Vec<Segment> = found
        .iter()
        .map(|d| Segment {
            from: d.start_s,
            to: d.end_s,
            kind: kind(&d.action),
        })
        .collect();
    figs.push(figures::render(
        "fig8_trajectory",
        &Plot::Trajectory {
            title: format!(
                "Trajectory of {}/{}: true vs extracted by {} (Fig. 8)",
                ft.name,
                r.name,
                method.name()
            ),
            t: r.rec.t.clone(),
            xyz: r.rec.xyz.clone(),
            legend: actions.clone(),
            truth,
            extracted,
        },
        (960, 420),
    )?);
    // Figs. 18-20.
    figs.push(figures::render(
        "fig18_psm_recognition",
        &heatmap(
            "PSM recognition, exact 3/4-subset average (Fig. 18)",
            &rec.psm,
            0.02,
            "log-likelihood",
        ),
        (960, 900),
    )?);
    let dm = distance_matrices(models)?;
    let labels: Vec<String> = models
        .iter()
        .map(|m| format!("{}/{}", m.task, m.action))
        .collect();
    let emd: Vec<Vec<f64>> = serde_json::from_value(dm["emd"].clone()).unwrap_or_default();
    let emd_m = Matrix {
        rows: labels.clone(),
        row_class: (0..labels.len()).collect(),
        columns: labels.clone(),
        values: emd.clone(),
    };
    let emd_range = figures::robust_range(&emd, 0.0);
    figs.push(figures::render(
        "fig19_emd",
        &Plot::Heatmap {
            title: "Earth Mover's distance between PSMs (Fig. 19)".into(),
            row_groups: groups(&emd_m),
            columns: labels.clone(),
            values: emd,
            range: (0.0, emd_range.1),
            low_is_warm: true,
            value_label: "EMD".into(),
        },
        (900, 760),
    )?);
    figs.push(figures::render(
        "fig20_phmm_recognition",
        &heatmap(
            "PHMM recognition of held-out trajectories, mean log-likelihood per sample (Fig. 20)",
            &rec.phmm_mean,
            0.05,
            "log-lik / sample",
        ),
        (960, 700),
    )?);

    Ok(figs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping() {
        assert_eq!(
            esc("<a href=\"x\">&</a>"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&lt;/a&gt;"
        );
    }
}
