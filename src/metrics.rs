//! Scoring extracted segments against the truth: the inner term of Eq. (18) and the IoU of
//! samples. Below both `extract` (calibration fits on held-out recordings) and `evaluate`.

/// Samples labelled correctly when the union of `pred` intervals is labelled as the action:
/// the inner term of Eq. (18), and the IoU of the prediction with the truth.
pub fn score_detections(truth: &[bool], pred: &[(usize, usize)]) -> (f64, f64) {
    let t = truth.len();
    let mut p = vec![false; t];
    for &(a, b) in pred {
        for v in &mut p[a.min(t)..(b + 1).min(t)] {
            *v = true;
        }
    }
    let (mut correct, mut inter, mut union) = (0usize, 0usize, 0usize);
    for (&y, &q) in truth.iter().zip(&p) {
        correct += (q == y) as usize;
        inter += (q && y) as usize;
        union += (q || y) as usize;
    }
    let acc = correct as f64 / t.max(1) as f64;
    // Both empty: nothing to find and nothing claimed, a perfect answer.
    let iou = if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    };
    (acc, iou)
}

/// One segment or nothing: the paper's case.
pub fn score_segment(truth: &[bool], pred: Option<(usize, usize)>) -> (f64, f64) {
    score_detections(truth, pred.as_slice())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq18_and_iou_by_hand() {
        let truth = [false, true, true, true, false, false];
        // Predict [2, 4]: correct = k0 (F,F), k2, k3, k5 -> 4 of 6; inter 2, union 4.
        let (acc, iou) = score_segment(&truth, Some((2, 4)));
        assert!((acc - 4.0 / 6.0).abs() < 1e-15);
        assert!((iou - 0.5).abs() < 1e-15);
        let (acc, iou) = score_segment(&truth, None);
        assert!((acc - 0.5).abs() < 1e-15);
        assert_eq!(iou, 0.0);
        assert_eq!(score_segment(&[false; 4], None), (1.0, 1.0));
    }
}

/// One scored detection of one class (an action), inclusive sample bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scored {
    pub start: usize,
    pub end: usize,
    pub score: f64,
}

/// IoU of two inclusive intervals.
fn iou(a: (usize, usize), b: (usize, usize)) -> f64 {
    let inter = (a.1.min(b.1) + 1).saturating_sub(a.0.max(b.0));
    let union = (a.1 - a.0 + 1) + (b.1 - b.0 + 1) - inter;
    inter as f64 / union as f64
}

/// Detections in decreasing score (ties: earlier start, then earlier end), each marked hit or
/// not: a detection is a hit when its best-overlapping true occurrence not yet claimed has
/// IoU >= `min_iou` (one to one, the convention of THUMOS / ActivityNet).
fn ranked_hits(dets: &[Scored], truth: &[(usize, usize)], min_iou: f64) -> Vec<bool> {
    let mut order: Vec<&Scored> = dets.iter().collect();
    order.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.start.cmp(&b.start))
            .then(a.end.cmp(&b.end))
    });
    let mut used = vec![false; truth.len()];
    order
        .iter()
        .map(|d| {
            let best = truth
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, &t)| (i, iou((d.start, d.end), t)))
                .max_by(|x, y| x.1.total_cmp(&y.1).then(y.0.cmp(&x.0)));
            match best {
                Some((i, v)) if v >= min_iou => {
                    used[i] = true;
                    true
                }
                _ => false,
            }
        })
        .collect()
}

/// The runs of `label` in `rec` as inclusive (start, end): the truth [`count_hits`] matches.
pub fn truth_runs(rec: &crate::data::recording::Recording, label: &str) -> Vec<(usize, usize)> {
    rec.runs_of(label)
        .iter()
        .map(|r| (r.start, r.end))
        .collect()
}

/// Hits, false alarms and misses of one class's detections (one to one, best score first).
pub fn count_hits(
    dets: &[Scored],
    truth: &[(usize, usize)],
    min_iou: f64,
) -> (usize, usize, usize) {
    let hits = ranked_hits(dets, truth, min_iou)
        .iter()
        .filter(|&&h| h)
        .count();
    (hits, dets.len() - hits, truth.len() - hits)
}

/// Average precision of one class's ranked detections at tIoU `min_iou`, ActivityNet style:
/// the area under the precision-recall curve with precision made monotone (each recall level
/// gets the best precision at that recall or beyond). None when there is no true occurrence.
pub fn average_precision(dets: &[Scored], truth: &[(usize, usize)], min_iou: f64) -> Option<f64> {
    if truth.is_empty() {
        return None;
    }
    let hits = ranked_hits(dets, truth, min_iou);
    let (mut tp, mut points) = (0usize, Vec::with_capacity(hits.len()));
    for (k, &h) in hits.iter().enumerate() {
        tp += h as usize;
        points.push((tp as f64 / truth.len() as f64, tp as f64 / (k + 1) as f64));
    }
    // Monotone envelope from the right, then sum precision over recall steps.
    let mut envelope = 0.0f64;
    for p in points.iter_mut().rev() {
        envelope = envelope.max(p.1);
        p.1 = envelope;
    }
    let (mut ap, mut last_recall) = (0.0, 0.0);
    for (r, p) in points {
        ap += (r - last_recall) * p;
        last_recall = r;
    }
    Some(ap)
}

#[cfg(test)]
mod ap_tests {
    use super::*;

    fn d(start: usize, end: usize, score: f64) -> Scored {
        Scored { start, end, score }
    }

    #[test]
    fn hits_are_one_to_one_best_score_first() {
        let truth = [(10, 19), (40, 49)];
        // The lower-scored copy of the first occurrence is a false alarm, not a second hit.
        let dets = [d(10, 19, 1.0), d(11, 20, 2.0), d(70, 80, 3.0)];
        assert_eq!(count_hits(&dets, &truth, 0.5), (1, 2, 1));
        assert_eq!(count_hits(&[], &truth, 0.5), (0, 0, 2));
    }

    #[test]
    fn average_precision_by_hand() {
        let truth = [(10, 19), (40, 49)];
        // Ranked: FA, hit, hit -> precision 0, 1/2, 2/3 at recall 0, 1/2, 1; envelope 2/3, 2/3.
        let dets = [d(70, 80, 3.0), d(10, 19, 2.0), d(40, 49, 1.0)];
        let ap = average_precision(&dets, &truth, 0.5).unwrap();
        assert!((ap - 2.0 / 3.0).abs() < 1e-12, "{ap}");
        // Perfect ranking: AP 1; a stricter tIoU can turn a hit into a miss.
        let good = [d(10, 19, 3.0), d(40, 49, 2.0), d(70, 80, 1.0)];
        assert_eq!(average_precision(&good, &truth, 0.5), Some(1.0));
        let loose = [d(10, 25, 3.0)];
        assert_eq!(average_precision(&loose, &truth, 0.5), Some(0.5));
        assert_eq!(average_precision(&loose, &truth, 0.7), Some(0.0));
        assert_eq!(average_precision(&loose, &[], 0.5), None);
    }
}
