//! `actionspot report`: one self-contained `index.html` (figures inline as SVG, no scripts, no
//! external resources) with the Section 3.1 evaluation, the recognition results of Section 3.2,
//! the model comparison of Section 3.2.1, the models' parameters and the settings used. Every
//! figure is also written as `figures/<name>.svg` and `figures/<name>.png`.

pub mod figures;
pub mod timeline;

use crate::analysis::recognize::{self, Matrix, PhaseMode, Protocol};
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
use std::fmt::Write as _;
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

fn table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::from("<table><tr>");
    for h in head {
        let _ = write!(s, "<th>{}</th>", esc(h));
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for c in r {
            let _ = write!(s, "<td>{}</td>", esc(c));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

fn f3(x: f64) -> String {
    format!("{x:.3}")
}

/// The open-world section: the detections table of every method on the mixed observation and
/// the timeline of `mixed::HEADLINE` (inline); returns the timeline's SVG.
fn open_world_section(h: &mut String, m: &evaluate::mixed::MixedReport) -> String {
    let rows: Vec<Vec<String>> = m
        .methods
        .iter()
        .map(|r| {
            let c = &r.overall;
            vec![
                r.method.clone(),
                c.hits.to_string(),
                c.false_alarms.to_string(),
                c.misses.to_string(),
                c.precision.map_or("-".into(), f3),
                f3(c.recall),
                f3(c.f1),
                f3(r.map_mean),
            ]
        })
        .collect();
    let _ = write!(
        h,
        "<h2>Open world: every task's held-out recordings end to end</h2><p>{} recordings, {} \
         samples ({:.0} s), {} true occurrences, all {} models loaded at once. Hit: same task and \
         action, one to one, IoU &gt;= 0.5; mAP: mean over actions of the average precision at \
         tIoU 0.3, 0.5, 0.7.</p>{}",
        m.recordings,
        m.samples,
        m.seconds,
        m.occurrences,
        m.timeline.len(),
        table(
            &[
                "method",
                "hits",
                "false alarms",
                "misses",
                "precision",
                "recall",
                "F1",
                "mAP"
            ],
            &rows
        )
    );
    let lanes: Vec<timeline::Lane> = m
        .timeline
        .iter()
        .map(|l| timeline::Lane {
            name: l.name.clone(),
            truth: l.truth.clone(),
            accepted: l.accepted.clone(),
            rejected: l.rejected.clone(),
        })
        .collect();
    let title = format!(
        "Timeline of the mixed observation: true occurrences, detections of method {} (solid) \
         and the per-recording `all` detections it did not keep (light)",
        evaluate::mixed::HEADLINE
    );
    let svg = timeline::svg(&title, 0.0, m.seconds, &lanes, 1200);
    let _ = writeln!(
        h,
        "<figure id=\"timeline_open_world\">{svg}<figcaption>{}</figcaption></figure>",
        esc(&title)
    );
    svg
}

/// Build the report's files (relative path, bytes).
pub fn build(
    tasks: &[Task],
    root: &Path,
    seed: u64,
    phmm_states: usize,
    warn: &mut dyn FnMut(String),
    progress: &crate::progress::Progress,
) -> Result<Vec<(String, Vec<u8>)>> {
    let cfg = TrainConfig {
        phmm_states,
        ..Default::default()
    };
    cfg.check_ref()?;
    let backend = Cpu;
    let mut eval_cfg = EvalConfig {
        seed,
        train: cfg.clone(),
        k: DEFAULT_TOP_K,
        ranking: extract::DEFAULT_RANKING,
        mode: evaluate::Mode::Full,
        pool: crate::extract::pool::PoolConfig::default(),
        progress: Default::default(),
    };
    // One count for the whole report: the evaluation's steps, then the recognition, each
    // task's models, and the figures.
    let eval_steps = evaluate::open_steps(tasks, &eval_cfg, &[1])?;
    let total = eval_steps + 1 + tasks.len() as u64 + 1;
    eval_cfg.progress = progress.part(0, total);
    // The per-recording evaluation and the open-world benchmark (one pass of the held-out set).
    let (report, mixed) =
        evaluate::evaluate_open(&backend, tasks, &eval_cfg, &[1], warn, &mut |_| {})?;
    let rargs = RecognizeArgs {
        seed,
        protocol: Protocol::Subsets,
        phase: PhaseMode::Uniform,
        states: cfg.psm_states,
        epsilon: cfg.epsilon,
        phmm_states,
        band: crate::analysis::dtw::DEFAULT_BAND,
    };
    let rec = run_recognition(tasks, &rargs, &mut *warn)?;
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
    let dm = distance_matrices(&models)?;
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

    // The page.
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>actionspot report</title><style>\
         body{{font-family:sans-serif;margin:24px;max-width:1000px;color:#222}}\
         table{{border-collapse:collapse;margin:8px 0 20px}}td,th{{border:1px solid #bbb;padding:3px 7px;font-size:13px;text-align:right}}\
         th{{background:#eee}}td:first-child{{text-align:left}}figure{{margin:16px 0}}svg{{max-width:100%;height:auto}}\
         </style></head><body>\n<h1>actionspot report</h1>\n"
    );
    let _ = write!(
        h,
        "<h2>Settings</h2>{}",
        table(
            &["setting", "value"],
            &[
                vec!["dataset".into(), root.display().to_string()],
                vec!["seed".into(), seed.to_string()],
                vec!["PSM bins Ns".into(), cfg.psm_states.to_string()],
                vec!["epsilon".into(), cfg.epsilon.to_string()],
                vec!["PHMM states".into(), phmm_states.to_string()],
                vec!["K (PSM candidates)".into(), DEFAULT_TOP_K.to_string()],
                vec!["ranking".into(), format!("{:?}", eval_cfg.ranking)],
                vec!["backend".into(), backend.name()],
            ],
        )
    );
    let mut rows = Vec::new();
    for t in &report.tasks {
        let mut row = vec![
            t.task.clone(),
            t.test_recordings.to_string(),
            t.paper_accuracy.map_or("-".into(), f3),
        ];
        for (_, m) in &t.methods {
            row.push(format!("{:.3} / {:.3}", m.accuracy, m.mean_iou));
        }
        rows.push(row);
    }
    let mut row = vec!["mean".into(), String::new(), "0.90".into()];
    for (_, m) in &report.methods {
        row.push(format!("{:.3} / {:.3}", m.accuracy, m.mean_iou));
    }
    rows.push(row);
    let mut head = vec!["task", "test", "paper"];
    head.extend(report.methods.iter().map(|(n, _)| n.as_str()));
    let _ = write!(
        h,
        "<h2>Extraction (Section 3.1)</h2><p>Eq. (18) accuracy / mean IoU per method.</p>{}",
        table(&head, &rows)
    );
    let mut rrows = Vec::new();
    for (name, m) in [
        ("PSM, exact subset average", &rec.psm),
        ("PHMM, raw log-likelihood", &rec.phmm_raw),
        ("PHMM, mean per sample", &rec.phmm_mean),
    ] {
        let c = recognize::classify(m, &rec.class_task);
        let rj = recognize::rejection(m, &rec.class_task);
        rrows.push(vec![
            name.to_string(),
            m.rows.len().to_string(),
            f3(c.accuracy),
            f3(c.within_task_accuracy),
            f3(rj.frr),
            f3(rj.system_far),
            f3(rj.mean_model_far),
        ]);
    }
    let _ = write!(
        h,
        "<h2>Recognition of presegmented actions (Section 3.2)</h2>{}<p>Thresholds: lowest \
         held-out own-action likelihood; FRR by leave-one-out over those scores; FAR: examples of \
         the other tasks presented as unknown (system: accepted by any other-task model).</p>",
        table(
            &[
                "scores",
                "examples",
                "accuracy",
                "within task",
                "FRR",
                "FAR (system)",
                "FAR (per model)"
            ],
            &rrows
        )
    );
    let timeline = mixed.first().map(|m| open_world_section(&mut h, m));
    for f in &figs {
        let _ = writeln!(
            h,
            "<figure id=\"{}\">{}<figcaption>{}</figcaption></figure>",
            esc(&f.name),
            f.svg,
            esc(&f.title)
        );
    }
    let mrows: Vec<Vec<String>> = models
        .iter()
        .map(|m| {
            vec![
                format!("{}/{}", m.task, m.action),
                m.psm.states().to_string(),
                m.psm.epsilon().to_string(),
                m.psm
                    .p_event()
                    .iter()
                    .map(|p| format!("{p:.2}"))
                    .collect::<Vec<_>>()
                    .join(" "),
                m.phmm.states().to_string(),
                format!("{}..{}", m.min_len, m.max_len),
            ]
        })
        .collect();
    let _ = write!(
        h,
        "<h2>Models (trained on each task's training split)</h2>{}",
        table(
            &["model", "Ns", "eps", "p_event", "PHMM states", "length"],
            &mrows
        )
    );
    h.push_str("</body></html>\n");
    let mut files = vec![("index.html".to_string(), h.into_bytes())];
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
    progress.report(total, total);
    Ok(files)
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
