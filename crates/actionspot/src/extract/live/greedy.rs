//! Greedy selection decided as the observation grows (`all`, `open`), and the orders it ranks by.

use super::*;

/// `combine::occurrences`' order: best score first, then earlier start, then earlier end.
pub(super) fn by_score(a: &Pick, b: &Pick) -> Ordering {
    b.score
        .total_cmp(&a.score)
        .then(a.features.start.cmp(&b.features.start))
        .then(a.features.end.cmp(&b.features.end))
}

pub(super) fn by_score_v(a: &Verified, b: &Verified) -> Ordering {
    b.score
        .total_cmp(&a.score)
        .then(a.features.start.cmp(&b.features.start))
        .then(a.features.end.cmp(&b.features.end))
}

/// `openworld::compete`'s order.
pub(super) fn by_margin(a: &Verified, b: &Verified) -> Ordering {
    b.margin
        .total_cmp(&a.margin)
        .then(a.features.start.cmp(&b.features.start))
        .then(a.model.cmp(&b.model))
}

pub(super) fn overlap(a: &Pick, b: &Pick) -> bool {
    a.features.start <= b.features.end && b.features.start <= a.features.end
}

pub(super) fn overlap_v(a: &Verified, b: &Verified) -> bool {
    a.features.start <= b.features.end && b.features.start <= a.features.end
}

/// Greedy selection decided as the observation grows: in rank order, an item is taken unless
/// it conflicts with a taken one (the offline rule). An item is decided once it is *closed*
/// (no item still to come can conflict with it) and every better item conflicting with it is
/// decided; by induction over the rank order, it is then decided as offline.
#[derive(Clone, Debug)]
pub(super) struct Greedy<T> {
    /// Items not yet decided.
    pub pending: Vec<T>,
    /// Taken items a pending or later item may still conflict with.
    taken: Vec<T>,
}

impl<T> Default for Greedy<T> {
    fn default() -> Self {
        Greedy {
            pending: Vec::new(),
            taken: Vec::new(),
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Decision {
    Taken,
    Dropped,
    Open,
}

impl<T: Copy + HasSpan> Greedy<T> {
    /// Decide what can be decided; returns the items newly taken, in rank order. `open(x)`:
    /// an item still to come may conflict with x. Taken items ending before `horizon` (no
    /// pending or later item reaches back so far) are forgotten.
    pub fn settle(
        &mut self,
        rank: impl Fn(&T, &T) -> Ordering,
        conflict: impl Fn(&T, &T) -> bool,
        open: impl Fn(&T) -> bool,
        horizon: usize,
    ) -> Vec<T> {
        self.pending.sort_by(&rank);
        let mut state = Vec::with_capacity(self.pending.len());
        for (i, x) in self.pending.iter().enumerate() {
            let before = || self.pending[..i].iter().zip(&state);
            let d = if self.taken.iter().any(|t| conflict(t, x))
                || before().any(|(y, s)| *s == Decision::Taken && conflict(y, x))
            {
                Decision::Dropped
            } else if open(x) || before().any(|(y, s)| *s == Decision::Open && conflict(y, x)) {
                Decision::Open
            } else {
                Decision::Taken
            };
            state.push(d);
        }
        let mut taken = Vec::new();
        let mut still = Vec::new();
        for (x, s) in self.pending.drain(..).zip(state) {
            match s {
                Decision::Taken => taken.push(x),
                Decision::Open => still.push(x),
                Decision::Dropped => {}
            }
        }
        self.pending = still;
        self.taken.extend(&taken);
        let horizon = self
            .pending
            .iter()
            .map(|x| x.span().0)
            .fold(horizon, usize::min);
        self.taken.retain(|t| t.span().1 >= horizon);
        taken
    }
}

/// An item's first and last sample.
pub trait HasSpan {
    /// First and last sample (inclusive): `Greedy::settle` forgets taken items that end before
    /// every pending one starts.
    fn span(&self) -> (usize, usize);
}

impl HasSpan for Pick {
    fn span(&self) -> (usize, usize) {
        (self.features.start, self.features.end)
    }
}

impl HasSpan for Verified {
    fn span(&self) -> (usize, usize) {
        (self.features.start, self.features.end)
    }
}
