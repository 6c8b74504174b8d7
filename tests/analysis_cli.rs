//! The analysis commands as a user meets them (recognize, tune, compare, train --phase dtw),
//! on a small generated dataset (two tasks, six recordings each) to keep debug runs short.

#![allow(clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{json, ok};

fn fails_with(args: &[&str], needle: &str) {
    common::fails_with(args, &[needle]);
}

/// A dataset of two tasks with six recordings each, generated once.
fn data() -> &'static (tempfile::TempDir, PathBuf) {
    static D: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let small =
            common::small_dataset(dir.path(), "small", 5, &["milk_pouring", "peg_in_hole"], 6);
        (dir, small)
    })
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn recognize_reports_matrices_accuracy_and_rejection() {
    let (dir, d) = data();
    let out = dir.path().join("rec_out");
    let v = json(&[
        "recognize",
        s(d),
        "--phmm-states",
        "5",
        "--json",
        "--out",
        s(&out),
        "--phase",
        "dtw",
    ]);
    let models = v["models"].as_array().unwrap();
    assert_eq!(models.len(), 6);
    let m = &v["psm"]["matrix"];
    let rows = m["rows"].as_array().unwrap();
    // 6 recordings x 3 actions x 2 tasks, each row labelled task/action/recording/start-end.
    assert_eq!(rows.len(), 36);
    assert_eq!(rows[0].as_str().unwrap().split('/').count(), 4);
    for row in m["values"].as_array().unwrap() {
        assert_eq!(row.as_array().unwrap().len(), 6);
        assert!(row
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x.as_f64().unwrap() < 0.0));
    }
    for sec in [&v["psm"], &v["dtw"], &v["phmm"]["raw"], &v["phmm"]["mean"]] {
        let acc = sec["classification"]["accuracy"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&acc));
        let conf = sec["classification"]["confusion"].as_array().unwrap();
        assert_eq!(conf.len(), 6);
        let far = sec["rejection"]["system_far"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&far));
    }
    assert_eq!(
        v["dtw"]["emd_uniform_vs_warped"].as_array().unwrap().len(),
        6
    );
    // PHMM rows are the held-out quarter: round(6 / 4) = 2 (6 - round(4.5)=... 1 or 2) per action.
    let phmm_rows = v["phmm"]["raw"]["matrix"]["rows"].as_array().unwrap().len();
    assert!((6..=12).contains(&phmm_rows), "{phmm_rows}");
    for f in [
        "psm_matrix.csv",
        "phmm_matrix.csv",
        "phmm_mean_matrix.csv",
        "psm_dtw_matrix.csv",
        "recognize.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("psm_matrix.csv")).unwrap();
    assert_eq!(csv.lines().count(), 37);
    assert!(csv.starts_with("example,milk_pouring/grasp,"));
    // LOO differs from the subset average but has the same shape; tables print without --json.
    let loo = json(&[
        "recognize",
        s(d),
        "--phmm-states",
        "5",
        "--json",
        "--protocol",
        "loo",
        "--task",
        "milk_pouring",
    ]);
    assert_eq!(loo["psm"]["matrix"]["rows"].as_array().unwrap().len(), 18);
    assert_ne!(loo["psm"]["matrix"]["values"], v["psm"]["matrix"]["values"]);
    let table = ok(&[
        "recognize",
        s(d),
        "--phmm-states",
        "5",
        "--task",
        "peg_in_hole",
    ]);
    assert!(table.contains("accuracy") && table.contains("peg_in_hole/insert"));
    // Seeded: the same run gives the same document.
    let again = json(&[
        "recognize",
        s(d),
        "--phmm-states",
        "5",
        "--json",
        "--protocol",
        "loo",
        "--task",
        "milk_pouring",
    ]);
    assert_eq!(again, loo);
}

#[test]
fn tune_writes_models_and_compare_reads_them() {
    let (dir, d) = data();
    let models = dir.path().join("tuned");
    let v = json(&[
        "tune",
        s(d),
        "--out",
        s(&models),
        "--phmm-states",
        "4",
        "--json",
        "--folds",
        "3",
    ]);
    let tasks = v["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 2);
    for t in tasks {
        assert!(t["tuned_accuracy"].as_f64().unwrap() >= t["default_accuracy"].as_f64().unwrap());
        for c in t["choices"].as_array().unwrap() {
            let task = t["task"].as_str().unwrap();
            let action = c["action"].as_str().unwrap();
            let m: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(models.join(task).join(format!("{action}.json"))).unwrap(),
            )
            .unwrap();
            assert_eq!(m["psm"]["states"], c["states"]);
            assert_eq!(m["psm"]["epsilon"], c["epsilon"]);
        }
    }
    assert!(models.join("tune.json").is_file());
    // compare: models of different Ns are resampled; matrices symmetric, zero diagonal.
    let c = json(&["compare", s(&models), "--json"]);
    for d in ["emd", "chi_squared", "quadratic_form"] {
        let m = c[d].as_array().unwrap();
        assert_eq!(m.len(), 6);
        for i in 0..6 {
            assert_eq!(m[i][i].as_f64().unwrap(), 0.0);
            for j in 0..6 {
                assert_eq!(m[i][j], m[j][i]);
            }
        }
    }
    assert!(ok(&["compare", s(&models)]).contains("emd distance"));
}

#[test]
fn train_with_dtw_phase_writes_loadable_models() {
    let (dir, d) = data();
    let uni = dir.path().join("m_uniform");
    let dtw = dir.path().join("m_dtw");
    let base = [
        "train",
        s(d),
        "--task",
        "milk_pouring",
        "--phmm-states",
        "4",
    ];
    let mut a = base.to_vec();
    a.extend(["--out", s(&uni)]);
    ok(&a);
    let mut b = base.to_vec();
    b.extend(["--out", s(&dtw), "--phase", "dtw"]);
    ok(&b);
    let c = json(&["compare", s(&dtw), "--json"]);
    assert_eq!(c["models"].as_array().unwrap().len(), 3);
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("milk_pouring/grasp.json")).unwrap())
            .unwrap()
    };
    // Same format, same PHMM; only the PSM's phase mapping differs.
    assert_eq!(read(&uni)["format"], read(&dtw)["format"]);
    assert_eq!(read(&uni)["phmm"], read(&dtw)["phmm"]);
}

#[test]
fn bad_input_is_one_line_exit_2() {
    let (dir, d) = data();
    fails_with(&["recognize", "/nonexistent/data"], "/nonexistent/data");
    fails_with(&["recognize", s(d), "--task", "nope"], "nope");
    fails_with(&["recognize", s(d), "--band", "0"], "--band");
    fails_with(&["recognize", s(d), "--epsilon", "0.7"], "--epsilon");
    fails_with(
        &[
            "tune",
            s(d),
            "--out",
            s(&dir.path().join("t2")),
            "--folds",
            "1",
        ],
        "--folds",
    );
    fails_with(&["compare", s(&dir.path().join("no_models"))], "no_models");
    let bad = dir.path().join("bad_models/x");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("a.json"), "{\"format\": 1}").unwrap();
    fails_with(&["compare", s(&dir.path().join("bad_models"))], "a.json");
    assert!(!dir.path().join("t2").exists());
}
