//! Helpers shared by the command-line test files: run the binary, expect success or a clean
//! failure, and build small datasets from the generator.

#![allow(dead_code)] // each test file uses a subset

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_actionspot"))
        .args(args)
        .output()
        .expect("binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Run and require success; returns stdout.
pub fn ok(args: &[&str]) -> String {
    let o = run(args);
    assert!(o.status.success(), "{args:?} failed: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// Run, require success and one JSON document on stdout.
pub fn json(args: &[&str]) -> serde_json::Value {
    serde_json::from_str(&ok(args)).expect("stdout is one JSON document")
}

/// Assert a clean failure: exit 2, exactly one `error:` line containing every needle, no panic,
/// nothing on stdout.
pub fn fails_with(args: &[&str], needles: &[&str]) {
    let o = run(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "args {args:?}\nstderr: {err}");
    assert!(!err.contains("panicked"), "panic for {args:?}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(
        lines.len(),
        1,
        "expected one error line for {args:?}: {err}"
    );
    for n in needles {
        assert!(lines[0].contains(n), "{args:?}: {:?} lacks {n:?}", lines[0]);
    }
    assert!(
        o.stdout.is_empty(),
        "stdout not empty for a failure: {args:?}"
    );
}

/// `synth --seed seed` into `dir/full`, then the first `per_task` recordings of `tasks` copied
/// to `dir/<dest>`, which is returned.
pub fn small_dataset(
    dir: &Path,
    dest: &str,
    seed: u64,
    tasks: &[&str],
    per_task: usize,
) -> PathBuf {
    let full = dir.join("full");
    ok(&[
        "synth",
        "--seed",
        &seed.to_string(),
        "--out",
        full.to_str().unwrap(),
    ]);
    let small = dir.join(dest);
    for t in tasks {
        std::fs::create_dir_all(small.join(t)).unwrap();
        let mut files: Vec<PathBuf> = std::fs::read_dir(full.join(t))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for f in files.iter().take(per_task) {
            std::fs::copy(f, small.join(t).join(f.file_name().unwrap())).unwrap();
        }
    }
    small
}

/// Say that a test skips itself, visibly: libtest captures `eprintln!` of passing tests (the
/// message would show only with `--nocapture`), but not writes to the process's stderr.
pub fn skip(test: &str, why: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {why}");
}
