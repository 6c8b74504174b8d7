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
