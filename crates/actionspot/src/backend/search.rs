//! The search contract shared by every backend: which subsequences are scored, how candidates
//! are ordered, and the bounded top-K that keeps memory at O(K).
//!
//! Every subsequence [a, b] (inclusive) with `min_len <= b - a + 1 <= max_len` is scored with the
//! PSM (Eq. 15). The best K are returned ordered by score descending, then start ascending, then
//! end ascending. Ties are common (a score only depends on which bins hold an event), so this
//! order is part of the contract: the GPU must return the same list.

use crate::error::{Error, Result};
use crate::model::psm::Psm;
use serde::Serialize;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

pub use crate::backend::shared::TILE_STARTS;

/// The paper's K (Section 3.1: "Thirty best matches were passed to the lower level").
pub const DEFAULT_TOP_K: usize = 30;

/// Most candidates kept per model (`--top` in the CLI, `k` in Python): every kept window is
/// rescored by the PHMM, so the bound is on work as well as memory.
pub const MAX_TOP_K: usize = 100_000;

/// `k` in `1..=MAX_TOP_K`, the one range every surface (CLI, Python, library) applies.
pub fn check_top_k(k: usize) -> Result<()> {
    if (1..=MAX_TOP_K).contains(&k) {
        Ok(())
    } else {
        Err(Error::invalid(
            "k",
            format!("must be in 1..={MAX_TOP_K}, found {k}"),
        ))
    }
}

/// One scored window of a search: inclusive sample bounds and its PSM score.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// First sample.
    pub start: usize,
    /// Last sample (inclusive).
    pub end: usize,
    /// The PSM log-likelihood (`Psm::score_mask` of the window's occupancy mask).
    pub score: f64,
}

impl Candidate {
    /// Samples in the window.
    pub fn len(&self) -> usize {
        self.end - self.start + 1
    }
    /// Always false: a window holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// The contract's order: `Less` means `a` ranks before `b`.
#[inline]
pub fn rank_order(a: &Candidate, b: &Candidate) -> Ordering {
    b.score
        .total_cmp(&a.score)
        .then(a.start.cmp(&b.start))
        .then(a.end.cmp(&b.end))
}

/// One model's search request.
#[derive(Clone, Copy, Debug)]
pub struct SearchSpec<'a> {
    /// The model's PSM.
    pub psm: &'a Psm,
    /// Shortest window searched, in samples.
    pub min_len: usize,
    /// Longest window searched, in samples.
    pub max_len: usize,
    /// How many of the best windows to keep.
    pub k: usize,
}

/// Check and clamp length bounds against an observation of `t` samples: `max_len` above `t` is
/// clamped to `t`; `min_len` below 2 (a one-sample window has no phase) or above `t` is an error.
pub fn resolve_bounds(min_len: usize, max_len: usize, t: usize) -> Result<(usize, usize)> {
    if t == 0 {
        return Err(Error::usage("the observation is empty"));
    }
    if min_len < 2 {
        return Err(Error::usage(format!(
            "min length must be at least 2 (a window [a, b] needs b > a), found {min_len}"
        )));
    }
    if max_len < min_len {
        return Err(Error::usage(format!(
            "max length {max_len} is below min length {min_len}"
        )));
    }
    if min_len > t {
        return Err(Error::usage(format!(
            "the observation has {t} samples, fewer than the min length {min_len}"
        )));
    }
    Ok((min_len, max_len.min(t)))
}

/// Number of subsequences with length in [min_len, max_len] of an observation of `t` samples.
pub fn count_subsequences(t: usize, min_len: usize, max_len: usize) -> u64 {
    (min_len..=max_len.min(t))
        .map(|n| (t + 1).saturating_sub(n) as u64)
        .sum()
}

/// Heap entry whose `Ord` puts the WORST candidate on top.
#[derive(Clone, Copy, Debug)]
struct Worst(Candidate);
impl PartialEq for Worst {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Worst {}
impl PartialOrd for Worst {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Worst {
    fn cmp(&self, o: &Self) -> Ordering {
        rank_order(&self.0, &o.0)
    }
}

/// The best `k` candidates seen so far. `offer` rejects most candidates with one comparison.
#[derive(Clone, Debug)]
pub struct TopK {
    k: usize,
    heap: BinaryHeap<Worst>,
    /// Score of the current worst kept candidate once full (-inf before).
    floor: f64,
}

impl TopK {
    /// An empty selection keeping the best `k`.
    pub fn new(k: usize) -> Self {
        TopK {
            k,
            heap: BinaryHeap::with_capacity(k.min(1 << 16) + 1),
            floor: f64::NEG_INFINITY,
        }
    }

    /// Score a candidate must reach to possibly enter (ties are then decided by position).
    #[inline]
    pub fn floor(&self) -> f64 {
        self.floor
    }

    /// Keep the window if it ranks among the best `k` so far (contract order).
    #[inline]
    pub fn offer(&mut self, start: usize, end: usize, score: f64) {
        if score < self.floor || self.k == 0 {
            return;
        }
        let c = Candidate { start, end, score };
        if self.heap.len() < self.k {
            self.heap.push(Worst(c));
        } else if let Some(top) = self.heap.peek() {
            if rank_order(&c, &top.0) == Ordering::Less {
                self.heap.pop();
                self.heap.push(Worst(c));
            } else {
                return;
            }
        }
        if self.heap.len() == self.k {
            self.floor = self.heap.peek().map_or(f64::NEG_INFINITY, |w| w.0.score);
        }
    }

    /// The best `k` of both selections (a thread's or a tile's partial results).
    pub fn merge(mut self, other: TopK) -> TopK {
        for w in other.heap {
            self.offer(w.0.start, w.0.end, w.0.score);
        }
        self
    }

    /// Kept candidates in contract order.
    pub fn into_sorted(self) -> Vec<Candidate> {
        let mut v: Vec<Candidate> = self.heap.into_iter().map(|w| w.0).collect();
        v.sort_by(rank_order);
        v
    }
}

/// Greedy non-maximum suppression: walk `ranked` in order, keep a candidate only if its IoU
/// with every kept one is below `max_iou`, stop at `limit`. O(n * kept).
pub fn nms(ranked: &[Candidate], max_iou: f64, limit: usize) -> Vec<Candidate> {
    nms_indices(ranked, max_iou, limit)
        .into_iter()
        .map(|i| ranked[i])
        .collect()
}

/// `nms`, as the positions in `ranked` of the candidates it keeps.
pub fn nms_indices(ranked: &[Candidate], max_iou: f64, limit: usize) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for (i, c) in ranked.iter().enumerate() {
        if kept.len() >= limit {
            break;
        }
        if kept.iter().all(|&k| {
            let k = &ranked[k];
            interval_iou(k.start, k.end, c.start, c.end) < max_iou
        }) {
            kept.push(i);
        }
    }
    kept
}

/// IoU of two inclusive sample intervals.
pub fn interval_iou(a0: usize, a1: usize, b0: usize, b1: usize) -> f64 {
    let inter = (a1.min(b1) + 1).saturating_sub(a0.max(b0));
    let union = (a1 - a0 + 1) + (b1 - b0 + 1) - inter;
    inter as f64 / union as f64
}

/// The definition, executed literally: score every subsequence with `Psm::score`, sort, take K.
/// O(T^2 * len) time and O(T^2) memory: for tests and tiny inputs only.
pub fn brute_force(events: &[bool], spec: &SearchSpec) -> Vec<Candidate> {
    let t = events.len();
    let mut all = Vec::new();
    for a in 0..t {
        for b in a + 1..t {
            let n = b - a + 1;
            if n >= spec.min_len && n <= spec.max_len {
                all.push(Candidate {
                    start: a,
                    end: b,
                    score: spec.psm.score(&events[a..=b]),
                });
            }
        }
    }
    all.sort_by(rank_order);
    all.truncate(spec.k);
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_score_desc_start_asc_end_asc() {
        let c = |start, end, score| Candidate { start, end, score };
        let mut v = vec![
            c(3, 9, -1.0),
            c(1, 5, -2.0),
            c(1, 4, -1.0),
            c(0, 8, -1.0),
            c(0, 2, -1.0),
        ];
        v.sort_by(rank_order);
        assert_eq!(
            v,
            vec![
                c(0, 2, -1.0),
                c(0, 8, -1.0),
                c(1, 4, -1.0),
                c(3, 9, -1.0),
                c(1, 5, -2.0)
            ]
        );
    }

    #[test]
    fn top_k_keeps_the_best_in_order_whatever_the_arrival_order() {
        let mut items = Vec::new();
        for a in 0..20 {
            for b in a + 1..20 {
                items.push((a, b, -(((a * 7 + b * 3) % 5) as f64)));
            }
        }
        let mut expect: Vec<Candidate> = items
            .iter()
            .map(|&(start, end, score)| Candidate { start, end, score })
            .collect();
        expect.sort_by(rank_order);
        expect.truncate(17);
        let mut fwd = TopK::new(17);
        items.iter().for_each(|&(a, b, s)| fwd.offer(a, b, s));
        let mut halves = (TopK::new(17), TopK::new(17));
        for (i, &(a, b, s)) in items.iter().rev().enumerate() {
            if i % 2 == 0 {
                &mut halves.0
            } else {
                &mut halves.1
            }
            .offer(a, b, s);
        }
        assert_eq!(fwd.into_sorted(), expect);
        assert_eq!(halves.0.merge(halves.1).into_sorted(), expect);
    }

    #[test]
    fn bounds_are_checked() {
        assert!(resolve_bounds(1, 5, 10).is_err());
        assert!(resolve_bounds(6, 5, 10).is_err());
        assert!(resolve_bounds(11, 20, 10).is_err());
        assert!(resolve_bounds(2, 5, 0).is_err());
        assert_eq!(resolve_bounds(2, 50, 10).unwrap(), (2, 10));
        assert_eq!(count_subsequences(10, 2, 10), 45);
        assert_eq!(count_subsequences(5, 2, 2), 4);
    }
}
