//! Task decoding: the best ordered, non-overlapping segmentation of a whole observation.
//!
//! When the task's action sequence is known (the order seen in training, e.g. grasp -> pour ->
//! withdraw), the observation is explained as a chain of segments whose actions follow that
//! order, each action possibly repeated and the whole task possibly performed again
//! (transitions i -> i, i -> i + 1, last -> first), with gaps of unrelated activity anywhere.
//! A segment of action i is worth its combined score minus the action's rejection threshold
//! (the score of "no action" over the same samples), gaps are worth 0, and the chain may start
//! with any action. Dynamic programming over time finds the best chain exactly over the given
//! candidate segments (the pools: PSM proposals, PHMM grid and refinement).
//!
//! Complexity: O(T * A + N * A) time and O(T * A + N) memory for T samples, A actions and N
//! candidate segments (the predecessor of a segment is read from a per-action running maximum
//! indexed by time). For T = 100,000 samples, 3 actions and a few hundred thousand candidates
//! that is well under a second.

/// A candidate segment of action `action` (index in task order), inclusive bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub action: usize,
    pub start: usize,
    pub end: usize,
    /// Combined score minus the action's threshold.
    pub value: f64,
}

/// Can action `to` follow action `from` in a task of `n` actions?
fn follows(from: usize, to: usize, n: usize) -> bool {
    to == from || to == from + 1 || (from + 1 == n && to == 0)
}

/// The best chain (indices into `segments`, in time order) and its total value. `t` is the observation length,
/// `n_actions` the task's action count.
pub fn decode(segments: &[Segment], t: usize, n_actions: usize) -> (Vec<usize>, f64) {
    if segments.is_empty() || n_actions == 0 || t == 0 {
        return (Vec::new(), 0.0);
    }
    // Bucket segments by end.
    let mut by_end: Vec<Vec<usize>> = vec![Vec::new(); t];
    for (i, s) in segments.iter().enumerate() {
        if s.end < t && s.start <= s.end && s.action < n_actions {
            by_end[s.end].push(i);
        }
    }
    const NONE: u32 = u32::MAX;
    // best[a][k]: best chain value whose last segment is action a and ends at or before k,
    // with the segment achieving it (arg).
    let mut best = vec![vec![f64::NEG_INFINITY; t]; n_actions];
    let mut arg = vec![vec![NONE; t]; n_actions];
    let mut value = vec![f64::NEG_INFINITY; segments.len()];
    let mut prev = vec![NONE; segments.len()];
    for k in 0..t {
        for a in 0..n_actions {
            if k > 0 {
                best[a][k] = best[a][k - 1];
                arg[a][k] = arg[a][k - 1];
            }
        }
        for &i in &by_end[k] {
            let s = segments[i];
            // Start a new chain here, or continue the best compatible chain ending before it.
            let mut v = s.value;
            let mut p = NONE;
            if s.start > 0 {
                for from in 0..n_actions {
                    if follows(from, s.action, n_actions) {
                        let b = best[from][s.start - 1];
                        if b > f64::NEG_INFINITY && b + s.value > v {
                            v = b + s.value;
                            p = arg[from][s.start - 1];
                        }
                    }
                }
            }
            value[i] = v;
            prev[i] = p;
            if v > best[s.action][k] {
                best[s.action][k] = v;
                arg[s.action][k] = i as u32;
            }
        }
    }
    // The best chain overall (the empty chain is worth 0).
    let mut end = NONE;
    let mut total = 0.0;
    for a in 0..n_actions {
        if best[a][t - 1] > total {
            total = best[a][t - 1];
            end = arg[a][t - 1];
        }
    }
    let mut chain = Vec::new();
    while end != NONE {
        chain.push(end as usize);
        end = prev[end as usize];
    }
    chain.reverse();
    (chain, total)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seg(action: usize, start: usize, end: usize, value: f64) -> Segment {
        Segment {
            action,
            start,
            end,
            value,
        }
    }

    /// Every ordered, non-overlapping chain, the slow way.
    fn brute(segments: &[Segment], n: usize) -> f64 {
        fn go(segments: &[Segment], n: usize, last: Option<usize>, free_from: usize) -> f64 {
            let mut best = 0.0f64;
            for (i, s) in segments.iter().enumerate() {
                let ok = s.start >= free_from
                    && last.is_none_or(|l| follows(segments[l].action, s.action, n));
                if ok {
                    best = best.max(s.value + go(segments, n, Some(i), s.end + 1));
                }
            }
            best
        }
        go(segments, n, None, 0)
    }

    #[test]
    fn order_is_enforced_and_gaps_are_free() {
        // grasp [0,9] +2, pour [12,20] -1, withdraw [22,30] +3: the chain needs the pour.
        let s = [seg(0, 0, 9, 2.0), seg(1, 12, 20, -1.0), seg(2, 22, 30, 3.0)];
        let (chain, v) = decode(&s, 40, 3);
        assert_eq!(v, 4.0);
        assert_eq!(chain.len(), 3);
        // Without the pour, grasp -> withdraw is not allowed: best is withdraw alone (3).
        let (chain, v) = decode(&[s[0], s[2]], 40, 3);
        assert_eq!((chain.len(), v), (1, 3.0));
        // Overlapping segments cannot both be used.
        let (_, v) = decode(&[seg(0, 0, 10, 1.0), seg(0, 10, 20, 1.0)], 30, 1);
        assert_eq!(v, 1.0);
        // Repetition and wrap-around: grasp, pour, withdraw, grasp.
        let s2 = [s[0], s[1], s[2], seg(0, 31, 39, 1.0)];
        assert_eq!(decode(&s2, 40, 3).1, 5.0);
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
            let (chain, v) = decode(&segs, t, n);
            assert!((v - brute(&segs, n)).abs() < 1e-9, "{segs:?}");
            let chain: Vec<Segment> = chain.iter().map(|&i| segs[i]).collect();
            let sum: f64 = chain.iter().map(|s| s.value).sum();
            assert!((sum - v).abs() < 1e-9);
            for w in chain.windows(2) {
                assert!(w[0].end < w[1].start && follows(w[0].action, w[1].action, n));
            }
        }
    }
}
