//! The KIT importer's variants and refusals through the CLI: hand names in any spelling,
//! metres vs millimetres (decided from the data, `--units` overrides), the ZED sample, takes
//! with no hand or a hand that never moves, unsafe names, sparse frame spans, many takes with
//! large frame numbers, and `spatial_relations` events.

use std::path::Path;

mod common;
use common::{fails_with, json, run};

/// One object of a frame file: a box of the given half sizes around `c`.
fn obj(name: &str, class: &str, c: [f64; 3], half: [f64; 3]) -> String {
    format!(
        r#"{{"bounding_box": {{"x0": {}, "x1": {}, "y0": {}, "y1": {}, "z0": {}, "z1": {}}},
            "certainty": 1.0, "class_index": 0, "class_name": "{class}", "colour": [0, 0, 0],
            "instance_name": "{name}"}}"#,
        c[0] - half[0],
        c[0] + half[0],
        c[1] - half[1],
        c[1] + half[1],
        c[2] - half[2],
        c[2] + half[2]
    )
}

struct Spec<'a> {
    right: (&'a str, &'a str),
    left: (&'a str, &'a str),
    /// Metres per unit of the written coordinates: 0.001 writes millimetres, 1.0 metres.
    unit_m: f64,
    /// Frame numbers written.
    frames: Vec<usize>,
    subject: &'a str,
    task: &'a str,
}

impl Default for Spec<'_> {
    fn default() -> Self {
        Spec {
            right: ("RightHand_4", "RightHand"),
            left: ("LeftHand_5", "LeftHand"),
            unit_m: 0.001,
            frames: (0..8).collect(),
            subject: "subject_0",
            task: "task_x",
        }
    }
}

/// The right hand reaches the whisk (within 140 mm from frame 2) and leaves (frame 5).
const HAND_X_MM: [f64; 8] = [400.0, 250.0, 100.0, 100.0, 100.0, 300.0, 400.0, 420.0];

fn write_source(root: &Path, s: &Spec, take: &str) {
    let dir = root.join(format!(
        "derived_data/{}/{}/{take}/3d_objects",
        s.subject, s.task
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let gt = root.join(format!("ground_truth/{}/{}", s.subject, s.task));
    std::fs::create_dir_all(&gt).unwrap();
    let last = *s.frames.last().unwrap();
    std::fs::write(
        gt.join(format!("{take}.json")),
        format!(
            r#"{{"right_hand": [0, [1, 4, "whisk_2"], 2, [5, 4, "whisk_2"], {last}],
                 "left_hand": [0, [0, null, null], {last}]}}"#
        ),
    )
    .unwrap();
    let u = 0.001 / s.unit_m; // written units per mm
    for (i, &n) in s.frames.iter().enumerate() {
        let x = HAND_X_MM[i % HAND_X_MM.len()];
        let body = format!(
            "[{}, {}, {}]",
            obj(
                s.right.0,
                s.right.1,
                [x * u, 0.0, 1000.0 * u],
                [50.0 * u, 100.0 * u, 25.0 * u]
            ),
            obj(
                s.left.0,
                s.left.1,
                [(-900.0 - i as f64) * u, 0.0, 1000.0 * u],
                [50.0 * u, 100.0 * u, 25.0 * u]
            ),
            obj(
                "whisk_2",
                "whisk",
                [0.0, 0.0, 1000.0 * u],
                [25.0 * u, 100.0 * u, 25.0 * u]
            )
        );
        std::fs::write(dir.join(format!("frame_{n}.json")), body).unwrap();
    }
}

fn import_json(src: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let (s, o) = (src.display().to_string(), out.display().to_string());
    let mut args = vec!["import", "kit-bimacs", &s, "--out", &o, "--json"];
    args.extend_from_slice(extra);
    json(&args)
}

fn read_csv(p: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn hand_names_and_units_variants_import_to_the_same_recording() {
    let dir = tempfile::tempdir().unwrap();
    let mocap = dir.path().join("mocap");
    write_source(&mocap, &Spec::default(), "take_0");
    let zed = dir.path().join("zed");
    write_source(
        &zed,
        &Spec {
            right: ("right hand_1", "right hand"),
            left: ("left hand_1", "left hand"),
            unit_m: 1.0,
            ..Spec::default()
        },
        "take_0",
    );
    let a = import_json(&mocap, &dir.path().join("a"), &[]);
    let b = import_json(&zed, &dir.path().join("b"), &[]);
    assert_eq!(a["units"], serde_json::json!(["mm"]));
    assert_eq!(b["units"], serde_json::json!(["m"]));
    assert_eq!(b["recordings"][0]["units_from"], "data");
    let rel = "kit_task_x_right/subject_0_take_0.csv";
    let (ra, rb) = (
        read_csv(&dir.path().join("a").join(rel)),
        read_csv(&dir.path().join("b").join(rel)),
    );
    assert_eq!(ra.len(), 8);
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!(x[1], y[1], "events differ");
        assert_eq!(x[5], y[5], "labels differ");
        for c in 2..5 {
            let (p, q): (f64, f64) = (x[c].parse().unwrap(), y[c].parse().unwrap());
            assert!((p - q).abs() < 1e-12, "{p} vs {q}");
        }
    }
    // Touch at frame 2, release at frame 5, in both units.
    let events: Vec<&str> = rb.iter().map(|r| r[1].as_str()).collect();
    assert_eq!(events, ["0", "0", "1", "0", "0", "1", "0", "0"]);
    // Positions are metres whatever the source unit: the hand starts 0.4 m from the whisk.
    assert_eq!(rb[0][2].parse::<f64>().unwrap(), 0.4);
}

#[test]
fn units_override_is_reported_and_a_wrong_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let zed = dir.path().join("zed");
    write_source(
        &zed,
        &Spec {
            unit_m: 1.0,
            ..Spec::default()
        },
        "take_0",
    );
    let v = import_json(&zed, &dir.path().join("m"), &["--units", "m"]);
    assert_eq!(v["recordings"][0]["units_from"], "--units");
    // Metres read as millimetres: the hand moves by less than 1 mm, a one-line refusal.
    let out = dir.path().join("mm");
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &zed.display().to_string(),
            "--out",
            &out.display().to_string(),
            "--units",
            "mm",
        ],
        &["3d_objects", "never moves", "read as mm"],
    );
    assert!(!out.exists());
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &zed.display().to_string(),
            "--out",
            "x",
            "--units",
            "cm",
        ],
        &["--units"],
    );
}

#[test]
fn the_zed_sample_imports_with_positions_and_events() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/kit-bimacs-zed");
    if !src.join("zed_derived_data").is_dir() {
        eprintln!("skipping: {} is absent", src.display());
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("zed");
    let v = import_json(&src, &out, &[]);
    assert_eq!(v["units"], serde_json::json!(["m"]));
    let recs = v["recordings"].as_array().unwrap();
    // Two people (subjects 2 and 3), 10 takes each, both hands.
    assert_eq!(recs.len(), 40);
    let rates = v["event_rates"].as_array().unwrap();
    assert_eq!(rates.len(), 4, "one row per person and hand: {rates:?}");
    for r in rates {
        assert_eq!(r["takes"], 10, "{r}");
        assert!(r["per_second"].as_f64().unwrap() > 0.0, "{r}");
    }
    for r in recs {
        assert!(r["events"].as_u64().unwrap() >= 2, "{r}");
        assert!(r["samples"].as_u64().unwrap() > 500, "{r}");
        let p = out
            .join(r["task"].as_str().unwrap())
            .join(format!("{}.csv", r["recording"].as_str().unwrap()));
        let rows = read_csv(&p);
        let moving = rows
            .iter()
            .filter(|row| row[2].parse::<f64>().unwrap().abs() > 0.01)
            .count();
        assert!(moving > rows.len() / 2, "{}: x is mostly 0", p.display());
    }
    // Relation events exist in this source.
    let v = import_json(&src, &dir.path().join("rel"), &["--events", "relations"]);
    let rel: u64 = v["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["relation_events"].as_u64().unwrap())
        .sum();
    assert!(rel > 20, "{rel}");
}

#[test]
fn a_take_without_a_hand_or_with_a_frozen_hand_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("nohand");
    write_source(
        &src,
        &Spec {
            right: ("Spoon_1", "Spoon"),
            ..Spec::default()
        },
        "take_0",
    );
    let out = dir.path().join("out");
    let s = src.display().to_string();
    let o = out.display().to_string();
    fails_with(
        &["import", "kit-bimacs", &s, "--out", &o],
        &["take_0/3d_objects", "no right hand track", "Spoon_1"],
    );
    assert!(!out.exists());
    // The left hand alone imports.
    let v = json(&[
        "import",
        "kit-bimacs",
        &s,
        "--out",
        &o,
        "--hand",
        "left",
        "--json",
    ]);
    assert_eq!(v["recordings"].as_array().unwrap().len(), 1);

    // A second take whose right hand never moves fails the whole import, nothing written.
    let frozen = dir.path().join("frozen");
    write_source(&frozen, &Spec::default(), "take_0");
    write_source(&frozen, &Spec::default(), "take_1");
    let f1 = frozen.join("derived_data/subject_0/task_x/take_1/3d_objects");
    for k in 0..8 {
        let body = format!(
            "[{}, {}]",
            obj(
                "RightHand_4",
                "RightHand",
                [300.0, 0.0, 0.0],
                [50.0, 100.0, 25.0]
            ),
            obj(
                "LeftHand_5",
                "LeftHand",
                [k as f64 * 10.0, 0.0, 0.0],
                [50.0, 100.0, 25.0]
            )
        );
        std::fs::write(f1.join(format!("frame_{k}.json")), body).unwrap();
    }
    let out2 = dir.path().join("out2");
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &frozen.display().to_string(),
            "--out",
            &out2.display().to_string(),
        ],
        &["take_1/3d_objects", "right hand never moves"],
    );
    assert!(!out2.exists());
}

#[test]
fn fps_must_be_finite_and_positive() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    write_source(&src, &Spec::default(), "take_0");
    for fps in ["0", "-1", "inf", "NaN", "1e-310", "1e300"] {
        let out = dir.path().join("out");
        fails_with(
            &[
                "import",
                "kit-bimacs",
                &src.display().to_string(),
                "--out",
                &out.display().to_string(),
                &format!("--fps={fps}"),
            ],
            &["--fps"],
        );
        assert!(!out.exists());
    }
}

#[test]
fn names_that_cannot_be_file_names_are_refused() {
    for (subject, task) in [
        ("subject_0", "task:x"),
        ("subject_0", "..task"),
        ("sub~0", "t"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let src = dir.path().join("src");
        write_source(
            &src,
            &Spec {
                subject,
                task,
                ..Spec::default()
            },
            "take_0",
        );
        let bad = if subject == "subject_0" {
            task
        } else {
            subject
        };
        fails_with(
            &[
                "import",
                "kit-bimacs",
                &src.display().to_string(),
                "--out",
                &dir.path().join("out").display().to_string(),
            ],
            &[bad, "cannot name an output file"],
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let long = format!("take_{}", "9".repeat(130));
    write_source(&src, &Spec::default(), &long);
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &src.display().to_string(),
            "--out",
            &dir.path().join("out").display().to_string(),
        ],
        &["take name", "cannot name an output file"],
    );
}

#[test]
fn many_takes_with_large_frame_numbers_stream_and_sparse_spans_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let spec = Spec {
        frames: (999_990..1_000_000 - 2).collect(),
        ..Spec::default()
    };
    for k in 0..80 {
        write_source(&src, &spec, &format!("take_{k}"));
    }
    let out = dir.path().join("out");
    let o = run(&[
        "import",
        "kit-bimacs",
        &src.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let recs = v["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 160);
    // Each recording holds its own 8 frames, timed from its first frame number, not 10^6 rows.
    assert!(recs.iter().all(|r| r["samples"] == 8));
    let rows = read_csv(&out.join("kit_task_x_right/subject_0_take_7.csv"));
    assert_eq!(rows.len(), 8);
    let t0: f64 = rows[0][0].parse().unwrap();
    assert!((t0 - 999_990.0 / 60.0).abs() < 1e-9, "{t0}");
    // Labels keep their absolute frame numbers: `hold` from frame 2 to the last frame.
    assert!(rows[..7].iter().all(|r| r[5] == "hold"), "{rows:?}");

    // Two frame files a million frames apart: refused, not a million held rows.
    let sparse = dir.path().join("sparse");
    write_source(
        &sparse,
        &Spec {
            frames: vec![0, 1, 2, 3, 4, 5, 6, 999_998],
            ..Spec::default()
        },
        "take_0",
    );
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &sparse.display().to_string(),
            "--out",
            &dir.path().join("o2").display().to_string(),
        ],
        &["3d_objects", "more than half of the span is missing"],
    );
}

#[test]
fn spatial_relations_give_debounced_events() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    let spec = Spec {
        frames: (0..60).collect(),
        ..Spec::default()
    };
    write_source(&src, &spec, "take_0");
    // Objects are listed right hand (0), left hand (1), whisk (2) in every frame. The right
    // hand moves together with the whisk in frames 20-39, flickers in frame 58.
    let rel = src.join("derived_data/subject_0/task_x/take_0/spatial_relations");
    std::fs::create_dir_all(&rel).unwrap();
    for k in 0..60 {
        let together = (20..40).contains(&k) || k == 58;
        let body = if together {
            r#"[{"subject_index": 2, "relation_name": "moving together", "object_index": 0},
                {"subject_index": 0, "relation_name": "above", "object_index": 1}]"#
        } else {
            r#"[{"subject_index": 0, "relation_name": "above", "object_index": 1}]"#
        };
        std::fs::write(rel.join(format!("frame_{k}.json")), body).unwrap();
    }
    let out = dir.path().join("out");
    let v = import_json(&src, &out, &["--events", "relations", "--hand", "right"]);
    assert_eq!(v["recordings"][0]["relation_events"], 2);
    let rows = read_csv(&out.join("kit_task_x_right/subject_0_take_0.csv"));
    let on: Vec<usize> = (0..rows.len()).filter(|&k| rows[k][1] == "1").collect();
    assert_eq!(on, vec![20, 40]);
    // Touch events are unchanged by the default source, and `both` is their union.
    let v = import_json(
        &src,
        &dir.path().join("b"),
        &["--events", "both", "--hand", "right"],
    );
    let r = &v["recordings"][0];
    let touch = r["touch_events"].as_u64().unwrap();
    assert!(
        touch > 0 && r["events"].as_u64().unwrap() >= touch.max(2),
        "{r}"
    );
    // Without a relations folder, asking for relation events warns and is not silent.
    std::fs::remove_dir_all(&rel).unwrap();
    let o = run(&[
        "import",
        "kit-bimacs",
        &src.display().to_string(),
        "--out",
        &dir.path().join("c").display().to_string(),
        "--events",
        "relations",
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no spatial_relations folder"));
}

#[test]
fn touch_takes_adaptive_or_on_off_frames_and_refuses_anything_else() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    write_source(&src, &Spec::default(), "take_0");
    // The right hand is within 140 mm of the whisk for frames 2-4 (three frames).
    let touches = |touch: &str, name: &str| {
        let v = import_json(
            &src,
            &dir.path().join(name),
            &["--hand", "right", &format!("--touch={touch}")],
        );
        v["recordings"][0]["touch_events"].as_u64().unwrap()
    };
    assert_eq!(touches("140,150", "a"), 2);
    assert_eq!(touches("140,150,3", "b"), 2);
    // A touch of three frames does not hold four.
    assert_eq!(touches("140,150,4", "c"), 0);
    // Eight frames are too few for a pair's own distribution: no touch, and no error.
    assert_eq!(touches("adaptive", "d"), 0);
    for bad in [
        "",
        "adaptivex",
        "140",
        "140,150,15,3",
        "150,140",
        "nan,150",
        "140,inf",
        "140,150,0",
        "140,150,-1",
        "140,150,1.5",
        "140,150,x",
        "140,150,99999999999999999999999",
    ] {
        let out = dir.path().join("bad");
        fails_with(
            &[
                "import",
                "kit-bimacs",
                &src.display().to_string(),
                "--out",
                &out.display().to_string(),
                &format!("--touch={bad}"),
            ],
            &["--touch"],
        );
        assert!(!out.exists());
    }
}

/// `--position object|other-hand`: the hand's x, y, z relative to the whisk or to the other
/// hand (metres, events and labels unchanged); `absolute` is the default's bytes; a take with
/// no object besides the hands is refused for `object` (one line naming the take, nothing
/// written), and an unknown position is a usage error.
#[test]
fn position_is_relative_to_the_object_or_the_other_hand() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src");
    write_source(&src, &Spec::default(), "take_0");
    for p in ["absolute", "object", "other-hand"] {
        import_json(&src, &dir.path().join(p), &["--position", p]);
    }
    import_json(&src, &dir.path().join("default"), &[]);
    let right = "kit_task_x_right/subject_0_take_0.csv";
    let left = "kit_task_x_left/subject_0_take_0.csv";
    for rel in [right, left] {
        let bytes = |p: &str| std::fs::read(dir.path().join(p).join(rel)).unwrap();
        assert_eq!(bytes("absolute"), bytes("default"));
    }
    let csv = |p: &str, rel: &str| read_csv(&dir.path().join(p).join(rel));
    let num = |s: &str| s.parse::<f64>().unwrap();
    let (abs, rel, other) = (
        csv("absolute", right),
        csv("object", right),
        csv("other-hand", right),
    );
    let abs_left = csv("absolute", left);
    for i in 0..abs.len() {
        // Events and labels do not depend on the position.
        assert_eq!((&abs[i][1], &abs[i][5]), (&rel[i][1], &rel[i][5]));
        assert_eq!((&abs[i][1], &abs[i][5]), (&other[i][1], &other[i][5]));
        // The whisk sits at the origin at the hands' height: relative x is the hand's x, z 0.
        let x = HAND_X_MM[i] / 1000.0;
        assert!((num(&rel[i][2]) - x).abs() < 1e-12, "{:?}", rel[i]);
        assert!(num(&rel[i][4]).abs() < 1e-12, "{:?}", rel[i]);
        assert!((num(&abs[i][4]) - 1.0).abs() < 1e-12, "{:?}", abs[i]);
        // Minus the left hand, which is at -0.9 m - i mm.
        let d = num(&other[i][2]) - (num(&abs[i][2]) - num(&abs_left[i][2]));
        assert!(d.abs() < 1e-12 && (num(&other[i][2]) - x - 0.9 - i as f64 / 1000.0).abs() < 1e-12);
    }

    // Only the two hands in every frame: `object` has no reference, the others import.
    let bare = dir.path().join("bare");
    write_source(&bare, &Spec::default(), "take_0");
    let frames = bare.join("derived_data/subject_0/task_x/take_0/3d_objects");
    for (k, &x) in HAND_X_MM.iter().enumerate() {
        let body = format!(
            "[{}, {}]",
            obj(
                "RightHand_4",
                "RightHand",
                [x, 0.0, 0.0],
                [50.0, 100.0, 25.0]
            ),
            obj(
                "LeftHand_5",
                "LeftHand",
                [-900.0 - k as f64, 0.0, 0.0],
                [50.0, 100.0, 25.0]
            )
        );
        std::fs::write(frames.join(format!("frame_{k}.json")), body).unwrap();
    }
    let out = dir.path().join("bare_out");
    let (s, o) = (bare.display().to_string(), out.display().to_string());
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &s,
            "--out",
            &o,
            "--position",
            "object",
        ],
        &["take_0/3d_objects", "--position object", "not a hand"],
    );
    assert!(!out.exists());
    import_json(&bare, &out, &["--position", "other-hand"]);
    fails_with(
        &[
            "import",
            "kit-bimacs",
            &s,
            "--out",
            &o,
            "--position",
            "sideways",
            "--force",
        ],
        &["--position"],
    );
}
