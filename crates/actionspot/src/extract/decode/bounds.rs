//! What a stream may still gain, for `Decoder::settled` to decide early (docs/live.md "Joint
//! decoding: the bound on a fresh chain" and "hypotheses that cannot catch up"): from proven
//! bounds on segment values, the most a chain starting afresh can be worth and the most a
//! chain can still gain after its last segment (longest paths through the chained
//! transitions, each segment at its action's bound, inflated by more than the DP's summation
//! can round); from the pending segments, what a chain gains by one of them.

use super::{Decoder, Rule};

/// `v` inflated by more than the DP's summation can round, so a cycle worth exactly nothing
/// counts as positive (unbounded) and every path's value is covered.
pub(super) fn up(v: f64) -> f64 {
    v + 1e-9 * (1.0 + v.abs())
}

/// `Decoder::reach`: what a chain can still gain after its last segment.
#[derive(Clone, Debug)]
pub(super) struct Reach {
    /// Per last action: with at least one more segment, all of them by chained transitions.
    pub(super) after: Vec<f64>,
    /// With at least one more segment, the first entered by the switch or jump rule.
    pub(super) switched: f64,
    /// Per action: what the chained segments after one of its segments can add (0: none).
    pub(super) more: Vec<f64>,
}

impl Reach {
    /// Nothing known: every chain may still gain anything.
    pub(super) fn unknown(n: usize) -> Reach {
        Reach {
            after: vec![f64::INFINITY; n],
            switched: f64::INFINITY,
            more: vec![f64::INFINITY; n],
        }
    }
}

impl<P: Copy> Decoder<P> {
    /// Joint decoding with a bound for every action (none NaN): its rules and the bounds,
    /// inflated (`up`).
    fn bounded(&self) -> Option<(&[Rule], Vec<f64>)> {
        let rules = self.rules.as_deref()?;
        let known = self.upper.len() == self.n && !self.upper.iter().any(|v| v.is_nan());
        known.then(|| (rules, self.upper.iter().map(|&v| up(v)).collect()))
    }

    /// Upper bounds (rounding covered) on what a chain can gain after its last segment, action
    /// `a`, within a prefix of a later answer: `after[a]`, at least one more segment by chained
    /// transitions (the longest path from `a` through them, each segment at its bound plus the
    /// chain bonus; gap costs only lower it); `switched`, at least one more segment entered by
    /// the switch or jump rule, then chained ones. +inf where a cycle of chained transitions is
    /// not provably worth less than nothing, or without bounds; -inf where nothing can follow.
    pub(super) fn reach(&self) -> Reach {
        let Some((rules, u)) = self.bounded() else {
            return Reach::unknown(self.n);
        };
        let g = &self.grammar;
        // `more[b]`: the most the chained segments after a segment of action b add (0: none;
        // it only rises from there).
        let mut more = vec![0.0f64; self.n];
        let step = |more: &[f64], to: usize| up(g.chain_bonus) + u[to] + more[to];
        let mut settled = false;
        for _ in 0..=self.n {
            let mut changed = false;
            for (to, rule) in rules.iter().enumerate() {
                for &from in &rule.chained_from {
                    let v = step(&more, to);
                    if v > more[from] {
                        more[from] = v;
                        changed = true;
                    }
                }
            }
            if !changed {
                settled = true;
                break;
            }
        }
        if !settled || more.iter().any(|v| v.is_nan()) {
            return Reach::unknown(self.n);
        }
        let mut after = vec![f64::NEG_INFINITY; self.n];
        for (to, rule) in rules.iter().enumerate() {
            for &from in &rule.chained_from {
                after[from] = after[from].max(step(&more, to));
            }
        }
        let mut switched = f64::NEG_INFINITY;
        for (to, rule) in rules.iter().enumerate() {
            let cost = rule.entry_cost(g);
            if cost.is_finite() {
                switched = switched.max(up(u[to] + more[to] - cost));
            }
        }
        Reach {
            after,
            switched,
            more,
        }
    }

    /// The most a chain can be worth (bound, rounding covered) that starts at a non-first
    /// action and whose every transition is chained: the longest path through the chained
    /// transitions, each segment at its action's bound plus the chain bonus per transition
    /// (gap costs only lower it), by Bellman-Ford; +inf when a cycle of them is not provably
    /// worth less than nothing, or without bounds.
    pub(super) fn fresh_prefix(&self) -> f64 {
        let Some((rules, u)) = self.bounded() else {
            return f64::INFINITY;
        };
        let bonus = up(self.grammar.chain_bonus);
        let mut best: Vec<f64> = (0..self.n)
            .map(|a| {
                if rules[a].first {
                    f64::NEG_INFINITY
                } else {
                    u[a]
                }
            })
            .collect();
        for round in 0..=self.n {
            let mut changed = false;
            for to in 0..self.n {
                for &from in &rules[to].chained_from {
                    let v = best[from] + bonus + u[to];
                    if v > best[to] {
                        best[to] = v;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
            if round == self.n || best.iter().any(|v| v.is_nan()) {
                return f64::INFINITY;
            }
        }
        best.into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// `Decoder::next_gains`: per position read only by pending segments, the most a chain ending
/// there can gain by one of them and the chained segments after it.
pub(super) struct NextGains {
    /// Row-major per position and last action: entering a pending segment by a chained
    /// transition (-inf: none starts right after).
    pub(super) chained: Vec<f64>,
    /// Per position: entering a pending segment by the switch or jump rule.
    pub(super) switched: Vec<f64>,
}

impl<P: Copy> Decoder<P> {
    /// `NextGains` over the positions `from..ahead` (rows, relative to `base`): each pending
    /// segment starting right after one at its own value (rounding covered) plus what chained
    /// segments may add after it (`Reach::more`), with the transition's bonus or cost; in task
    /// decoding +inf wherever a pending segment may follow.
    pub(super) fn next_gains(&self, from: usize, ahead: usize) -> NextGains {
        let (n, rows) = (self.n, ahead.saturating_sub(from));
        let mut out = NextGains {
            chained: vec![f64::NEG_INFINITY; rows * n],
            switched: vec![f64::NEG_INFINITY; rows],
        };
        let g = &self.grammar;
        for (s, _) in &self.pending {
            let Some(r) = s.start.checked_sub(1 + self.base) else {
                continue;
            };
            if r < from || r >= ahead {
                continue;
            }
            let k = r - from;
            let Some(rules) = self.rules.as_ref() else {
                // Task decoding has no bounds: whatever may follow is unbounded.
                for a in 0..n {
                    if super::follows(a, s.action, n, g).is_some() {
                        out.chained[k * n + a] = f64::INFINITY;
                    }
                }
                continue;
            };
            let tail = up(s.value) + self.reach.more[s.action];
            let rule = &rules[s.action];
            for &a in &rule.chained_from {
                let e = &mut out.chained[k * n + a];
                *e = e.max(up(up(g.chain_bonus) + tail));
            }
            let cost = rule.entry_cost(g);
            if cost.is_finite() {
                out.switched[k] = out.switched[k].max(up(tail - cost));
            }
        }
        out
    }
}
