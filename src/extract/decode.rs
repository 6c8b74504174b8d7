//! Task decoding: the best ordered, non-overlapping segmentation of a whole observation.
//!
//! When the task's action sequence is known (the order seen in training, e.g. grasp -> pour ->
//! withdraw), the observation is explained as a chain of segments whose actions follow that
//! order, the whole task possibly performed again (transitions i -> i + 1 and last -> first;
//! with `repeat`, also i -> i for actions performed several times in a row), with gaps of
//! unrelated activity anywhere. A segment of action i is worth its combined score minus the
//! action's rejection threshold (the score of "no action" over the same samples), gaps are worth
//! 0, and the chain may start with any action. Dynamic programming over time finds the best chain
//! exactly over the given candidate segments (every window of the pools: PSM proposals, PHMM grid
//! and refinement).
//!
//! The DP streams (`Decoder`): segments arrive in batches of increasing start, and once every
//! segment ending before sample k is known, positions before k are final. A segment's best
//! predecessor is read from a per-action running maximum indexed by time, so only the running
//! maxima near the current batch and the segments that ever set one (at most one per action and
//! sample, in practice a few per occurrence) are kept; segments that set no maximum can never be
//! a predecessor and are dropped as soon as their end is processed.
//!
//! Complexity: O(T * A + N * A) time for T samples, A actions and N candidate segments; memory
//! O(batch) for pending segments and the window of running maxima, plus the kept segments
//! (at most T * A). For T = 100,000 samples, 3 actions and a few hundred thousand candidates
//! that is well under a second.

use std::collections::BTreeMap;

/// A candidate segment of action `action` (index in task order), inclusive bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub action: usize,
    pub start: usize,
    pub end: usize,
    /// Combined score minus the action's threshold.
    pub value: f64,
}

/// What may follow what.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grammar {
    /// An action may follow itself (performed several times in a row).
    pub repeat: bool,
    /// Value subtracted when the task starts again after its last action (a second
    /// instance must be worth more than this to be reported).
    pub restart_cost: f64,
    /// Joint decoding only: any other transition (entering a task after its first action,
    /// skipping or going back within one) at `restart_cost + jump_cost`; infinite: never. A
    /// chain whose first action was missed still reports the rest.
    pub jump_cost: f64,
    /// Joint decoding only: value added for each free in-task transition (an action followed
    /// by its task's next action), so a chain of actions performed in order is worth more than
    /// its segments alone: context the per-window verifier does not see.
    pub chain_bonus: f64,
}

impl Default for Grammar {
    fn default() -> Self {
        Grammar {
            repeat: false,
            restart_cost: 0.0,
            jump_cost: f64::INFINITY,
            chain_bonus: 0.0,
        }
    }
}

/// Can action `to` follow action `from` in a task of `n` actions, and at what cost?
fn follows(from: usize, to: usize, n: usize, g: &Grammar) -> Option<f64> {
    if from + 1 == n && to == 0 {
        Some(g.restart_cost)
    } else if to == from + 1 || (g.repeat && to == from) {
        Some(0.0)
    } else {
        None
    }
}

const NONE: u32 = u32::MAX;

/// A segment that set a running maximum, with its payload and its chain's predecessor.
struct Kept<P> {
    segment: Segment,
    payload: P,
    prev: u32,
}

/// The streaming DP. Push segments (any order among those not yet final), `advance` to a
/// position once every segment ending before it has been pushed, `finish` at the end.
pub struct Decoder<P> {
    n: usize,
    /// Joint decoding: per action, (its task's first action, the task's number of actions);
    /// None for one task.
    tasks: Option<Vec<(usize, usize)>>,
    /// Joint decoding: `successors[a][b]`, b may follow a at no cost (the transitions seen in
    /// training), replacing the fixed in-task order; None: the fixed order.
    successors: Option<Vec<Vec<bool>>>,
    t: usize,
    grammar: Grammar,
    /// `best[a][k - base]`: best chain value whose last segment is action `a` and ends at or
    /// before `k`; `arg` the kept segment achieving it.
    base: usize,
    best: Vec<Vec<f64>>,
    arg: Vec<Vec<u32>>,
    /// Positions below `done` are final.
    done: usize,
    pending: BTreeMap<usize, Vec<(Segment, P)>>,
    kept: Vec<Kept<P>>,
}

impl<P: Copy> Decoder<P> {
    /// A decoder for an observation of `t` samples and a task of `n_actions` actions.
    pub fn new(t: usize, n_actions: usize, grammar: Grammar) -> Self {
        Decoder {
            n: n_actions,
            tasks: None,
            successors: None,
            t,
            grammar,
            base: 0,
            best: vec![Vec::new(); n_actions],
            arg: vec![Vec::new(); n_actions],
            done: 0,
            pending: BTreeMap::new(),
            kept: Vec::new(),
        }
    }

    /// Joint decoding of several tasks (`task_sizes[i]` actions each, numbered task after
    /// task): within a task its order as for one task; any action may be followed by the first
    /// action of any task, at `grammar.restart_cost` (a task switch or restart), and any action
    /// by any other at `restart_cost + jump_cost`, so the observation is any sequence of any
    /// task's action chains with gaps of background.
    pub fn joint(t: usize, task_sizes: &[usize], grammar: Grammar) -> Self {
        let mut d = Self::new(t, task_sizes.iter().sum(), grammar);
        let mut lo = 0;
        let mut layout = Vec::new();
        for &n in task_sizes {
            layout.extend(std::iter::repeat_n((lo, n), n));
            lo += n;
        }
        d.tasks = Some(layout);
        d
    }

    /// Joint decoding where, within a task, the actions that may follow each other freely are
    /// the learned ones (`successors[a][b]`, actions numbered as in `joint`; an action may
    /// follow itself if so marked) instead of the fixed order: a task like KIT's left hand
    /// (approach, hold, retreat, approach, lift, ...) has no single order. Everything else as
    /// `joint`. Entries across tasks are ignored.
    pub fn joint_learned(
        t: usize,
        task_sizes: &[usize],
        grammar: Grammar,
        successors: Vec<Vec<bool>>,
    ) -> Self {
        let mut d = Self::joint(t, task_sizes, grammar);
        d.successors = Some(successors);
        d
    }

    fn follows(&self, from: usize, to: usize) -> Option<f64> {
        let Some(layout) = &self.tasks else {
            return follows(from, to, self.n, &self.grammar);
        };
        // layout[a] = (first action of a's task, its number of actions).
        let ((lf, _), (lt, _)) = (layout[from], layout[to]);
        if lf == lt {
            let free = match &self.successors {
                Some(s) => s[from][to],
                // The task's order (its restart falls through to the switch rule below).
                None => to == from + 1 || (self.grammar.repeat && to == from),
            };
            if free {
                return Some(-self.grammar.chain_bonus);
            }
        }
        if to == lt {
            Some(self.grammar.restart_cost)
        } else {
            let c = self.grammar.restart_cost + self.grammar.jump_cost;
            c.is_finite().then_some(c)
        }
    }

    /// Add a candidate. Segments outside the observation, of an unknown action, or ending at a
    /// position already final (a caller's ordering error) are ignored (and flagged in debug).
    pub fn push(&mut self, segment: Segment, payload: P) {
        let valid = segment.start <= segment.end && segment.end < self.t && segment.action < self.n;
        debug_assert!(
            segment.end >= self.done,
            "segment pushed after its end was final"
        );
        debug_assert!(
            segment.start == 0 || segment.start > self.base,
            "segment starts before the kept window of running maxima"
        );
        if valid && segment.end >= self.done {
            self.pending
                .entry(segment.end)
                .or_default()
                .push((segment, payload));
        }
    }

    fn at(&self, a: usize, k: usize) -> (f64, u32) {
        if k < self.base {
            // Dropped by `forget_before`: callers promise not to look there.
            return (f64::NEG_INFINITY, NONE);
        }
        (self.best[a][k - self.base], self.arg[a][k - self.base])
    }

    /// Make every position below `upto` final (all segments ending there have been pushed).
    pub fn advance(&mut self, upto: usize) {
        let upto = upto.min(self.t);
        while self.done < upto {
            let k = self.done;
            for a in 0..self.n {
                let carry = if k > self.base {
                    self.at(a, k - 1)
                } else {
                    (f64::NEG_INFINITY, NONE)
                };
                self.best[a].push(carry.0);
                self.arg[a].push(carry.1);
            }
            let here = self.pending.remove(&k).unwrap_or_default();
            // The best new chain per action ending exactly here (first wins ties).
            let mut winner: Vec<Option<(f64, u32, usize)>> = vec![None; self.n];
            for (i, (s, _)) in here.iter().enumerate() {
                // Start a new chain here, or continue the best compatible chain before it.
                let mut v = s.value;
                let mut p = NONE;
                if s.start > 0 {
                    for from in 0..self.n {
                        if let Some(cost) = self.follows(from, s.action) {
                            let (b, arg) = self.at(from, s.start - 1);
                            let b = b - cost;
                            if b > f64::NEG_INFINITY && b + s.value > v {
                                v = b + s.value;
                                p = arg;
                            }
                        }
                    }
                }
                if winner[s.action].is_none_or(|(w, _, _)| v > w) {
                    winner[s.action] = Some((v, p, i));
                }
            }
            for (a, w) in winner.into_iter().enumerate() {
                if let Some((v, prev, i)) = w {
                    if v > self.best[a][k - self.base] {
                        let (segment, payload) = here[i];
                        self.kept.push(Kept {
                            segment,
                            payload,
                            prev,
                        });
                        self.best[a][k - self.base] = v;
                        self.arg[a][k - self.base] = (self.kept.len() - 1) as u32;
                    }
                }
            }
            self.done += 1;
        }
    }

    /// Drop the running maxima that no segment can read any more: the caller promises that no
    /// segment pushed from now on starts before `k`; pending ones may start earlier.
    pub fn forget_before(&mut self, k: usize) {
        let first_start = self
            .pending
            .values()
            .flatten()
            .map(|(s, _)| s.start)
            .fold(k, usize::min);
        let keep_from = first_start
            .saturating_sub(1)
            .min(self.done.saturating_sub(1));
        if keep_from > self.base {
            let cut = keep_from - self.base;
            for a in 0..self.n {
                self.best[a].drain(..cut);
                self.arg[a].drain(..cut);
            }
            self.base = keep_from;
        }
    }

    /// The best chain (segments with their payloads, in time order) and its total value.
    pub fn finish(mut self) -> (Vec<(Segment, P)>, f64) {
        self.advance(self.t);
        let mut end = NONE;
        let mut total = 0.0;
        if self.t > 0 {
            for a in 0..self.n {
                let (b, arg) = self.at(a, self.t - 1);
                if b > total {
                    total = b;
                    end = arg;
                }
            }
        }
        let mut chain = Vec::new();
        while end != NONE {
            let k = &self.kept[end as usize];
            chain.push((k.segment, k.payload));
            end = k.prev;
        }
        chain.reverse();
        (chain, total)
    }
}

/// The best chain (indices into `segments`, in time order) and its total value, all segments
/// at once. `t` is the observation length, `n_actions` the task's action count.
pub fn decode(
    segments: &[Segment],
    t: usize,
    n_actions: usize,
    grammar: &Grammar,
) -> (Vec<usize>, f64) {
    let mut d = Decoder::new(t, n_actions, *grammar);
    for (i, s) in segments.iter().enumerate() {
        d.push(*s, i);
    }
    let (chain, total) = d.finish();
    (chain.into_iter().map(|(_, i)| i).collect(), total)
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
    fn brute(segments: &[Segment], n: usize, g: &Grammar) -> f64 {
        fn go(
            segments: &[Segment],
            n: usize,
            g: &Grammar,
            last: Option<usize>,
            free: usize,
        ) -> f64 {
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
            ok: &dyn Fn(usize, usize) -> Option<f64>,
            last: Option<usize>,
            free: usize,
        ) -> f64 {
            let mut best = 0.0f64;
            for (i, s) in segs.iter().enumerate() {
                let cost = match last {
                    None => Some(0.0),
                    Some(l) => ok(segs[l].action, s.action),
                };
                if let (true, Some(c)) = (s.start >= free, cost) {
                    best = best.max(s.value - c + go(segs, ok, Some(i), s.end + 1));
                }
            }
            best
        }
        let mut rng = crate::rng::Rng::new(5);
        for case in 0..200 {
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
            };
            // The grammar over two tasks, given which in-task transitions are free.
            let rule = |free: &dyn Fn(usize, usize) -> bool, from: usize, to: usize| {
                let first = |a: usize| if a < 3 { 0 } else { 3 };
                if first(from) == first(to) && free(from, to) {
                    Some(-g.chain_bonus)
                } else if to == first(to) {
                    Some(g.restart_cost)
                } else {
                    let c = g.restart_cost + g.jump_cost;
                    c.is_finite().then_some(c)
                }
            };
            let in_order = |from: usize, to: usize| to == from + 1 || (g.repeat && to == from);
            let ok = |from: usize, to: usize| rule(&in_order, from, to);
            let mut d = Decoder::joint(t, &[3, 2], g);
            for (i, s) in segs.iter().enumerate() {
                d.push(*s, i);
            }
            let (_, v) = d.finish();
            assert!(
                (v - go(&segs, &ok, None, 0)).abs() < 1e-9,
                "case {case}: {segs:?}"
            );
            // Learned successors instead of the fixed order (self-transitions included).
            let succ: Vec<Vec<bool>> = (0..5)
                .map(|_| (0..5).map(|_| rng.bernoulli(0.4)).collect())
                .collect();
            let seen = |from: usize, to: usize| succ[from][to];
            let learned = |from: usize, to: usize| rule(&seen, from, to);
            let mut d = Decoder::joint_learned(t, &[3, 2], g, succ.clone());
            for (i, s) in segs.iter().enumerate() {
                d.push(*s, i);
            }
            let (chain, v) = d.finish();
            assert!(
                (v - go(&segs, &learned, None, 0)).abs() < 1e-9,
                "case {case} (learned): {segs:?}"
            );
            for w in chain.windows(2) {
                assert!(learned(w[0].0.action, w[1].0.action).is_some());
            }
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
                chain_bonus: 0.0,
            };
            let (chain, v) = decode(&segs, t, n, &g);
            let batch = 1 + rng.below(40) as usize;
            let mut d = Decoder::new(t, n, g);
            let mut i = 0;
            for lo in (0..t).step_by(batch) {
                d.advance(lo);
                d.forget_before(lo);
                while i < segs.len() && segs[i].start < lo + batch {
                    d.push(segs[i], i);
                    i += 1;
                }
            }
            let (streamed, w) = d.finish();
            assert_eq!(w, v, "case {case}");
            let streamed: Vec<usize> = streamed.into_iter().map(|(_, i)| i).collect();
            assert_eq!(streamed, chain, "case {case}");
        }
    }
}
