//! The fast CPU forward (`backend::cpu::phmm_fast`, what the CPU backend runs) against the f64
//! log-space oracle (`Phmm::forward_to`) on random models (any band up to 3, 1-60 states,
//! covariance scales over three decades), windows of 1-5,000 samples, observations near and
//! far from the means, both end-state sets; both instantiations (portable and, where the CPU
//! has them, AVX2+FMA).
//!
//! Tolerance: |fast - oracle| <= FAST_TOL * (1 + |oracle|), and -inf exactly where the oracle
//! is -inf.

use actionspot::backend::cpu::phmm_fast::{forward, forward_portable, Prepared, Scratch};
use actionspot::backend::cpu::phmm_forward::{phmm_forward, phmm_forward_oracle};
use actionspot::backend::{EndStates, Window};
use actionspot::model::phmm::{theta_of, Phmm};
use actionspot::rng::Rng;
use actionspot::testkit;
use proptest::prelude::*;

const FAST_TOL: f64 = 1e-9;

fn close(fast: f64, oracle: f64) -> bool {
    if oracle == f64::NEG_INFINITY || fast == f64::NEG_INFINITY {
        return fast == oracle;
    }
    (fast - oracle).abs() <= FAST_TOL * (1.0 + oracle.abs())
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
    for (name, v) in [
        ("dispatched", forward(&prep, x, theta, end, &mut sc)),
        ("portable", forward_portable(&prep, x, theta, end, &mut sc)),
    ] {
        if !close(v, oracle) {
            return Err(format!("{name} {v} vs oracle {oracle}"));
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
        let model = testkit::random_phmm(states, (seed % 4) as usize, seed);
        let x = observation(len, far, seed);
        let theta = if own_theta { theta_of(&x) } else { [0.1, -0.2, 0.9] };
        let end = if tail { EndStates::Tail } else { EndStates::All };
        let r = check(&model, &x, theta, end);
        prop_assert!(r.is_ok(), "{} (states {states}, band {}, len {len}, far {far})", r.unwrap_err(), model.band());
    }
}

/// The backend entry point equals the oracle entry point window by window, models mixed.
#[test]
fn batched_backend_matches_the_oracle() {
    let models: Vec<Phmm> = (0..3)
        .map(|k| testkit::random_phmm(20 + 10 * k, 2, k as u64))
        .collect();
    let refs: Vec<&Phmm> = models.iter().collect();
    let xyz = testkit::trajectory(5_000, 7);
    let mut windows = testkit::windows(&xyz, 400, 1, 900, 3, 11);
    for (i, w) in windows.iter_mut().enumerate() {
        if i % 2 == 1 {
            w.end = EndStates::Tail;
        }
    }
    let fast = phmm_forward(&xyz, &refs, &windows).unwrap();
    let oracle = phmm_forward_oracle(&xyz, &refs, &windows).unwrap();
    for (i, (f, o)) in fast.iter().zip(&oracle).enumerate() {
        assert!(close(*f, *o), "window {i} {:?}: {f} vs {o}", windows[i]);
    }
    let bad = [Window {
        len: 0,
        ..windows[0]
    }];
    assert!(phmm_forward(&xyz, &refs, &bad).is_err());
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
