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
    /// First sample.
    pub start: usize,
    /// Last sample (inclusive).
    pub end: usize,
    /// Rank key: higher is more confident.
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

/// Whether each of `dets` (in the order given) is a hit under [`count_hits`]'s one-to-one
/// matching (best score first): what a confidence's reliability is measured against.
pub fn hit_flags(dets: &[Scored], truth: &[(usize, usize)], min_iou: f64) -> Vec<bool> {
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|&a, &b| {
        let (a, b) = (&dets[a], &dets[b]);
        b.score
            .total_cmp(&a.score)
            .then(a.start.cmp(&b.start))
            .then(a.end.cmp(&b.end))
    });
    let ranked: Vec<Scored> = order.iter().map(|&i| dets[i]).collect();
    let flags = ranked_hits(&ranked, truth, min_iou);
    let mut out = vec![false; dets.len()];
    for (k, &i) in order.iter().enumerate() {
        out[i] = flags[k];
    }
    out
}

/// Bins of [`expected_calibration_error`]: equal width over [0, 1].
pub const ECE_BINS: usize = 10;

/// Expected calibration error of confidences `(p, hit)`: over [`ECE_BINS`] equal-width bins of
/// p, the mean |fraction of hits - mean p| weighted by the bin's share of detections (Naeini et
/// al. 2015; Guo et al. 2017, Eq. 3). None without detections.
pub fn expected_calibration_error(conf: &[(f64, bool)]) -> Option<f64> {
    if conf.is_empty() {
        return None;
    }
    let mut bins = [(0usize, 0.0f64, 0usize); ECE_BINS];
    for &(p, hit) in conf {
        let b = ((p.clamp(0.0, 1.0) * ECE_BINS as f64) as usize).min(ECE_BINS - 1);
        bins[b].0 += 1;
        bins[b].1 += p;
        bins[b].2 += hit as usize;
    }
    let n = conf.len() as f64;
    Some(
        bins.iter()
            .filter(|b| b.0 > 0)
            .map(|&(k, sum_p, hits)| {
                let k = k as f64;
                k / n * (hits as f64 / k - sum_p / k).abs()
            })
            .sum(),
    )
}

/// The label of samples no action covers, in frame-wise output (`extract --frames`).
pub const BACKGROUND: &str = "background";

/// Per-sample class labels from segments `(class, start, end, rank)` (inclusive bounds): a
/// sample covered by several segments takes the one of highest `rank` (ties: the first given);
/// None is background. The frame-wise view temporal action segmentation is scored on.
pub fn frame_classes(
    len: usize,
    segments: impl IntoIterator<Item = (usize, usize, usize, f64)>,
) -> Vec<Option<usize>> {
    let mut segs: Vec<(usize, usize, usize, f64)> = segments.into_iter().collect();
    // Stable: equal ranks keep their given order.
    segs.sort_by(|a, b| b.3.total_cmp(&a.3));
    let mut out = vec![None; len];
    for (class, start, end, _) in segs {
        for v in out
            .iter_mut()
            .take(end.saturating_add(1).min(len))
            .skip(start)
        {
            if v.is_none() {
                *v = Some(class);
            }
        }
    }
    out
}

/// The runs of equal non-background labels as `(class, start, end_exclusive)`, in time order
/// (MS-TCN's `get_labels_start_end_time` with the background class left out).
pub fn label_segments(labels: &[Option<usize>]) -> Vec<(usize, usize, usize)> {
    let mut out: Vec<(usize, usize, usize)> = Vec::new();
    let mut k = 0;
    while k < labels.len() {
        let mut e = k + 1;
        while e < labels.len() && labels[e] == labels[k] {
            e += 1;
        }
        if let Some(c) = labels[k] {
            out.push((c, k, e));
        }
        k = e;
    }
    out
}

/// The standard temporal action segmentation metrics of a frame-wise prediction against the
/// frame-wise truth (as in MS-TCN's evaluation, Farha & Gall, CVPR 2019, and Lea et al.,
/// CVPR 2017), all in [0, 1]:
/// - `frame_accuracy`: the fraction of samples labelled correctly (background included);
/// - `edit`: the segmental edit score, 1 - Levenshtein(predicted, true segment label
///   sequences) / the longer sequence's length (1 when both are empty);
/// - `f1`: F1@{10, 25, 50}: predicted segments in time order, each a true positive when its
///   best-IoU true segment of the same label reaches the level and is not yet matched.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Segmentation {
    /// Share of samples whose label is right.
    pub frame_accuracy: f64,
    /// Edit score (above).
    pub edit: f64,
    /// F1@10, F1@25, F1@50.
    pub f1: [f64; 3],
}

/// IoU levels of [`Segmentation::f1`].
pub const SEG_F1_IOU: [f64; 3] = [0.10, 0.25, 0.50];

/// [`Segmentation`] of `pred` against `truth` (equal length; None is background).
pub fn segmentation(pred: &[Option<usize>], truth: &[Option<usize>]) -> Segmentation {
    let n = pred.len().min(truth.len());
    let correct = (0..n).filter(|&k| pred[k] == truth[k]).count();
    let p = label_segments(&pred[..n]);
    let y = label_segments(&truth[..n]);
    let edit = {
        let (a, b): (Vec<usize>, Vec<usize>) = (
            p.iter().map(|s| s.0).collect(),
            y.iter().map(|s| s.0).collect(),
        );
        let longest = a.len().max(b.len());
        if longest == 0 {
            1.0
        } else {
            1.0 - levenshtein(&a, &b) as f64 / longest as f64
        }
    };
    let f1 = SEG_F1_IOU.map(|level| {
        let mut used = vec![false; y.len()];
        let mut tp = 0usize;
        for s in &p {
            let best = y
                .iter()
                .enumerate()
                .filter(|(_, t)| t.0 == s.0)
                .map(|(i, t)| {
                    let inter = s.2.min(t.2).saturating_sub(s.1.max(t.1));
                    let union = s.2.max(t.2) - s.1.min(t.1);
                    (i, inter as f64 / union as f64)
                })
                .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
            if let Some((i, iou)) = best {
                if iou >= level && !used[i] {
                    used[i] = true;
                    tp += 1;
                }
            }
        }
        let (fp, fne) = (p.len() - tp, y.len() - tp);
        if tp == 0 {
            0.0
        } else {
            2.0 * tp as f64 / (2 * tp + fp + fne) as f64
        }
    });
    Segmentation {
        frame_accuracy: correct as f64 / n.max(1) as f64,
        edit,
        f1,
    }
}

fn levenshtein(a: &[usize], b: &[usize]) -> usize {
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, x) in a.iter().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, y) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(x != y)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod segmentation_tests {
    use super::*;

    /// Labels from a string: '.' background, a digit a class.
    fn l(s: &str) -> Vec<Option<usize>> {
        s.chars()
            .map(|c| c.to_digit(10).map(|d| d as usize))
            .collect()
    }

    #[test]
    fn segmentation_metrics_by_hand() {
        // Truth: class 1 on 2..6, class 2 on 8..12 (exclusive ends), 12 samples.
        let truth = l("..1111..2222");
        assert_eq!(label_segments(&truth), [(1, 2, 6), (2, 8, 12)]);
        let s = segmentation(&truth, &truth);
        assert_eq!((s.frame_accuracy, s.edit, s.f1), (1.0, 1.0, [1.0; 3]));
        // Prediction: class 1 on 3..5 (IoU 2/4), class 3 on 8..12 (wrong class).
        // Frames: 0,1 ok; 2 wrong; 3,4 ok; 5 wrong; 6,7 ok; 8..11 wrong: 6/12 correct.
        let pred = l("...11...3333");
        let s = segmentation(&pred, &truth);
        assert_eq!(s.frame_accuracy, 0.5);
        // Segment labels [1, 3] against [1, 2]: one substitution of two.
        assert_eq!(s.edit, 0.5);
        // At 10% and 25%: tp 1, fp 1, fn 1 -> F1 0.5; at 50% IoU 0.5 still counts.
        assert_eq!(s.f1, [0.5, 0.5, 0.5]);
        // A shorter overlap: IoU 1/4 passes 10% and 25%, not 50%.
        let s = segmentation(&l("..1.........")[..], &truth);
        assert_eq!(s.f1[0], 2.0 / 3.0);
        assert_eq!(s.f1[2], 0.0);
        // Over-segmentation: two pieces of one true segment: the second is a false positive
        // and the edit score counts one insertion of three.
        let s = segmentation(&l("..11.1..2222"), &truth);
        assert!((s.edit - (1.0 - 1.0 / 3.0)).abs() < 1e-15);
        assert_eq!(s.f1[0], 2.0 * 2.0 / (4.0 + 1.0));
        // Nothing predicted, nothing true: perfect; nothing predicted: F1 0, edit 0.
        let bg = l("....");
        assert_eq!(segmentation(&bg, &bg).edit, 1.0);
        let s = segmentation(&bg, &l(".11."));
        assert_eq!((s.edit, s.f1[0], s.frame_accuracy), (0.0, 0.0, 0.5));
        assert_eq!(levenshtein(&[1, 2, 3], &[2, 3, 4, 5]), 3);
    }

    #[test]
    fn frames_take_the_best_ranked_segment_and_ece_by_hand() {
        // Segments (class, start, end inclusive, rank): 1 on 0..=3 rank 1, 2 on 2..=5 rank 2.
        let f = frame_classes(8, [(1, 0, 3, 1.0), (2, 2, 5, 2.0), (3, 7, 20, 0.0)]);
        assert_eq!(f, l("112222.3"));
        // ECE: bin 0.9-1: p 0.95 twice, one hit -> |0.5 - 0.95| * 2/4; bin 0.2-0.3: p 0.25 twice,
        // no hit -> |0 - 0.25| * 2/4.
        let e = expected_calibration_error(&[
            (0.95, true),
            (0.95, false),
            (0.25, false),
            (0.25, false),
        ])
        .unwrap();
        assert!((e - (0.45 * 0.5 + 0.25 * 0.5)).abs() < 1e-12, "{e}");
        assert_eq!(expected_calibration_error(&[(1.0, true)]), Some(0.0));
        assert_eq!(expected_calibration_error(&[]), None);
        // Hit flags in the order given, matched best score first.
        let truth = [(10, 19)];
        let dets = [
            Scored {
                start: 10,
                end: 19,
                score: 1.0,
            },
            Scored {
                start: 11,
                end: 20,
                score: 2.0,
            },
        ];
        assert_eq!(hit_flags(&dets, &truth, 0.5), [false, true]);
    }
}
