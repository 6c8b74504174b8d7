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

enum Content {
    Text(&'static str),
    Bytes(fn() -> Vec<u8>),
    /// The shared recording / model file, unchanged.
    Rec,
    Model,
    Dir,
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
        // Controls: the same commands succeed on good input, writing only their output.
        Case {
            name: "train: good input writes only --out",
            files: &[],
            args: &["train", "{DATA}", "--out", "{D}/out", "--phmm-states", "2"],
            code: 0,
            expect: "withdraw",
            writes: Some("out"),
        },
        Case {
            name: "score: good input",
            files: &[("m.json", Model), ("r.csv", Rec)],
            args: &["score", "--model", "{D}/m.json", "{D}/r.csv"],
            code: 0,
            expect: "phmm log-lik",
            writes: None,
        },
    ]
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
            Dir => unreachable!(),
        };
        std::fs::write(&p, bytes).unwrap();
    }
    let before = tree(dir.path());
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
    let o = Command::new(env!("CARGO_BIN_EXE_actionspot"))
        .args(&args)
        .current_dir(&d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let out = String::from_utf8_lossy(&o.stdout);
    let mut problems = Vec::new();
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
