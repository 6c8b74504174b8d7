//! `import kit-bimacs`: the importer streams into the dataset directory; this prints its
//! summary (the library prints nothing).

use super::*;
use actionspot::data::import::kit_source::{import_to_dir, ImportOptions, ImportSummary};
use actionspot::error::Result;
use std::path::Path;

// The arguments of `import`; the command's doc comment (its `--help`) is on `Command`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(value_enum)]
    pub format: ImportFormat,
    /// The source tree (for kit-bimacs: the folder holding *derived_data and *ground_truth).
    pub src: PathBuf,
    /// Output dataset directory.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = actionspot::data::import::kit::HandChoice::Both)]
    pub hand: actionspot::data::import::kit::HandChoice,
    /// Frame rate: t = frame / fps (the motion-capture sample is about 60 Hz; the ZED sample
    /// does not state its rate).
    #[arg(long, default_value_t = 60.0)]
    pub fps: f64,
    /// Coordinate units of the source: auto (decided from box sizes), mm or m.
    #[arg(long, default_value = "auto")]
    pub units: actionspot::data::import::units::UnitsChoice,
    /// Semantic events: touch (box-centre distances), relations (the source's
    /// spatial_relations files, debounced) or both.
    #[arg(long, default_value = "touch")]
    pub events: actionspot::data::import::kit_source::EventSource,
    /// Relation names that make relation events (comma-separated).
    #[arg(long, default_value = "moving together", value_delimiter = ',')]
    pub relations: Vec<String>,
    /// Event channels: none (only `event`) or objects (also one `event:<class>` column per
    /// object class, which object's touching changed; needs --events touch).
    #[arg(long, value_enum, default_value_t = ChannelChoice::None)]
    pub channels: ChannelChoice,
    /// Touch rule: ON,OFF in millimetres (start below ON, stop above OFF), optionally ,FRAMES
    /// (a change counts once the new state has held that many frames); or adaptive (per take
    /// and hand-object pair, thresholds from the pair's own grasp distance, 15 frames; see
    /// docs/kit.md).
    #[arg(long, default_value = "140,150")]
    pub touch: String,
    /// What x, y, z are: absolute (the hand's box centre), object (hand minus the nearest
    /// object that is not a hand, the object held until another has been nearest for 15
    /// frames) or other-hand (hand minus the other hand); metres in every case (see
    /// docs/kit.md).
    #[arg(long, value_enum, default_value_t = actionspot::data::import::kit::Position::default())]
    pub position: actionspot::data::import::kit::Position,
    /// Replace OUT if it exists.
    #[arg(long)]
    pub force: bool,
    #[arg(long)]
    pub json: bool,
}

/// `import`: the options checked and turned into the importer's, then the import.
pub fn run(args: Args) -> Result<()> {
    let Args {
        format: ImportFormat::KitBimacs,
        src,
        out,
        hand,
        fps,
        units,
        events,
        relations,
        channels,
        touch,
        position,
        force,
        json,
    } = args;
    let opts = actionspot::data::import::kit_source::ImportOptions {
        hands: hand,
        fps,
        rule: parse_touch(&touch)?,
        units,
        events,
        relations,
        channels: channels == ChannelChoice::Objects,
        position,
    };
    import::cmd_import(&src, &out, &opts, force, json)
}

pub(super) fn cmd_import(
    src: &Path,
    out: &Path,
    opts: &ImportOptions,
    force: bool,
    json: bool,
) -> Result<()> {
    // Per take (a recording per hand): the library reports after each.
    let bar = super::progress(0, "import");
    let steps = super::hook(&bar);
    let summary = import_to_dir(src, out, opts, force, &steps, &mut |w| {
        bar.suspend(|| warn(w))
    });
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
fn print_rates(rates: &[actionspot::data::import::kit_source::EventRate]) {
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
