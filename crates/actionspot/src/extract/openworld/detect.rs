//! Open-world detection: verified candidates, accepted, competing for time.

use super::{candidates, Evidence, Verified, Verifier};
use crate::extract::pool::Features;
use crate::model::open::OpenWorld;
use crate::model::ActionModel;

/// Overlap (intersection over the shorter) above which two detections claim the same time.
pub const COMPETE_OVERLAP: f64 = 0.5;

pub fn claims_same(a: &Features, b: &Features) -> bool {
    let inter = (a.end.min(b.end) + 1).saturating_sub(a.start.max(b.start));
    inter as f64 > COMPETE_OVERLAP * a.len().min(b.len()) as f64
}

/// Competition: greedily by decreasing margin, a detection is kept unless it claims the same
/// time as one already kept (of any model). Returned in time order.
pub fn compete(mut dets: Vec<Verified>) -> Vec<Verified> {
    dets.sort_by(|a, b| {
        b.margin
            .total_cmp(&a.margin)
            .then(a.features.start.cmp(&b.features.start))
            .then(a.model.cmp(&b.model))
    });
    let mut kept: Vec<Verified> = Vec::new();
    for d in dets {
        if !kept.iter().any(|k| claims_same(&k.features, &d.features)) {
            kept.push(d);
        }
    }
    kept.sort_by_key(|d| (d.features.start, d.model));
    kept
}

/// Open-world detections over one recording from every model's pool: each model's
/// candidates, verified; accepted ones only (`margin > 0`, or all with `candidates`); then
/// competition across models when `compete_models`. `open[i]` is model i's calibration.
pub fn detect(
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
    compete_models: bool,
) -> Vec<Verified> {
    let mut out = Vec::new();
    for (i, (pool, m)) in pools.iter().zip(models).enumerate() {
        let v = Verifier::new(i, m, open[i], evidence);
        out.extend(
            candidates(pool, m)
                .iter()
                .map(|f| v.verify(f))
                .filter(|d| d.margin >= 0.0),
        );
    }
    if compete_models {
        compete(out)
    } else {
        out.sort_by_key(|d| (d.features.start, d.model));
        out
    }
}

/// `detect` with competition, and each model's best rejected candidate (`extract
/// --candidates`) when none of its candidates was kept.
pub fn detect_with_rejected(
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
) -> (Vec<Verified>, Vec<Verified>) {
    let mut accepted = Vec::new();
    let mut best: Vec<Option<Verified>> = vec![None; models.len()];
    for (i, (pool, m)) in pools.iter().zip(models).enumerate() {
        let v = Verifier::new(i, m, open[i], evidence);
        for f in candidates(pool, m) {
            let d = v.verify(&f);
            if d.margin >= 0.0 {
                accepted.push(d);
            } else if best[i].is_none_or(|b| d.margin > b.margin) {
                best[i] = Some(d);
            }
        }
    }
    let kept = compete(accepted);
    let rejected = best
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !kept.iter().any(|k| k.model == *i))
        .filter_map(|(_, b)| b)
        .collect();
    (kept, rejected)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::openworld::tests::v;

    #[test]
    fn competition_gives_shared_time_to_the_best_margin() {
        let kept = compete(vec![
            v(0, 0, 19, 1.0),
            v(1, 5, 24, 2.0),  // claims most of model 0's time, better margin: wins
            v(2, 22, 40, 0.5), // overlaps model 1 by 3 samples only: kept
            v(0, 60, 70, 0.1),
        ]);
        let got: Vec<(usize, usize)> = kept.iter().map(|d| (d.model, d.features.start)).collect();
        assert_eq!(got, vec![(1, 5), (2, 22), (0, 60)]);
    }
}
