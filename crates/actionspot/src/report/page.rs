//! The report's page: one self-contained HTML document from what `build` measured and drew.

use super::figures::Figure;
use super::timeline;
use super::{esc, Measured};
use crate::analysis::recognize;
use crate::backend::search::DEFAULT_TOP_K;
use crate::backend::Backend;
use crate::evaluate;
use std::fmt::Write as _;
use std::path::Path;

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

/// The page, and the open-world timeline's SVG (also written as its own file).
pub(super) fn html(
    root: &Path,
    seed: u64,
    m: &Measured,
    figs: &[Figure],
) -> (String, Option<String>) {
    let (cfg, eval_cfg, report, mixed, rec, models) = (
        &m.cfg,
        &m.eval_cfg,
        &m.report,
        &m.mixed,
        &m.recognition,
        &m.models,
    );
    let backend = crate::backend::cpu::Cpu;
    let phmm_states = cfg.phmm_states;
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
    for f in figs {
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
    (h, timeline)
}
