//! The fast CPU forward (`backend::cpu::phmm_fast`, what the CPU backend runs) against the f64
//! log-space oracle (`Phmm::forward_to`) on random models (any band up to 3, 1-60 states,
//! covariance scales over three decades), windows of 1-5,000 samples, observations near and
//! far from the means, both end-state sets; both precisions (f64, and the mixed one that runs
//! band-1 models in f32) and both instantiations (portable and, where the CPU has them,
//! AVX2+FMA).
//!
//! Tolerances, and -inf exactly where the oracle is -inf:
//! * f64: |fast - oracle| <= FAST_TOL * (1 + |oracle|);
//! * mixed: |fast - oracle| <= MIXED_TOL * (len + |oracle|): f32 rounds each sample's update
//!   (~1e-7 of the emission's magnitude), so the error grows with the window's length even
//!   where the log-likelihood cancels to near 0.

use actionspot::backend::cpu::phmm_fast::{forward_with, Isa, Precision, Prepared, Scratch};
use actionspot::backend::cpu::phmm_forward::{phmm_forward, phmm_forward_oracle};
use actionspot::backend::{EndStates, Window};
use actionspot::model::phmm::{theta_of, Phmm};
use actionspot::rng::Rng;
use actionspot::testkit;
use proptest::prelude::*;

const FAST_TOL: f64 = 1e-9;
const MIXED_TOL: f64 = 1e-4;
/// The mixed path's tolerance on windows like extraction's (a trained-like model, the
/// trajectory it was built on, 1-5,000 samples); MIXED_TOL is set by observations far from
/// every mean (offsets of ~100 m), where states far below the maximum later dominate.
const MIXED_TOL_NEAR: f64 = 5e-6;

/// |fast - oracle| <= tol * (scale + |oracle|), -inf exactly where the oracle is -inf.
fn close_within(tol: f64, scale: f64, fast: f64, oracle: f64) -> bool {
    if oracle == f64::NEG_INFINITY || fast == f64::NEG_INFINITY {
        return fast == oracle;
    }
    (fast - oracle).abs() <= tol * (scale + oracle.abs())
}

/// The tolerance of what the backend runs on a window of `len` samples.
fn close(len: usize, fast: f64, oracle: f64) -> bool {
    close_within(MIXED_TOL, len as f64, fast, oracle)
}

/// An observation: the smooth trajectory, optionally with far-away spikes or a far offset.
fn observation(t: usize, far: u8, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = Rng::new(seed ^ 0x5eed);
    let mut x = testkit::trajectory(t, seed);
    match far {
        1 => {
            for p in x.iter_mut() {
                if rng.bernoulli(0.02) {
                    *p = [0, 1, 2].map(|_| rng.gauss(0.0, 50.0));
                }
            }
        }
        2 => {
            let off = [0, 1, 2].map(|_| rng.gauss(0.0, 100.0));
            let from = rng.below(t as u64) as usize;
            for p in &mut x[from..] {
                *p = [0, 1, 2].map(|k| p[k] + off[k]);
            }
        }
        _ => {}
    }
    x
}

fn check(model: &Phmm, x: &[[f64; 3]], theta: [f64; 3], end: EndStates) -> Result<(), String> {
    let prep = Prepared::new(model);
    let mut sc = Scratch::default();
    let oracle = model.forward_to(x, theta, end);
    let len = x.len() as f64;
    for (precision, tol, scale) in [
        (Precision::F64, FAST_TOL, 1.0),
        (Precision::Mixed, MIXED_TOL, len),
    ] {
        for isa in [Isa::Best, Isa::Portable] {
            let v = forward_with(precision, isa, &prep, x, theta, end, &mut sc);
            if !close_within(tol, scale, v, oracle) {
                return Err(format!("{precision:?} {isa:?} {v} vs oracle {oracle}"));
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn fast_forward_matches_the_oracle(
        states in 1usize..60,
        seed in 0u64..1_000_000,
        len in prop_oneof![1usize..20, 20usize..400, 400usize..5_000],
        far in 0u8..3,
        tail in any::<bool>(),
        own_theta in any::<bool>(),
    ) {
        let band = if seed % 2 == 0 { 1 } else { (seed / 2 % 4) as usize };
        let model = testkit::random_phmm(states, band, seed);
        let x = observation(len, far, seed);
        let theta = if own_theta { theta_of(&x) } else { [0.1, -0.2, 0.9] };
        let end = if tail { EndStates::Tail } else { EndStates::All };
        let r = check(&model, &x, theta, end);
        prop_assert!(r.is_ok(), "{} (states {states}, band {}, len {len}, far {far})", r.unwrap_err(), model.band());
    }
}

/// The backend entry point equals the oracle entry point window by window: three models of
/// `band` (1 is the f32 kernel, 2 the f64 one), every other window `Tail`. Returns the
/// observation and windows for further checks.
fn batched_matches_the_oracle(band: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<Window>, Vec<Phmm>) {
    let models: Vec<Phmm> = (0..3)
        .map(|k| testkit::random_phmm(15 + 10 * k, band, seed + k as u64))
        .collect();
    let refs: Vec<&Phmm> = models.iter().collect();
    let xyz = testkit::trajectory(5_000, seed + 7);
    let mut windows = testkit::windows(&xyz, 401, 1, 900, 3, seed + 11);
    for (i, w) in windows.iter_mut().enumerate() {
        if i % 2 == 1 {
            w.end = EndStates::Tail;
        }
    }
    let fast = phmm_forward(&xyz, &refs, &windows).unwrap();
    let oracle = phmm_forward_oracle(&xyz, &refs, &windows).unwrap();
    for (i, (f, o)) in fast.iter().zip(&oracle).enumerate() {
        assert!(
            close(windows[i].len, *f, *o),
            "band {band}, window {i} {:?}: {f} vs {o}",
            windows[i]
        );
    }
    (xyz, windows, models)
}

#[test]
fn batched_backend_matches_the_oracle() {
    let (xyz, windows, models) = batched_matches_the_oracle(2, 0);
    let refs: Vec<&Phmm> = models.iter().collect();
    let bad = [Window {
        len: 0,
        ..windows[0]
    }];
    assert!(phmm_forward(&xyz, &refs, &bad).is_err());
}

/// The same on band-1 models: the f32 kernel the backend runs for trained models.
#[test]
fn batched_band1_models_match_the_oracle() {
    batched_matches_the_oracle(1, 40);
}

/// A trajectory that wanders away from the model's means: states whose mass falls below 1e-300
/// of the rest later dominate, which a linear-domain scaled forward loses (it was 10-30% off
/// here); the log-domain fast path must not.
#[test]
fn wandering_trajectory_keeps_every_state() {
    let model = testkit::phmm(50, 3);
    let x = testkit::trajectory(3000, 4);
    for len in [200, 400, 800, 1600, 3000] {
        for end in [EndStates::All, EndStates::Tail] {
            let theta = theta_of(&x[..len]);
            let r = check(&model, &x[..len], theta, end);
            assert!(r.is_ok(), "len {len} {end:?}: {}", r.unwrap_err());
        }
    }
}

/// The mixed path on extraction-like windows: the bench's model and trajectory, lengths 1 to
/// 5,000, both end-state sets, both instantiations, within MIXED_TOL_NEAR.
#[test]
fn mixed_precision_on_extraction_like_windows() {
    let model = testkit::phmm(50, 3);
    assert_eq!(model.band(), 1, "the mixed path must be the one under test");
    let prep = Prepared::new(&model);
    let mut sc = Scratch::default();
    let xyz = testkit::trajectory(20_000, 4);
    let mut windows = testkit::windows(&xyz, 300, 1, 400, 1, 5);
    windows.extend(testkit::windows(&xyz, 20, 400, 5_000, 1, 6));
    let mut worst = 0.0f64;
    for (i, w) in windows.iter().enumerate() {
        let x = &xyz[w.start..w.start + w.len];
        let end = if i % 2 == 0 {
            EndStates::All
        } else {
            EndStates::Tail
        };
        let oracle = model.forward_to(x, w.theta, end);
        for isa in [Isa::Best, Isa::Portable] {
            let v = forward_with(Precision::Mixed, isa, &prep, x, w.theta, end, &mut sc);
            assert!(
                close_within(MIXED_TOL_NEAR, w.len as f64, v, oracle),
                "window {i} {w:?} {isa:?}: {v} vs {oracle}"
            );
            if oracle.is_finite() {
                worst = worst.max((v - oracle).abs() / (w.len as f64 + oracle.abs()));
            }
        }
    }
    eprintln!("mixed precision, extraction-like windows: worst relative error {worst:.2e}");
}

/// A model trained like the shipped ones (50 states, the synthetic milk-pouring grasps) on
/// windows of a recording of the same task: its covariances are tight, so the tail states
/// of a window that ends early sit hundreds below the maximum, where f32's ulp is ~1e-5 and
/// `EndStates::Tail` reads them. MIXED_TOL is set by this case (measured 3.6e-5 at worst on
/// the 15 models of `data/`, docs/performance.md "PHMM forward on the CPU").
#[test]
fn mixed_precision_on_a_trained_model() {
    use actionspot::data::dataset::{NamedRecording, Task};
    let synth = actionspot::data::synth::generate(5);
    let recs: Vec<NamedRecording> = synth
        .iter()
        .filter(|r| r.task == "milk_pouring")
        .take(6)
        .map(|r| NamedRecording {
            name: r.name.clone(),
            path: "x".into(),
            rec: r.rec.clone(),
        })
        .collect();
    let task = Task {
        name: "milk_pouring".into(),
        recordings: recs,
    };
    let cfg = actionspot::train::TrainConfig::default();
    let (m, _) =
        actionspot::train::train_action(&task, "grasp", &[0, 1, 2, 3, 4, 5], &cfg).unwrap();
    assert_eq!(m.phmm.band(), 1);
    let xyz: Vec<[f64; 3]> = synth
        .iter()
        .filter(|r| r.task == "milk_pouring")
        .skip(6)
        .flat_map(|r| r.rec.xyz.clone())
        .collect();
    let prep = Prepared::new(&m.phmm);
    let mut sc = Scratch::default();
    let mut rng = Rng::new(9);
    for i in 0..300 {
        let len = m.min_len + rng.below((m.max_len - m.min_len + 1) as u64) as usize;
        let a = rng.below((xyz.len() - len) as u64) as usize;
        let x = &xyz[a..a + len];
        let theta = theta_of(x);
        let end = if i % 3 == 0 {
            EndStates::All
        } else {
            EndStates::Tail
        };
        let oracle = m.phmm.forward_to(x, theta, end);
        let v = forward_with(Precision::Mixed, Isa::Best, &prep, x, theta, end, &mut sc);
        assert!(
            close(len, v, oracle),
            "window {a}+{len} {end:?}: {v} vs {oracle}"
        );
    }
}

/// With a floor (`forward_above`, what the rivals run): every value is the unfloored pass's
/// bit for bit, or -inf where that value is below the floor. Floors a hair below the value,
/// at it, above it and far above it; both instantiations, both end-state sets, observations
/// near and far from the means.
fn floored_forward_is_the_pass_or_below_its_floor(
    model: &Phmm,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
) -> Result<usize, String> {
    use actionspot::backend::cpu::phmm_fast::forward_above;
    let prep = Prepared::new(model);
    let mut sc = Scratch::default();
    let len = x.len() as f64;
    let mut stopped = 0;
    for isa in [Isa::Best, Isa::Portable] {
        let v = forward_with(Precision::Mixed, isa, &prep, x, theta, end, &mut sc);
        let floors = [
            f64::NEG_INFINITY,
            v - 1e-12 * (1.0 + v.abs()),
            v,
            v + 1.0,
            v + 10.0 * len,
            v + 1e3 * len,
            if v.is_finite() {
                v.abs() * 2.0 + 1e4
            } else {
                0.0
            },
        ];
        for floor in floors {
            let f = forward_above(Precision::Mixed, isa, &prep, x, theta, end, floor, &mut sc);
            if f == f64::NEG_INFINITY && v != f64::NEG_INFINITY {
                if v >= floor {
                    return Err(format!(
                        "{isa:?}: stopped at floor {floor}, the pass gives {v}"
                    ));
                }
                stopped += 1;
            } else if f.to_bits() != v.to_bits() {
                return Err(format!("{isa:?} floor {floor}: {f}, the pass gives {v}"));
            }
        }
    }
    Ok(stopped)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn floored_forward_matches_the_pass_above_its_floor(
        states in 1usize..60,
        seed in 0u64..1_000_000,
        len in prop_oneof![1usize..20, 20usize..400, 400usize..3_000],
        far in 0u8..3,
        tail in any::<bool>(),
    ) {
        let band = if seed % 3 == 0 { 2 } else { 1 };
        let model = testkit::random_phmm(states, band, seed);
        let x = observation(len, far, seed);
        let end = if tail { EndStates::Tail } else { EndStates::All };
        let r = floored_forward_is_the_pass_or_below_its_floor(&model, &x, theta_of(&x), end);
        prop_assert!(r.is_ok(), "{} (states {states}, band {band}, len {len}, far {far})", r.unwrap_err());
    }
}

/// The floor stops passes (so the test above is not vacuous) and the batched entry point
/// agrees: a trained-like model on its trajectory and on the same trajectory moved 30 cm.
#[test]
fn floored_forward_stops_passes_that_cannot_reach_their_floor() {
    use actionspot::backend::cpu::phmm_forward::phmm_forward_above;
    let model = testkit::phmm(50, 3);
    let near = testkit::trajectory(6_000, 4);
    let moved: Vec<[f64; 3]> = near
        .iter()
        .map(|p| [p[0] + 0.3, p[1], p[2] - 0.3])
        .collect();
    let mut stopped = 0;
    for x in [&near, &moved] {
        for len in [30, 300, 3_000] {
            let theta = [0.0, 0.0, 0.8];
            for end in [EndStates::All, EndStates::Tail] {
                stopped +=
                    floored_forward_is_the_pass_or_below_its_floor(&model, &x[..len], theta, end)
                        .unwrap_or_else(|e| panic!("len {len} {end:?}: {e}"));
            }
        }
        let windows = testkit::windows(x, 200, 20, 900, 1, 8);
        let plain = phmm_forward(x, &[&model], &windows).unwrap();
        let floors: Vec<f64> = plain
            .iter()
            .enumerate()
            .map(|(i, v)| v + [-1.0, 0.0, 5.0, 50.0 * windows[i].len as f64][i % 4])
            .collect();
        let floored = phmm_forward_above(x, &[&model], &windows, &floors).unwrap();
        for (i, ((p, f), fl)) in plain.iter().zip(&floored).zip(&floors).enumerate() {
            assert!(
                f.to_bits() == p.to_bits() || (*f == f64::NEG_INFINITY && p < fl),
                "window {i}: {f} with floor {fl}, the pass gives {p}"
            );
            stopped += usize::from(*f == f64::NEG_INFINITY && p.is_finite());
        }
        assert!(phmm_forward_above(x, &[&model], &windows, &floors[1..]).is_err());
    }
    assert!(stopped > 20, "only {stopped} passes stopped: a weak test");
}
