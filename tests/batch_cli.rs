//! Many recordings per call: `extract` and `search` over several files or a directory, one
//! JSON line per recording, a failing recording reported on its line without losing the
//! others (exit 1), and the single-recording output unchanged.

mod common;

use common::{ok, run, small_dataset, stderr};

#[test]
fn extract_and_search_many_recordings_stream_one_line_each() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_dataset(dir.path(), "small", 7, &["milk_pouring"], 3);
    let models = dir.path().join("models");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    ok(&[
        "train",
        &s(&data),
        "--out",
        &s(&models),
        "--phmm-states",
        "8",
    ]);
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t,event,x,y,z\n0,1,a,2,3\n").unwrap();
    let out = dir.path().join("res.jsonl");
    let o = run(&[
        "extract",
        "--backend",
        "cpu",
        "--models",
        &s(&models),
        &s(&data),
        &s(&bad),
        "--out",
        &s(&out),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("bad.csv") && err.contains("1 of 4 recordings failed"),
        "{err}"
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("each line is one JSON object"))
        .collect();
    assert_eq!(lines.len(), 4);
    let failed: Vec<_> = lines.iter().filter(|l| l.get("error").is_some()).collect();
    assert_eq!(failed.len(), 1);
    assert!(failed[0]["recording"]
        .as_str()
        .unwrap()
        .ends_with("bad.csv"));
    assert!(failed[0]["error"].as_str().unwrap().contains("line 2"));
    // Each good line equals the single-recording output of the same file.
    for l in lines.iter().filter(|l| l.get("error").is_none()) {
        let rec = l["recording"].as_str().unwrap();
        let one: serde_json::Value = serde_json::from_str(&ok(&[
            "extract",
            "--backend",
            "cpu",
            "--models",
            &s(&models),
            rec,
            "--json",
        ]))
        .unwrap();
        assert_eq!(l["actions"], one["actions"], "{rec}");
    }
    // search: two files to stdout, all good: exit 0, two lines.
    let model = std::fs::read_dir(models.join("milk_pouring"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let recs: Vec<String> = lines
        .iter()
        .filter_map(|l| {
            l.get("actions")
                .map(|_| l["recording"].as_str().unwrap().to_string())
        })
        .take(2)
        .collect();
    let stdout = ok(&[
        "search",
        "--backend",
        "cpu",
        "--model",
        &s(&model),
        &recs[0],
        &recs[1],
    ]);
    let found: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(found.len(), 2);
    assert!(found
        .iter()
        .all(|l| !l["candidates"].as_array().unwrap().is_empty()));
}
