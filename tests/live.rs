//! Live extraction (`extract::live`): after the whole stream, the detections equal offline
//! extraction's of the same observation, window for window and bit for bit, whatever the
//! chunking; a detection reported final is in the offline answer of every longer observation;
//! a defective chunk is refused whole and the stream goes on.

use actionspot::backend::cpu::Cpu;
use actionspot::data::recording::Recording;
use actionspot::extract::live::{Final, LiveExtractor};
use actionspot::extract::pool::{grid_stride, PoolConfig, PSM_PER_BLOCK};
use actionspot::extract::{Detection, Extractor, Method};
use actionspot::model::ActionModel;
use proptest::prelude::*;
use std::sync::OnceLock;

mod common;

struct Fixture {
    models: Vec<ActionModel>,
    obs: Recording,
    dir: tempfile::TempDir,
}

/// Models of two tasks trained together (open-world calibration), and their recordings end to
/// end: about 6,000 samples, 24 blocks of 256 starts.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let data = common::small_dataset(
            dir.path(),
            "data",
            3,
            &["milk_pouring", "peg_in_hole"],
            usize::MAX,
        );
        let models = dir.path().join("models");
        common::ok(&[
            "train",
            data.to_str().unwrap(),
            "--out",
            models.to_str().unwrap(),
            "--phmm-states",
            "12",
        ]);
        let mut recs = Vec::new();
        for task in ["milk_pouring", "peg_in_hole"] {
            let mut files: Vec<_> = std::fs::read_dir(data.join(task))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            files.sort();
            for f in files.iter().take(4) {
                recs.push((task, Recording::load(f).unwrap()));
            }
        }
        let parts: Vec<(&str, usize, &Recording)> = recs
            .iter()
            .enumerate()
            .map(|(i, (t, r))| (*t, i, r))
            .collect();
        let (obs, _) = actionspot::data::mixed::build(&parts, 1, 7).unwrap();
        Fixture {
            models: actionspot::model::load_all(&models).unwrap(),
            obs,
            dir,
        }
    })
}

/// Small blocks, so the observation has many and the stream decides often.
fn config() -> PoolConfig {
    PoolConfig {
        block_starts: 256,
        psm_per_block: Some(PSM_PER_BLOCK),
        ..Default::default()
    }
}

fn methods() -> Vec<Method> {
    vec![
        Method::All,
        Method::Decode {
            task: "milk_pouring".into(),
        },
        Method::Open,
        Method::Joint,
    ]
}

fn period(rec: &Recording) -> f64 {
    actionspot::extract::openworld::seconds_per_sample(rec)
}

fn offline(f: &Fixture, rec: &Recording, m: &Method) -> Vec<Detection> {
    let ex = Extractor::new(&f.models, &Cpu, config())
        .unwrap()
        .with_period(Some(period(&f.obs)));
    let mut v = ex.run(rec, m).unwrap();
    v.sort_by_key(|d| (d.model, d.start));
    v
}

fn stream(f: &Fixture, m: &Method, sizes: &[usize]) -> Vec<Final> {
    let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
    let mut s = LiveExtractor::new(ex, m.clone(), period(&f.obs)).unwrap();
    let rec = &f.obs;
    let mut out = Vec::new();
    let (mut a, mut k) = (0, 0);
    while a < rec.len() {
        let b = (a + sizes[k % sizes.len()]).min(rec.len());
        k += 1;
        out.extend(
            s.push(&rec.t[a..b], &rec.event[a..b], &rec.xyz[a..b])
                .unwrap(),
        );
        a = b;
    }
    out.extend(s.finish().unwrap());
    out
}

fn sorted(v: &[Final]) -> Vec<Detection> {
    let mut d: Vec<Detection> = v.iter().map(|f| f.detection.clone()).collect();
    d.sort_by_key(|d| (d.model, d.start));
    d
}

/// After the whole stream: exactly offline's detections, each decided no earlier than the
/// sample it ends at; and some are decided long before the end, so the stream is live.
#[test]
fn the_stream_ends_with_offline_detections_decided_as_they_happen() {
    let f = fixture();
    let last = f.obs.len() - 1;
    for m in methods() {
        let want = offline(f, &f.obs, &m);
        assert!(!want.is_empty(), "{}: a weak test", m.name());
        let got = stream(f, &m, &[97]);
        assert_eq!(sorted(&got), want, "{}", m.name());
        for d in &got {
            assert!(
                d.decided >= d.detection.end,
                "{}: decided before its end",
                m.name()
            );
            assert!(d.decided <= last);
            assert_eq!(d.decided_s, f.obs.t[d.decided]);
        }
        let early = got.iter().filter(|d| d.decided < last).count();
        // Decision latency in observation time, over the detections (not a timing).
        let mut lat: Vec<f64> = got
            .iter()
            .map(|d| d.decided_s - d.detection.end_s)
            .collect();
        lat.sort_by(f64::total_cmp);
        let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize];
        eprintln!(
            "{}: {} detections, {early} final before the end; decided_s - end_s p50 {:.1} s, \
             p95 {:.1} s, max {:.1} s ({} samples, blocks of 256 starts)",
            m.name(),
            got.len(),
            q(0.5),
            q(0.95),
            q(1.0),
            f.obs.len()
        );
        // Joint decoding decides before the end where its chains outweigh what a chain
        // starting afresh could be worth (the margin bound, docs/live.md).
        if m == Method::Joint {
            assert!(early > 0, "joint: nothing final before the end");
        }
        if m == Method::All || m == Method::Open {
            assert!(
                early * 2 >= got.len(),
                "{}: {early} of {}",
                m.name(),
                got.len()
            );
        }
    }
}

/// The sample times a stream holds are those a detection not yet final can still read: for
/// every method that decides before the end, well under the observation's length after it
/// was pushed whole (the detections' seconds are still offline's, bit for bit: the test
/// above).
#[test]
fn times_held_follow_what_is_not_final() {
    let f = fixture();
    let r = &f.obs;
    for m in methods() {
        let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
        let mut s = LiveExtractor::new(ex, m.clone(), period(r)).unwrap();
        for a in (0..r.len()).step_by(500) {
            let b = (a + 500).min(r.len());
            s.push(&r.t[a..b], &r.event[a..b], &r.xyz[a..b]).unwrap();
        }
        assert_eq!(s.len(), r.len());
        let held = s.times_held();
        eprintln!("{}: {held} of {} sample times held", m.name(), r.len());
        assert!(
            held * 2 < r.len(),
            "{}: {held} of {} sample times held",
            m.name(),
            r.len()
        );
    }
}

/// Joint decoding alone runs in the pool pass (`openworld::decode_stream`), each chunk dropped
/// once decoded; beside another method it decodes the planned pools. Both give the same
/// detections, bit for bit, whether the joint keep is below, at or above the pool's keep,
/// with small blocks and chunks or the defaults.
#[test]
fn joint_decoded_in_the_pool_pass_equals_the_planned_joint() {
    let f = fixture();
    let jk = f.models[0]
        .calibration
        .as_ref()
        .unwrap()
        .open_world
        .as_ref()
        .unwrap()
        .joint_keep;
    let mut checked = 0;
    for (block_starts, chunk_blocks) in [(256, 1), (256, 3), (1024, 16)] {
        for keep in [1, jk, 2 * jk] {
            let cfg = PoolConfig {
                block_starts,
                chunk_blocks,
                keep_per_block: keep,
                ..Default::default()
            };
            let ex = Extractor::new(&f.models, &Cpu, cfg).unwrap();
            let alone = ex.run(&f.obs, &Method::Joint).unwrap();
            let planned = ex
                .run_many(&f.obs, &[Method::Joint, Method::Open])
                .unwrap()
                .swap_remove(0);
            assert_eq!(
                alone, planned,
                "blocks {block_starts} x {chunk_blocks}, keep {keep}"
            );
            checked += alone.len();
        }
    }
    assert!(checked > 20, "{checked} detections: a weak test");
}

/// The bound joint decoding's finality reads holds on real models and windows: every
/// verifier margin `open` and `joint` report offline is at most its model's
/// `openworld::margin_bound`.
#[test]
fn real_margins_stay_within_their_bounds() {
    let f = fixture();
    let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
    let models = ex.models().to_vec();
    let mut checked = 0;
    for m in [Method::Open, Method::Joint] {
        for d in offline(f, &f.obs, &m) {
            let model = models[d.model];
            let open = model
                .calibration
                .as_ref()
                .unwrap()
                .open_world
                .as_ref()
                .unwrap();
            let bound = actionspot::extract::openworld::margin_bound(model, open);
            let margin = d.margin.unwrap();
            assert!(
                margin <= bound,
                "{}/{}: margin {margin} over {bound}",
                d.task,
                d.action
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked} margins: a weak test");
}

/// What a stream reports as final before its end is in the offline answer of the whole
/// observation, for a stream cut anywhere: no later sample changed it.
#[test]
fn final_means_no_later_sample_changes_it() {
    let f = fixture();
    for m in methods() {
        let want = offline(f, &f.obs, &m);
        for cut in [1500, 3333, f.obs.len() * 3 / 4] {
            let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
            let mut s = LiveExtractor::new(ex, m.clone(), period(&f.obs)).unwrap();
            let r = &f.obs;
            let early = s.push(&r.t[..cut], &r.event[..cut], &r.xyz[..cut]).unwrap();
            for d in &early {
                assert!(
                    want.contains(&d.detection),
                    "{} cut {cut}: {:?} final but not in the whole answer",
                    m.name(),
                    (d.detection.model, d.detection.start, d.detection.end)
                );
            }
        }
    }
}

fn iou(a: &Detection, b: &Detection) -> f64 {
    let inter = (a.end.min(b.end) + 1).saturating_sub(a.start.max(b.start));
    inter as f64 / ((a.end.max(b.end) + 1) - a.start.min(b.start)) as f64
}

/// The guess (`provisional`) reads the blocks not yet scored without changing the stream: a
/// stream polled after every sample ends with the finals and decision samples of one never
/// polled; every guess ends by the latest sample; and, per method, some final detection was
/// guessed (same model, IoU >= 0.5) before its block of starts was complete, i.e. before a
/// guess over the scored blocks alone could hold it.
#[test]
fn guesses_come_before_their_block_and_change_no_final() {
    let f = fixture();
    let r = &f.obs;
    let block = config().block_starts;
    let lookahead = f.models.iter().map(|m| m.max_len).max().unwrap();
    for m in methods() {
        let quiet = stream(f, &m, &[1]);
        let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
        let mut s = LiveExtractor::new(ex, m.clone(), period(r)).unwrap();
        let mut polled = Vec::new();
        // Per guessed window, the first sample at whose poll it was guessed.
        let mut first: Vec<(Detection, usize)> = Vec::new();
        for k in 0..r.len() {
            polled.extend(s.push(&r.t[k..=k], &r.event[k..=k], &r.xyz[k..=k]).unwrap());
            for d in s.provisional().unwrap() {
                assert!(
                    d.end <= k,
                    "{}: a guess ends after the latest sample",
                    m.name()
                );
                let key = |x: &Detection| (x.model, x.start, x.end);
                if !first.iter().any(|(g, _)| key(g) == key(&d)) {
                    first.push((d, k));
                }
            }
        }
        polled.extend(s.finish().unwrap());
        assert_eq!(polled, quiet, "{}: polling changed the finals", m.name());
        // The sample that completes the block of a window's start (`push` scores it then).
        let complete = |d: &Detection| (d.start / block + 1) * block + lookahead - 1;
        let early = polled
            .iter()
            .filter(|fin| fin.detection.accepted)
            .filter(|fin| {
                first.iter().any(|(g, k)| {
                    g.model == fin.detection.model
                        && iou(g, &fin.detection) >= 0.5
                        && *k < complete(&fin.detection)
                        && *k < complete(g)
                })
            })
            .count();
        eprintln!(
            "{}: {early} of {} final detections guessed before their block was complete",
            m.name(),
            polled.len()
        );
        assert!(early > 0, "{}: no guess before its block", m.name());
        // A grid window starts at a multiple of its model's stride (`pool::grid`: twice the
        // shortest length times `grid_stride`); a guess before its block was complete that
        // starts elsewhere is a refinement window the guess scored speculatively.
        let order = Extractor::new(&f.models, &Cpu, config()).unwrap();
        let stride = |d: &Detection| grid_stride(order.models()[d.model], &config());
        let refined = first
            .iter()
            .filter(|(g, k)| *k < complete(g) && g.start % stride(g) != 0)
            .count();
        eprintln!(
            "{}: {refined} refinement windows guessed before their block",
            m.name()
        );
        // The decoders' guesses refine speculatively (`live::Guess`).
        if matches!(m, Method::Joint | Method::Decode { .. }) {
            assert!(
                refined > 0,
                "{}: no refinement window guessed before its block",
                m.name()
            );
        }
    }
}

/// Defects refuse the chunk, naming the field and the sample, and change nothing: the
/// stream carries on to the offline answer.
#[test]
fn a_defective_chunk_is_refused_whole() {
    let f = fixture();
    let r = &f.obs;
    let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
    let mut s = LiveExtractor::new(ex, Method::All, period(r)).unwrap();
    let mut out = s.push(&r.t[..500], &r.event[..500], &r.xyz[..500]).unwrap();
    // A repeated timestamp, a time going backwards, a non-finite position, short columns.
    let mut t = r.t[500..600].to_vec();
    t[10] = t[9];
    let e = s
        .push(&t, &r.event[500..600], &r.xyz[500..600])
        .unwrap_err();
    assert!(e.to_string().contains("sample 510"), "{e}");
    t[10] = r.t[400];
    assert!(s.push(&t, &r.event[500..600], &r.xyz[500..600]).is_err());
    let mut xyz = r.xyz[500..600].to_vec();
    xyz[3][1] = f64::NAN;
    let e = s
        .push(&r.t[500..600], &r.event[500..600], &xyz)
        .unwrap_err();
    assert!(
        e.to_string().contains("xyz") && e.to_string().contains("sample 503"),
        "{e}"
    );
    assert!(s
        .push(&r.t[500..600], &r.event[500..599], &r.xyz[500..600])
        .is_err());
    assert_eq!(s.len(), 500);
    let n = r.len();
    out.extend(
        s.push(&r.t[500..n], &r.event[500..n], &r.xyz[500..n])
            .unwrap(),
    );
    out.extend(s.finish().unwrap());
    assert_eq!(sorted(&out), offline(f, r, &Method::All));
    assert!(
        s.push(&r.t[..1], &r.event[..1], &r.xyz[..1]).is_err(),
        "pushed after finish"
    );
}

/// The methods that answer one window per model for the whole observation are refused, and
/// so is a stream too short for a model.
#[test]
fn whole_observation_methods_and_short_streams_are_refused() {
    let f = fixture();
    for m in [
        Method::Combined,
        Method::paper(),
        Method::PsmOnly,
        Method::Diverse,
    ] {
        let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
        let e = LiveExtractor::new(ex, m, 1.0 / 30.0).err().unwrap();
        assert!(
            e.to_string().contains("cannot extract from a stream"),
            "{e}"
        );
    }
    let ex = Extractor::new(&f.models, &Cpu, config()).unwrap();
    let mut s = LiveExtractor::new(ex, Method::All, 1.0 / 30.0).unwrap();
    s.push(&f.obs.t[..3], &f.obs.event[..3], &f.obs.xyz[..3])
        .unwrap();
    let e = s.finish().unwrap_err();
    assert!(e.to_string().contains("fewer than the min length"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4, ..ProptestConfig::default() })]

    /// Any chunking, 1 to 10,000 samples at a time, gives what one chunk gives, decisions
    /// included, for every method `watch` offers.
    #[test]
    fn any_chunking_gives_the_one_shot_answer(
        sizes in prop::collection::vec(prop_oneof![1usize..8, 8usize..400, 400usize..=10_000], 1..12),
        which in 0usize..4,
    ) {
        let f = fixture();
        let m = &methods()[which];
        let one = stream(f, m, &[f.obs.len()]);
        let many = stream(f, m, &sizes);
        prop_assert_eq!(sorted(&many), sorted(&one));
        // Decided at the same sample: a block is decided when the sample completing it
        // arrives, whatever chunk brought it.
        let key = |v: &[Final]| {
            let mut k: Vec<(usize, usize, usize)> =
                v.iter().map(|d| (d.detection.model, d.detection.start, d.decided)).collect();
            k.sort();
            k
        };
        prop_assert_eq!(key(&many), key(&one));
    }
}

/// Detections as (task, action, start, end), sorted.
type Found = Vec<(String, String, u64, u64)>;

/// `watch --models` (the fixture's) with `flags`, `csv` on its stdin, run to its end.
fn run_watch(f: &Fixture, csv: &str, flags: &[&str]) -> std::process::Output {
    use std::io::Write;
    let models = f.dir.path().join("models");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_actionspot"))
        .args(["watch", "--models", models.to_str().unwrap()])
        .args(flags)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let text = csv.to_string();
    let writer = std::thread::spawn(move || stdin.write_all(text.as_bytes()));
    let o = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    o
}

/// `watch` on stdin with `flags`: (exit code, final detections as (task, action, start, end),
/// stderr).
fn watch(f: &Fixture, csv: &str, flags: &[&str]) -> (i32, Found, String) {
    let o = run_watch(f, csv, flags);
    let mut dets: Found = String::from_utf8(o.stdout.clone())
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("one JSON object a line");
            assert!(v["decided_s"].is_f64() && v["wall_s"].is_f64(), "{l}");
            (
                v["task"].as_str().unwrap().to_string(),
                v["action"].as_str().unwrap().to_string(),
                v["start"].as_u64().unwrap(),
                v["end"].as_u64().unwrap(),
            )
        })
        .collect();
    dets.sort();
    (o.status.code().unwrap_or(-1), dets, common::stderr(&o))
}

/// `extract` of a file with `watch`'s stream settings.
fn extract_cli(f: &Fixture, csv: &str, flags: &[&str]) -> Found {
    let path = f.dir.path().join(format!("obs-{}.csv", std::process::id()));
    std::fs::write(&path, csv).unwrap();
    let models = f.dir.path().join("models");
    let period = (1.0f64 / 30.0).to_string();
    let mut args = vec![
        "extract",
        "--models",
        models.to_str().unwrap(),
        path.to_str().unwrap(),
    ];
    args.extend(flags);
    args.extend(["--psm-per-block", "8", "--period", &period, "--json"]);
    let v = common::json(&args);
    let mut d: Found = v["actions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            (
                a["task"].as_str().unwrap().to_string(),
                a["action"].as_str().unwrap().to_string(),
                a["start"].as_u64().unwrap(),
                a["end"].as_u64().unwrap(),
            )
        })
        .collect();
    d.sort();
    d
}

/// `watch` writes what `extract` finds in the whole file (with the stream's settings), for
/// every method it offers; and each stream anomaly gets its documented answer without losing
/// a final detection.
#[test]
fn watch_equals_extract_and_answers_every_anomaly() {
    let f = fixture();
    let csv = f.obs.to_csv();
    for flags in [
        &["--all"][..],
        &["--task", "milk_pouring"],
        &["--open"],
        &["--decode"],
    ] {
        let (code, got, err) = watch(f, &csv, flags);
        assert_eq!(code, 0, "{flags:?}: {err}");
        assert_eq!(got, extract_cli(f, &csv, flags), "{flags:?}");
        assert!(!got.is_empty(), "{flags:?}: a weak test");
    }
    let clean = watch(f, &csv, &["--all"]).1;
    let lines: Vec<&str> = csv.lines().collect();
    let with = |k: usize, row: &str| -> String {
        let mut v: Vec<&str> = lines.clone();
        v.insert(k, row);
        v.join("\n") + "\n"
    };
    // A repeated timestamp and a time going backwards: the row is skipped, named.
    for (row, what) in [
        (lines[2000], "repeated timestamp"),
        (lines[1000], "time goes back"),
    ] {
        let (code, got, err) = watch(f, &with(2001, row), &["--all"]);
        assert_eq!(code, 0, "{err}");
        assert!(err.contains(what) && err.contains("line 2002:"), "{err}");
        assert_eq!(got, clean, "{what}");
    }
    // A gap of 60 s: kept, with a warning; the same as extract of the same file.
    let t_col = 0;
    let gapped: String = lines
        .iter()
        .enumerate()
        .map(|(k, l)| {
            if k > 3000 {
                let mut fields: Vec<String> = l.split(',').map(str::to_string).collect();
                let t: f64 = fields[t_col].parse().unwrap();
                fields[t_col] = (t + 60.0).to_string();
                fields.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n";
    let (code, got, err) = watch(f, &gapped, &["--all"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("a gap of 60.0") && err.contains("line 3002:"),
        "{err}"
    );
    assert_eq!(got, extract_cli(f, &gapped, &["--all"]));
    // A truncated last line: skipped, named.
    let cut = format!("{csv}{}", &lines[5][..7]);
    let (code, got, err) = watch(f, &cut, &["--all"]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("no newline"), "{err}");
    assert_eq!(got, clean);
    // A header mid-stream: an error naming the line, exit 2, after what was final.
    let (code, got, err) = watch(f, &with(5001, lines[0]), &["--all"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("line 5002:") && err.contains("header"),
        "{err}"
    );
    assert!(
        !got.is_empty(),
        "nothing was final before line 5002: a weak test"
    );
    assert!(
        got.iter().all(|d| clean.contains(d)),
        "a detection written was not final"
    );
}

/// `watch --provisional` writes guesses, each marked and ending by the time it was written at,
/// some of them before the final detection they guess; its final lines are those of `watch`
/// without guesses, decided at the same samples.
#[test]
fn watch_guesses_and_keeps_its_finals() {
    let f = fixture();
    let csv = f.obs.to_csv();
    let lines = |flags: &[&str]| -> Vec<serde_json::Value> {
        let o = run_watch(f, &csv, &[&["--all"], flags].concat());
        assert!(o.status.success(), "{}", common::stderr(&o));
        String::from_utf8(o.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).expect("one JSON object a line"))
            .collect()
    };
    // A final line without its wall-clock time (which differs from run to run).
    let fixed = |mut v: serde_json::Value| {
        v.as_object_mut().unwrap().remove("wall_s");
        v
    };
    let quiet: Vec<_> = lines(&[]).into_iter().map(fixed).collect();
    let (guesses, finals): (Vec<_>, Vec<_>) = lines(&["--provisional", "--every", "0.5"])
        .into_iter()
        .partition(|v| v["provisional"] == true);
    let finals: Vec<_> = finals.into_iter().map(fixed).collect();
    assert_eq!(finals, quiet, "the guesses changed the finals");
    assert!(!guesses.is_empty(), "no guess written");
    for g in &guesses {
        assert!(
            g["end_s"].as_f64().unwrap() <= g["at_s"].as_f64().unwrap(),
            "{g}"
        );
    }
    let early = finals.iter().any(|d| {
        guesses.iter().any(|g| {
            g["action"] == d["action"]
                && g["start"] == d["start"]
                && g["end"] == d["end"]
                && g["at_s"].as_f64().unwrap() < d["decided_s"].as_f64().unwrap()
        })
    });
    assert!(
        early,
        "no final detection was guessed before it was decided"
    );
}
