//! `actionspot report` opened in a real headless browser: the page loads with no console
//! errors and the screenshot is not blank. Skips (saying why) when chromium is not installed,
//! unless ACTIONSPOT_REQUIRE_BROWSER=1.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

fn run(args: &[&str]) {
    common::ok(args);
}

fn browser() -> Option<PathBuf> {
    for name in ["chromium", "chromium-browser", "google-chrome"] {
        if let Ok(o) = Command::new("which").arg(name).output() {
            if o.status.success() {
                let p = String::from_utf8_lossy(&o.stdout).trim().to_string();
                if !p.is_empty() {
                    return Some(PathBuf::from(p));
                }
            }
        }
    }
    None
}

fn small_dataset(dir: &Path) -> PathBuf {
    common::small_dataset(dir, "small", 9, &["milk_pouring", "peg_in_hole"], 6)
}

#[test]
fn report_opens_in_a_headless_browser() {
    let required = std::env::var("ACTIONSPOT_REQUIRE_BROWSER").is_ok_and(|v| v == "1");
    let Some(chromium) = browser() else {
        assert!(
            !required,
            "ACTIONSPOT_REQUIRE_BROWSER=1 but no chromium found"
        );
        common::skip(
            "report_opens_in_a_headless_browser",
            "chromium is not installed (apt-get install -y chromium, or set ACTIONSPOT_REQUIRE_BROWSER=1 to fail)",
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path());
    let out = dir.path().join("report");
    run(&[
        "report",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--phmm-states",
        "5",
    ]);
    let index = out.join("index.html");
    let html = std::fs::read_to_string(&index).unwrap();
    // Self-contained: figures inline, nothing fetched.
    assert!(html.matches("<svg").count() >= 8);
    assert!(!html.contains("src=\"http") && !html.contains("<script"));
    for f in [
        "fig18_psm_recognition",
        "fig19_emd",
        "fig20_phmm_recognition",
        "fig6_hypotheses",
    ] {
        assert!(out.join(format!("figures/{f}.png")).is_file(), "{f}");
    }
    let shot = dir.path().join("shot.png");
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new(&chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            &format!("--user-data-dir={}", profile.path().display()),
            &format!("--screenshot={}", shot.display()),
            "--window-size=1280,2000",
            &format!("file://{}", index.display()),
        ])
        .output()
        .expect("chromium runs");
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "chromium failed: {log}");
    for bad in ["Uncaught", "ERROR:CONSOLE", ":CONSOLE("] {
        assert!(!log.contains(bad), "console error in the report: {log}");
    }
    let dec = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&shot).expect("screenshot written"),
    ));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.width, 1280);
    let px = &buf[..info.buffer_size()];
    let n = px.len() as f64;
    let mean = px.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = px.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    assert!(
        var > 100.0,
        "screenshot looks blank: mean {mean}, variance {var}"
    );
    let non_white = px
        .chunks(info.color_type.samples())
        .filter(|p| p[0] < 200)
        .count();
    assert!(non_white > 10_000, "too few drawn pixels: {non_white}");
}
