//! The command line as a user meets it: the happy path on generated data, and every kind of bad
//! input giving a one-line error that names the file (line, field), exit code 2, no panic and
//! no partial output.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

mod common;
use common::{fails_with, run, stderr};

struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }
    fn s(&self, rel: &str) -> String {
        self.path(rel).display().to_string()
    }
}

/// One generated dataset (milk + peg, to keep debug runs short) and its trained models.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        common::small_dataset(
            dir.path(),
            "data",
            3,
            &["milk_pouring", "peg_in_hole"],
            usize::MAX,
        );
        let f = Fixture { dir };
        let o = run(&[
            "train",
            &f.s("data"),
            "--out",
            &f.s("models"),
            "--phmm-states",
            "12",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        f
    })
}

fn write(f: &Fixture, rel: &str, text: &str) -> String {
    let p = f.path(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

/// Open world: models trained together carry open-world calibration; `--open` and `--decode`
/// report accepted detections only, `--truth` scores them against the file's labels, `--plot`
/// writes a timeline.
#[test]
fn open_world_extract_truth_and_plot() {
    let f = fixture();
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let model: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(f.path("models/milk_pouring/grasp.json")).unwrap(),
    )
    .unwrap();
    assert!(model["calibration"]["open_world"]["verifier"].is_array());
    // Joint decoding's retention, chosen on the training observation from the grid.
    let keep = model["calibration"]["open_world"]["joint_keep"].as_u64();
    let grid = actionspot::extract::open_calibrate::JOINT_KEEPS;
    assert!(grid.iter().any(|&k| Some(k as u64) == keep), "{keep:?}");
    for flag in ["--open", "--decode"] {
        let v = json(&run(&[
            "extract",
            "--models",
            &f.s("models"),
            &rec,
            flag,
            "--truth",
            "--json",
        ]));
        let acts = v["actions"].as_array().unwrap();
        assert!(acts.iter().all(|a| a["accepted"] == true), "{flag}");
        let total = &v["truth"]["total"];
        let (h, fa) = (
            total["hits"].as_u64().unwrap(),
            total["false_alarms"].as_u64().unwrap(),
        );
        assert_eq!(
            h + fa,
            acts.len() as u64,
            "{flag}: every accepted detection is scored"
        );
        // The recording holds each of milk_pouring's 3 actions at least once.
        let milk: u64 = v["truth"]["actions"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| r["task"] == "milk_pouring")
            .map(|r| r["occurrences"].as_u64().unwrap())
            .sum();
        assert!(milk >= 3, "{flag}: {milk}");
    }
    let svg = f.s("timeline.svg");
    let o = run(&[
        "extract",
        "--models",
        &f.s("models"),
        &rec,
        "--decode",
        "--plot",
        &svg,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("milk_pouring/grasp"));
    // --truth on a file without labels: a one-line error naming the file, exit 2.
    let unlabelled = write(
        f,
        "unlabelled.csv",
        &std::fs::read_to_string(&rec)
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_string() + "\n")
            .collect::<String>(),
    );
    fails_with(
        &[
            "extract",
            "--models",
            &f.s("models"),
            &unlabelled,
            "--truth",
        ],
        &["unlabelled.csv", "--truth"],
    );
}

/// The default `extract`: joint decoding for models trained together, named on stderr, the
/// same answer as `--decode`; the former default one flag away; models without open-world
/// calibration fall back, saying why. Confidences in [0, 1] and `--min-confidence` filters;
/// `--frames` writes one label per sample; a single-task recording's plain labels count for
/// its own task only; an unknown task lists the tasks.
#[test]
fn default_method_confidence_frames_and_truth() {
    let f = fixture();
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let models = f.s("models");
    let o = run(&["extract", "--models", &models, &rec, "--json"]);
    let note = stderr(&o);
    assert!(
        note.contains("note: method joint") && note.contains("--per-model"),
        "{note}"
    );
    let default = json(&o);
    let decode = json(&run(&[
        "extract", "--models", &models, &rec, "--decode", "--json",
    ]));
    assert_eq!(default, decode);
    assert_eq!(default["method"], "joint");
    // `--method NAME` is the long form of every method flag: the same answers.
    for (name, flag) in [("joint", "--decode"), ("open", "--open"), ("all", "--all")] {
        let by_name = json(&run(&[
            "extract", "--models", &models, &rec, "--method", name, "--json",
        ]));
        let by_flag = json(&run(&[
            "extract", "--models", &models, &rec, flag, "--json",
        ]));
        assert_eq!(by_name, by_flag, "--method {name} vs {flag}");
    }
    let by_name = json(&run(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--method",
        "decode",
        "--task",
        "milk_pouring",
        "--json",
    ]));
    let by_flag = json(&run(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--task",
        "milk_pouring",
        "--json",
    ]));
    assert_eq!(by_name, by_flag);
    fails_with(
        &["extract", "--models", &models, &rec, "--method", "nope"],
        &["unknown method", "nope"],
    );
    // `--adapt` takes its value only with `=`: before a recording it does not swallow it, and
    // `--adapt` alone is `--adapt=both`.
    let alone = json(&run(&[
        "extract", "--models", &models, "--adapt", &rec, "--all", "--json",
    ]));
    let both = json(&run(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--adapt=both",
        "--all",
        "--json",
    ]));
    assert_eq!(alone, both);
    fails_with(
        &["extract", "--models", &models, &rec, "--adapt=sideways"],
        &["sideways"],
    );
    fails_with(
        &[
            "extract",
            "--models",
            &models,
            &rec,
            "--method",
            "all",
            "--task",
            "milk_pouring",
        ],
        &["--task", "decode"],
    );
    fails_with(
        &[
            "extract",
            "--models",
            &models,
            &rec,
            "--method",
            "verified_nobg",
        ],
        &["only `evaluate`"],
    );
    let explicit = run(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--per-model",
        "--json",
    ]);
    assert!(
        !stderr(&explicit).contains("note:"),
        "{}",
        stderr(&explicit)
    );
    assert_eq!(json(&explicit)["method"], "combined");
    let acts = default["actions"].as_array().unwrap();
    let conf: Vec<f64> = acts
        .iter()
        .map(|a| {
            a["confidence"]
                .as_f64()
                .expect("joint detections carry a confidence")
        })
        .collect();
    assert!(conf.iter().all(|c| (0.0..=1.0).contains(c)), "{conf:?}");
    // --min-confidence keeps exactly the detections at or above it.
    if let Some(&mid) = conf.iter().min_by(|a, b| a.total_cmp(b)) {
        let kept = json(&run(&[
            "extract",
            "--models",
            &models,
            &rec,
            "--min-confidence",
            &format!("{mid}"),
            "--json",
        ]));
        assert_eq!(kept["actions"].as_array().unwrap().len(), acts.len());
        let none = json(&run(&[
            "extract",
            "--models",
            &models,
            &rec,
            "--min-confidence",
            "1",
            "--json",
        ]));
        let n = conf.iter().filter(|&&c| c >= 1.0).count();
        assert_eq!(none["actions"].as_array().unwrap().len(), n);
    }
    fails_with(
        &[
            "extract",
            "--models",
            &models,
            &rec,
            "--per-model",
            "--min-confidence",
            "0.5",
        ],
        &["--min-confidence", "combined"],
    );
    fails_with(
        &[
            "extract",
            "--models",
            &models,
            &rec,
            "--min-confidence",
            "2",
        ],
        &["--min-confidence", "[0, 1]"],
    );
    // Frame-wise labels: one line per sample, the detections' labels, background elsewhere.
    let frames = f.s("frames.csv");
    let o = run(&["extract", "--models", &models, &rec, "--frames", &frames]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&frames).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let samples = std::fs::read_to_string(&rec).unwrap().lines().count() - 1;
    assert_eq!(lines[0], "t,label");
    assert_eq!(lines.len() - 1, samples);
    let labelled = lines[1..]
        .iter()
        .filter(|l| !l.ends_with(",background"))
        .count();
    let covered: u64 = acts
        .iter()
        .map(|a| a["end"].as_u64().unwrap() - a["start"].as_u64().unwrap() + 1)
        .sum();
    assert_eq!(labelled as u64, covered, "joint detections do not overlap");
    for a in acts {
        let k = a["start"].as_u64().unwrap() as usize + 1;
        let want = format!(
            ",{}.{}",
            a["task"].as_str().unwrap(),
            a["action"].as_str().unwrap()
        );
        assert!(lines[k].ends_with(&want), "{} vs {want}", lines[k]);
    }
    // --truth on one task's recording: only milk_pouring's models have occurrences.
    let v = json(&run(&[
        "extract", "--models", &models, &rec, "--truth", "--json",
    ]));
    let rows = v["truth"]["actions"].as_array().unwrap();
    for r in rows {
        let n = r["occurrences"].as_u64().unwrap();
        if r["task"] == "milk_pouring" {
            assert!(n >= 1, "{r}");
        } else {
            assert_eq!((n, r["label"].as_str()), (0, Some("-")), "{r}");
        }
    }
    let total = &v["truth"]["total"];
    let milk: u64 = rows
        .iter()
        .filter(|r| r["task"] == "milk_pouring")
        .map(|r| r["occurrences"].as_u64().unwrap())
        .sum();
    assert_eq!(
        total["hits"].as_u64().unwrap() + total["misses"].as_u64().unwrap(),
        milk,
        "misses are the recording's own task's only"
    );
    // Models without open-world calibration: the fallback, saying why.
    let mut m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(f.path("models/milk_pouring/grasp.json")).unwrap(),
    )
    .unwrap();
    m["calibration"]
        .as_object_mut()
        .unwrap()
        .remove("open_world");
    let lone = write(f, "lone/milk_pouring/grasp.json", &m.to_string());
    let o = run(&["extract", "--models", &lone, &rec, "--json"]);
    let note = stderr(&o);
    assert!(
        note.contains("note: method combined") && note.contains("open-world"),
        "{note}"
    );
    assert_eq!(json(&o)["method"], "combined");
    // An unknown task lists the tasks there are.
    fails_with(
        &["extract", "--models", &models, &rec, "--task", "milk"],
        &["\"milk\"", "milk_pouring, peg_in_hole"],
    );
}

/// Retraining one task into a model set: refused without --force (before any training);
/// with it, a warning that the set's joint decoding no longer holds, and `extract` then
/// falls back saying why while `--decode` refuses naming the model.
#[test]
fn retraining_one_task_into_a_set() {
    let f = fixture();
    let set = f.path("retrain");
    for e in walk(&f.path("models")) {
        let rel = e.strip_prefix(f.path("models")).unwrap();
        std::fs::create_dir_all(set.join(rel).parent().unwrap()).unwrap();
        std::fs::copy(&e, set.join(rel)).unwrap();
    }
    let set = set.display().to_string();
    let args = [
        "train",
        &f.s("data"),
        "--task",
        "peg_in_hole",
        "--out",
        &set,
        "--phmm-states",
        "12",
    ];
    fails_with(&args, &["peg_in_hole", "--force"]);
    let mut forced = args.to_vec();
    forced.push("--force");
    let o = run(&forced);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("milk_pouring") && err.contains("--force"),
        "{err}"
    );
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let note = stderr(&run(&["extract", "--models", &set, &rec]));
    assert!(
        note.contains("note: method combined") && note.contains("peg_in_hole/"),
        "{note}"
    );
    fails_with(
        &["extract", "--models", &set, &rec, "--decode"],
        &["peg_in_hole/", "open-world calibration"],
    );
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// A recording in millimetres is refused with the remedy; `--units mm` converts it and finds
/// what the metre file finds; a 2-sample stationary file gets no unit warning.
#[test]
fn units_refusal_and_conversion() {
    let f = fixture();
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let models = f.s("models");
    let text = std::fs::read_to_string(&rec).unwrap();
    let mut mm = String::new();
    for (i, line) in text.lines().enumerate() {
        let c: Vec<&str> = line.split(',').collect();
        if i == 0 {
            mm.push_str(line);
        } else {
            let x = |k: usize| format!("{}", c[k].parse::<f64>().unwrap() * 1000.0);
            mm.push_str(&format!(
                "{},{},{},{},{},{}",
                c[0],
                c[1],
                x(2),
                x(3),
                x(4),
                c[5..].join(",")
            ));
        }
        mm.push('\n');
    }
    let mm = write(f, "units/mm.csv", &mm);
    fails_with(
        &["extract", "--models", &models, &mm, "--per-model"],
        &["mm.csv", "millimetres", "--units mm"],
    );
    let a = json(&run(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--per-model",
        "--json",
    ]));
    let b = json(&run(&[
        "extract",
        "--models",
        &models,
        &mm,
        "--per-model",
        "--units",
        "mm",
        "--json",
    ]));
    let spans = |v: &serde_json::Value| -> Vec<(u64, u64)> {
        v["actions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| (a["start"].as_u64().unwrap(), a["end"].as_u64().unwrap()))
            .collect()
    };
    assert_eq!(spans(&a), spans(&b));
    let still = write(
        f,
        "units/still.csv",
        "t,event,x,y,z\n0,1,0.3,0.1,0.9\n0.033,0,0.3,0.1,0.9\n",
    );
    let o = run(&["extract", "--models", &models, &still, "--per-model"]);
    assert!(!stderr(&o).contains("length unit"), "{}", stderr(&o));
}

#[test]
fn happy_path_json_shapes() {
    let f = fixture();
    let model = f.s("models/milk_pouring/grasp.json");
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let v = json(&run(&[
        "search", "--model", &model, &rec, "--top", "7", "--json",
    ]));
    let c = v["candidates"].as_array().unwrap();
    assert_eq!(c.len(), 7);
    for w in c.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (sa, sb) = (a["score"].as_f64().unwrap(), b["score"].as_f64().unwrap());
        assert!(sa > sb || (sa == sb && a["start"].as_u64() <= b["start"].as_u64()));
    }
    let v = json(&run(&[
        "score", "--model", &model, &rec, "--from", "10", "--to", "90", "--json",
    ]));
    assert!(v["psm_log_likelihood"].as_f64().unwrap() < 0.0);
    assert!(v["phmm_log_likelihood"].as_f64().unwrap().is_finite());
    assert_eq!(v["theta"].as_array().unwrap().len(), 3);
    // --per-model: with --candidates, one window per model, accepted or not; without, only
    // accepted ones.
    let v = json(&run(&[
        "extract",
        "--models",
        &f.s("models"),
        &rec,
        "--per-model",
        "--candidates",
        "--json",
    ]));
    let acts = v["actions"].as_array().unwrap();
    assert_eq!(acts.len(), 6, "3 actions x 2 tasks");
    let accepted = acts.iter().filter(|a| a["accepted"] == true).count();
    let v = json(&run(&[
        "extract",
        "--models",
        &f.s("models"),
        &rec,
        "--per-model",
        "--json",
    ]));
    let shown = v["actions"].as_array().unwrap();
    assert_eq!(shown.len(), accepted);
    assert!(shown
        .iter()
        .all(|a| a["accepted"] == true && a["margin"].as_f64() >= Some(0.0)));
    for a in acts {
        let (s0, e0) = (a["start_s"].as_f64().unwrap(), a["end_s"].as_f64().unwrap());
        assert!(s0 <= e0);
    }
    for a in acts {
        assert!(a["start"].as_u64().unwrap() <= a["end"].as_u64().unwrap());
        for k in ["task", "action", "psm_score", "phmm_score"] {
            assert!(!a[k].is_null(), "{k} missing");
        }
    }
    let v = json(&run(&[
        "evaluate",
        &f.s("data"),
        "--phmm-states",
        "12",
        "--json",
    ]));
    let tasks = v["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 2);
    for t in tasks {
        let acc = t["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&acc));
        assert!(t["mean_iou"].as_f64().unwrap() >= 0.0);
        assert!(t["test_recordings"].as_u64().unwrap() >= 1);
    }
    assert!(v["mean_accuracy"].as_f64().is_some() && v["mean_iou"].as_f64().is_some());
    // Every extraction mode; --all and --task report non-overlapping segments.
    for mode in ["paper", "diverse", "combined"] {
        let v = json(&run(&[
            "extract",
            "--models",
            &f.s("models"),
            &rec,
            "--mode",
            mode,
            "--candidates",
            "--json",
        ]));
        assert_eq!(v["actions"].as_array().unwrap().len(), 6, "mode {mode}");
    }
    let v = json(&run(&[
        "extract",
        "--models",
        &f.s("models"),
        &rec,
        "--all",
        "--json",
    ]));
    let all = v["actions"].as_array().unwrap();
    for a in all {
        assert!(a["score"].as_f64().is_some());
        for b in all {
            let same = a["action"] == b["action"] && a["task"] == b["task"] && a != b;
            if same {
                let (s1, e1) = (a["start"].as_u64().unwrap(), a["end"].as_u64().unwrap());
                let (s2, e2) = (b["start"].as_u64().unwrap(), b["end"].as_u64().unwrap());
                assert!(e1 < s2 || e2 < s1, "overlapping occurrences {a} {b}");
            }
        }
    }
    let v = json(&run(&[
        "extract",
        "--models",
        &f.s("models"),
        &rec,
        "--task",
        "milk_pouring",
        "--json",
    ]));
    let chain = v["actions"].as_array().unwrap();
    assert!(!chain.is_empty());
    let order = ["grasp", "pour", "withdraw"];
    for w in chain.windows(2) {
        assert!(
            w[0]["end"].as_u64() < w[1]["start"].as_u64(),
            "decoded segments overlap"
        );
        let i = order.iter().position(|o| w[0]["action"] == *o).unwrap();
        assert_eq!(w[1]["action"], order[(i + 1) % 3], "decoded order broken");
    }
    fails_with(
        &[
            "extract",
            "--models",
            &f.s("models"),
            &rec,
            "--task",
            "juggling",
        ],
        &["juggling"],
    );
    fails_with(
        &[
            "extract",
            "--models",
            &f.s("models"),
            &rec,
            "--nms-iou",
            "0",
        ],
        &["--nms-iou"],
    );
    fails_with(
        &[
            "extract",
            "--models",
            &f.s("models"),
            &rec,
            "--pool-keep",
            "0",
        ],
        &["--pool-keep"],
    );
    // The paper mode of evaluate runs the paper's methods only.
    let v = json(&run(&[
        "evaluate",
        &f.s("data"),
        "--phmm-states",
        "12",
        "--mode",
        "paper",
        "--json",
    ]));
    let names: Vec<&str> = v["methods"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m[0].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["paper_raw", "paper_mean", "psm_only", "label_nothing"]
    );
    // Tables print without --json.
    let o = run(&["evaluate", &f.s("data"), "--phmm-states", "12"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("label_nothing"));
}

#[test]
fn bad_recordings() {
    let f = fixture();
    let model = f.s("models/milk_pouring/grasp.json");
    let cases: &[(&str, &[&str])] = &[
        (
            "t,event,x,y,z\n0,0,1,1,1\n0.1,0,1,oops,1\n",
            &["line 3", "field `y`", "not a number"],
        ),
        (
            "t,event,x,y\n0,0,1,1\n",
            &["line 1", "field `z`", "missing"],
        ),
        (
            "t,event,x,y,z\n0,0,1,1,1\n0,0,1,1,1\n",
            &["line 3", "field `t`", "strictly increasing"],
        ),
        ("t,event,x,y,z\n0,5,1,1,1\n", &["line 2", "field `event`"]),
        (
            "t,event,x,y,z\n0,0,1,1,inf\n",
            &["line 2", "field `z`", "not finite"],
        ),
        ("t,event,x,y,z\n0,0,1,1\n", &["line 2", "fields"]),
        ("", &["empty"]),
        ("t,event,x,y,z\n", &["no samples"]),
        (
            "t,event,x,y,z\n0,0,1,1,1\n1,0,1,1,1\n",
            &["fewer than the min length"],
        ),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let p = write(f, &format!("bad/rec{i}.csv"), text);
        let mut n = needles.to_vec();
        n.push(&p);
        fails_with(&["search", "--model", &model, &p], &n);
    }
    fails_with(
        &["search", "--model", &model, &f.s("nope.csv")],
        &["nope.csv"],
    );
    let bin = write(f, "bad/binary.csv", "t,event,x,y,z\n0,0,1,1,\u{0}\u{1}");
    fails_with(&["search", "--model", &model, &bin], &["binary.csv"]);
    let mut bytes = b"t,event,x,y,z\n0,0,1,1,1\n".to_vec();
    bytes.extend([0xff, 0xfe, b'\n']);
    let p = f.path("bad/latin1.csv");
    std::fs::write(&p, bytes).unwrap();
    fails_with(
        &["search", "--model", &model, p.to_str().unwrap()],
        &["UTF-8"],
    );
}

fn model_text(f: &Fixture) -> serde_json::Value {
    let text = std::fs::read_to_string(f.path("models/milk_pouring/grasp.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn bad_models() {
    let f = fixture();
    let rec = f.s("data/milk_pouring/rec_000.csv");
    let edit = |name: &str, change: &dyn Fn(&mut serde_json::Value)| -> String {
        let mut v = model_text(f);
        change(&mut v);
        write(f, &format!("badmodels/{name}.json"), &v.to_string())
    };
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            edit("format", &|v| v["format"] = "actionspot.model.v0".into()),
            vec!["field `format`", "v0"],
        ),
        (
            edit("pdim", &|v| v["psm"]["p_event"][3] = 1.5.into()),
            vec!["field `psm`", "p_event[3]"],
        ),
        (
            edit("pcount", &|v| v["psm"]["states"] = 11.into()),
            vec!["psm.p_event"],
        ),
        (
            edit("rows", &|v| v["phmm"]["transition"][0][0] = 0.2.into()),
            vec!["field `phmm`", "sums to"],
        ),
        (
            edit("cov", &|v| v["phmm"]["cov"][1][0][0] = (-1.0).into()),
            vec!["cov[1]"],
        ),
        (
            edit("shape", &|v| {
                v["phmm"]["b"][2] = serde_json::json!([1.0, 2.0])
            }),
            vec!["b[2]"],
        ),
        (
            edit("len", &|v| v["length"]["min"] = 1.into()),
            vec!["field `length`"],
        ),
        (
            edit("extra", &|v| v["surprise"] = 1.into()),
            vec!["unknown field"],
        ),
        (
            edit("joint_keep", &|v| {
                v["calibration"]["open_world"]["joint_keep"] = 0.into()
            }),
            vec!["calibration.open_world", "joint_keep"],
        ),
    ];
    for (p, needles) in &cases {
        let mut n = needles.clone();
        n.push(p);
        fails_with(&["search", "--model", p, &rec], &n);
    }
    let nan = write(
        f,
        "badmodels/nan.json",
        &model_text(f).to_string().replacen("0.", "NaN", 1),
    );
    fails_with(
        &["search", "--model", &nan, &rec],
        &["nan.json", "line 1", "invalid model JSON"],
    );
    let trunc = write(
        f,
        "badmodels/trunc.json",
        "{\"format\": \"actionspot.model.v1\",\n\"task\"",
    );
    fails_with(
        &["extract", "--models", &trunc, &rec],
        &["trunc.json", "line 2"],
    );
    fails_with(
        &["extract", "--models", &f.s("empty-models"), &rec],
        &["empty-models"],
    );
}

#[test]
fn bad_flags_and_requests() {
    let f = fixture();
    let model = f.s("models/milk_pouring/grasp.json");
    let rec = f.s("data/milk_pouring/rec_000.csv");
    fails_with(
        &["search", "--model", &model, &rec, "--min-len", "1"],
        &["min length"],
    );
    fails_with(
        &[
            "search",
            "--model",
            &model,
            &rec,
            "--min-len",
            "9",
            "--max-len",
            "5",
        ],
        &["below"],
    );
    fails_with(
        &["search", "--model", &model, &rec, "--top", "0"],
        &["--top"],
    );
    fails_with(
        &["score", "--model", &model, &rec, "--from", "5", "--to", "5"],
        &["--from"],
    );
    fails_with(
        &["score", "--model", &model, &rec, "--to", "999999"],
        &["--to"],
    );
    // The grammar search is one of the library's `GrammarSearch` values, for train and evaluate.
    let (data, never) = (f.s("data"), f.s("never"));
    for args in [
        vec!["train", &data, "--out", &never],
        vec!["evaluate", &data],
    ] {
        let args = [args, vec!["--grammar-search", "coarse"]].concat();
        fails_with(&args, &["--grammar-search", "coarse"]);
    }
    let o = run(&["search", "--model", &model, &rec, "--bogus"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&["search", "--model", &model, &rec, "--top", "x"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn bad_datasets_write_nothing() {
    let f = fixture();
    let out = f.s("never");
    fails_with(
        &["train", &f.s("missing"), "--out", &out],
        &["missing", "not found"],
    );
    std::fs::create_dir_all(f.path("emptyset/task")).unwrap();
    fails_with(
        &["train", &f.s("emptyset"), "--out", &out],
        &["emptyset", "no recordings"],
    );
    // A task whose only recording gives one example per action.
    let one = f.path("one/milk_pouring");
    std::fs::create_dir_all(&one).unwrap();
    std::fs::copy(
        f.path("data/milk_pouring/rec_000.csv"),
        one.join("rec_000.csv"),
    )
    .unwrap();
    fails_with(
        &["train", &f.s("one"), "--out", &out],
        &["1 training example", "at least 2"],
    );
    fails_with(&["evaluate", &f.s("one")], &["at least 2"]);
    // A bad recording anywhere in the dataset stops training before anything is written.
    let mixed = f.path("mixed/milk_pouring");
    std::fs::create_dir_all(&mixed).unwrap();
    for r in ["rec_000.csv", "rec_001.csv", "rec_002.csv"] {
        std::fs::copy(f.path("data/milk_pouring").join(r), mixed.join(r)).unwrap();
    }
    write(
        f,
        "mixed/milk_pouring/rec_009.csv",
        "t,event,x,y,z\n0,0,1,1,1\n-1,0,1,1,1\n",
    );
    fails_with(
        &["train", &f.s("mixed"), "--out", &out],
        &["rec_009.csv", "line 3"],
    );
    let list = write(
        f,
        "list.txt",
        "# train on these\nmilk_pouring/rec_000\nmilk_pouring/rec_404\n",
    );
    fails_with(
        &["train", &f.s("data"), "--out", &out, "--recordings", &list],
        &["list.txt", "line 3", "rec_404"],
    );
    let list = write(f, "list2.txt", "milk_pouring\n");
    fails_with(
        &["train", &f.s("data"), "--out", &out, "--recordings", &list],
        &["line 1"],
    );
    fails_with(
        &["train", &f.s("data"), "--out", &out, "--states", "0"],
        &["--states"],
    );
    fails_with(
        &["train", &f.s("data"), "--out", &out, "--epsilon", "0.7"],
        &["--epsilon"],
    );
    assert!(
        !Path::new(&out).exists(),
        "a failed command left output behind"
    );
    // synth refuses to overwrite without --force.
    fails_with(&["synth", "--out", &f.s("data")], &["already exists"]);
}

#[test]
fn train_on_a_listed_subset() {
    let f = fixture();
    let list = write(
        f,
        "subset.txt",
        "milk_pouring/rec_000.csv\nmilk_pouring/rec_001\nmilk_pouring/rec_002\n",
    );
    let out = f.s("subset-models");
    let v = json(&run(&[
        "train",
        &f.s("data"),
        "--out",
        &out,
        "--recordings",
        &list,
        "--task",
        "milk_pouring",
        "--phmm-states",
        "8",
        "--json",
    ]));
    assert_eq!(v["models"].as_array().unwrap().len(), 3);
    assert!(f.path("subset-models/milk_pouring/pour.json").is_file());
    assert!(!f.path("subset-models/peg_in_hole").exists());
}

/// Several recordings end to end: an observation of several pool blocks (1,024 starts) with one
/// occurrence of each action per recording. Task decoding and `--all` must find the grasps in
/// most of the recordings, not only in the best block.
#[test]
fn long_observations_are_searched_block_by_block() {
    let f = fixture();
    let (mut csv, mut truth) = (String::from("t,event,x,y,z,label\n"), Vec::new());
    let mut k = 0usize;
    for i in 0..5 {
        let text =
            std::fs::read_to_string(f.path(&format!("data/milk_pouring/rec_00{i}.csv"))).unwrap();
        let mut grasp: Option<(usize, usize)> = None;
        for line in text.lines().skip(1) {
            let fields: Vec<&str> = line.split(',').collect();
            if fields[5] == "grasp" {
                grasp = Some((grasp.map_or(k, |g| g.0), k));
            }
            csv.push_str(&format!(
                "{:.4},{}\n",
                k as f64 / 30.0,
                fields[1..].join(",")
            ));
            k += 1;
        }
        truth.push(grasp.expect("a grasp in every recording"));
    }
    assert!(k > 3 * 1024, "only {k} samples: not several blocks");
    let rec = write(f, "long/five.csv", &csv);
    let hit = |segs: &[(usize, usize)]| {
        truth
            .iter()
            .filter(|&&(a, b)| {
                segs.iter()
                    .any(|&(s, e)| actionspot::backend::search::interval_iou(s, e, a, b) >= 0.5)
            })
            .count()
    };
    let models = f.s("models");
    let grasps = |extra: &[&str]| -> Vec<(usize, usize)> {
        let mut args = vec!["extract", "--models", &models, &rec, "--json"];
        args.extend(extra);
        json(&run(&args))["actions"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["action"] == "grasp" && a["task"] == "milk_pouring")
            .map(|a| {
                let at = |k: &str| a[k].as_u64().unwrap() as usize;
                (at("start"), at("end"))
            })
            .collect()
    };
    let chain = grasps(&["--task", "milk_pouring"]);
    // These fixture models have 12 states; decoding hits 4 of 5 and `--all` 5 of 5 today.
    assert!(
        hit(&chain) >= 3,
        "decoding hit {} of 5 grasps: {chain:?}",
        hit(&chain)
    );
    let all = grasps(&["--all"]);
    assert!(
        hit(&all) >= 4,
        "--all hit {} of 5 grasps: {all:?}",
        hit(&all)
    );
}

/// Progress bars are for a terminal: with stderr a pipe (as in this test) `train` and
/// `evaluate` write no bar, no ETA and no cursor control, only what they always print.
#[test]
fn no_progress_bar_off_a_terminal() {
    let f = fixture();
    let out = tempfile::tempdir().unwrap();
    let models = out.path().join("m").display().to_string();
    let data = f.s("data");
    for args in [
        vec!["train", &data, "--out", &models, "--phmm-states", "8"],
        vec!["evaluate", &data, "--mode", "paper", "--phmm-states", "8"],
    ] {
        let o = run(&args);
        let err = stderr(&o);
        assert!(o.status.success(), "{args:?}: {err}");
        for bar in ["ETA", "\r", "\x1b[", "=>"] {
            assert!(
                !err.contains(bar),
                "{args:?} wrote {bar:?} to a pipe: {err:?}"
            );
        }
    }
}
