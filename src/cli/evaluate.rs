//! `evaluate`: the split evaluation and its table.

use super::*;
use actionspot::backend::Backend;
use actionspot::data::dataset;
use actionspot::error::Result;
use actionspot::evaluate::{self, cross, EvalConfig};
use std::path::PathBuf;

// The arguments of `evaluate`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(default_value = "data")]
    pub dataset: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    #[arg(long = "top", default_value_t = DEFAULT_TOP_K, value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
    pub top: usize,
    /// Ranking of the paper protocol's headline (both are always reported).
    #[arg(long, value_enum, default_value_t = actionspot::extract::DEFAULT_RANKING)]
    pub ranking: Ranking,
    /// paper: the paper's protocol exactly and its baselines; full: also every extraction
    /// mode of actionspot (pools, combined score, occurrences, task decoding).
    #[arg(long, value_enum, default_value_t = actionspot::evaluate::Scope::Full)]
    pub mode: actionspot::evaluate::Scope,
    #[command(flatten)]
    pub params: TrainArgs,
    /// Open-world benchmark: also the observation repeating the held-out set 3 times
    /// (the one-pass observation is always evaluated in full mode).
    #[arg(long)]
    pub mixed: bool,
    /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    /// Cross-dataset: train on every recording of this dataset (with --test; DATASET is
    /// then unused).
    #[arg(long, requires = "test_set")]
    pub train: Option<PathBuf>,
    /// Cross-dataset: test on every recording of this dataset, task by task name.
    #[arg(long = "test", id = "test_set", requires = "train")]
    pub test: Option<PathBuf>,
    /// Per subject (recording names `subject_<N>_...`): train on the other subjects, test
    /// on this one; also the within-subject split of each subject.
    #[arg(long, conflicts_with = "train")]
    pub leave_subject_out: bool,
    /// Adapt to each test recording and mixed observation (`extract --adapt[=WHAT]`: both,
    /// shift or tempo): a first pass, the positions shifted and the duration priors moved,
    /// a second pass.
    #[arg(long, value_name = "WHAT", num_args = 0..=1, require_equals = true, default_missing_value = "both", value_parser = ["both", "shift", "tempo"])]
    pub adapt: Option<String>,
    #[arg(long)]
    pub json: bool,
}

/// `evaluate`: the arguments checked and turned into the library's types, then the command.
pub fn run(args: Args) -> Result<()> {
    let backend = actionspot::backend::select(args.backend)?;
    let Args {
        dataset,
        seed,
        top,
        ranking,
        mode,
        params,
        mixed,
        train,
        test,
        leave_subject_out,
        json,
        adapt,
        ..
    } = args;
    check_top(top)?;
    // A command accepts only the flags it uses: the paper's protocol has no pools.
    if mode == actionspot::evaluate::Scope::Paper && params.pool.given() {
        return Err(Error::usage(
            "--pool-size, --nms-iou and --pool-keep do not apply to --mode paper",
        ));
    }
    let cfg = EvalConfig {
        seed,
        train: params.config()?,
        k: top,
        ranking,
        mode,
        pool: params.pool.checked()?,
        adapt: adapt
            .map(|w| actionspot::extract::AdaptOptions::named(&w))
            .transpose()?,
    };
    let repeats: &[usize] = if mixed { &[1, 3] } else { &[1] };
    let what = match (train, test) {
        (Some(a), Some(b)) => What::Cross(a, b),
        _ if leave_subject_out => What::LeaveSubjectOut(dataset),
        _ => What::Split(dataset),
    };
    cmd_evaluate(&*backend, &what, &cfg, repeats, json)
}

/// What `evaluate` measures.
pub(super) enum What {
    /// The seeded split of each task of one dataset.
    Split(PathBuf),
    /// Train on one dataset, test on another (`--train A --test B`).
    Cross(PathBuf, PathBuf),
    /// Leave one subject out (`--leave-subject-out`).
    LeaveSubjectOut(PathBuf),
}

pub(super) fn cmd_evaluate(
    backend: &dyn Backend,
    what: &What,
    cfg: &EvalConfig,
    repeats: &[usize],
    json: bool,
) -> Result<()> {
    let (root, test_root) = match what {
        What::Split(r) | What::LeaveSubjectOut(r) => (r, None),
        What::Cross(a, b) => (a, Some(b)),
    };
    let tasks = dataset::load(root, None, &mut warn)?;
    let test_tasks = match test_root {
        Some(b) => Some(dataset::load(b, None, &mut warn)?),
        None => None,
    };
    // Per recording of each task (the library reports them), the task's name as the message.
    let bar = progress(0, "evaluate");
    let steps = &hook(&bar);
    let mut w = |w: String| bar.suspend(|| warn(w));
    let mut p = |name: &str| bar.set_message(name.to_string());
    match (what, &test_tasks) {
        (What::Cross(a, b), Some(test)) => {
            let (report, mixed) =
                cross::cross_dataset(backend, &tasks, test, cfg, steps, repeats, &mut w, &mut p)?;
            bar.finish_and_clear();
            if json {
                let mut v = serde_json::to_value(&report).unwrap_or_default();
                v["mixed"] = serde_json::to_value(&mixed).unwrap_or_default();
                print_json(&v);
                return Ok(());
            }
            println!(
                "Cross-dataset: trained on every recording of {}, tested on every recording of {}",
                a.display(),
                b.display()
            );
            print_report(&report);
            for m in &mixed {
                println!();
                print_mixed(m);
            }
        }
        (What::LeaveSubjectOut(_), _) => {
            let report =
                cross::leave_subject_out(backend, &tasks, cfg, steps, repeats, &mut w, &mut p)?;
            bar.finish_and_clear();
            if json {
                print_json(&serde_json::to_value(&report).unwrap_or_default());
                return Ok(());
            }
            println!("Held out: each subject tested with models trained on the other subjects");
            print_report(&report.held_out);
            println!();
            println!("Within subject: the seeded split of each subject's own recordings");
            print_report(&report.within);
            for o in &report.open_world {
                for m in &o.mixed {
                    println!();
                    println!(
                        "Subject {} held out: models trained and calibrated on the other subjects",
                        o.subject
                    );
                    print_mixed(m);
                }
            }
        }
        _ => {
            let (report, mixed) =
                evaluate::evaluate_open(backend, &tasks, cfg, steps, repeats, &mut w, &mut p)?;
            bar.finish_and_clear();
            if json {
                let mut v = serde_json::to_value(&report).unwrap_or_default();
                v["mixed"] = serde_json::to_value(&mixed).unwrap_or_default();
                print_json(&v);
                return Ok(());
            }
            print_report(&report);
            for m in &mixed {
                println!();
                print_mixed(m);
            }
        }
    }
    Ok(())
}

pub(super) fn print_mixed(r: &evaluate::mixed::MixedReport) {
    use evaluate::mixed::{MIXED_METHODS, TIOU};
    println!(
        "Open world: the held-out recordings of every task end to end{} ({} recordings, {} samples, {:.0} s, {} true occurrences), all models loaded at once.",
        if r.repeats > 1 { format!(", {} times in different orders", r.repeats) } else { String::new() },
        r.recordings,
        r.samples,
        r.seconds,
        r.occurrences
    );
    println!("Hit: same task and action, one to one, IoU >= 0.5. mAP: average precision per action over the ranked detections, mean over actions.");
    let mut head = format!(
        "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7} {:>6}",
        "method", "hits", "false", "misses", "precision", "recall", "F1"
    );
    for t in TIOU {
        head.push_str(&format!(" {:>7}", format!("mAP@{t}")));
    }
    head.push_str(&format!(" {:>7}", "mAP"));
    println!("{head}");
    for m in &r.methods {
        let c = &m.overall;
        let p = c.precision.map_or("-".to_string(), |p| format!("{p:.3}"));
        let mut line = format!(
            "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7.3} {:>6.3}",
            m.method, c.hits, c.false_alarms, c.misses, p, c.recall, c.f1
        );
        for v in &m.map {
            line.push_str(&format!(" {v:>7.3}"));
        }
        line.push_str(&format!(" {:>7.3}", m.map_mean));
        println!("{line}");
    }
    println!();
    println!("Frame-wise (one label per sample, background included; segments of equal labels): frame accuracy, segmental edit score, F1@{{10,25,50}}:");
    println!(
        "{:<14} {:>9} {:>6} {:>6} {:>6} {:>6}",
        "method", "frame_acc", "edit", "F1@10", "F1@25", "F1@50"
    );
    for m in &r.methods {
        let g = &m.segmentation;
        println!(
            "{:<14} {:>9.3} {:>6.3} {:>6.3} {:>6.3} {:>6.3}",
            m.method, g.frame_accuracy, g.edit, g.f1[0], g.f1[1], g.f1[2]
        );
    }
    if let Some(c) = &r.confidence {
        println!();
        println!(
            "Joint decoding's confidence, held out: {} detections, mean confidence {:.3}, precision {:.3}, expected calibration error {:.3} ({} bins)",
            c.detections,
            c.mean_confidence,
            c.precision,
            c.ece,
            actionspot::metrics::ECE_BINS
        );
    }
    println!();
    println!(
        "F1 per task (hits/false alarms/misses; false alarms inside other tasks' recordings):"
    );
    let tasks: Vec<&String> = r
        .methods
        .first()
        .map_or(Vec::new(), |m| m.tasks.iter().map(|t| &t.0).collect());
    let mut head = format!("{:<14}", "method");
    for t in &tasks {
        head.push_str(&format!(" {:>20}", t));
    }
    println!("{head}");
    for m in &r.methods {
        let mut line = format!("{:<14}", m.method);
        for ((_, c), (_, f)) in m.tasks.iter().zip(&m.foreign_false_alarms) {
            line.push_str(&format!(
                " {:>20}",
                format!(
                    "{:.2} {}/{}/{} ({f})",
                    c.f1, c.hits, c.false_alarms, c.misses
                )
            ));
        }
        println!("{line}");
    }
    println!();
    println!(
        "Open-world calibration (training candidates only): positives, negatives, acceptance level, F1"
    );
    for c in &r.calibration {
        println!(
            "  {:<34} {:>4} {:>6} {:>6.3} {:>6.3}",
            c.label, c.positives, c.negatives, c.accept, c.train_f1
        );
    }
    if let Some(c) = r.calibration.first() {
        let jump = c.jump_cost.map_or("never".to_string(), |j| format!("{j}"));
        println!(
            "Joint decoding's switch cost {}, other transitions +{jump}, chain bonus {}, gap cost {} per second, {} windows kept per block (F1 {:.3} on the training observation)",
            c.switch_cost, c.chain_bonus, c.gap_cost, c.joint_keep, c.joint_train_f1
        );
    }
    println!();
    for (name, what) in MIXED_METHODS {
        if r.methods.iter().any(|m| m.method == name) {
            println!("{name:<14} {what}");
        }
    }
}

pub(super) fn print_report(r: &evaluate::Report) {
    println!(
        "Extraction on {} tasks, seed {}, K = {} (mode {:?}; headline: {})",
        r.tasks.len(),
        r.seed,
        r.k,
        r.mode,
        r.headline
    );
    println!("Eq. (18) accuracy / mean IoU of the extracted segments, per method and task:");
    println!();
    let mut head = format!("{:<14}", "method");
    for t in &r.tasks {
        head.push_str(&format!(" {:>14}", t.task));
    }
    head.push_str(&format!(" {:>14}", "mean"));
    println!("{head}");
    let mut paper = format!("{:<14}", "paper (Eq.18)");
    for t in &r.tasks {
        let p = t
            .paper_accuracy
            .map_or("-".to_string(), |p| format!("{p:.2}"));
        paper.push_str(&format!(" {p:>14}"));
    }
    let known: Vec<f64> = r.tasks.iter().filter_map(|t| t.paper_accuracy).collect();
    let pm = if known.is_empty() {
        "-".to_string()
    } else {
        format!("{:.2}", known.iter().sum::<f64>() / known.len() as f64)
    };
    paper.push_str(&format!(" {pm:>14}"));
    println!("{paper}");
    for (i, (name, overall)) in r.methods.iter().enumerate() {
        let mut line = format!("{name:<14}");
        for t in &r.tasks {
            let m = &t.methods[i].1;
            line.push_str(&format!(" {:>8.3}/{:.3}", m.accuracy, m.mean_iou));
        }
        line.push_str(&format!(
            " {:>8.3}/{:.3}",
            overall.accuracy, overall.mean_iou
        ));
        println!("{line}");
    }
    println!();
    println!("Detections over all test recordings (hit: IoU >= 0.5 with a true occurrence):");
    println!(
        "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7}",
        "method", "hits", "false", "misses", "precision", "recall"
    );
    for (name, m) in &r.methods {
        let p = m.precision.map_or("-".to_string(), |p| format!("{p:.3}"));
        println!(
            "{:<14} {:>6} {:>7} {:>7} {:>10} {:>7.3}",
            name, m.hits, m.false_alarms, m.misses, p, m.recall
        );
    }
    println!();
    for (name, what) in evaluate::METHODS {
        if r.methods.iter().any(|(n, _)| n == name) {
            println!("{name:<14} {what}");
        }
    }
}
