//! The CPU search against the definition executed literally (`search::brute_force`), on random
//! and adversarial observations: ties everywhere, empty bins, bounds at 2 and at T.

use actionspot::backend::cpu::psm_search::psm_search;
use actionspot::backend::search::{brute_force, SearchSpec};
use actionspot::model::psm::Psm;
use proptest::prelude::*;

fn check(events: &[bool], p: &[f64], min_len: usize, max_len: usize, k: usize) {
    let psm = Psm::new(0.01, p.to_vec()).unwrap();
    let spec = SearchSpec {
        psm: &psm,
        min_len,
        max_len,
        k,
    };
    let fast = psm_search(events, &[spec]).unwrap().remove(0);
    let slow = brute_force(
        events,
        &SearchSpec {
            max_len: max_len.min(events.len()),
            ..spec
        },
    );
    assert_eq!(
        fast,
        slow,
        "T {} bounds {min_len}..{max_len} k {k}",
        events.len()
    );
}

fn probs(ns: usize) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(0.01f64..0.99, ns)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn search_equals_brute_force(
        events in prop::collection::vec(prop::bool::weighted(0.15), 2..70),
        p in (1usize..14).prop_flat_map(probs),
        lo in 2usize..30,
        span in 0usize..80,
        k in 1usize..60,
    ) {
        let t = events.len();
        let lo = lo.min(t);
        check(&events, &p, lo, lo + span, k);
    }

    /// Longer observations: several 64-start blocks per length, sparse and dense survivors.
    #[test]
    fn longer_observations_equal_brute_force(
        density in 0.0f64..0.6,
        t in 60usize..260,
        seed in any::<u64>(),
        p in (1usize..12).prop_flat_map(probs),
        lo in 2usize..40,
        k in prop::sample::select(vec![1usize, 5, 30, 500]),
    ) {
        let events = actionspot::testkit::events(t, density, seed);
        check(&events, &p, lo, lo + 120, k);
    }

    /// Scores take few distinct values when p is coarse: ties must break by (start, end).
    #[test]
    fn ties_break_by_start_then_end(
        events in prop::collection::vec(any::<bool>(), 2..60),
        ns in 1usize..12,
        k in 1usize..200,
    ) {
        check(&events, &vec![0.5; ns], 2, 60, k);
    }
}

#[test]
fn adversarial_cases() {
    for t in [2usize, 3, 9, 10, 11, 33] {
        let none = vec![false; t];
        let all = vec![true; t];
        let alt: Vec<bool> = (0..t).map(|k| k % 2 == 0).collect();
        for ev in [&none, &all, &alt] {
            for ns in [1usize, 2, 10, 13] {
                let p: Vec<f64> = (0..ns).map(|i| 0.05 + 0.9 * i as f64 / ns as f64).collect();
                check(ev, &p, 2, t, 1000); // K above the number of subsequences
                check(ev, &p, t, t, 5); // min = max = T
                check(ev, &p, 2, 2, 7); // min = max = 2
                check(ev, &p, 2, 5, 3); // lengths < Ns: empty bins
            }
        }
    }
}

#[test]
fn many_bins_use_the_direct_sum() {
    let ev: Vec<bool> = (0..90).map(|k| (k * 13 % 7) == 0).collect();
    for ns in [17usize, 33, 64] {
        let p: Vec<f64> = (0..ns)
            .map(|i| 0.02 + 0.96 * ((i * 37 % ns) as f64) / ns as f64)
            .collect();
        check(&ev, &p, 2, 90, 40);
    }
}

#[test]
fn bad_bounds_are_errors() {
    let psm = Psm::new(0.01, vec![0.5; 4]).unwrap();
    let ev = vec![false; 10];
    let spec = |min_len, max_len| SearchSpec {
        psm: &psm,
        min_len,
        max_len,
        k: 3,
    };
    assert!(psm_search(&ev, &[spec(1, 5)]).is_err());
    assert!(psm_search(&ev, &[spec(11, 12)]).is_err());
    assert!(psm_search(&[], &[spec(2, 5)]).is_err());
    assert_eq!(psm_search(&ev, &[spec(2, 100)]).unwrap()[0].len(), 3);
}
