//! `import kit-bimacs`: the importer streams into the dataset directory; this prints its
//! summary (the library prints nothing).

use super::{print_json, warn};
use crate::data::import::kit_source::{import_to_dir, ImportOptions, ImportSummary};
use crate::error::Result;
use std::path::Path;

pub(super) fn cmd_import(
    src: &Path,
    out: &Path,
    opts: &ImportOptions,
    force: bool,
    json: bool,
) -> Result<()> {
    // Per take (a recording per hand): the library reports after each.
    let bar = super::progress(0, "import");
    let opts = &ImportOptions {
        progress: super::hook(&bar),
        ..opts.clone()
    };
    let summary = import_to_dir(src, out, opts, force, &mut |w| bar.suspend(|| warn(w)));
    bar.finish_and_clear();
    let summary = summary?;
    let rates = summary.event_rates(opts.fps);
    if json {
        let mut v = serde_json::to_value(&summary).unwrap_or_default();
        v["out"] = serde_json::Value::String(out.display().to_string());
        v["event_rates"] = serde_json::to_value(&rates).unwrap_or_default();
        print_json(&v);
        return Ok(());
    }
    print_summary(&summary);
    print_rates(&rates);
    eprintln!(
        "wrote {} recordings to {} (coordinates read as {})",
        summary.recordings.len(),
        out.display(),
        units_line(&summary)
    );
    Ok(())
}

fn units_line(s: &ImportSummary) -> String {
    let names: Vec<&str> = s.units.iter().map(|u| u.name()).collect();
    let from = s.recordings.first().map_or("data", |r| r.units_from);
    let median = s.recordings.first().map_or(f64::NAN, |r| r.median_box);
    if from == "data" {
        format!(
            "{}, decided from the box sizes: median box side {median:.3} in the first take; \
             --units overrides",
            names.join(" and ")
        )
    } else {
        format!("{}, from --units", names.join(" and "))
    }
}

/// Events per second per person and hand: a person whose rate differs several-fold from the
/// training person's will not match the models' event timing.
fn print_rates(rates: &[crate::data::import::kit_source::EventRate]) {
    println!();
    println!(
        "{:<34} {:<12} {:>5} {:>8} {:>7} {:>10}",
        "task", "subject", "takes", "samples", "events", "events/s"
    );
    for r in rates {
        println!(
            "{:<34} {:<12} {:>5} {:>8} {:>7} {:>10.3}",
            r.task, r.subject, r.takes, r.samples, r.events, r.per_second
        );
    }
}

fn print_summary(s: &ImportSummary) {
    // The channels column only when there are channels: the default table is as before.
    let with = s.recordings.iter().any(|r| !r.channels.is_empty());
    let tail = |c: String| if with { format!(" {c}") } else { String::new() };
    println!(
        "{:<34} {:<20} {:>7} {:>7} {:>6} {:>6} {:>9} {:>8} {:>5}{}",
        "task",
        "recording",
        "samples",
        "events",
        "touch",
        "track",
        "relations",
        "labelled",
        "units",
        tail("channels".into())
    );
    for r in &s.recordings {
        println!(
            "{:<34} {:<20} {:>7} {:>7} {:>6} {:>6} {:>9} {:>8} {:>5}{}",
            r.task,
            r.recording,
            r.samples,
            r.events,
            r.touch_events,
            r.track_events,
            r.relation_events,
            r.labelled_samples,
            r.units.name(),
            tail(r.channels.join(","))
        );
    }
}
