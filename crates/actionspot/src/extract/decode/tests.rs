//! The decoder against brute force, streaming against one shot, and collection's bound.

use super::*;

/// The decoder with every segment pushed, its index as payload.
fn push_all(mut d: Decoder<usize>, segs: &[Segment]) -> Decoder<usize> {
    for (i, s) in segs.iter().enumerate() {
        d.push(*s, i);
    }
    d
}

/// `count` random segments of `n` actions over `t` samples, 3 to `len` + 2 samples long (cut
/// at the end), values uniform in `values`, sorted by start (a stream's push order).
fn sorted_segments(
    rng: &mut crate::rng::Rng,
    t: usize,
    n: usize,
    count: u64,
    len: u64,
    values: (f64, f64),
) -> Vec<Segment> {
    let mut segs: Vec<Segment> = (0..count)
        .map(|_| {
            let a = rng.below(t as u64) as usize;
            let b = (a + 2 + rng.below(len) as usize).min(t - 1);
            seg(
                rng.below(n as u64) as usize,
                a,
                b,
                rng.range(values.0, values.1),
            )
        })
        .collect();
    segs.sort_by_key(|s| s.start);
    segs
}

/// A valid bound per action: at least every segment's value (and `lowest`), exact with
/// probability `tight`, else up to `slack` above.
fn valid_bounds(
    rng: &mut crate::rng::Rng,
    segs: &[Segment],
    n: usize,
    lowest: f64,
    tight: f64,
    slack: f64,
) -> Vec<f64> {
    (0..n)
        .map(|a| {
            let most = segs
                .iter()
                .filter(|s| s.action == a)
                .map(|s| s.value)
                .fold(lowest, f64::max);
            most + if rng.bernoulli(tight) {
                0.0
            } else {
                rng.range(0.0, slack)
            }
        })
        .collect()
}

fn seg(action: usize, start: usize, end: usize, value: f64) -> Segment {
    Segment {
        action,
        start,
        end,
        value,
    }
}

/// Every ordered, non-overlapping chain, the slow way.
fn brute(segments: &[Segment], n: usize, g: &Grammar) -> f64 {
    fn go(segments: &[Segment], n: usize, g: &Grammar, last: Option<usize>, free: usize) -> f64 {
        let mut best = 0.0f64;
        for (i, s) in segments.iter().enumerate() {
            let cost = match last {
                None => Some(0.0),
                Some(l) => follows(segments[l].action, s.action, n, g),
            };
            if let (true, Some(c)) = (s.start >= free, cost) {
                best = best.max(s.value - c + go(segments, n, g, Some(i), s.end + 1));
            }
        }
        best
    }
    go(segments, n, g, None, 0)
}

#[test]
fn order_is_enforced_and_gaps_are_free() {
    // grasp [0,9] +2, pour [12,20] -1, withdraw [22,30] +3: the chain needs the pour.
    let s = [seg(0, 0, 9, 2.0), seg(1, 12, 20, -1.0), seg(2, 22, 30, 3.0)];
    let g = Grammar::default();
    let (chain, v) = decode(&s, 40, 3, &g);
    assert_eq!(v, 4.0);
    assert_eq!(chain.len(), 3);
    // Without the pour, grasp -> withdraw is not allowed: best is withdraw alone (3).
    let (chain, v) = decode(&[s[0], s[2]], 40, 3, &g);
    assert_eq!((chain.len(), v), (1, 3.0));
    // Overlapping segments cannot both be used.
    let rep = Grammar { repeat: true, ..g };
    let (_, v) = decode(&[seg(0, 0, 10, 1.0), seg(0, 10, 20, 1.0)], 30, 1, &rep);
    assert_eq!(v, 1.0);
    // Wrap-around: grasp, pour, withdraw, grasp; a restart cost can veto it.
    let s2 = [s[0], s[1], s[2], seg(0, 31, 39, 1.0)];
    assert_eq!(decode(&s2, 40, 3, &g).1, 5.0);
    let costly = Grammar {
        restart_cost: 2.0,
        ..g
    };
    assert_eq!(decode(&s2, 40, 3, &costly).1, 4.0);
    // An action repeated in a row only with `repeat`.
    let twice = [seg(0, 0, 9, 1.0), seg(0, 10, 19, 1.0)];
    assert_eq!(decode(&twice, 20, 3, &g).1, 1.0);
    assert_eq!(decode(&twice, 20, 3, &rep).1, 2.0);
}

#[test]
fn equals_brute_force_on_random_segments() {
    let mut rng = crate::rng::Rng::new(9);
    for _ in 0..200 {
        let t = 30;
        let n = 1 + rng.below(3) as usize;
        let segs: Vec<Segment> = (0..rng.below(9))
            .map(|_| {
                let a = rng.below(t as u64) as usize;
                let b = (a + rng.below(8) as usize).min(t - 1);
                seg(rng.below(n as u64) as usize, a, b, rng.range(-2.0, 3.0))
            })
            .collect();
        let g = Grammar {
            repeat: rng.bernoulli(0.5),
            restart_cost: if rng.bernoulli(0.5) {
                0.0
            } else {
                rng.range(0.0, 2.0)
            },
            jump_cost: f64::INFINITY,
            chain_bonus: 0.0,
            gap_cost: 0.0,
        };
        let (chain, v) = decode(&segs, t, n, &g);
        assert!((v - brute(&segs, n, &g)).abs() < 1e-9, "{segs:?}");
        let chain: Vec<Segment> = chain.iter().map(|&i| segs[i]).collect();
        let mut sum: f64 = chain.iter().map(|s| s.value).sum();
        for w in chain.windows(2) {
            let cost = follows(w[0].action, w[1].action, n, &g);
            assert!(w[0].end < w[1].start && cost.is_some());
            sum -= cost.unwrap_or(0.0);
        }
        assert!((sum - v).abs() < 1e-9);
    }
}

/// Joint decoding of two tasks equals the brute force over its grammar: in-task order (or
/// learned successors) with the chain bonus, any action followed by the first action of
/// either task at the switch cost, anything else at the switch plus jump cost.
#[test]
fn joint_equals_brute_force() {
    fn go(
        segs: &[Segment],
        ok: &dyn Fn(&Segment, &Segment) -> Option<f64>,
        last: Option<usize>,
        free: usize,
    ) -> f64 {
        let mut best = 0.0f64;
        for (i, s) in segs.iter().enumerate() {
            let cost = match last {
                None => Some(0.0),
                Some(l) => ok(&segs[l], s),
            };
            if let (true, Some(c)) = (s.start >= free, cost) {
                best = best.max(s.value - c + go(segs, ok, Some(i), s.end + 1));
            }
        }
        best
    }
    let mut rng = crate::rng::Rng::new(5);
    for case in 0..300 {
        let t = 40;
        // Task A: actions 0, 1, 2; task B: actions 3, 4.
        let segs: Vec<Segment> = (0..rng.below(9))
            .map(|_| {
                let a = rng.below(t as u64) as usize;
                let b = (a + rng.below(8) as usize).min(t - 1);
                seg(rng.below(5) as usize, a, b, rng.range(-2.0, 3.0))
            })
            .collect();
        let g = Grammar {
            repeat: rng.bernoulli(0.3),
            restart_cost: rng.range(0.0, 1.5),
            jump_cost: if rng.bernoulli(0.5) {
                f64::INFINITY
            } else {
                rng.range(0.0, 2.0)
            },
            chain_bonus: if rng.bernoulli(0.5) {
                0.0
            } else {
                rng.range(0.0, 2.0)
            },
            gap_cost: if rng.bernoulli(0.5) {
                0.0
            } else {
                rng.range(0.0, 0.5)
            },
        };
        // The grammar over two tasks, given which in-task transitions are free: a free one
        // earns the bonus and pays for its gap, or is taken by the other rule if cheaper.
        let rule = |free: &dyn Fn(usize, usize) -> bool, a: &Segment, b: &Segment| {
            let (from, to) = (a.action, b.action);
            let first = |a: usize| if a < 3 { 0 } else { 3 };
            let other = if to == first(to) {
                Some(g.restart_cost)
            } else {
                let c = g.restart_cost + g.jump_cost;
                c.is_finite().then_some(c)
            };
            let chained = (first(from) == first(to) && free(from, to))
                .then(|| g.gap_cost * b.start.saturating_sub(a.end + 1) as f64 - g.chain_bonus);
            match (chained, other) {
                (Some(c), Some(o)) => Some(c.min(o)),
                (c, o) => c.or(o),
            }
        };
        let in_order = |from: usize, to: usize| to == from + 1 || (g.repeat && to == from);
        let ok = |a: &Segment, b: &Segment| rule(&in_order, a, b);
        let (_, v) = push_all(Decoder::joint(t, &[3, 2], g), &segs).finish();
        assert!(
            (v - go(&segs, &ok, None, 0)).abs() < 1e-9,
            "case {case}: {segs:?}"
        );
        // Learned successors instead of the fixed order (self-transitions included).
        let succ: Vec<Vec<bool>> = (0..5)
            .map(|_| (0..5).map(|_| rng.bernoulli(0.4)).collect())
            .collect();
        let seen = |from: usize, to: usize| succ[from][to];
        let learned = |a: &Segment, b: &Segment| rule(&seen, a, b);
        let d = Decoder::joint_learned(t, &[3, 2], g, succ.clone());
        let (chain, v) = push_all(d, &segs).finish();
        assert!(
            (v - go(&segs, &learned, None, 0)).abs() < 1e-9,
            "case {case} (learned): {segs:?}"
        );
        // The chain reported is worth what the decoder says.
        let mut sum: f64 = chain.iter().map(|(s, _)| s.value).sum();
        for w in chain.windows(2) {
            let cost = learned(&w[0].0, &w[1].0);
            assert!(w[0].0.end < w[1].0.start && cost.is_some());
            sum -= cost.unwrap_or(0.0);
        }
        assert!(
            (sum - v).abs() < 1e-9,
            "case {case}: chain worth {sum}, not {v}"
        );
    }
}

/// Streaming in batches of increasing start (advancing and forgetting between batches, as
/// the pools do) gives the same chain and value as all segments at once.
#[test]
fn streaming_in_batches_equals_one_shot() {
    let mut rng = crate::rng::Rng::new(21);
    for case in 0..300 {
        let t = 20 + rng.below(200) as usize;
        let n = 1 + rng.below(4) as usize;
        let mut segs: Vec<Segment> = (0..rng.below(120))
            .map(|_| {
                let a = rng.below(t as u64) as usize;
                let b = (a + rng.below(30) as usize).min(t - 1);
                seg(rng.below(n as u64) as usize, a, b, rng.range(-2.0, 3.0))
            })
            .collect();
        segs.sort_by_key(|s| s.start);
        let g = Grammar {
            repeat: rng.bernoulli(0.5),
            restart_cost: rng.range(0.0, 2.0),
            jump_cost: f64::INFINITY,
            chain_bonus: rng.range(0.0, 1.0),
            gap_cost: rng.range(0.0, 0.2),
        };
        // One task alone, or joint decoding of it beside a second task (with a gap cost).
        let joint = rng.bernoulli(0.5);
        let make = || {
            if joint {
                Decoder::joint(t, &[n, 2], g)
            } else {
                Decoder::new(t, n, g)
            }
        };
        let (chain, v) = push_all(make(), &segs).finish();
        let chain: Vec<usize> = chain.into_iter().map(|(_, i)| i).collect();
        // A decoder used for other costs and reset decodes as a new one.
        let mut d = make();
        d.reset(
            t,
            Grammar {
                restart_cost: 0.0,
                chain_bonus: 2.0,
                gap_cost: 0.0,
                ..g
            },
        );
        let mut d = push_all(d, &segs);
        d.best_chain();
        d.reset(t, g);
        let (again, w) = push_all(d, &segs).finish();
        assert_eq!(w, v, "case {case}");
        assert!(again.iter().map(|(_, i)| *i).eq(chain.iter().copied()));
        let batch = 1 + rng.below(40) as usize;
        let mut d = make();
        // Collect at every chance: memory follows the window, the answer does not change.
        d.collect_at = 1;
        let mut i = 0;
        let mut most = 0;
        for lo in (0..t).step_by(batch) {
            d.advance(lo);
            d.forget_before(lo);
            most = most.max(d.kept.len());
            while i < segs.len() && segs[i].start < lo + batch {
                d.push(segs[i], i);
                i += 1;
            }
        }
        let (streamed, w) = d.finish();
        assert_eq!(w, v, "case {case}");
        let streamed: Vec<usize> = streamed.into_iter().map(|(_, i)| i).collect();
        assert_eq!(streamed, chain, "case {case}");
        assert!(most <= segs.len(), "case {case}");
    }
}

/// Collection bounds what a long stream keeps: a million samples of candidates every few
/// samples keep a few window's worth of segments, not the whole stream's.
#[test]
fn collection_bounds_the_kept_segments() {
    let mut rng = crate::rng::Rng::new(3);
    let t = 1_000_000;
    let g = Grammar {
        restart_cost: 1.0,
        chain_bonus: 1.0,
        gap_cost: 0.05,
        ..Grammar::default()
    };
    let mut d = Decoder::joint(t, &[3, 2], g);
    let (batch, mut pushed, mut most) = (1000, 0usize, 0usize);
    for lo in (0..t - 50).step_by(batch) {
        d.advance(lo);
        d.forget_before(lo);
        most = most.max(d.kept.len());
        for s in (lo..lo + batch).step_by(3) {
            let end = (s + 5 + rng.below(40) as usize).min(t - 1);
            d.push(seg(rng.below(5) as usize, s, end, rng.range(-2.0, 1.0)), ());
            pushed += 1;
        }
    }
    let (chain, v) = d.finish();
    assert!(v > 0.0 && !chain.is_empty());
    assert!(
        most < 4 * COLLECT_AT_LEAST && most * 4 < pushed,
        "kept {most} of {pushed} pushed"
    );
}

/// Partial traceback: after every batch, what `settled` reports is the start of the final
/// chain (no later segment changed it), it only grows, and on streams where chains are worth
/// much (so no action can start afresh) it reports most of the chain before the end. Task
/// decoding and joint decoding, with and without a gap cost and a jump cost.
#[test]
fn settled_is_always_the_start_of_the_final_chain() {
    let mut rng = crate::rng::Rng::new(23);
    let (mut early, mut total) = (0, 0);
    for case in 0..300 {
        let t = 200 + rng.below(600) as usize;
        let n = 1 + rng.below(3) as usize;
        let mut segs: Vec<Segment> = (0..rng.below(300))
            .map(|_| {
                let a = rng.below(t as u64) as usize;
                let b = (a + 2 + rng.below(20) as usize).min(t - 1);
                let joint_n = n + 2;
                seg(
                    rng.below(joint_n as u64) as usize,
                    a,
                    b,
                    rng.range(-1.0, 4.0),
                )
            })
            .collect();
        segs.sort_by_key(|s| s.start);
        let g = Grammar {
            repeat: rng.bernoulli(0.3),
            restart_cost: rng.range(0.0, 2.0),
            jump_cost: if rng.bernoulli(0.5) {
                rng.range(0.0, 2.0)
            } else {
                f64::INFINITY
            },
            chain_bonus: rng.range(0.0, 1.0),
            gap_cost: if rng.bernoulli(0.5) {
                rng.range(0.0, 0.1)
            } else {
                0.0
            },
        };
        let joint = rng.bernoulli(0.5);
        let make = || {
            if joint {
                Decoder::joint(t, &[n, 2], g)
            } else {
                Decoder::new(t, n + 2, g)
            }
        };
        let (chain, _) = push_all(make(), &segs).finish();
        let chain: Vec<usize> = chain.into_iter().map(|(_, i)| i).collect();
        let batch = 1 + rng.below(60) as usize;
        let mut d = make();
        d.collect_at = 1 + rng.below(4) as usize;
        let (mut i, mut shown) = (0, 0);
        for lo in (0..t).step_by(batch) {
            d.advance(lo);
            d.forget_before(lo);
            while i < segs.len() && segs[i].start < lo + batch {
                d.push(segs[i], i);
                i += 1;
            }
            let s: Vec<usize> = d.settled().into_iter().map(|(_, i)| i).collect();
            assert!(s.len() >= shown || s.is_empty(), "case {case}: shrank");
            assert!(
                chain.starts_with(&s),
                "case {case}: settled {s:?} is not the start of {chain:?}"
            );
            shown = shown.max(s.len());
        }
        early += shown;
        total += chain.len();
    }
    assert!(
        early * 4 >= total,
        "settled {early} of {total} chain segments early: a weak test"
    );
}

/// Long observations: `decode_sorted` forgetting rows and collecting kept segments (tens of
/// thousands of them) gives the chain and value of one pass that forgets nothing, bit for bit,
/// joint decoding with learned successors, with and without a gap cost.
#[test]
fn decoding_sorted_segments_forgetting_rows_equals_keeping_them() {
    let mut rng = crate::rng::Rng::new(78);
    let mut collected = false;
    for case in 0..6 {
        let t = 20_000 + rng.below(20_000) as usize;
        let sizes = [3, 2, 4];
        let n: usize = sizes.iter().sum();
        let segs = (0..60_000).map(|i| {
            let a = rng.below(t as u64) as usize;
            let b = a + rng.below(300) as usize;
            // Mostly positive: chains grow, so many segments set a maximum and are kept.
            let v = (rng.range(-1.0, 3.0) * 4.0).round() / 4.0;
            (seg(rng.below(n as u64) as usize, a, b, v), i)
        });
        let sorted = Sorted::new(t, n, segs.collect::<Vec<_>>());
        let succ: Vec<Vec<bool>> = (0..n)
            .map(|_| (0..n).map(|_| rng.bernoulli(0.4)).collect())
            .collect();
        let g = Grammar {
            repeat: false,
            restart_cost: rng.range(0.0, 2.0),
            jump_cost: rng.range(0.0, 2.0),
            chain_bonus: rng.range(0.0, 2.0),
            gap_cost: if case % 2 == 0 {
                0.0
            } else {
                rng.range(0.0, 0.01)
            },
        };
        let mut d = Decoder::joint_learned(t, &sizes, g, succ.clone());
        let (kept_all, v) = d.decode_sorted_by(g, &sorted, usize::MAX);
        let held_all = d.pending();
        // Collected far more often than by default, so collection runs here.
        let mut d = Decoder::joint_learned(t, &sizes, g, succ);
        d.collect_at = 256;
        let (forgot, w) = d.decode_sorted(g, &sorted);
        assert_eq!(w.to_bits(), v.to_bits(), "case {case}");
        assert_eq!(forgot, kept_all, "case {case}");
        assert!(!forgot.is_empty(), "case {case}: nothing decoded");
        assert!(d.best.len() < t * n, "case {case}: rows not forgotten");
        collected |= d.pending() < held_all;
    }
    assert!(collected, "no case collected kept segments");
}

/// `decode_sorted` (segments sorted once, one pass) gives the chain, payloads and value of
/// streaming the same segments in batches, bit for bit, for one task and for joint decoding
/// (fixed and learned successors, jump and gap costs), with equal ends and invalid segments
/// among them, and again after decoding another grammar.
#[test]
fn decoding_sorted_segments_equals_streaming() {
    let mut rng = crate::rng::Rng::new(77);
    for case in 0..400 {
        let t = 1 + rng.below(250) as usize;
        let sizes: Vec<usize> = (0..1 + rng.below(3))
            .map(|_| 1 + rng.below(3) as usize)
            .collect();
        let n: usize = sizes.iter().sum();
        let mut segs: Vec<Segment> = (0..rng.below(200))
            .map(|_| {
                let a = rng.below(t as u64) as usize;
                // Some end past the observation or of an unknown action: ignored by both.
                let b = a + rng.below(25) as usize;
                let action = rng.below(n as u64 + 1) as usize;
                // Coarse values, so ties happen.
                seg(action, a, b, (rng.range(-3.0, 3.0) * 4.0).round() / 4.0)
            })
            .collect();
        segs.sort_by_key(|s| s.start);
        let g = Grammar {
            repeat: rng.bernoulli(0.3),
            restart_cost: rng.range(0.0, 2.0),
            jump_cost: if rng.bernoulli(0.5) {
                f64::INFINITY
            } else {
                rng.range(0.0, 2.0)
            },
            chain_bonus: rng.range(0.0, 2.0),
            gap_cost: if rng.bernoulli(0.5) {
                0.0
            } else {
                rng.range(0.0, 0.3)
            },
        };
        let kind = rng.below(3);
        let succ: Vec<Vec<bool>> = (0..n)
            .map(|_| (0..n).map(|_| rng.bernoulli(0.4)).collect())
            .collect();
        let make = |g: Grammar| -> Decoder<usize> {
            match kind {
                0 => Decoder::new(t, n, g),
                1 => Decoder::joint(t, &sizes, g),
                _ => Decoder::joint_learned(t, &sizes, g, succ.clone()),
            }
        };
        let batch = 1 + rng.below(50) as usize;
        let mut d = make(g);
        let mut i = 0;
        for lo in (0..t).step_by(batch) {
            d.advance(lo);
            d.forget_before(lo);
            while i < segs.len() && segs[i].start < lo + batch {
                d.push(segs[i], i);
                i += 1;
            }
        }
        let (streamed, v) = d.finish();
        let sorted = Sorted::new(t, n, segs.iter().copied().zip(0..));
        let other = Grammar {
            restart_cost: 0.5,
            chain_bonus: 3.0,
            gap_cost: 0.1,
            ..g
        };
        let mut d = make(other);
        d.decode_sorted(other, &sorted);
        let (once, w) = d.decode_sorted(g, &sorted);
        assert_eq!(w.to_bits(), v.to_bits(), "case {case}");
        assert_eq!(once, streamed, "case {case}");
        // Forgetting rows every few positions (long observations' path) changes nothing.
        let every = 1 + rng.below(40) as usize;
        let (windowed, u) = d.decode_sorted_by(g, &sorted, every);
        assert_eq!(u.to_bits(), v.to_bits(), "case {case}, every {every}");
        assert_eq!(windowed, streamed, "case {case}, every {every}");
    }
}

/// Joint decoding where no non-first action is reachable from any chain (jump cost "never")
/// and chained transitions pay a gap cost, the grammar that keeps the empty chain live: with
/// proven per-action bounds on the segments (`bound_segments`), what `settled` reports is
/// still always the start of the final chain, and it reports some of it before the end,
/// where without the bounds it reports nothing. Fixed and learned successors (self-loops
/// included, which make the prefix bound infinite when a cycle is worth something).
#[test]
fn bounded_segments_settle_joint_chains_before_the_end() {
    let mut rng = crate::rng::Rng::new(2023);
    let (mut early, mut early_unbounded, mut total) = (0, 0, 0);
    for case in 0..300 {
        let t = 300 + rng.below(900) as usize;
        let sizes = [2 + rng.below(2) as usize, 2];
        let n: usize = sizes.iter().sum();
        let count = 50 + rng.below(300);
        let segs = sorted_segments(&mut rng, t, n, count, 20, (-1.0, 4.0));
        let upper = valid_bounds(&mut rng, &segs, n, -1.0, 0.3, 2.0);
        let g = Grammar {
            repeat: false,
            restart_cost: rng.range(0.0, 2.0),
            jump_cost: f64::INFINITY,
            chain_bonus: rng.range(0.0, 1.0),
            gap_cost: rng.range(0.001, 0.1),
        };
        let learned = rng.bernoulli(0.3);
        let succ: Vec<Vec<bool>> = (0..n)
            .map(|_| (0..n).map(|_| rng.bernoulli(0.4)).collect())
            .collect();
        let make = |bounded: bool| {
            let mut d = if learned {
                Decoder::joint_learned(t, &sizes, g, succ.clone())
            } else {
                Decoder::joint(t, &sizes, g)
            };
            if bounded {
                d.bound_segments(upper.clone());
            }
            d
        };
        let (chain, _) = push_all(make(true), &segs).finish();
        let chain: Vec<usize> = chain.into_iter().map(|(_, i)| i).collect();
        let (plain, _) = push_all(make(false), &segs).finish();
        let plain: Vec<usize> = plain.into_iter().map(|(_, i)| i).collect();
        assert_eq!(chain, plain, "case {case}: the bounds changed the answer");
        let batch = 1 + rng.below(60) as usize;
        for bounded in [true, false] {
            let mut d = make(bounded);
            let (mut i, mut shown) = (0, 0);
            for lo in (0..t).step_by(batch) {
                d.advance(lo);
                d.forget_before(lo);
                while i < segs.len() && segs[i].start < lo + batch {
                    d.push(segs[i], i);
                    i += 1;
                }
                let s: Vec<usize> = d.settled().into_iter().map(|(_, i)| i).collect();
                assert!(
                    chain.starts_with(&s),
                    "case {case}: settled {s:?} is not the start of {chain:?}"
                );
                shown = shown.max(s.len());
            }
            if bounded {
                early += shown;
            } else {
                early_unbounded += shown;
            }
        }
        total += chain.len();
    }
    assert_eq!(
        early_unbounded, 0,
        "the empty chain should stay live without bounds"
    );
    assert!(
        early * 4 >= total,
        "settled {early} of {total} chain segments early with bounds: a weak test"
    );
}

/// The prefix bound is the longest path through the chained transitions from a non-first
/// action (by hand on a small grammar), and infinite when a chained cycle is worth anything.
#[test]
fn prefix_bound_is_the_longest_chained_path() {
    let g = Grammar {
        chain_bonus: 0.5,
        gap_cost: 0.01,
        ..Grammar::default()
    };
    // Task of 3 actions (0 -> 1 -> 2) and one of 2 (3 -> 4).
    let mut d: Decoder<usize> = Decoder::joint(100, &[3, 2], g);
    d.bound_segments(vec![9.0, 2.0, 3.0, 7.0, -1.0]);
    // From a non-first action: 1 -> 2 is 2 + 0.5 + 3 = 5.5 (4 alone is -1; 2 alone is 3).
    assert!((d.prefix_bound - 5.5).abs() < 1e-6, "{}", d.prefix_bound);
    // Learned successors with 1 <-> 2: a cycle worth 2 + 3 + 1 > 0, unbounded.
    let mut succ = vec![vec![false; 5]; 5];
    (succ[1][2], succ[2][1]) = (true, true);
    let mut d: Decoder<usize> = Decoder::joint_learned(100, &[3, 2], g, succ.clone());
    d.bound_segments(vec![9.0, 2.0, 3.0, 7.0, -1.0]);
    assert_eq!(d.prefix_bound, f64::INFINITY);
    // The same cycle worth less than nothing: the longest simple path, 1 -> 2 = 5.5.
    d.bound_segments(vec![9.0, -5.0, 3.0, 7.0, -1.0]);
    assert!((d.prefix_bound - 3.0).abs() < 1e-6, "{}", d.prefix_bound);
}

/// A stream's guess holds a chain in progress: a task's first action after a switch (worth
/// less than the switch cost on its own) is guessed before its successor is in, where the
/// decoded chain so far leaves it out; one worth nothing is not; once the successor is in,
/// the guess is the decoded chain; task decoding's guess is its chain so far.
#[test]
fn the_guess_holds_the_chain_in_progress() {
    let g = Grammar {
        restart_cost: 4.0,
        chain_bonus: 4.0,
        ..Grammar::default()
    };
    let actions = |c: &[(Segment, usize)]| c.iter().map(|(s, _)| s.action).collect::<Vec<_>>();
    let mut d = Decoder::joint(usize::MAX, &[2, 2], g);
    d.push(seg(0, 0, 9, 1.0), 0);
    d.push(seg(1, 10, 19, 1.0), 1);
    d.push(seg(2, 30, 39, 1.0), 2);
    d.push(seg(2, 45, 49, -0.5), 3);
    d.advance(50);
    assert_eq!(actions(&d.so_far()), [0, 1]);
    let guess = d.guess();
    assert_eq!(actions(&guess), [0, 1, 2]);
    assert_eq!(
        guess[2].1, 2,
        "the guess holds the first action worth more than nothing, not the other"
    );
    d.push(seg(3, 50, 59, 0.5), 4);
    d.advance(60);
    assert_eq!(actions(&d.so_far()), [0, 1, 2, 3]);
    assert_eq!(d.guess().len(), 4);
    let mut task = Decoder::new(usize::MAX, 2, g);
    task.push(seg(0, 0, 9, 1.0), 0);
    task.push(seg(1, 12, 19, -0.5), 1);
    task.advance(20);
    assert_eq!(actions(&task.guess()), actions(&task.so_far()));
}

/// The guess's credit: a task's first action worth less than nothing on its own is guessed
/// once the chain in progress is credited with more transitions than one, as far as its
/// task's chain goes (a 3-action task: 2); one worth less than minus that credit is not;
/// the final chain does not read the credit.
#[test]
fn the_guess_credit_counts_the_rest_of_the_chain() {
    let g = Grammar {
        restart_cost: 4.0,
        chain_bonus: 4.0,
        ..Grammar::default()
    };
    let actions = |c: &[(Segment, usize)]| c.iter().map(|(s, _)| s.action).collect::<Vec<_>>();
    // Tasks 0 -> 1 and 2 -> 3 -> 4; the first chain is worth 1 + 1 + 4 = 6 and its last
    // action has no successor, so it is not credited.
    let at = |credit: Option<f64>, grasp: f64| {
        let mut d = Decoder::joint(100, &[2, 3], g);
        if let Some(c) = credit {
            d.set_guess_credit(c);
        }
        d.push(seg(0, 0, 9, 1.0), 0);
        d.push(seg(1, 10, 19, 1.0), 1);
        // Worth 6 - 4 + grasp after the switch.
        d.push(seg(2, 30, 39, grasp), 2);
        d.advance(40);
        let guess = actions(&d.guess());
        (guess, d.finish())
    };
    let (one, final_one) = at(Some(1.0), -1.0);
    assert_eq!(one, [0, 1], "1 + 4 = 5 is less than 6");
    assert_eq!(at(None, -1.0).0, at(Some(GUESS_CREDIT), -1.0).0);
    assert_eq!(at(Some(1.5), -1.0).0, [0, 1, 2], "1 + 6 = 7 beats 6");
    let (two, final_two) = at(Some(2.0), -1.0);
    assert_eq!(two, [0, 1, 2], "1 + 8 = 9 beats 6");
    assert_eq!(
        final_two, final_one,
        "the final chain does not read the credit"
    );
    // Capped at the task's two transitions: -3 + 8 = 5 < 6 at any credit.
    assert_eq!(at(Some(5.0), -5.0).0, [0, 1]);
    assert_eq!(at(Some(5.0), -3.5).0, [0, 1, 2], "-1.5 + 8 = 6.5 beats 6");
    assert_eq!(at(Some(2.0), -3.5).0, [0, 1, 2]);
    assert_eq!(
        at(Some(1.5), -3.5).0,
        [0, 1],
        "-1.5 + 6 = 4.5 is less than 6"
    );
}

/// Dominance: with bounds, a running maximum that cannot reach the best chain so far with
/// what may follow it is no live hypothesis. `settled` stays the start of the final chain
/// after every batch (random grammars: gap costs or none, jumps or none, learned successors,
/// repeats whose cycles leave the gain unknown; bounds tight in some cases), never reports
/// less than without dominance, and in most cases reports more of the chain sooner.
#[test]
fn dominated_hypotheses_settle_chains_sooner() {
    let mut rng = crate::rng::Rng::new(4242);
    let (mut with, mut without, mut sooner) = (0usize, 0usize, 0);
    let cases = 300;
    for case in 0..cases {
        let t = 1000 + rng.below(2000) as usize;
        let sizes = [3, 2, 2];
        let n: usize = sizes.iter().sum();
        let count = 100 + rng.below(500);
        let segs = sorted_segments(&mut rng, t, n, count, 40, (-2.0, 6.0));
        let upper = valid_bounds(&mut rng, &segs, n, -2.0, 0.4, 3.0);
        let g = Grammar {
            repeat: rng.bernoulli(0.2),
            restart_cost: rng.range(0.0, 4.0),
            jump_cost: if rng.bernoulli(0.5) {
                f64::INFINITY
            } else {
                rng.range(0.0, 2.0)
            },
            chain_bonus: rng.range(0.0, 4.0),
            gap_cost: if rng.bernoulli(0.5) {
                0.0
            } else {
                rng.range(0.001, 0.1)
            },
        };
        let learned = rng.bernoulli(0.3);
        let succ: Vec<Vec<bool>> = (0..n)
            .map(|_| (0..n).map(|_| rng.bernoulli(0.3)).collect())
            .collect();
        let make = || {
            let mut d = if learned {
                Decoder::joint_learned(t, &sizes, g, succ.clone())
            } else {
                Decoder::joint(t, &sizes, g)
            };
            d.bound_segments(upper.clone());
            d
        };
        let (chain, _) = push_all(make(), &segs).finish();
        let chain: Vec<usize> = chain.into_iter().map(|(_, i)| i).collect();
        let ids =
            |s: Vec<(Segment, usize)>| -> Vec<usize> { s.into_iter().map(|(_, i)| i).collect() };
        let batch = 1 + rng.below(60) as usize;
        let mut d = make();
        let (mut i, mut before) = (0, (0, 0));
        for lo in (0..t).step_by(batch) {
            d.advance(lo);
            d.forget_before(lo);
            while i < segs.len() && segs[i].start < lo + batch {
                d.push(segs[i], i);
                i += 1;
            }
            let (dom, plain) = (ids(d.settled_by(true)), ids(d.settled_by(false)));
            assert!(
                chain.starts_with(&dom),
                "case {case} at {lo}: settled {dom:?} is not the start of {chain:?}"
            );
            assert!(
                dom.len() >= plain.len(),
                "case {case} at {lo}: dominance settled less ({} < {})",
                dom.len(),
                plain.len()
            );
            before = (before.0 + dom.len(), before.1 + plain.len());
        }
        with += before.0;
        without += before.1;
        sooner += usize::from(before.0 > before.1);
    }
    assert!(
        with > without && sooner * 2 >= cases,
        "dominance settled {with} segment-batches against {without}, sooner in {sooner} of \
         {cases} cases: a weak test"
    );
}
