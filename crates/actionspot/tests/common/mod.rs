//! Helpers shared by the integration tests that train on generated data.

use actionspot::data::{dataset, synth};

/// Three tasks of the generated dataset, their first `n` recordings each.
pub fn tasks(n: usize) -> (tempfile::TempDir, Vec<dataset::Task>) {
    let dir = tempfile::tempdir().unwrap();
    let mut kept = std::collections::HashMap::new();
    for (rel, bytes) in synth::files(5) {
        let task = rel.split('/').next().unwrap().to_string();
        if !["milk_pouring", "box_opening", "peg_in_hole"].contains(&task.as_str()) {
            continue;
        }
        let k = kept.entry(task).or_insert(0);
        if *k < n {
            let p = dir.path().join(&rel);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, bytes).unwrap();
            *k += 1;
        }
    }
    let tasks = dataset::load(dir.path(), None, &mut |_| {}).unwrap();
    assert_eq!(tasks.len(), 3);
    (dir, tasks)
}
