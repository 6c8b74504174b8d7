//! Invariants on random inputs (proptest): model files round-trip exactly, Eq. (18) and IoU
//! equal a direct count, and recording CSVs round-trip. The other two invariants of the issue
//! live beside their code: search equals brute force (tests/search.rs) and GPU equals CPU
//! (tests/backends.rs).

use actionspot::data::recording::Recording;
use actionspot::metrics::score_detections;
use actionspot::model::{ActionModel, Calibration, Duration, ModelFile, Weights};
use actionspot::rng::Rng;
use actionspot::train::{train_task, TrainConfig};
use proptest::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// Real trained models (peg-in-hole of the shipped data, small PHMMs to keep it quick).
fn trained() -> &'static [ActionModel] {
    static M: OnceLock<Vec<ActionModel>> = OnceLock::new();
    M.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
        let tasks =
            actionspot::data::dataset::load(&root, Some("peg_in_hole"), &mut |_| {}).unwrap();
        let cfg = TrainConfig {
            phmm_states: 8,
            ..TrainConfig::default()
        };
        let idx: Vec<usize> = (0..tasks[0].recordings.len()).collect();
        train_task(&tasks[0], &idx, &cfg).unwrap().0
    })
}

/// Any finite f64, including subnormals, huge values and negative zero.
fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO,
        -1e3f64..1e3,
    ]
}

/// Any coordinate a recording accepts (`recording::MAX_ABS_COORD`): normal, subnormal, zero.
fn coord() -> impl Strategy<Value = f64> {
    finite().prop_filter("within the coordinate bound", |v| {
        v.abs() <= actionspot::data::recording::MAX_ABS_COORD
    })
}

/// A trained model with every free float replaced or perturbed (within what `check` accepts).
fn perturbed(
    base: &ActionModel,
    seed: u64,
    wild: &[f64],
    cov_scale: f64,
    calibrated: bool,
) -> ModelFile {
    let mut rng = Rng::new(seed);
    let mut f = base.to_file();
    let mut it = wild.iter().copied().cycle();
    let eps = f.psm.epsilon;
    for p in &mut f.psm.p_event {
        *p = rng.range(eps, 1.0 - eps);
    }
    for m in &mut f.phmm.w {
        for row in m {
            for v in row {
                *v = it.next().unwrap_or(0.0);
            }
        }
    }
    for row in &mut f.phmm.b {
        for v in row {
            *v += rng.range(-1.0, 1.0) * 10f64.powi(rng.below(20) as i32 - 10);
        }
    }
    // Scaling a symmetric positive definite matrix by a positive scalar keeps both properties
    // exactly (equal entries scale to equal entries).
    for m in &mut f.phmm.cov {
        for row in m {
            for v in row {
                *v *= cov_scale;
            }
        }
    }
    f.duration = Some(Duration {
        log_mean: rng.range(-5.0, 10.0),
        log_sd: rng.range(1e-6, 3.0),
    });
    f.calibration = calibrated.then(|| Calibration {
        order: rng.below(5) as usize,
        weights: Weights {
            phmm_mean: it.next().unwrap_or(1.0),
            phmm_raw: rng.range(-2.0, 2.0),
            psm: rng.range(-2.0, 2.0),
            duration: it.next().unwrap_or(0.5),
            channels: 0.0,
        },
        threshold: rng.range(-100.0, 100.0),
        threshold_rule: format!("rule {seed} \"quoted\" \u{e9}"),
        decode_value: [rng.range(0.0, 5.0), it.next().unwrap_or(-1.0)],
        restart_cost: rng.range(0.0, 50.0),
        open_world: None,
        // `--score-norm`'s threshold, in half of the files.
        norm_threshold: seed.is_multiple_of(2).then(|| rng.range(-5.0, 5.0)),
    });
    f
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Saving and loading gives back the identical model, and saving again the identical bytes.
    #[test]
    fn model_json_round_trips_exactly(
        which in 0usize..3,
        seed in any::<u64>(),
        wild in prop::collection::vec(finite(), 1..40),
        cov_scale in prop_oneof![1e-3f64..1e3, Just(1.0)],
        calibrated in any::<bool>(),
    ) {
        let base = &trained()[which % trained().len()];
        let file = perturbed(base, seed, &wild, cov_scale, calibrated);
        let model = match file.check() {
            Ok(m) => m,
            // A perturbation the validator refuses (e.g. a scaled covariance that is no longer
            // numerically positive definite) is not a round-trip case.
            Err(_) => return Ok(()),
        };
        let text = model.to_json();
        let back = ActionModel::from_json(&text, Path::new("m.json")).unwrap();
        prop_assert_eq!(&back, &model);
        prop_assert_eq!(back.to_json(), text);
    }

    /// `score_detections` against the definition counted sample by sample.
    #[test]
    fn eq18_and_iou_match_a_direct_count(
        truth in prop::collection::vec(any::<bool>(), 0..200),
        pred in prop::collection::vec((0usize..260, 0usize..60), 0..6),
    ) {
        let pred: Vec<(usize, usize)> = pred.into_iter().map(|(a, l)| (a, a + l)).collect();
        let (acc, iou) = score_detections(&truth, &pred);
        let claimed = |k: usize| pred.iter().any(|&(a, b)| a <= k && k <= b);
        let n = truth.len();
        let correct = (0..n).filter(|&k| claimed(k) == truth[k]).count();
        let inter = (0..n).filter(|&k| claimed(k) && truth[k]).count();
        let union = (0..n).filter(|&k| claimed(k) || truth[k]).count();
        prop_assert_eq!(acc, correct as f64 / n.max(1) as f64);
        let expect = if union == 0 { 1.0 } else { inter as f64 / union as f64 };
        prop_assert_eq!(iou, expect);
    }

    /// Writing a recording and parsing it back gives the identical recording.
    #[test]
    fn recording_csv_round_trips(
        rows in prop::collection::vec(
            (1e-9f64..10.0, any::<bool>(), coord(), coord(), coord(),
             prop::option::of(prop::sample::select(vec!["grasp", "pour", "v1.2", "größe", "x y"]))),
            1..60),
        t0 in -1e6f64..1e6,
    ) {
        let mut t = Vec::new();
        let mut now = t0;
        for r in &rows {
            let next = now + r.0;
            // Keep time strictly increasing after rounding (large t0, tiny steps).
            now = if next > now { next } else { now + now.abs() * 1e-12 + 1e-9 };
            t.push(now);
        }
        prop_assume!(t.windows(2).all(|w| w[1] > w[0]));
        let event = rows.iter().map(|r| r.1).collect();
        let xyz = rows.iter().map(|r| [r.2, r.3, r.4]).collect();
        let labels: Vec<Option<&str>> = rows.iter().map(|r| r.5).collect();
        let rec = Recording::new(t, event, xyz, &labels).unwrap();
        let back = Recording::parse(rec.to_csv().as_bytes(), Path::new("r.csv")).unwrap();
        prop_assert_eq!(back, rec);
    }
}
