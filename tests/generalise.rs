//! Cross-dataset and cross-subject evaluation through the CLI: `synth --subjects`,
//! `evaluate --leave-subject-out`, `evaluate --train A --test B` with its sanity warning on a
//! dataset in another length unit, and `transform`.

use std::path::Path;

mod common;
use common::{fails_with, json, ok, run};

/// Keep only `task` of a generated dataset (the evaluations below train one task).
fn only(root: &Path, task: &str) {
    for e in std::fs::read_dir(root).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() && p.file_name().unwrap() != task {
            std::fs::remove_dir_all(p).unwrap();
        }
    }
}

const FAST: [&str; 6] = ["--mode", "paper", "--phmm-states", "5", "--backend", "cpu"];

/// `synth --subjects 2 --per-subject 3 --seed SEED --out <dir>/subj`: the dataset and its path.
fn two_subjects(dir: &Path, seed: &str) -> (std::path::PathBuf, String) {
    let out = dir.join("subj");
    let o = out.display().to_string();
    ok(&[
        "synth",
        "--subjects",
        "2",
        "--per-subject",
        "3",
        "--seed",
        seed,
        "--out",
        &o,
    ]);
    (out, o)
}

#[test]
fn subjects_are_generated_and_left_out_one_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let (out, o) = two_subjects(dir.path(), "3");
    let styles: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("subjects.json")).unwrap()).unwrap();
    assert_eq!(styles.as_array().unwrap().len(), 2);
    assert!(out.join("peg_in_hole/subject_1_rec_002.csv").is_file());
    only(&out, "peg_in_hole");
    let mut args = vec!["evaluate", &o, "--leave-subject-out", "--json"];
    args.extend_from_slice(&FAST);
    let v = json(&args);
    assert_eq!(v["subjects"], serde_json::json!(["subject_0", "subject_1"]));
    let rows = v["held_out"]["tasks"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    // Each subject is tested on its own 3 recordings with models of the other's 3.
    for r in rows {
        assert_eq!(
            (
                r["train_recordings"].as_u64(),
                r["test_recordings"].as_u64()
            ),
            (Some(3), Some(3))
        );
    }
    assert_eq!(v["within"]["tasks"].as_array().unwrap().len(), 2);

    // The shipped single-style data has no subjects: a clear refusal.
    let pd = dir.path().join("p");
    std::fs::create_dir_all(&pd).unwrap();
    let plain = common::small_dataset(&pd, "plain", 3, &["peg_in_hole"], 3);
    fails_with(
        &[
            "evaluate",
            &plain.display().to_string(),
            "--leave-subject-out",
        ],
        &["rec_000", "subject"],
    );
    fails_with(
        &["synth", "--subjects", "0", "--out", &o, "--force"],
        &["--subjects"],
    );
}

/// Leave-one-subject-out in full mode ends, per held-out subject, with the open-world
/// benchmark: every task's models trained and calibrated on the other subjects, all loaded at
/// once on that subject's recordings end to end (the cross-person figure in one command).
#[test]
fn leave_subject_out_runs_the_open_world_benchmark_per_person() {
    let dir = tempfile::tempdir().unwrap();
    let (out, o) = two_subjects(dir.path(), "5");
    for e in std::fs::read_dir(&out).unwrap() {
        let p = e.unwrap().path();
        let keep = ["peg_in_hole", "box_opening"];
        if p.is_dir() && !keep.iter().any(|k| p.file_name().unwrap() == *k) {
            std::fs::remove_dir_all(p).unwrap();
        }
    }
    let v = json(&[
        "evaluate",
        &o,
        "--leave-subject-out",
        "--json",
        "--phmm-states",
        "5",
        "--backend",
        "cpu",
        "--subject-folds",
    ]);
    let ow = v["open_world"].as_array().unwrap();
    let subjects: Vec<&str> = ow.iter().map(|s| s["subject"].as_str().unwrap()).collect();
    assert_eq!(subjects, ["subject_0", "subject_1"]);
    for s in ow {
        let m = &s["mixed"][0];
        // The subject's 3 recordings of each of the 2 tasks, end to end.
        assert_eq!(m["recordings"].as_u64(), Some(6), "{m}");
        let methods: Vec<&str> = m["methods"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["method"].as_str().unwrap())
            .collect();
        assert!(methods.contains(&"joint") && methods.contains(&"truth"));
        let truth = m["methods"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["method"] == "truth")
            .unwrap();
        assert_eq!(truth["overall"]["hits"], m["occurrences"]);
    }
}

/// A copy of a dataset with positions multiplied by `f` (metres -> millimetres).
fn scaled_copy(src: &Path, dst: &Path, f: f64) {
    for task in std::fs::read_dir(src).unwrap() {
        let task = task.unwrap().path();
        let out = dst.join(task.file_name().unwrap());
        std::fs::create_dir_all(&out).unwrap();
        for file in std::fs::read_dir(&task).unwrap() {
            let file = file.unwrap().path();
            let text = std::fs::read_to_string(&file).unwrap();
            let mut lines = text.lines();
            let mut body = format!("{}\n", lines.next().unwrap());
            for l in lines {
                let mut c: Vec<String> = l.split(',').map(str::to_string).collect();
                for v in &mut c[2..5] {
                    *v = (v.parse::<f64>().unwrap() * f).to_string();
                }
                body.push_str(&c.join(","));
                body.push('\n');
            }
            std::fs::write(out.join(file.file_name().unwrap()), body).unwrap();
        }
    }
}

#[test]
fn train_on_one_dataset_test_on_another_and_warn_on_units() {
    let dir = tempfile::tempdir().unwrap();
    let (da, db) = (dir.path().join("da"), dir.path().join("db"));
    std::fs::create_dir_all(&da).unwrap();
    std::fs::create_dir_all(&db).unwrap();
    let a = common::small_dataset(&da, "a", 5, &["peg_in_hole"], 4);
    let b = common::small_dataset(&db, "b", 6, &["peg_in_hole"], 3);
    let (sa, sb) = (a.display().to_string(), b.display().to_string());
    let mut args = vec!["evaluate", "--train", &sa, "--test", &sb, "--json"];
    args.extend_from_slice(&FAST);
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = &v["tasks"][0];
    assert_eq!(
        (
            t["train_recordings"].as_u64(),
            t["test_recordings"].as_u64()
        ),
        (Some(4), Some(3))
    );
    assert!(!String::from_utf8_lossy(&o.stderr).contains("another scale"));
    // In full mode the open-world benchmark on the test dataset follows: B's 3 recordings
    // end to end, the models of A calibrated on A.
    let o = run(&[
        "evaluate",
        "--train",
        &sa,
        "--test",
        &sb,
        "--json",
        "--phmm-states",
        "5",
        "--backend",
        "cpu",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let m = &v["mixed"][0];
    assert_eq!(m["recordings"].as_u64(), Some(3), "{m}");
    let methods: Vec<&str> = m["methods"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|x| x["method"].as_str())
        .collect();
    assert!(
        methods.contains(&"joint") && methods.contains(&"open"),
        "{methods:?}"
    );
    let occurrences = m["occurrences"].as_u64().unwrap();
    let joint = m["methods"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["method"] == "joint")
        .unwrap();
    let c = &joint["overall"];
    assert_eq!(
        c["hits"].as_u64().unwrap() + c["misses"].as_u64().unwrap(),
        occurrences,
        "{c}"
    );

    let mm = dir.path().join("mm");
    scaled_copy(&b, &mm, 1000.0);
    let smm = mm.display().to_string();
    let mut args = vec!["evaluate", "--train", &sa, "--test", &smm, "--json"];
    args.extend_from_slice(&FAST);
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("another scale"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(
        line.starts_with("warning: task peg_in_hole") && line.contains("3 of 3"),
        "{line}"
    );
    assert!(err.contains("mean position far from"), "{err}");
    // --train without --test is a usage error.
    let o = run(&["evaluate", "--train", &sa]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn transform_centres_or_differentiates_positions() {
    let dir = tempfile::tempdir().unwrap();
    let a = common::small_dataset(dir.path(), "a", 5, &["peg_in_hole"], 2);
    let out = dir.path().join("c");
    ok(&[
        "transform",
        &a.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--features",
        "centred",
    ]);
    let text = std::fs::read_to_string(out.join("peg_in_hole/rec_000.csv")).unwrap();
    let mut x: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    x.sort_by(f64::total_cmp);
    assert!(x[x.len() / 2].abs() < 1e-12);
    fails_with(
        &[
            "transform",
            &a.display().to_string(),
            "--out",
            &out.display().to_string(),
            "--features",
            "x",
        ],
        &["--features"],
    );
}

/// The regularisation and augmentation options of `train`: refused when invalid (exit 2, one
/// line naming the field, nothing written), recorded in every model file when used, and an
/// augmented training is reproducible from its seed.
#[test]
fn regularisation_and_augmentation_are_validated_recorded_and_seeded() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::small_dataset(dir.path(), "d", 5, &["peg_in_hole"], 4);
    let d = data.display().to_string();
    let out = |name: &str| dir.path().join(name).display().to_string();
    let base = ["train", &d, "--phmm-states", "5", "--backend", "cpu"];
    let with = |extra: &[&str], to: &str| -> Vec<String> {
        let mut v: Vec<String> = base.iter().map(|s| s.to_string()).collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v.extend(["--out".to_string(), out(to)]);
        v
    };
    for (extra, needle) in [
        // The error names the flag typed, not the library's field (`params::PARAM_NAMES`).
        (&["--cov-shrink", "1.5"][..], "--cov-shrink must be"),
        (&["--cov-floor=-1"][..], "--cov-floor must be"),
        (&["--cov-floor", "NaN"][..], "--cov-floor must be"),
        (
            &["--phmm-samples-per-state", "0.5"][..],
            "--phmm-samples-per-state must be",
        ),
        (&["--augment", "21"][..], "--augment must be"),
    ] {
        let args = with(extra, "bad");
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        fails_with(&refs, &[needle]);
        assert!(!dir.path().join("bad").exists(), "{extra:?} wrote models");
    }
    let opts = [
        "--cov-shrink",
        "0.25",
        "--cov-floor",
        "1e-5",
        "--augment",
        "2",
        "--augment-seed",
        "9",
    ];
    let trained = |extra: &[&str], to: &str| -> Vec<(String, Vec<u8>)> {
        let args = with(extra, to);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&refs);
        let task = dir.path().join(to).join("peg_in_hole");
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&task)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                let name = p.file_name().unwrap().to_string_lossy().to_string();
                (name, std::fs::read(&p).unwrap())
            })
            .collect();
        files.sort();
        files
    };
    let a = trained(&opts, "a");
    let b = trained(&opts, "b");
    assert_eq!(a, b, "same augmentation seed, same model bytes");
    for (name, bytes) in &a {
        let v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
        let t = &v["training"];
        assert_eq!(t["regularisation"]["cov_shrink"], 0.25, "{name}");
        assert_eq!(t["augment"]["copies"], 2, "{name}");
        assert_eq!(t["augment"]["seed"], 9, "{name}");
    }
    let mut other = opts;
    other[7] = "10";
    assert_ne!(trained(&other, "c"), a, "another seed, other models");
    // Without the options the files carry no record, as before.
    let plain = trained(&[], "plain");
    assert!(plain
        .iter()
        .all(|(_, b)| !String::from_utf8_lossy(b).contains("\"training\"")));
    // Models trained with the options are read back by extract.
    let rec = data.join("peg_in_hole").join("rec_000.csv");
    ok(&[
        "extract",
        "--models",
        &out("a"),
        &rec.display().to_string(),
        "--backend",
        "cpu",
        "--json",
    ]);
}

/// Add event channels to every recording of `root`: `event:obj` = the recording's events,
/// `event:other` = none. Returns the recordings rewritten.
fn add_channels(root: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for task in std::fs::read_dir(root).unwrap() {
        for f in std::fs::read_dir(task.unwrap().path()).unwrap() {
            let p = f.unwrap().path();
            let text = std::fs::read_to_string(&p).unwrap();
            let mut lines = text.lines();
            assert_eq!(lines.next(), Some("t,event,x,y,z,label"));
            let mut new = String::from("t,event,event:obj,event:other,x,y,z,label\n");
            for l in lines {
                let (t, rest) = l.split_once(',').unwrap();
                let (e, rest) = rest.split_once(',').unwrap();
                new.push_str(&format!("{t},{e},{e},0,{rest}\n"));
            }
            std::fs::write(&p, new).unwrap();
            out.push(p);
        }
    }
    out.sort();
    out
}

/// Event channels through the CLI: hostile channel columns exit 2 with one line naming file,
/// line and field, nothing written; data with channels trains per-channel PSMs (stored in the
/// model file) and extracts; data without channels writes no channel key anywhere.
#[test]
fn event_channels_are_validated_trained_and_optional() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::small_dataset(dir.path(), "d", 5, &["peg_in_hole"], 4);
    let d = data.display().to_string();
    let plain_models = dir.path().join("plain").display().to_string();
    let train_args = |out: &str| -> Vec<String> {
        [
            "train",
            &d,
            "--phmm-states",
            "5",
            "--backend",
            "cpu",
            "--out",
            out,
        ]
        .map(String::from)
        .to_vec()
    };
    let train = |out: &str| {
        ok(&train_args(out)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>())
    };
    train(&plain_models);
    let rec = data
        .join("peg_in_hole")
        .join("rec_000.csv")
        .display()
        .to_string();
    let plain_det = ok(&[
        "extract",
        "--models",
        &plain_models,
        &rec,
        "--backend",
        "cpu",
        "--json",
    ]);
    assert!(!plain_det.contains("channel"), "{plain_det}");

    let recs = add_channels(&data);
    let models = dir.path().join("m").display().to_string();
    train(&models);
    for e in std::fs::read_dir(Path::new(&models).join("peg_in_hole")).unwrap() {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(e.unwrap().path()).unwrap()).unwrap();
        let names: Vec<&str> = v["channels"]
            .as_array()
            .expect("a channels field")
            .iter()
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["obj", "other"]);
        // `obj` repeats `event`: its PSM is the action's PSM.
        assert_eq!(v["channels"][0]["p_event"], v["psm"]["p_event"]);
    }
    let det = json(&[
        "extract",
        "--models",
        &models,
        &rec,
        "--per-model",
        "--backend",
        "cpu",
        "--json",
    ]);
    assert!(det.to_string().contains("\"channel_score\""), "{det}");

    // Hostile channel columns: the file, the line and the field, exit 2, no models written.
    let target = &recs[1];
    let good = std::fs::read_to_string(target).unwrap();
    let name = target.display().to_string();
    let bad = dir.path().join("bad").display().to_string();
    let cases: Vec<(String, Vec<String>)> = vec![
        (
            good.replacen("event:other", "event:obj", 1),
            vec![
                "line 1".into(),
                "field `event:obj`".into(),
                "more than once".into(),
            ],
        ),
        (
            {
                let extra: String = (0..33).map(|i| format!(",event:c{i}")).collect();
                let zeros: String = (0..33).map(|_| ",0").collect();
                let mut lines = good.lines();
                let mut s = format!("{}{extra}\n", lines.next().unwrap());
                for l in lines {
                    s.push_str(&format!("{l}{zeros}\n"));
                }
                s
            },
            vec![
                "line 1".into(),
                "field `event:c30`".into(),
                "more than 32".into(),
            ],
        ),
    ];
    // A bad value: row 3's `event:other` (the fourth field) becomes 2.
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    let mut fields: Vec<&str> = lines[2].split(',').collect();
    fields[3] = "2";
    lines[2] = fields.join(",");
    let bad_value = lines.join("\n") + "\n";
    for (text, needles) in cases.into_iter().chain([(
        bad_value,
        vec![
            "line 3".into(),
            "field `event:other`".into(),
            "expected 0 or 1".into(),
        ],
    )]) {
        std::fs::write(target, &text).unwrap();
        let mut all: Vec<&str> = needles.iter().map(String::as_str).collect();
        all.push(&name);
        let args = train_args(&bad);
        fails_with(&args.iter().map(String::as_str).collect::<Vec<_>>(), &all);
        assert!(!Path::new(&bad).exists(), "models written for {needles:?}");
    }
}

/// `train --score-norm` stores what it fitted only when asked (a normalised `--all` threshold
/// per action, normalised verifier features), deterministically; `extract` reads it (every
/// `--all` detection accepted, its margin in the normalised units); `watch`, which cannot
/// know a whole observation's candidates, refuses such models; default training writes
/// neither key.
#[test]
fn score_norm_is_stored_only_when_used_and_refused_by_watch() {
    let dir = tempfile::tempdir().unwrap();
    let (out, o) = two_subjects(dir.path(), "9");
    for e in std::fs::read_dir(&out).unwrap() {
        let p = e.unwrap().path();
        let keep = ["peg_in_hole", "box_opening"];
        if p.is_dir() && !keep.iter().any(|k| p.file_name().unwrap() == *k) {
            std::fs::remove_dir_all(p).unwrap();
        }
    }
    let train = |name: &str, extra: &[&str]| -> std::path::PathBuf {
        let m = dir.path().join(name);
        let ms = m.display().to_string();
        let mut args = vec![
            "train",
            &o,
            "--out",
            &ms,
            "--phmm-states",
            "5",
            "--backend",
            "cpu",
        ];
        args.extend_from_slice(extra);
        ok(&args);
        m
    };
    // Every `<task>/<action>.json` under a models directory, by path, with its text.
    let files = |m: &Path| -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = Vec::new();
        for task in std::fs::read_dir(m).unwrap() {
            let task = task.unwrap().path();
            if !task.is_dir() {
                continue;
            }
            for f in std::fs::read_dir(&task).unwrap() {
                let p = f.unwrap().path();
                if p.extension().is_some_and(|x| x == "json") {
                    let name = p.strip_prefix(m).unwrap().display().to_string();
                    v.push((name, std::fs::read_to_string(&p).unwrap()));
                }
            }
        }
        v.sort();
        v
    };
    let normed = train("normed", &["--score-norm", "--subject-folds"]);
    let again = train("again", &["--score-norm", "--subject-folds"]);
    let plain = train("plain", &["--subject-folds"]);
    let (n, p) = (files(&normed), files(&plain));
    assert!(!n.is_empty());
    assert_eq!(n, files(&again), "deterministic");
    for ((_, a), (_, b)) in n.iter().zip(&p) {
        let (a, b): (serde_json::Value, serde_json::Value) = (
            serde_json::from_str(a).unwrap(),
            serde_json::from_str(b).unwrap(),
        );
        let cal = &a["calibration"];
        assert!(cal["norm_threshold"].as_f64().unwrap().is_finite(), "{cal}");
        assert_eq!(cal["open_world"]["score_norm"], serde_json::json!(true));
        assert!(b["calibration"].get("norm_threshold").is_none());
        assert!(b["calibration"]["open_world"].get("score_norm").is_none());
        // What is not normalised is the same fit.
        assert_eq!(cal["weights"], b["calibration"]["weights"]);
        assert_eq!(cal["threshold"], b["calibration"]["threshold"]);
    }
    let obs = out.join("peg_in_hole/subject_1_rec_000.csv");
    let obs = obs.display().to_string();
    let ns = normed.display().to_string();
    let all = json(&[
        "extract",
        "--models",
        &ns,
        &obs,
        "--all",
        "--json",
        "--backend",
        "cpu",
    ]);
    let dets = all["actions"].as_array().unwrap();
    for d in dets {
        assert_eq!(d["accepted"], serde_json::json!(true), "{d}");
        assert!(d["margin"].as_f64().unwrap() >= 0.0, "{d}");
    }
    let joint = json(&[
        "extract",
        "--models",
        &ns,
        &obs,
        "--json",
        "--backend",
        "cpu",
    ]);
    assert_eq!(joint["method"], serde_json::json!("joint"));
    fails_with(
        &["watch", "--models", &ns, "--all", "--backend", "cpu"],
        &["--score-norm"],
    );
}
