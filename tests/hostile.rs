//! Hostile input, table-driven (issue 14). Each row of `cases()` names the files to create in
//! a fresh directory, the command line, the exit code and a substring of the one `error:`
//! line. Every row also checks: no panic; every stderr line short (< 500 characters); stdout
//! empty on failure; nothing created in the case directory except under the row's `writes`
//! path (nothing at all on failure), and no `.actionspot-tmp-*`/`.actionspot-old-*` left.
//! The classes of the issue (path traversal, allocation, unbounded reads, CPU denial of
//! service, output errors, partial output, NaN, flag ranges, error messages) are marked on
//! the rows; output pipes, concurrency and timing have their own tests below.

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

mod common;

/// A dataset (peg_in_hole) and models trained on it with small PHMMs, shared by every row.
struct Fx {
    dir: tempfile::TempDir,
}

impl Fx {
    fn p(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }
    fn rec(&self) -> String {
        std::fs::read_to_string(self.p("data/peg_in_hole/rec_000.csv")).unwrap()
    }
    fn model_json(&self) -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(self.p("models/peg_in_hole/insert.json")).unwrap(),
        )
        .unwrap()
    }
}

fn fx() -> &'static Fx {
    static F: OnceLock<Fx> = OnceLock::new();
    F.get_or_init(|| {
        let f = Fx {
            dir: tempfile::tempdir().unwrap(),
        };
        common::small_dataset(f.dir.path(), "data", 5, &["peg_in_hole"], 6);
        common::ok(&[
            "train",
            f.p("data").to_str().unwrap(),
            "--out",
            f.p("models").to_str().unwrap(),
            "--phmm-states",
            "4",
        ]);
        f
    })
}

/// The shared recording with every label replaced by `label` (where one was).
fn relabelled(label: &str) -> Vec<u8> {
    let text = fx().rec();
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        if i > 0 && !line.ends_with(',') {
            let cut = line.rfind(',').unwrap();
            out.push_str(&line[..=cut]);
            out.push_str(label);
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    out.into_bytes()
}

/// The shared model file with `edit` applied to its JSON.
fn model_with(edit: fn(&mut serde_json::Value)) -> Vec<u8> {
    let mut v = fx().model_json();
    edit(&mut v);
    serde_json::to_vec(&v).unwrap()
}

/// A PHMM of `s` states whose transition rows are uniform over all later states (full upper
/// triangle: band s - 1).
fn dense_phmm(v: &mut serde_json::Value, s: usize) {
    let p = &mut v["phmm"];
    let unit = serde_json::json!([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    p["states"] = s.into();
    p["initial"] = (0..s)
        .map(|i| if i == 0 { 1.0 } else { 0.0 })
        .collect::<Vec<f64>>()
        .into();
    p["transition"] = (0..s)
        .map(|i| {
            (0..s)
                .map(|j| if j >= i { 1.0 / (s - i) as f64 } else { 0.0 })
                .collect::<Vec<f64>>()
        })
        .collect::<Vec<_>>()
        .into();
    p["w"] = vec![unit.clone(); s].into();
    p["b"] = vec![serde_json::json!([0.0, 0.0, 0.0]); s].into();
    p["cov"] = vec![unit; s].into();
}

/// A recording of `n` samples with coordinates `v`.
fn recording_at(n: usize, v: &str) -> Vec<u8> {
    let mut s = String::from("t,event,x,y,z,label\n");
    for k in 0..n {
        s.push_str(&format!("{k},{},{v},{v},{v},\n", k % 2));
    }
    s.into_bytes()
}

/// One task with three 40,000-sample examples of one action (recognize needs three).
fn long_examples() -> Vec<u8> {
    let mut s = String::from("t,event,x,y,z,label\n");
    let mut k = 0;
    for _ in 0..3 {
        for i in 0..40_000 {
            let x = (i as f64 * 1e-3).sin();
            s.push_str(&format!("{k},{},{x},0,0,a\n", (i / 5000) % 2));
            k += 1;
        }
        for _ in 0..10 {
            s.push_str(&format!("{k},0,0,0,0,\n"));
            k += 1;
        }
    }
    s.into_bytes()
}

/// `recording_at(400, "0.1")` with its second data line (line 3) padded to exactly `len`
/// bytes (without its newline) by zeros in `x`.
fn padded(len: usize) -> Vec<u8> {
    let text = String::from_utf8(recording_at(400, "0.1")).unwrap();
    let (head, tail) = ("1,1,0.", ",0.1,0.1,");
    let line = format!("{head}{}{tail}", "0".repeat(len - head.len() - tail.len()));
    assert_eq!(line.len(), len);
    let mut lines: Vec<&str> = text.lines().collect();
    lines[2] = &line;
    (lines.join("\n") + "\n").into_bytes()
}

/// The longest line a recording may hold (`recording::MAX_LINE_BYTES`), and one byte more.
const MAX_LINE: usize = 64 << 10;

/// A model with an open-world calibration whose verifier has a coefficient of 1e308.
fn huge_verifier(v: &mut serde_json::Value) {
    v["calibration"]["open_world"] = serde_json::json!({
        "background": null,
        "verifier": [0.0, 1e308, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        "accept": 0.5, "positives": 3, "negatives": 9, "train_f1": 0.8
    });
}

enum Content {
    Text(&'static str),
    Bytes(fn() -> Vec<u8>),
    /// The shared recording / model file, unchanged.
    Rec,
    Model,
    Dir,
    /// A symbolic link with this target (as written: relative to the link's directory).
    Link(&'static str),
    /// A named pipe nobody writes (opening it for reading blocks).
    Fifo,
}

struct Case {
    name: &'static str,
    /// Files (relative to the case directory) to create first.
    files: &'static [(&'static str, Content)],
    /// `{D}` is the case directory, `{REC}` the shared recording, `{MODEL}` a shared model,
    /// `{MODELS}` the shared models directory, `{DATA}` the shared dataset.
    args: &'static [&'static str],
    code: i32,
    /// Substring of the `error:` line (exit 2), or of stdout (exit 0).
    expect: &'static str,
    /// The only path (relative to the case directory) a row may create.
    writes: Option<&'static str>,
    /// Lines stdout must hold (a batch: one per recording), when given.
    lines: Option<usize>,
}

use Content::*;

const fn fail(
    name: &'static str,
    files: &'static [(&'static str, Content)],
    args: &'static [&'static str],
    expect: &'static str,
) -> Case {
    Case {
        name,
        files,
        args,
        code: 2,
        expect,
        writes: None,
        lines: None,
    }
}

/// A row that succeeds: `expect` is in stdout, which holds `lines` lines when given.
const fn pass(
    name: &'static str,
    files: &'static [(&'static str, Content)],
    args: &'static [&'static str],
    expect: &'static str,
    lines: Option<usize>,
) -> Case {
    Case {
        name,
        files,
        args,
        code: 0,
        expect,
        writes: None,
        lines,
    }
}

fn cases() -> Vec<Case> {
    vec![
        // 1. Path traversal: names are checked where they enter.
        fail(
            "train: label climbing out of --out",
            &[
                (
                    "ds/peg_in_hole/rec_000.csv",
                    Bytes(|| relabelled("../../../escaped/x")),
                ),
                (
                    "ds/peg_in_hole/rec_001.csv",
                    Bytes(|| relabelled("../../../escaped/x")),
                ),
            ],
            &["train", "{D}/ds", "--out", "{D}/out/models"],
            "rec_000.csv: line 285, field `label`: name \"../../../escaped/x\" contains '/'",
        ),
        fail(
            "train: absolute label",
            &[
                (
                    "ds/peg_in_hole/rec_000.csv",
                    Bytes(|| relabelled("/tmp/actionspot-escaped")),
                ),
                (
                    "ds/peg_in_hole/rec_001.csv",
                    Bytes(|| relabelled("/tmp/actionspot-escaped")),
                ),
            ],
            &["train", "{D}/ds", "--out", "{D}/out"],
            "field `label`",
        ),
        fail(
            "train: label `..`",
            &[("ds/peg_in_hole/rec_000.csv", Bytes(|| relabelled("..")))],
            &["train", "{D}/ds", "--out", "{D}/out"],
            "must not start with '.'",
        ),
        fail(
            "tune: label climbing out of --out",
            &[(
                "ds/peg_in_hole/rec_000.csv",
                Bytes(|| relabelled("../../x")),
            )],
            &["tune", "{D}/ds", "--out", "{D}/out"],
            "field `label`",
        ),
        fail(
            "report: label climbing out of --out",
            &[(
                "ds/peg_in_hole/rec_000.csv",
                Bytes(|| relabelled("..\\..\\x")),
            )],
            &["report", "{D}/ds", "--out", "{D}/out"],
            "field `label`",
        ),
        fail(
            "train: task directory with a backslash",
            &[("ds/a\\b/rec_000.csv", Rec)],
            &["train", "{D}/ds", "--out", "{D}/out"],
            "task directory: name \"a\\\\b\" contains '\\\\'",
        ),
        fail(
            "train: recording name with a colon",
            &[("ds/peg_in_hole/c:x.csv", Rec)],
            &["train", "{D}/ds", "--out", "{D}/out"],
            "recording file name",
        ),
        fail(
            "extract: model whose action climbs out",
            &[(
                "m/peg_in_hole/insert.json",
                Bytes(|| model_with(|v| v["action"] = "../../evil".into())),
            )],
            &["extract", "--models", "{D}/m", "{REC}"],
            "field `action`",
        ),
        fail(
            "score: model whose task is absolute",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["task"] = "/etc".into())),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `task`",
        ),
        // 2. Allocation from untrusted numbers.
        fail(
            "search: --top 10^12",
            &[],
            &[
                "search",
                "--model",
                "{MODEL}",
                "{REC}",
                "--top",
                "1000000000000",
            ],
            "--top",
        ),
        fail(
            "extract: --top 10^12",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--top",
                "1000000000000",
            ],
            "--top",
        ),
        fail(
            "bench: --samples 10^12",
            &[],
            &["bench", "--extraction", "--samples", "1000000000000"],
            "--samples",
        ),
        fail(
            "recognize: DTW of 40,000-sample examples",
            &[("ds/t/rec_000.csv", Bytes(long_examples))],
            &[
                "recognize",
                "{D}/ds",
                "--phase",
                "dtw",
                "--phmm-states",
                "2",
            ],
            "alignment cells",
        ),
        // 3. Reading without a bound.
        fail(
            "score: recording /dev/zero",
            &[],
            &["score", "--model", "{MODEL}", "/dev/zero"],
            "line 1: line longer than",
        ),
        fail(
            "score: recording is a directory",
            &[("r.csv", Dir)],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "is a directory",
        ),
        fail(
            "score: model /dev/zero",
            &[],
            &["score", "--model", "/dev/zero", "{REC}"],
            "more than 67108864 bytes",
        ),
        fail(
            "extract: models /dev/zero",
            &[],
            &["extract", "--models", "/dev/zero", "{REC}"],
            "/dev/zero",
        ),
        fail(
            "train: --recordings /dev/zero",
            &[],
            &[
                "train",
                "{DATA}",
                "--out",
                "{D}/out",
                "--recordings",
                "/dev/zero",
            ],
            "/dev/zero",
        ),
        // 4. CPU denial of service: what a model may hold.
        fail(
            "score: 200 states with a full transition triangle",
            &[("m.json", Bytes(|| model_with(|v| dense_phmm(v, 200))))],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `phmm.transition`: 200 states with a transition band of 199",
        ),
        fail(
            "score: 1,001 states",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["phmm"]["states"] = 1001.into())),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `phmm.states`",
        ),
        fail(
            "search: action length 10^9",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["length"]["max"] = 1_000_000_000u64.into())),
            )],
            &["search", "--model", "{D}/m.json", "{REC}"],
            "field `length`",
        ),
        // 5 and 6: see the tests below the table (pipes, full disk, concurrency); one row here.
        fail(
            "train: output blocked half-way leaves nothing",
            &[("out/peg_in_hole/withdraw.json/blocker", Text("x"))],
            &["train", "{DATA}", "--out", "{D}/out", "--phmm-states", "2"],
            "withdraw.json",
        ),
        // 7. NaN: ranges and bounded coordinates.
        fail(
            "extract: coordinates of 1e308",
            &[("r.csv", Bytes(|| recording_at(400, "1e308")))],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "--mode",
                "paper",
                "{D}/r.csv",
            ],
            "line 2, field `x`: coordinate 1e308 is outside",
        ),
        fail(
            "extract: duration log_sd 1e-300",
            &[(
                "m/t/a.json",
                Bytes(|| model_with(|v| v["duration"]["log_sd"] = 1e-300.into())),
            )],
            &["extract", "--models", "{D}/m", "{REC}"],
            "field `duration`",
        ),
        fail(
            "score: covariance 1e-200 (finite Cholesky, beyond the eigenvalue range)",
            &[(
                "m.json",
                Bytes(|| {
                    model_with(|v| {
                        for c in v["phmm"]["cov"].as_array_mut().unwrap() {
                            *c = serde_json::json!([
                                [1e-200, 0.0, 0.0],
                                [0.0, 1e-200, 0.0],
                                [0.0, 0.0, 1e-200]
                            ]);
                        }
                    })
                }),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `phmm.cov`",
        ),
        fail(
            "score: W of 1e300",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["phmm"]["w"][0][0][0] = 1e300.into())),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `phmm.w`",
        ),
        fail(
            "extract: calibration weight 1e300",
            &[(
                "m/t/a.json",
                Bytes(|| model_with(|v| v["calibration"]["weights"]["psm"] = 1e300.into())),
            )],
            &["extract", "--models", "{D}/m", "{REC}"],
            "field `calibration`",
        ),
        Case {
            name: "extract: coordinates at the bound give finite scores",
            files: &[("r.csv", Bytes(|| recording_at(400, "-1e6")))],
            args: &[
                "extract",
                "--models",
                "{MODELS}",
                "--mode",
                "paper",
                "{D}/r.csv",
            ],
            code: 0,
            expect: "peg_in_hole",
            writes: None,
            lines: None,
        },
        // 8. Flags without ranges, flags a command does not use.
        fail(
            "train: --pool-size 0",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--pool-size", "0"],
            "--pool-size",
        ),
        fail(
            "extract: --pool-keep 0",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--pool-keep",
                "0",
            ],
            "--pool-keep",
        ),
        fail(
            "train: --phmm-states 5000",
            &[],
            &[
                "train",
                "{DATA}",
                "--out",
                "{D}/out",
                "--phmm-states",
                "5000",
            ],
            "--phmm-states",
        ),
        fail(
            "report: --phmm-states 0",
            &[],
            &["report", "{DATA}", "--out", "{D}/out", "--phmm-states", "0"],
            "--phmm-states",
        ),
        fail(
            "train: --states 65",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--states", "65"],
            "--states",
        ),
        fail(
            "search: --top 0",
            &[],
            &["search", "--model", "{MODEL}", "{REC}", "--top", "0"],
            "--top",
        ),
        fail(
            "tune: --folds 1",
            &[],
            &["tune", "{DATA}", "--out", "{D}/out", "--folds", "1"],
            "--folds",
        ),
        fail(
            "tune: --folds 10^6",
            &[],
            &["tune", "{DATA}", "--out", "{D}/out", "--folds", "1000000"],
            "--folds",
        ),
        fail(
            "extract: --top is not a flag of --mode combined",
            &[],
            &["extract", "--models", "{MODELS}", "{REC}", "--top", "5"],
            "--top and --ranking apply to --mode paper only",
        ),
        fail(
            "extract: --ranking with --all",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--all",
                "--ranking",
                "mean",
            ],
            "--mode paper only",
        ),
        fail(
            "extract: pool flags are not flags of --mode paper",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--mode",
                "paper",
                "--nms-iou",
                "0.3",
            ],
            "do not apply to --mode paper",
        ),
        fail(
            "extract: --nms-iou 0",
            &[],
            &["extract", "--models", "{MODELS}", "{REC}", "--nms-iou", "0"],
            "--nms-iou",
        ),
        fail(
            "recognize: pool flags are not its flags",
            &[],
            &["recognize", "{DATA}", "--pool-size", "5"],
            "unexpected argument '--pool-size'",
        ),
        fail(
            "bench: --samples without --extraction",
            &[],
            &["bench", "--samples", "5000"],
            "required arguments were not provided",
        ),
        fail(
            "bench: --size with --extraction",
            &[],
            &["bench", "--extraction", "--size", "small"],
            "--size",
        ),
        // 9. Error messages quote a short, escaped excerpt.
        fail(
            "score: 10 MB numeric field",
            &[(
                "r.csv",
                Bytes(|| format!("t,event,x,y,z\n0,0,{},0,0\n", "9".repeat(10 << 20)).into_bytes()),
            )],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "line 2: line longer than",
        ),
        fail(
            "score: 60 kB field inside the line limit",
            &[(
                "r.csv",
                Bytes(|| format!("t,event,x,y,z\n0,0,{}x,0,0\n", "9".repeat(60_000)).into_bytes()),
            )],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "field `x`: not a number: \"9999",
        ),
        fail(
            "score: file of NUL bytes",
            &[("r.csv", Bytes(|| vec![0u8; 100_000]))],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "line 1",
        ),
        fail(
            "score: NUL header within the line limit",
            &[(
                "r.csv",
                Bytes(|| {
                    let mut v = vec![0u8; 30_000];
                    v.push(b'\n');
                    v
                }),
            )],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "field `t`: required column missing",
        ),
        fail(
            "score: file name with a newline",
            &[("bad\nname.csv", Text("t,event,x,y,z\n0,0,1,1,nan\n"))],
            &["score", "--model", "{MODEL}", "{D}/bad\nname.csv"],
            "bad\\nname.csv: line 2, field `z`: not finite",
        ),
        fail(
            "score: 1 MB model format string",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["format"] = "f".repeat(1 << 20).into())),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "field `format`",
        ),
        fail(
            "score: 1 MB string where a number belongs",
            &[(
                "m.json",
                Bytes(|| model_with(|v| v["psm"]["epsilon"] = "e".repeat(1 << 20).into())),
            )],
            &["score", "--model", "{D}/m.json", "{REC}"],
            "invalid model JSON",
        ),
        fail(
            "train: --recordings line of 1 MB",
            &[("list.txt", Bytes(|| "x".repeat(1 << 20).into_bytes()))],
            &[
                "train",
                "{DATA}",
                "--out",
                "{D}/out",
                "--recordings",
                "{D}/list.txt",
            ],
            "list.txt: line 1",
        ),
        // Second round (issue 20). 1. Directory walks: no link to a directory followed, no
        // FIFO opened.
        pass(
            "search: a directory that links to itself twice",
            &[
                ("recs/a.csv", Rec),
                ("recs/loop", Link(".")),
                ("recs/sub/up", Link("..")),
            ],
            &["search", "--model", "{MODEL}", "{D}/recs"],
            "a.csv",
            Some(1),
        ),
        pass(
            "search: a FIFO named x.csv in the directory",
            &[("recs/a.csv", Rec), ("recs/x.csv", Fifo)],
            &["search", "--model", "{MODEL}", "{D}/recs"],
            "a.csv",
            Some(1),
        ),
        pass(
            "extract: a FIFO named x.json in --models",
            &[
                ("m/peg_in_hole/insert.json", Model),
                ("m/peg_in_hole/x.json", Fifo),
            ],
            &["extract", "--models", "{D}/m", "{REC}"],
            "peg_in_hole",
            None,
        ),
        // 2. --out never destroys or feeds back into an input.
        fail(
            "extract: --out is one of the recordings",
            &[("a.csv", Rec), ("b.csv", Rec)],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{D}/a.csv",
                "{D}/b.csv",
                "--out",
                "{D}/a.csv",
            ],
            "--out {D}/a.csv: is also an input",
        ),
        fail(
            "search: --out is the model",
            &[("m.json", Model)],
            &[
                "search",
                "--model",
                "{D}/m.json",
                "{REC}",
                "--out",
                "{D}/m.json",
            ],
            "is also an input",
        ),
        fail(
            "search: --out inside the input directory, read back as a recording",
            &[("recs/a.csv", Rec)],
            &[
                "search",
                "--model",
                "{MODEL}",
                "{D}/recs",
                "--out",
                "{D}/recs/results.csv",
            ],
            "lies inside the input directory",
        ),
        Case {
            name: "search: --out results.jsonl beside the recordings is written",
            files: &[("recs/a.csv", Rec)],
            args: &[
                "search",
                "--model",
                "{MODEL}",
                "{D}/recs",
                "--out",
                "{D}/recs/results.jsonl",
            ],
            code: 0,
            expect: "",
            writes: Some("recs/results.jsonl"),
            lines: Some(0),
        },
        // 4. --plot: a regular file that is not an input; errors name the path given.
        fail(
            "extract: --plot /dev/null",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--plot",
                "/dev/null",
            ],
            "not a regular file",
        ),
        fail(
            "extract: --plot a link to /proc/self/fd/1",
            &[("p.svg", Link("/proc/self/fd/1"))],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--plot",
                "{D}/p.svg",
            ],
            "symbolic link",
        ),
        fail(
            "extract: --plot the recording itself",
            &[("r.csv", Rec)],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{D}/r.csv",
                "--plot",
                "{D}/r.csv",
            ],
            "is also an input",
        ),
        fail(
            "extract: --plot /proc/x.svg names the path given",
            &[],
            &[
                "extract",
                "--models",
                "{MODELS}",
                "{REC}",
                "--plot",
                "/proc/x.svg",
            ],
            "error: /proc/x.svg: ",
        ),
        // 6. Open-world numbers are range-checked like the calibration's.
        fail(
            "extract --decode: verifier coefficient 1e308",
            &[("m/t/a.json", Bytes(|| model_with(huge_verifier)))],
            &["extract", "--models", "{D}/m", "{REC}", "--decode"],
            "field `calibration.open_world`: verifier coefficients must be finite and within",
        ),
        // 7. The line cap is exact.
        pass(
            "score: a data line of exactly 64 KiB is read",
            &[("r.csv", Bytes(|| padded(MAX_LINE)))],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "phmm log-lik",
            None,
        ),
        fail(
            "score: a data line of 64 KiB + 1",
            &[("r.csv", Bytes(|| padded(MAX_LINE + 1)))],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "line 3: line longer than 65536 bytes",
        ),
        fail(
            "score: a 100 kB data line",
            &[("r.csv", Bytes(|| padded(100_000)))],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "line 3: line longer than 65536 bytes",
        ),
        // 8. A header field is quoted as an excerpt (every row checks the line is short).
        fail(
            "score: a 60 kB event: column name",
            &[(
                "r.csv",
                Bytes(|| {
                    format!("t,event,x,y,z,event:{}\n0,0,0,0,0,0\n", "c".repeat(60_000))
                        .into_bytes()
                }),
            )],
            &["score", "--model", "{MODEL}", "{D}/r.csv"],
            "line 1, field `event:cccccccccccccccccccccccccccccccccc... (60006 bytes)`",
        ),
        // 10. A test set with nothing to score is refused.
        fail(
            "evaluate: --test set without labels",
            &[("unl/peg_in_hole/rec_000.csv", Bytes(|| relabelled("")))],
            &[
                "evaluate", "--train", "{DATA}", "--test", "{D}/unl", "--mode", "paper",
            ],
            "has no labelled occurrence of its trained actions",
        ),
        // 11. Errors name the flag typed. 12. One set of ranges, checked before training.
        fail(
            "train: --cov-shrink 1.5",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--cov-shrink", "1.5"],
            "error: --cov-shrink must be in [0, 1], found 1.5",
        ),
        fail(
            "train: --cov-floor inf",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--cov-floor", "inf"],
            "error: --cov-floor must be in [0, 1e12], found inf",
        ),
        fail(
            "train: --phmm-samples-per-state 0",
            &[],
            &[
                "train",
                "{DATA}",
                "--out",
                "{D}/out",
                "--phmm-samples-per-state",
                "0",
            ],
            "error: --phmm-samples-per-state must be finite and >= 1",
        ),
        fail(
            "train: --cov-floor 1e14 (models extract would refuse)",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--cov-floor", "1e14"],
            "error: --cov-floor must be in [0, 1e12]",
        ),
        fail(
            "evaluate: --cov-floor 1e300",
            &[],
            &["evaluate", "{DATA}", "--cov-floor", "1e300"],
            "error: --cov-floor must be in [0, 1e12]",
        ),
        fail(
            "train: --epsilon 1e-300 (infinite PSM scores)",
            &[],
            &["train", "{DATA}", "--out", "{D}/out", "--epsilon", "1e-300"],
            "error: --epsilon must be in [1e-9, 0.5)",
        ),
        // 13. synth is bounded by what a dataset may hold.
        fail(
            "synth: --subjects 1000 --per-subject 10000",
            &[],
            &[
                "synth",
                "--out",
                "{D}/s",
                "--subjects",
                "1000",
                "--per-subject",
                "10000",
            ],
            "error: --per-subject must be at most 20 with 1000 subjects",
        ),
        // 17. A batch exits 1 when any recording failed, every one of them included.
        Case {
            name: "search: a batch where every recording fails exits 1",
            files: &[
                ("bad1.csv", Text("t,event\n")),
                ("bad2.csv", Text("x\n0\n")),
            ],
            args: &[
                "search",
                "--model",
                "{MODEL}",
                "{D}/bad1.csv",
                "{D}/bad2.csv",
            ],
            code: 1,
            expect: "\"error\":",
            writes: None,
            lines: Some(2),
        },
        Case {
            name: "search: a batch where one recording fails exits 1",
            files: &[("bad1.csv", Text("t,event\n")), ("a.csv", Rec)],
            args: &["search", "--model", "{MODEL}", "{D}/a.csv", "{D}/bad1.csv"],
            code: 1,
            expect: "\"candidates\":",
            writes: None,
            lines: Some(2),
        },
        // Controls: the same commands succeed on good input, writing only their output.
        Case {
            name: "train: good input writes only --out",
            files: &[],
            args: &["train", "{DATA}", "--out", "{D}/out", "--phmm-states", "2"],
            code: 0,
            expect: "withdraw",
            writes: Some("out"),
            lines: None,
        },
        Case {
            name: "score: good input",
            files: &[("m.json", Model), ("r.csv", Rec)],
            args: &["score", "--model", "{D}/m.json", "{D}/r.csv"],
            code: 0,
            expect: "phmm log-lik",
            writes: None,
            lines: None,
        },
    ]
}

/// Longest a row may run: a walk that loops or a FIFO opened for reading never ends.
const ROW_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(120);

/// Run `cmd` to its end, or kill it after `limit` (None).
fn output_within(cmd: &mut Command, limit: std::time::Duration) -> Option<std::process::Output> {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let drain = |mut r: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = r.read_to_end(&mut v);
            v
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    Some(std::process::Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    })
}

/// The bytes of every regular file under `root` (links and FIFOs are not read).
fn regular_files(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    tree(root)
        .into_iter()
        .map(|rel| root.join(rel))
        .filter(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_file()))
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

/// Every path under `root`, relative.
fn tree(root: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.insert(p.strip_prefix(root).unwrap().to_path_buf());
            if p.is_dir() && !p.is_symlink() {
                stack.push(p);
            }
        }
    }
    out
}

fn leftovers(root: &Path) -> Vec<PathBuf> {
    tree(root)
        .into_iter()
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(".actionspot-"))
        })
        .collect()
}

fn run_case(c: &Case) -> Result<(), String> {
    let f = fx();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("case");
    std::fs::create_dir_all(&d).unwrap();
    for (rel, content) in c.files {
        let p = d.join(rel);
        if let Dir = content {
            std::fs::create_dir_all(&p).unwrap();
            continue;
        }
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        let bytes = match content {
            Text(t) => t.as_bytes().to_vec(),
            Bytes(g) => g(),
            Rec => f.rec().into_bytes(),
            Model => std::fs::read(f.p("models/peg_in_hole/insert.json")).unwrap(),
            Link(target) => {
                std::os::unix::fs::symlink(target, &p).unwrap();
                continue;
            }
            Fifo => {
                let made = Command::new("mkfifo").arg(&p).status();
                if !made.is_ok_and(|s| s.success()) {
                    eprintln!("{}: no mkfifo on this system; row skipped", c.name);
                    return Ok(());
                }
                continue;
            }
            Dir => unreachable!(),
        };
        std::fs::write(&p, bytes).unwrap();
    }
    let before = tree(dir.path());
    let contents = regular_files(dir.path());
    let sub = |a: &str| {
        a.replace("{D}", d.to_str().unwrap())
            .replace(
                "{REC}",
                f.p("data/peg_in_hole/rec_000.csv").to_str().unwrap(),
            )
            .replace("{MODELS}", f.p("models").to_str().unwrap())
            .replace(
                "{MODEL}",
                f.p("models/peg_in_hole/insert.json").to_str().unwrap(),
            )
            .replace("{DATA}", f.p("data").to_str().unwrap())
    };
    let args: Vec<String> = c.args.iter().map(|a| sub(a)).collect();
    let Some(o) = output_within(
        Command::new(env!("CARGO_BIN_EXE_actionspot"))
            .args(&args)
            .current_dir(&d),
        ROW_TIMEOUT,
    ) else {
        return Err(format!(
            "{}: still running after {ROW_TIMEOUT:?} (killed)\n  args {args:?}",
            c.name
        ));
    };
    let err = String::from_utf8_lossy(&o.stderr);
    let out = String::from_utf8_lossy(&o.stdout);
    let mut problems = Vec::new();
    if let Some(n) = c.lines {
        if out.lines().count() != n {
            problems.push(format!(
                "{} stdout lines, expected {n}",
                out.lines().count()
            ));
        }
    }
    for (p, bytes) in &contents {
        let allowed = c.writes.is_some_and(|w| p.starts_with(d.join(w)));
        if !allowed && std::fs::read(p).ok().as_ref() != Some(bytes) {
            problems.push(format!("changed the input {}", p.display()));
        }
    }
    if o.status.code() != Some(c.code) {
        problems.push(format!("exit {:?}, expected {}", o.status.code(), c.code));
    }
    if err.contains("panicked") || err.contains("RUST_BACKTRACE") {
        problems.push("panicked".into());
    }
    if let Some(l) = err.lines().find(|l| l.len() >= 500) {
        problems.push(format!("stderr line of {} characters", l.len()));
    }
    if c.code == 2 {
        let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
        if errors.len() != 1 {
            problems.push(format!("{} error lines", errors.len()));
        } else if !errors[0].contains(&sub(c.expect)) {
            problems.push(format!("error line lacks {:?}", c.expect));
        }
        if !out.is_empty() {
            problems.push("stdout not empty".into());
        }
    } else if !out.contains(c.expect) {
        problems.push(format!("stdout lacks {:?}", c.expect));
    }
    if c.code == 0 && (out.contains("NaN") || out.contains("inf")) {
        problems.push("NaN or inf in the output".into());
    }
    let after = tree(dir.path());
    let allowed = c.writes.map(|w| Path::new("case").join(w));
    let new: Vec<&PathBuf> = after
        .difference(&before)
        .filter(|p| allowed.as_ref().is_none_or(|a| !p.starts_with(a)))
        .collect();
    if !new.is_empty() {
        problems.push(format!("created {new:?}"));
    }
    let left = leftovers(dir.path());
    if !left.is_empty() {
        problems.push(format!("left {left:?}"));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}: {}\n  args {args:?}\n  stderr {}",
            c.name,
            problems.join("; "),
            err.chars().take(2000).collect::<String>()
        ))
    }
}

#[test]
fn hostile_input_table() {
    let failures: Vec<String> = cases().iter().filter_map(|c| run_case(c).err()).collect();
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        cases().len(),
        failures.join("\n")
    );
}

/// Class 5: a reader that goes away ends the command quietly with exit 0.
#[test]
fn closed_pipe_ends_quietly() {
    let f = fx();
    let mut child = Command::new(env!("CARGO_BIN_EXE_actionspot"))
        .args([
            "search",
            "--model",
            f.p("models/peg_in_hole/insert.json").to_str().unwrap(),
            f.p("data/peg_in_hole/rec_000.csv").to_str().unwrap(),
            "--top",
            "100000",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is dropped here, like `| head -1`; megabytes of output remain.
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(first.contains("rank"), "{first}");
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.is_empty(), "stderr: {err}");
}

/// Class 5: a full disk is one error line and exit 2.
#[test]
fn full_disk_is_one_error_line() {
    let f = fx();
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        eprintln!("no /dev/full on this system");
        return;
    };
    let o = Command::new(env!("CARGO_BIN_EXE_actionspot"))
        .args([
            "search",
            "--model",
            f.p("models/peg_in_hole/insert.json").to_str().unwrap(),
            f.p("data/peg_in_hole/rec_000.csv").to_str().unwrap(),
            "--json",
        ])
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: writing to standard output: No space left"),
        "{err}"
    );
}

/// Class 6: concurrent `synth --force` into one directory, repeated: every run succeeds, the
/// result is one complete dataset and no temporary is left beside it.
#[test]
fn concurrent_synth_force_leaves_one_whole_directory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("d");
    let once = tempfile::tempdir().unwrap();
    common::ok(&[
        "synth",
        "--seed",
        "3",
        "--out",
        once.path().join("d").to_str().unwrap(),
    ]);
    let expect = tree(&once.path().join("d"));
    for round in 0..3 {
        let children: Vec<_> = (0..4)
            .map(|_| {
                Command::new(env!("CARGO_BIN_EXE_actionspot"))
                    .args([
                        "synth",
                        "--seed",
                        "3",
                        "--out",
                        d.to_str().unwrap(),
                        "--force",
                    ])
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in children {
            let o = c.wait_with_output().unwrap();
            assert!(
                o.status.success(),
                "round {round}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        assert_eq!(tree(&d), expect, "round {round}");
        assert_eq!(
            leftovers(dir.path()),
            Vec::<PathBuf>::new(),
            "round {round}"
        );
        let siblings: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(siblings.len(), 1, "round {round}: {siblings:?}");
    }
}

/// Issue 20, class 3: concurrent batches writing one `--out`, repeated: every run succeeds and
/// the file is one run's whole output (one JSON line per recording), with no temporary left.
#[test]
fn concurrent_batches_writing_one_out_leave_one_whole_file() {
    let f = fx();
    let dir = tempfile::tempdir().unwrap();
    let recs = dir.path().join("recs");
    std::fs::create_dir(&recs).unwrap();
    for i in 0..6 {
        std::fs::write(recs.join(format!("r{i}.csv")), f.rec()).unwrap();
    }
    let out = dir.path().join("r.jsonl");
    for round in 0..3 {
        let children: Vec<_> = (0..4)
            .map(|_| {
                Command::new(env!("CARGO_BIN_EXE_actionspot"))
                    .args([
                        "search",
                        "--model",
                        f.p("models/peg_in_hole/insert.json").to_str().unwrap(),
                        recs.to_str().unwrap(),
                        "--out",
                        out.to_str().unwrap(),
                    ])
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in children {
            let o = c.wait_with_output().unwrap();
            assert!(
                o.status.success(),
                "round {round}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        let text = std::fs::read_to_string(&out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 6, "round {round}: {text}");
        for l in lines {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            assert!(v["candidates"].is_array(), "round {round}: {l}");
        }
        assert_eq!(
            leftovers(dir.path()),
            Vec::<PathBuf>::new(),
            "round {round}"
        );
    }
}

/// Issue 22 and issue 20 class 4: files actionspot writes (models, the timeline SVG, batch
/// JSON lines) get the mode the umask gives a new file, as a shell's `>` would (0644 under
/// umask 022), not a temporary's 0600.
#[cfg(unix)]
#[test]
fn written_files_get_the_umask_mode() {
    use std::os::unix::fs::PermissionsExt;
    let f = fx();
    let dir = tempfile::tempdir().unwrap();
    let probe = dir.path().join("probe");
    std::fs::write(&probe, b"").unwrap();
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    let want = mode(&probe);
    assert_eq!(
        mode(&f.p("models/peg_in_hole/insert.json")),
        want,
        "a model written by train"
    );
    let svg = dir.path().join("t.svg");
    let jsonl = dir.path().join("r.jsonl");
    let rec = f.p("data/peg_in_hole/rec_000.csv");
    let models = f.p("models");
    common::ok(&[
        "extract",
        "--models",
        models.to_str().unwrap(),
        rec.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    common::ok(&[
        "extract",
        "--models",
        models.to_str().unwrap(),
        rec.to_str().unwrap(),
        "--out",
        jsonl.to_str().unwrap(),
    ]);
    assert_eq!(mode(&svg), want, "--plot");
    assert_eq!(mode(&jsonl), want, "--out");
}

/// Issue 20, class 5: the timeline of a recording whose file name holds control characters
/// and whose timestamps span +-1.7e308 is well-formed SVG with finite coordinates.
#[test]
fn plot_of_a_hostile_recording_is_valid_svg() {
    let f = fx();
    let dir = tempfile::tempdir().unwrap();
    let n = 400;
    let mut csv = String::from("t,event,x,y,z,label\n");
    for (k, line) in f.rec().lines().skip(1).take(n).enumerate() {
        let t = -1.7e308 * (1.0 - 2.0 * k as f64 / (n - 1) as f64);
        let rest = line.split_once(',').unwrap().1;
        csv.push_str(&format!("{t:e},{rest}\n"));
    }
    let rec = dir.path().join("bad\u{1}name\u{7f}.csv");
    std::fs::write(&rec, csv).unwrap();
    let svg = dir.path().join("t.svg");
    common::ok(&[
        "extract",
        "--models",
        f.p("models").to_str().unwrap(),
        rec.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.ends_with("</svg>"));
    assert!(
        !text.chars().any(char::is_control),
        "a control character in the SVG"
    );
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    assert!(text.contains("bad\\u{1}name\\u{7f}.csv"), "title escaped");
    assert_eq!(
        text.matches("<text").count(),
        text.matches("</text>").count()
    );
}

/// Issue 20, class 12: the largest values `train` accepts give models that `extract` loads and
/// scores with finite numbers (the ranges are the model file's).
#[test]
fn models_trained_at_the_range_limits_load_and_score() {
    let f = fx();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    common::ok(&[
        "train",
        f.p("data").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--phmm-states",
        "2",
        "--cov-floor",
        "1e12",
        "--epsilon",
        "1e-9",
    ]);
    let o = common::ok(&[
        "extract",
        "--models",
        out.to_str().unwrap(),
        f.p("data/peg_in_hole/rec_000.csv").to_str().unwrap(),
        "--candidates",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&o).unwrap();
    let actions = v["actions"].as_array().unwrap();
    assert!(!actions.is_empty(), "{o}");
    for a in actions {
        for key in ["psm_score", "phmm_score", "phmm_mean", "score", "margin"] {
            assert!(a[key].as_f64().is_some_and(f64::is_finite), "{key}: {a}");
        }
    }
}

/// Class 4: label storage is linear. 200,000 rows with distinct labels parse in seconds (the
/// quadratic interning took 8.8 s for 100,000 in a release build, about 4x that for 200,000).
#[test]
fn distinct_labels_parse_in_linear_time() {
    let mut s = String::from("t,event,x,y,z,label\n");
    for k in 0..200_000 {
        s.push_str(&format!("{k},0,0.1,0.2,0.3,l{k}\n"));
    }
    let t0 = std::time::Instant::now();
    let rec =
        actionspot::data::recording::Recording::parse(s.as_bytes(), Path::new("r.csv")).unwrap();
    let secs = t0.elapsed().as_secs_f64();
    assert_eq!(rec.label_names().len(), 200_000);
    assert_eq!(rec.runs_of("l199999").len(), 1);
    assert!(secs < 20.0, "parsing took {secs:.1} s");
}

/// Class 7: a NaN PHMM score is never picked over a number.
#[test]
fn nan_never_ranks_above_a_number() {
    use actionspot::extract::paper::{pick, Scored};
    use actionspot::extract::Ranking;
    let c = |phmm_score: f64| Scored {
        start: 0,
        end: 9,
        psm_score: 0.0,
        phmm_score,
        phmm_mean: phmm_score / 10.0,
    };
    for ranking in [Ranking::Raw, Ranking::Mean] {
        assert_eq!(pick(&[c(f64::NAN), c(-5.0), c(-3.0)], ranking), Some(2));
        assert_eq!(pick(&[c(-5.0), c(f64::NAN)], ranking), Some(0));
        assert_eq!(pick(&[c(f64::NAN)], ranking), Some(0));
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 500, ..Default::default() })]

    /// Class 1: any name the check accepts is one plain path component: joined under an output
    /// directory (as `<task>/<action>.json`), it cannot leave it.
    #[test]
    fn accepted_names_stay_inside(name in "\\PC{0,12}|[./\\\\a-z ]{0,8}|\\.\\.?/.*") {
        use std::path::Component;
        if actionspot::names::problem(&name).is_none() {
            let rel = Path::new(&name).join(format!("{name}.json"));
            proptest::prop_assert!(rel.components().all(|c| matches!(c, Component::Normal(_))));
            proptest::prop_assert_eq!(rel.components().count(), 2);
            proptest::prop_assert!(!name.starts_with('.'));
        }
    }

    /// Class 9: an error message stays one short line whatever it quotes.
    #[test]
    fn errors_are_one_short_line(field in "\\PC{0,3000}", file in "[a-z\\n\\t]{1,20}") {
        let msg = format!("not a number: {}", actionspot::error::excerpt(&field));
        let e = actionspot::Error::at(Path::new(&file), Some(2), Some("x"), msg).to_string();
        proptest::prop_assert!(!e.contains('\n'), "{}", e);
        proptest::prop_assert!(e.chars().count() < 500, "{}", e.len());
        let e = actionspot::Error::usage(field.clone()).to_string();
        proptest::prop_assert!(!e.contains('\n') && e.chars().count() < 500);
    }
}
