//! `extract REC.csv --truth`: score detections against the file's own `label` column, so a user
//! can check one labelled file without a dataset. A detection of (task, action) is matched to
//! the label `task.action` (a mixed observation, `data::mixed::find_label`)
//! or, when the file has no such label, to `action` (one task's recording); hits are one to
//! one at IoU >= 0.5.

use crate::data::mixed;
use crate::data::recording::Recording;
use crate::evaluate::mixed::Counts;
use crate::metrics::{count_hits, Scored};
use serde::Serialize;

/// One action's figures in the file.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ActionTruth {
    pub task: String,
    pub action: String,
    /// The label it was matched against.
    pub label: String,
    pub occurrences: usize,
    pub counts: Counts,
}

/// Per (task, action) of `models` (in that order), the hits, false alarms and misses of the
/// detections `(model index, start, end, score)`, and the total over all.
pub fn score(
    rec: &Recording,
    models: &[(String, String)],
    dets: &[(usize, usize, usize, f64)],
) -> (Vec<ActionTruth>, Counts) {
    let mut rows = Vec::new();
    for (i, (task, action)) in models.iter().enumerate() {
        let label = mixed::find_label(rec, task, action);
        let truth = crate::metrics::truth_runs(rec, &label);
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
            label,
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
/// `names` the (task, action) of each model in [`Detection::model`] order; each is ranked by
/// the score that decided it (margin, else combined score, else PHMM score).
pub fn score_accepted(
    rec: &Recording,
    names: &[(String, String)],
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
    score(rec, names, &accepted)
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
        let (rows, total) = score(&rec, &models, &dets);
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
}
