//! Error paths the issue lists that tests/cli.rs does not already cover (there: missing
//! recording, empty dataset directory, one-recording task for train/evaluate, mismatched
//! format version, `NaN` token, empty observation and short observation for `search`). Every
//! case must be one `error:` line naming the culprit, exit code 2, no panic, nothing on stdout.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::{fails_with, run};

struct Fx {
    dir: tempfile::TempDir,
}

impl Fx {
    fn p(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }
    fn s(&self, rel: &str) -> String {
        self.p(rel).display().to_string()
    }
    fn write(&self, rel: &str, text: &str) -> String {
        let p = self.p(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }
}

/// peg_in_hole of a generated dataset and its models (small PHMMs: quick in debug builds).
fn fx() -> &'static Fx {
    static F: OnceLock<Fx> = OnceLock::new();
    F.get_or_init(|| {
        let f = Fx {
            dir: tempfile::tempdir().unwrap(),
        };
        common::small_dataset(f.dir.path(), "data", 5, &["peg_in_hole"], usize::MAX);
        let o = run(&[
            "train",
            &f.s("data"),
            "--out",
            &f.s("models"),
            "--phmm-states",
            "6",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        f
    })
}

fn a_model(f: &Fx) -> String {
    let dir = f.p("models/peg_in_hole");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files[0].display().to_string()
}

#[test]
fn missing_files_on_every_command() {
    let f = fx();
    let rec = f.s("data/peg_in_hole/rec_000.csv");
    let model = a_model(f);
    fails_with(
        &["score", "--model", &f.s("nope.json"), &rec],
        &["nope.json"],
    );
    fails_with(
        &["search", "--model", &f.s("nope.json"), &rec],
        &["nope.json"],
    );
    fails_with(
        &["extract", "--models", &f.s("nomodels"), &rec],
        &["nomodels", "not found"],
    );
    fails_with(
        &["extract", "--models", &f.s("models"), &f.s("gone.csv")],
        &["gone.csv"],
    );
    fails_with(
        &["score", "--model", &model, &f.s("gone.csv")],
        &["gone.csv"],
    );
    fails_with(&["evaluate", &f.s("nodata")], &["nodata", "not found"]);
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &f.s("nokit"),
            "--out",
            &f.s("kitout"),
        ],
        &["nokit", "not found"],
    );
    assert!(!f.p("kitout").exists());
}

#[test]
fn directories_without_recordings() {
    let f = fx();
    std::fs::create_dir_all(f.p("hollow/task_a")).unwrap();
    f.write("hollow/task_a/notes.txt", "not a recording\n");
    fails_with(&["evaluate", &f.s("hollow")], &["hollow", "no recordings"]);
    std::fs::create_dir_all(f.p("emptymodels/task")).unwrap();
    fails_with(
        &[
            "extract",
            "--models",
            &f.s("emptymodels"),
            &f.s("data/peg_in_hole/rec_000.csv"),
        ],
        &["emptymodels", "no models"],
    );
    // A KIT tree with the derived data but no takes in it.
    std::fs::create_dir_all(f.p("kit/optitrack_derived_data/subject0/task_x")).unwrap();
    std::fs::create_dir_all(f.p("kit/optitrack_data_ground_truth/subject_0")).unwrap();
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &f.s("kit"),
            "--out",
            &f.s("kitout2"),
        ],
        &["no takes"],
    );
    assert!(!f.p("kitout2").exists());
}

#[test]
fn an_action_with_one_example() {
    let f = fx();
    // Two recordings, but only the first is labelled: every action has one example.
    let dir = f.p("single/peg_in_hole");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(f.p("data/peg_in_hole/rec_000.csv"), dir.join("rec_000.csv")).unwrap();
    let text = std::fs::read_to_string(f.p("data/peg_in_hole/rec_001.csv")).unwrap();
    let unlabelled: String = text
        .lines()
        .map(|l| {
            let mut cols: Vec<&str> = l.split(',').collect();
            if l.starts_with("t,") {
                return format!("{l}\n");
            }
            cols.pop();
            format!("{},\n", cols.join(","))
        })
        .collect();
    std::fs::write(dir.join("rec_001.csv"), unlabelled).unwrap();
    fails_with(
        &["train", &f.s("single"), "--out", &f.s("never")],
        &["1 training example", "at least 2"],
    );
    assert!(!f.p("never").exists());
}

#[test]
fn model_format_version_and_non_finite_numbers() {
    let f = fx();
    let rec = f.s("data/peg_in_hole/rec_000.csv");
    let text = std::fs::read_to_string(a_model(f)).unwrap();
    let v2 = f.write(
        "badm/v2/peg_in_hole/grasp.json",
        &text.replace("actionspot.model.v1", "actionspot.model.v2"),
    );
    fails_with(&["search", "--model", &v2, &rec], &["field `format`", "v2"]);
    // The version check also guards `extract` over a whole models directory.
    fails_with(
        &["extract", "--models", &f.s("badm/v2"), &rec],
        &["grasp.json", "field `format`"],
    );
    // JSON has no NaN; an overflowing literal is how an infinity reaches a file.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["phmm"]["b"][0][0] = serde_json::json!(12345.678);
    let inf = f.write(
        "badm/inf.json",
        &v.to_string().replace("12345.678", "1e999"),
    );
    fails_with(
        &["search", "--model", &inf, &rec],
        &["inf.json", "invalid model JSON"],
    );
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["duration"] = serde_json::json!({"log_mean": 1.0, "log_sd": -1.0});
    let dur = f.write("badm/dur.json", &v.to_string());
    fails_with(&["score", "--model", &dur, &rec], &["field `duration`"]);
}

fn extract_modes() -> [&'static [&'static str]; 5] {
    [
        &["--mode", "paper"],
        &["--mode", "diverse"],
        &["--mode", "combined"],
        &["--all"],
        &["--task", "peg_in_hole"],
    ]
}

fn short_observation(f: &Fx) -> String {
    f.write(
        "obs/short.csv",
        "t,event,x,y,z\n0,0,0.1,0.2,0.3\n0.03,1,0.1,0.2,0.3\n0.06,0,0.1,0.2,0.3\n",
    )
}

#[test]
fn empty_observations_in_every_extraction_mode() {
    let f = fx();
    let models = f.s("models");
    let empty = f.write("obs/empty.csv", "t,event,x,y,z\n");
    for m in extract_modes() {
        let mut args = vec!["extract", "--models", &models, &empty, "--backend", "cpu"];
        args.extend_from_slice(m);
        fails_with(&args, &["empty.csv", "no samples"]);
    }
    fails_with(&["score", "--model", &a_model(f), &empty], &["no samples"]);
    // The paper's protocol refuses an observation shorter than every model's min length.
    let short = short_observation(f);
    fails_with(
        &[
            "extract",
            "--models",
            &models,
            &short,
            "--backend",
            "cpu",
            "--mode",
            "paper",
        ],
        &["short.csv", "fewer than the min length"],
    );
}

/// Every extraction mode refuses an observation shorter than a model's min length.
#[test]
fn short_observations_in_every_extraction_mode() {
    let f = fx();
    let models = f.s("models");
    let short = short_observation(f);
    for m in extract_modes() {
        let mut args = vec!["extract", "--models", &models, &short, "--backend", "cpu"];
        args.extend_from_slice(m);
        fails_with(&args, &["short.csv", "min"]);
    }
}

#[test]
fn import_refuses_to_overwrite_and_bad_fps() {
    let f = fx();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/kit-bimacs");
    if !src.join("optitrack_derived_data").is_dir() {
        eprintln!(
            "skipping import_refuses_to_overwrite_and_bad_fps: {} is absent",
            src.display()
        );
        return;
    }
    let src = src.display().to_string();
    std::fs::create_dir_all(f.p("exists")).unwrap();
    fails_with(
        &["import", "kit-bimacs", &src, "--out", &f.s("exists")],
        &["already exists", "--force"],
    );
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &src,
            "--out",
            &f.s("fps"),
            "--fps",
            "0",
        ],
        &["--fps"],
    );
    assert!(!f.p("fps").exists());
}

#[test]
fn kit_frames_with_absurd_coordinates_or_bad_truth() {
    let f = fx();
    let frames = f.p("kitbad/derived_data/subject0/task_x/take_0/3d_objects");
    std::fs::create_dir_all(&frames).unwrap();
    let obj = |name: &str, x: &str| {
        format!(
            r#"{{"bounding_box": {{"x0": {x}, "x1": {x}, "y0": 0, "y1": 1, "z0": 0, "z1": 1}},
                "certainty": 1.0, "class_name": "{name}", "instance_name": "{name}_1"}}"#
        )
    };
    // Finite, but the centre would overflow to infinity.
    std::fs::write(
        frames.join("frame_0.json"),
        format!("[{}, {}]", obj("RightHand", "1e308"), obj("cup", "0")),
    )
    .unwrap();
    f.write(
        "kitbad/ground_truth/subject_0/task_x/take_0.json",
        r#"{"right_hand": [0, [1, 0, "cup"], 1], "left_hand": [0, [0, null, null], 1]}"#,
    );
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &f.s("kitbad"),
            "--out",
            &f.s("kitbad_out"),
        ],
        &["frame_0.json", "field `[0].bounding_box`"],
    );
    std::fs::write(
        frames.join("frame_0.json"),
        format!("[{}, {}]", obj("RightHand", "10"), obj("cup", "0")),
    )
    .unwrap();
    f.write(
        "kitbad/ground_truth/subject_0/task_x/take_0.json",
        r#"{"right_hand": [0, [99, 0, "cup"], 1], "left_hand": [0, [0, null, null], 1]}"#,
    );
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &f.s("kitbad"),
            "--out",
            &f.s("kitbad_out"),
        ],
        &[
            "take_0.json",
            "field `right_hand[1]`",
            "unknown KIT action id 99",
        ],
    );
    f.write(
        "kitbad/ground_truth/subject_0/task_x/take_0.json",
        r#"{"right_hand": [0, [1, 0, "cup"], 1], "left_hand": [0, [0, null, null], 1]}"#,
    );
    // The right hand must move to be a track (tests/kit.rs covers the refusal).
    std::fs::write(
        frames.join("frame_1.json"),
        format!("[{}, {}]", obj("RightHand", "20"), obj("cup", "0")),
    )
    .unwrap();
    let o = run(&[
        "import",
        "kit-bimacs",
        &f.s("kitbad"),
        "--out",
        &f.s("kitbad_out"),
        "--hand",
        "right",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["recordings"].as_array().unwrap().len(), 1);
    assert!(f
        .p("kitbad_out/kit_task_x_right/subject0_take_0.csv")
        .is_file());
}
