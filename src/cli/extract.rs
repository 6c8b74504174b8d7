//! `extract`: one extraction method over one recording, through [`Extractor`].

use super::*;
use actionspot::backend::Backend;
use actionspot::data::import::units::Units;
use actionspot::data::recording::Recording;
use actionspot::error::{Error, Result};
use actionspot::extract::{Detection, Extractor, Method};
use actionspot::model;
use serde_json::json;
use std::path::{Path, PathBuf};

// The arguments of `extract`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A models directory (or one model file).
    #[arg(long)]
    pub models: PathBuf,
    /// Recordings (CSV files or directories of them). Several, a directory, or `--out`:
    /// in parallel, one JSON line per recording (docs/cli.md "Many recordings per call").
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Write the JSON lines of a batch here instead of stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// K of `--mode paper`: PSM windows rescored by the PHMM [default: 30].
    #[arg(long = "top", value_parser = ranges::count::<1, { ranges::MAX_TOP_K }>)]
    pub top: Option<usize>,
    /// PHMM ranking of `--mode paper`: raw log-likelihood (the paper) or mean per sample
    /// [default: raw].
    #[arg(long, value_enum)]
    pub ranking: Option<Ranking>,
    /// One window per model. paper: K best PSM windows rescored by the PHMM (Section 3.1);
    /// diverse: an NMS-diverse PSM pool; combined: PSM + PHMM-grid pool and the calibrated
    /// combined score [default: joint decoding when the models allow it, see above].
    #[arg(long, value_parser = ["paper", "diverse", "combined"], conflicts_with_all = ["all", "task", "open", "decode", "per_model"])]
    pub mode: Option<String>,
    /// The method by name: joint, open, all, decode (with --task), combined, diverse,
    /// paper, paper_mean, psm_only. --decode, --open, --all, --task, --per-model and
    /// --mode are its short forms.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["all", "open", "decode", "per_model", "mode"])]
    pub method: Option<String>,
    /// The best window per model by the calibrated combined score (`--mode combined`):
    /// one detection per action, for recordings of one task's demonstration.
    #[arg(long = "per-model", conflicts_with_all = ["all", "task", "open", "decode"])]
    pub per_model: bool,
    /// Every non-overlapping occurrence whose combined score passes the model's calibrated
    /// threshold (implies the combined pool).
    #[arg(long, conflicts_with = "task")]
    pub all: bool,
    /// Decode the whole observation as task TASK's actions in their trained order.
    #[arg(long)]
    pub task: Option<String>,
    /// Open world: every model's candidates judged by its verifier (calibrated with
    /// negatives, background model), competition across models for shared time.
    #[arg(long, conflicts_with_all = ["all", "task", "decode"])]
    pub open: bool,
    /// Joint decoding with every loaded model: any sequence of any task's action chains
    /// and background (needs models trained together: `train DATASET`). The default when
    /// the models allow it.
    #[arg(long, conflicts_with_all = ["all", "task"])]
    pub decode: bool,
    /// Keep only detections whose calibrated confidence (P(true occurrence), joint
    /// decoding) is at least P.
    #[arg(long = "min-confidence", value_name = "P")]
    pub min_confidence: Option<f64>,
    /// Length unit of the recordings' positions: mm converts them to metres (the unit of
    /// the shipped data and models trained on it); m runs them as they are. Without it a
    /// recording surely in millimetres is refused.
    #[arg(long, value_enum)]
    pub units: Option<actionspot::data::import::units::Units>,
    /// Write one label per sample to this CSV (`t,label`: `task.action`, or `background`).
    #[arg(long, value_name = "CSV")]
    pub frames: Option<PathBuf>,
    /// Also show the rejected best windows, marked as rejected (default: only accepted).
    #[arg(long)]
    pub candidates: bool,
    /// Score the detections against the recording's own `label` column (hits, false
    /// alarms, misses per action).
    #[arg(long)]
    pub truth: bool,
    /// Draw a timeline (one lane per action: true occurrences, accepted and rejected
    /// detections) to this SVG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub pool: PoolArgs,
    /// PSM proposals per block of starts (K per block) instead of over the whole
    /// observation: what `watch` does, so its detections are these (docs/live.md).
    #[arg(long = "psm-per-block", value_name = "K", value_parser = ranges::count::<1, { ranges::MAX_POOL }>)]
    pub psm_per_block: Option<usize>,
    /// Seconds per sample of joint decoding's gap cost [default: the recording's mean step]
    /// (`watch --period`).
    #[arg(long, value_name = "S")]
    pub period: Option<f64>,
    /// Compute backend: auto = a hardware GPU if there is one, else the CPU.
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    #[arg(long)]
    pub json: bool,
    /// Adapt to each observation before extracting (unsupervised, no labels read): a first
    /// pass, then its positions shifted onto the trained person's (estimated from the first
    /// pass's segments) and the duration priors moved to its tempo, then the method. WHAT:
    /// both (default), shift or tempo. Twice the time; docs/generalise.md has what it does
    /// for a new person.
    #[arg(long, value_name = "WHAT", num_args = 0..=1, require_equals = true, default_missing_value = "both", value_parser = ["both", "shift", "tempo"])]
    pub adapt: Option<String>,
}

/// `extract`: the method the flags name (`--method` or its short forms; None: the models'
/// best, `default_method`), the checked pool settings, then `cmd_extract`.
pub fn run(args: Args) -> Result<()> {
    let backend = actionspot::backend::select(args.backend)?;
    let Args {
        models,
        recordings,
        out,
        top,
        ranking,
        mode,
        method,
        per_model,
        all,
        task,
        open,
        decode,
        min_confidence,
        units,
        frames,
        candidates,
        truth,
        plot,
        pool,
        psm_per_block,
        period,
        json,
        adapt,
        ..
    } = args;
    let mode = mode.or(per_model.then(|| "combined".to_string()));
    // None: the best method the models support (`extract::default_method`).
    let method = match (all, task, mode) {
        (_, task, _) if method.is_some() => Some(method_named(
            method.as_deref().unwrap_or_default(),
            top,
            ranking,
            task,
        )?),
        _ if open => Some(Method::Open),
        _ if decode => Some(Method::Joint),
        (true, _, _) => Some(Method::All),
        (false, Some(task), _) => Some(Method::Decode { task }),
        (false, None, Some(mode)) => Some(method_named(&mode, top, ranking, None)?),
        (false, None, None) => None,
    };
    // A command accepts only the flags it uses.
    let paper = matches!(method, Some(Method::Paper { .. }));
    if !paper && (top.is_some() || ranking.is_some()) {
        return Err(Error::usage(format!(
            "--top and --ranking apply to --mode paper only, not to {}",
            method.as_ref().map_or("the default method", |m| m.name())
        )));
    }
    if paper && pool.given() {
        return Err(Error::usage(
            "--pool-size, --nms-iou and --pool-keep do not apply to --mode paper",
        ));
    }
    let view = crate::cli::extract::View {
        candidates,
        truth,
        plot,
        frames,
        min_confidence,
        units,
    };
    if let Some(p) = period.filter(|p| !(p.is_finite() && *p > 0.0)) {
        return Err(Error::usage(format!(
            "--period must be positive, found {p}"
        )));
    }
    cmd_extract(
        &*backend,
        &models,
        &Inputs::new(recordings, out, &models),
        method.as_ref(),
        &pool,
        &crate::cli::extract::Stream {
            psm_per_block,
            period,
        },
        &view,
        json,
        adapt
            .map(|w| actionspot::extract::AdaptOptions::named(&w))
            .transpose()?,
    )
}

/// `--method NAME` as a [`Method`] (`Method::from_name`, the parser Python shares), with the
/// flags that qualify it: `--top` and `--ranking` for the paper's, `--task` for decode and
/// for nothing else.
pub(crate) fn method_named(
    name: &str,
    top: Option<usize>,
    ranking: Option<Ranking>,
    task: Option<String>,
) -> Result<Method> {
    let mut method = Method::from_name(name, top.unwrap_or(DEFAULT_TOP_K), task.as_deref())?;
    if let (Method::Paper { ranking: r, .. }, Some(given)) = (&mut method, ranking) {
        *r = given;
    }
    if task.is_some() && !matches!(method, Method::Decode { .. }) {
        return Err(Error::usage(format!(
            "--task applies to --method decode only, not to {}",
            method.name()
        )));
    }
    Ok(method)
}

/// What a stream cannot know that `extract` can be told, to give `watch`'s answer.
pub struct Stream {
    pub psm_per_block: Option<usize>,
    pub period: Option<f64>,
}

/// What `extract` reads and shows besides the accepted detections.
pub struct View {
    /// The rejected best windows too, marked as rejected.
    pub candidates: bool,
    /// Hits, false alarms and misses against the file's own labels.
    pub truth: bool,
    /// Timeline SVG to write.
    pub plot: Option<PathBuf>,
    /// One label per sample (CSV `t,label`) to write.
    pub frames: Option<PathBuf>,
    /// Keep only detections of at least this confidence (joint decoding).
    pub min_confidence: Option<f64>,
    /// The recording's length unit (`--units`); None: metres, refused when surely not.
    pub units: Option<Units>,
}

/// The method `extract` runs: the one named, else `extract::default_method` with a one-line
/// note on stderr saying which and why.
fn choose(method: Option<&Method>, models: &[&model::ActionModel]) -> Method {
    if let Some(m) = method {
        return m.clone();
    }
    let (m, why) = actionspot::extract::default_method(models);
    match why {
        None => warn(format!(
            "note: method {}: joint decoding with all {} loaded models (trained together with open-world calibration); --per-model for the best window per model instead",
            m.name(),
            models.len()
        )),
        Some(why) => warn(format!(
            "note: method {}, the best window per model: no joint decoding because {why}",
            m.name()
        )),
    }
    m
}

#[allow(clippy::too_many_arguments)]
pub(super) fn cmd_extract(
    backend: &dyn Backend,
    models: &Path,
    inputs: &Inputs,
    method: Option<&Method>,
    pool: &PoolArgs,
    stream: &Stream,
    view: &View,
    json: bool,
    adapt: Option<actionspot::extract::AdaptOptions>,
) -> Result<()> {
    if let Some(plot) = &view.plot {
        inputs.check_output(plot, "--plot")?;
    }
    if let Some(frames) = &view.frames {
        inputs.check_output(frames, "--frames")?;
    }
    let models = model::load_all_with(models, &mut warn)?;
    let method = &choose(method, &models.iter().collect::<Vec<_>>());
    if let Some(p) = view.min_confidence {
        if !(0.0..=1.0).contains(&p) {
            return Err(Error::usage(format!(
                "--min-confidence must lie in [0, 1], found {p}"
            )));
        }
        if *method != Method::Joint {
            return Err(Error::usage(format!(
                "--min-confidence applies to joint decoding (--decode, the default for models trained together), not to {}",
                method.name()
            )));
        }
        if let Some(m) = models.iter().find(|m| {
            m.calibration
                .as_ref()
                .and_then(|c| c.open_world.as_ref())
                .is_some_and(|o| o.confidence.is_none())
        }) {
            return Err(Error::usage(format!(
                "--min-confidence: model {}/{} was calibrated without confidences (retrain: `actionspot train DATASET --out DIR --force`)",
                m.task, m.action
            )));
        }
    }
    let pool_config = || -> Result<actionspot::extract::pool::PoolConfig> {
        Ok(actionspot::extract::pool::PoolConfig {
            psm_per_block: stream.psm_per_block,
            ..pool.config()?
        })
    };
    let Some(recording) = inputs.single() else {
        if view.plot.is_some() || view.frames.is_some() {
            return Err(Error::usage(
                "--plot and --frames write one recording's file: give one recording file and no --out",
            ));
        }
        let extractor = Extractor::new(&models, backend, pool_config()?)?
            .with_period(stream.period)
            .with_adapt(adapt);
        return inputs.run_batch("extract", &|path| {
            let (rec, found) = extract_one(&extractor, path, method, view)?;
            let names = names_of(&extractor);
            let mut v = json!({
                "method": method.name(),
                "actions": found.iter().filter(|d| d.accepted || view.candidates).collect::<Vec<_>>(),
            });
            if view.truth {
                let (rows, total) = truth_of(path, &rec, &names, &found)?;
                v["truth"] = json!({ "actions": rows, "total": total });
            }
            Ok(v)
        });
    };
    // One recording: a bar per block of the observation while it is scored.
    let bar = progress(0, "extract");
    let extractor = Extractor::new(&models, backend, pool_config()?)?
        .with_period(stream.period)
        .with_progress(hook(&bar))
        .with_adapt(adapt);
    let result = extract_one(&extractor, recording, method, view);
    bar.finish_and_clear();
    let (rec, found) = result?;
    let names = names_of(&extractor);
    if let Some(path) = &view.plot {
        let svg = timeline_svg(&rec, recording, method, &names, &found);
        actionspot::fsutil::write_atomic(path, svg.as_bytes())?;
    }
    let detections: Vec<&actionspot::extract::Detection> = found
        .iter()
        .filter(|d| d.accepted || view.candidates)
        .collect();
    if let Some(path) = &view.frames {
        let mut csv = String::with_capacity(rec.len() * 24);
        csv.push_str("t,label\n");
        let labels: Vec<String> = names
            .iter()
            .map(|(t, a)| actionspot::data::mixed::label(t, a))
            .collect();
        for (k, c) in actionspot::extract::labels_per_frame(&found, rec.len())
            .into_iter()
            .enumerate()
        {
            let l = c.map_or(actionspot::metrics::BACKGROUND, |c| labels[c].as_str());
            csv.push_str(&format!("{},{l}\n", rec.t[k]));
        }
        actionspot::fsutil::write_atomic(path, csv.as_bytes())?;
    }
    let truth = if view.truth {
        Some(truth_of(recording, &rec, &names, &found)?)
    } else {
        None
    };
    if json {
        let mut v = json!({ "method": method.name(), "actions": detections });
        if let Some((rows, total)) = &truth {
            v["truth"] = json!({ "actions": rows, "total": total });
        }
        print_json(&v);
        return Ok(());
    }
    if detections.is_empty() {
        println!(
            "no accepted detection ({} models, method {}){}",
            names.len(),
            method.name(),
            if view.candidates {
                ""
            } else {
                "; --candidates shows the rejected best windows"
            }
        );
    } else {
        print_detections(&detections, view.candidates);
    }
    if let Some((rows, total)) = &truth {
        println!();
        println!("Against the file's labels (hit: same action, one to one, IoU >= 0.5; accepted detections):");
        println!(
            "{:<16} {:<10} {:<22} {:>5} {:>5} {:>6} {:>7}",
            "task", "action", "label", "true", "hits", "false", "misses"
        );
        for r in rows {
            println!(
                "{:<16} {:<10} {:<22} {:>5} {:>5} {:>6} {:>7}",
                r.task,
                r.action,
                r.label,
                r.occurrences,
                r.counts.hits,
                r.counts.false_alarms,
                r.counts.misses
            );
        }
        let p = total
            .precision
            .map_or("-".to_string(), |p| format!("{p:.3}"));
        println!(
            "total: {} hits, {} false alarms, {} misses; precision {p}, recall {:.3}, F1 {:.3}",
            total.hits, total.false_alarms, total.misses, total.recall, total.f1
        );
    }
    Ok(())
}

/// Load one recording, warn where it looks unlike the models' training data, extract.
fn extract_one(
    extractor: &Extractor,
    recording: &Path,
    method: &Method,
    view: &View,
) -> Result<(Recording, Vec<Detection>)> {
    let mut rec = load_recording(recording)?;
    if view.truth && !rec.has_labels() {
        return Err(Error::input(
            recording,
            "--truth needs a `label` column with at least one labelled sample",
        ));
    }
    let name = recording.display().to_string();
    match view.units {
        Some(u) => actionspot::extract::sanity::to_metres(&mut rec, u),
        None => actionspot::extract::sanity::check_units(recording, &rec, extractor.models())?,
    }
    actionspot::extract::sanity::warnings(&name, &rec, extractor.models(), None)
        .into_iter()
        .for_each(warn);
    let mut found = extractor
        .run(&rec, method)
        .map_err(|e| e.context(name.clone()))?;
    if let Some(p) = view.min_confidence {
        found.retain(|d| d.confidence.is_some_and(|c| c >= p));
    }
    Ok((rec, found))
}

fn names_of(extractor: &Extractor) -> Vec<(String, String)> {
    extractor
        .models()
        .iter()
        .map(|m| (m.task.clone(), m.action.clone()))
        .collect()
}

/// The accepted detections scored against the recording's own labels (`--truth`).
fn truth_of(
    path: &Path,
    rec: &Recording,
    names: &[(String, String)],
    found: &[Detection],
) -> Result<(
    Vec<actionspot::evaluate::truth::ActionTruth>,
    actionspot::evaluate::mixed::Counts,
)> {
    let own = actionspot::evaluate::truth::own_task(path, rec, names)
        .map_err(|e| Error::input(path, format!("--truth: {e}")))?;
    Ok(actionspot::evaluate::truth::score_accepted(
        rec,
        names,
        own.as_deref(),
        found,
    ))
}

/// The timeline of `extract --plot`: one lane per model, truth from the file's labels.
fn timeline_svg(
    rec: &actionspot::data::recording::Recording,
    path: &Path,
    method: &Method,
    names: &[(String, String)],
    found: &[actionspot::extract::Detection],
) -> String {
    use actionspot::report::timeline::{svg, Lane};
    let lanes: Vec<Lane> = names
        .iter()
        .enumerate()
        .map(|(i, (task, action))| {
            let label = actionspot::data::mixed::find_label(rec, task, action);
            let secs = |a: usize, b: usize| (rec.t[a], rec.t[b]);
            let mine = found.iter().filter(|d| d.model == i);
            Lane {
                name: format!("{task}/{action}"),
                truth: rec
                    .runs_of(&label)
                    .iter()
                    .map(|r| secs(r.start, r.end))
                    .collect(),
                accepted: mine
                    .clone()
                    .filter(|d| d.accepted)
                    .map(|d| secs(d.start, d.end))
                    .collect(),
                rejected: mine
                    .filter(|d| !d.accepted)
                    .map(|d| secs(d.start, d.end))
                    .collect(),
            }
        })
        .collect();
    let (t0, t1) = (rec.t[0], rec.t[rec.len() - 1]);
    svg(
        &format!("{} (method {})", path.display(), method.name()),
        t0,
        t1,
        &lanes,
        1200,
    )
}

fn print_detections(detections: &[&actionspot::extract::Detection], candidates: bool) {
    let confident = detections.iter().any(|d| d.confidence.is_some());
    println!(
        "{:<16} {:<10} {:>8} {:>8} {:>9} {:>9} {:>10} {:>14} {:>10} {:>10} {:>9}{}{}",
        "task",
        "action",
        "start",
        "end",
        "start_s",
        "end_s",
        "psm",
        "phmm",
        "phmm/n",
        "score",
        "margin",
        if confident { "  confidence" } else { "" },
        if candidates { "  status" } else { "" }
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    for d in detections {
        println!(
            "{:<16} {:<10} {:>8} {:>8} {:>9.3} {:>9.3} {:>10.4} {:>14.3} {:>10.4} {:>10} {:>9}{}{}",
            d.task,
            d.action,
            d.start,
            d.end,
            d.start_s,
            d.end_s,
            d.psm_score,
            d.phmm_score,
            d.phmm_mean,
            opt(d.score),
            opt(d.margin),
            match (confident, d.confidence) {
                (false, _) => String::new(),
                (true, c) => format!("  {:>10}", c.map_or("-".to_string(), |c| format!("{c:.3}"))),
            },
            match (candidates, d.accepted) {
                (false, _) => "",
                (true, true) => "  accepted",
                (true, false) => "  rejected",
            }
        );
    }
}
