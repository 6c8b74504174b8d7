//! `extract REC.csv --truth`: score detections against the file's own `label` column, so a user
//! can check one labelled file without a dataset. A detection of (task, action) is matched to
//! the label `task.action` (a mixed observation, `data::mixed::find_label`)
//! or, when the file has no such label, to `action` if `task` is the recording's own task
//! ([`own_task`]; plain labels such as `grasp` name its actions, not every task's `grasp`),
//! and to nothing otherwise (every detection of another task's model is a false alarm); hits
//! are one to one at IoU >= 0.5.

use crate::data::mixed;
use crate::data::recording::Recording;
use crate::evaluate::mixed::Counts;
use crate::metrics::{count_hits, Scored};
use serde::Serialize;

/// One action's figures in the file.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ActionTruth {
    /// The model's task.
    pub task: String,
    /// The model's action.
    pub action: String,
    /// The label it was matched against.
    pub label: String,
    /// Runs of `label` in the file: the occurrences to find.
    pub occurrences: usize,
    /// The action's detections against those occurrences.
    pub counts: Counts,
}

/// The task a recording with plain labels (`grasp`, not `task.action`) belongs to: the folder
/// holding it when that names one of the `models`' tasks (a dataset's layout,
/// `<root>/<task>/<recording>.csv`), else the only task whose actions include every plain
/// label. None when the labels are all `task.action` (a mixed observation: no own task) or
/// nothing decides (an [`Error::Usage`](crate::Error::Usage) naming the candidates, for the
/// caller's message).
pub fn own_task(
    path: &std::path::Path,
    rec: &Recording,
    models: &[(String, String)],
) -> crate::Result<Option<String>> {
    let names = rec.label_names();
    let qualified = |l: &String| models.iter().any(|(t, a)| *l == mixed::label(t, a));
    let plain: Vec<&String> = names.iter().filter(|l| !qualified(l)).collect();
    if plain.is_empty() {
        return Ok(None);
    }
    let mut tasks: Vec<&str> = models.iter().map(|m| m.0.as_str()).collect();
    tasks.sort_unstable();
    tasks.dedup();
    let folder = path
        .parent()
        .and_then(|p| p.file_name())
        .and_then(|f| f.to_str());
    if let Some(t) = folder.filter(|f| tasks.contains(f)) {
        return Ok(Some(t.to_string()));
    }
    let covering: Vec<&str> = tasks
        .iter()
        .copied()
        .filter(|t| {
            plain
                .iter()
                .all(|l| models.iter().any(|(mt, a)| mt == t && a == *l))
        })
        .collect();
    match covering[..] {
        [t] => Ok(Some(t.to_string())),
        _ => Err(crate::Error::usage(format!(
            "its plain labels ({}) could be actions of {}: keep the file in a folder named after its task, or label its samples `task.action`",
            plain.iter().map(|l| l.as_str()).collect::<Vec<_>>().join(", "),
            if covering.is_empty() {
                "none of the loaded tasks".to_string()
            } else {
                covering.join(" or ")
            }
        ))),
    }
}

/// Per (task, action) of `models` (in that order), the hits, false alarms and misses of the
/// detections `(model index, start, end, score)`, and the total over all. Plain labels count
/// for `own` task's models only ([`own_task`]).
pub fn score(
    rec: &Recording,
    models: &[(String, String)],
    own: Option<&str>,
    dets: &[(usize, usize, usize, f64)],
) -> (Vec<ActionTruth>, Counts) {
    let mut rows = Vec::new();
    for (i, (task, action)) in models.iter().enumerate() {
        let label = mixed::find_label(rec, task, action);
        let plain = label == *action;
        let truth = if plain && own.is_some_and(|o| o != task) {
            Vec::new()
        } else {
            crate::metrics::truth_runs(rec, &label)
        };
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.0 == i)
            .map(|d| Scored {
                start: d.1,
                end: d.2,
                score: d.3,
            })
            .collect();
        let (h, fa, mi) = count_hits(&mine, &truth, crate::extract::combine::HIT_IOU);
        rows.push(ActionTruth {
            task: task.clone(),
            action: action.clone(),
            label: if truth.is_empty() && plain && own.is_some_and(|o| o != task) {
                "-".to_string()
            } else {
                label
            },
            occurrences: truth.len(),
            counts: Counts::new(h, fa, mi),
        });
    }
    let total = rows
        .iter()
        .fold(Counts::new(0, 0, 0), |a, r| a.plus(r.counts));
    (rows, total)
}

/// [`score`] of an extraction's accepted detections (`extract --truth`, Python's `truth`),
/// `names` the (task, action) of each model in
/// [`Detection::model`](crate::extract::Detection::model) order; each is ranked by the score
/// that decided it (margin, else combined score, else PHMM score); plain labels count for
/// `own` task's models only ([`own_task`]).
pub fn score_accepted(
    rec: &Recording,
    names: &[(String, String)],
    own: Option<&str>,
    found: &[crate::extract::Detection],
) -> (Vec<ActionTruth>, Counts) {
    let accepted: Vec<(usize, usize, usize, f64)> = found
        .iter()
        .filter(|d| d.accepted)
        .map(|d| {
            (
                d.model,
                d.start,
                d.end,
                d.margin.or(d.score).unwrap_or(d.phmm_score),
            )
        })
        .collect();
    score(rec, names, own, &accepted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_task_dot_action_labels_or_plain_actions() {
        let n = 100;
        let labels: Vec<Option<&str>> = (0..n)
            .map(|k| match k {
                10..=19 => Some("milk.pour"),
                40..=49 => Some("pour"),
                60..=69 => Some("box.open"),
                _ => None,
            })
            .collect();
        let rec = Recording::new(
            (0..n).map(|k| k as f64).collect(),
            vec![false; n],
            vec![[0.0; 3]; n],
            &labels,
        )
        .unwrap();
        let models = vec![
            ("milk".to_string(), "pour".to_string()),
            ("cereal".to_string(), "pour".to_string()),
            ("box".to_string(), "open".to_string()),
        ];
        // milk.pour: a hit and a false alarm; cereal/pour falls back to "pour": one miss.
        let dets = [(0, 11, 19, 2.0), (0, 60, 70, 1.0), (2, 60, 69, 1.0)];
        let (rows, total) = score(&rec, &models, None, &dets);
        assert_eq!(rows[0].label, "milk.pour");
        assert_eq!((rows[0].counts.hits, rows[0].counts.false_alarms), (1, 1));
        assert_eq!(rows[1].label, "pour");
        assert_eq!((rows[1].counts.hits, rows[1].counts.misses), (0, 1));
        assert_eq!(
            (rows[2].label.as_str(), rows[2].counts.hits),
            ("box.open", 1)
        );
        assert_eq!((total.hits, total.false_alarms, total.misses), (2, 1, 1));
    }

    /// One task's recording (plain labels): only its own task's models have occurrences; a
    /// detection of the same action name by another task's model is a false alarm.
    #[test]
    fn plain_labels_count_for_the_recordings_own_task_only() {
        let n = 60;
        let labels: Vec<Option<&str>> = (0..n)
            .map(|k| match k {
                5..=14 => Some("grasp"),
                20..=39 => Some("pour"),
                _ => None,
            })
            .collect();
        let rec = Recording::new(
            (0..n).map(|k| k as f64).collect(),
            vec![false; n],
            vec![[0.0; 3]; n],
            &labels,
        )
        .unwrap();
        let models: Vec<(String, String)> = [
            ("cereal", "grasp"),
            ("cereal", "pour"),
            ("milk", "grasp"),
            ("milk", "pour"),
            ("peg", "grasp"),
        ]
        .iter()
        .map(|(t, a)| (t.to_string(), a.to_string()))
        .collect();
        // Both pouring tasks have grasp and pour: the folder decides.
        let path = std::path::Path::new("data/milk/rec_001.csv");
        assert_eq!(
            own_task(path, &rec, &models).unwrap().as_deref(),
            Some("milk")
        );
        let e = own_task(std::path::Path::new("x.csv"), &rec, &models)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cereal or milk"), "{e}");
        // Peg has no pour: only milk would be left without cereal.
        assert_eq!(
            own_task(std::path::Path::new("x.csv"), &rec, &models[2..])
                .unwrap()
                .as_deref(),
            Some("milk")
        );
        let dets = [(2, 5, 14, 1.0), (3, 20, 39, 1.0), (4, 5, 14, 1.0)];
        let (rows, total) = score(&rec, &models, Some("milk"), &dets);
        assert_eq!((total.hits, total.false_alarms, total.misses), (2, 1, 0));
        assert_eq!(rows[0].occurrences, 0);
        assert_eq!(rows[0].label, "-");
        assert_eq!((rows[2].label.as_str(), rows[2].counts.hits), ("grasp", 1));
        // Without an own task, every task's grasp and pour count the file's: cereal misses both.
        let (_, before) = score(&rec, &models, None, &dets);
        assert_eq!((before.hits, before.misses), (3, 2));
    }
}
