//! CPU twin of `shaders/psm_search.wgsl`: score every subsequence with the PSM, keep the best K.
//!
//! For a fixed length the bin boundaries are the same offsets from every start, so the masks of
//! consecutive starts come from shifted reads of one array. Two such arrays are used:
//!
//! * prefix counts `c` (the GPU kernel's input): `bit i of mask[a] = c[a + off[i+1]] != c[a + off[i]]`,
//!   a branch-free loop over a block of starts that vectorises;
//! * dilated event bitsets `D_w` (bit k = an event in [k, k + w)): one shifted 64-bit read of
//!   `D_{width of bin i}` gives bin i's occupancy for 64 consecutive starts at once.
//!
//! The bitsets feed a filter. Let `best` be the highest score any mask can reach and `floor` the
//! score of the K-th candidate kept so far: a start can only enter if its deficit `best - score`
//! is at most `slack = best - floor`, and every bin that disagrees with the best mask costs
//! `|ln p_i - ln(1 - p_i)|`. So every bin whose cost exceeds the slack must agree; ANDing those
//! bins' words rejects most blocks of 64 starts with a handful of word operations. Blocks that
//! survive are scored exactly: sparse survivors by gathering their mask bits, dense blocks by the
//! prefix-count loop. The score is always `psm::score_table` / `Psm::score_mask`, so the result
//! is the contract's exact list. Work is split over lengths with rayon; each thread keeps its own
//! O(K) top list and O(T / 64) words per cached width, so memory is O(T + K * threads).

use crate::backend::search::{resolve_bounds, Candidate, SearchSpec, TopK, TILE_STARTS};
use crate::error::{Error, Result};
use crate::model::phase::{bin_offsets, prefix_counts};
use crate::model::psm::{score_table, Psm};
use rayon::prelude::*;

/// Surviving starts in a 64-start block above which the block is scored densely.
const DENSE: u32 = 12;
/// Widths kept per thread (consecutive lengths share bin widths).
const WIDTH_CACHE: usize = 6;

/// Each spec's best K windows over `events`, in contract order (exactly brute force's).
pub fn psm_search(events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
    search_each(
        events,
        specs,
        |_, spec| TopK::new(spec.k),
        TopK::merge,
        TopK::into_sorted,
    )
}

/// Resolve each spec's bounds and scan all its lengths in parallel into sinks made by `new`
/// (one per rayon job, merged by `merge`), then turn the final sink into the result.
fn search_each<S: Sink + Send>(
    events: &[bool],
    specs: &[SearchSpec],
    new: impl Fn(usize, &SearchSpec) -> S + Sync,
    merge: impl Fn(S, S) -> S + Sync,
    finish: impl Fn(S) -> Vec<Candidate>,
) -> Result<Vec<Vec<Candidate>>> {
    if events.len() > u32::MAX as usize - 1 {
        return Err(Error::usage(
            "observations longer than 2^32 - 2 samples are not supported",
        ));
    }
    let c = prefix_counts(events);
    let t = events.len();
    specs
        .iter()
        .map(|spec| {
            let (min_len, max_len) = resolve_bounds(spec.min_len, spec.max_len, t)?;
            let bits = Dilations::new(events, max_len);
            let table = score_table(spec.psm);
            let bounds = Bounds::new(spec.psm);
            let n_starts = t + 1 - min_len;
            let sink = (min_len..=max_len)
                .into_par_iter()
                .fold(
                    || (new(n_starts, spec), Scratch::default()),
                    |(mut sink, mut scratch), len| {
                        let mut scan = Scan {
                            c: &c,
                            bits: &bits,
                            psm: spec.psm,
                            table: table.as_deref(),
                            bounds: &bounds,
                            scratch: &mut scratch,
                        };
                        scan.length(len, &mut sink);
                        (sink, scratch)
                    },
                )
                .map(|(sink, _)| sink)
                .reduce(|| new(n_starts, spec), &merge);
            Ok(finish(sink))
        })
        .collect()
}

/// Where scored candidates go: one top list, or one per tile of starts (the GPU's layout).
trait Sink {
    /// The score floor that applies to the 64 starts from `a0` (a multiple of 64).
    fn floor_at(&self, a0: usize) -> f64;
    fn offer(&mut self, start: usize, end: usize, score: f64);
}

impl Sink for TopK {
    #[inline]
    fn floor_at(&self, _a0: usize) -> f64 {
        self.floor()
    }
    #[inline]
    fn offer(&mut self, start: usize, end: usize, score: f64) {
        TopK::offer(self, start, end, score)
    }
}

/// One top list per tile of `TILE_STARTS` consecutive starts.
struct Tiles(Vec<TopK>);

impl Sink for Tiles {
    #[inline]
    fn floor_at(&self, a0: usize) -> f64 {
        self.0[a0 / TILE_STARTS].floor()
    }
    #[inline]
    fn offer(&mut self, start: usize, end: usize, score: f64) {
        self.0[start / TILE_STARTS].offer(start, end, score)
    }
}

/// Per tile of `TILE_STARTS` starts, the best `spec.k` windows starting in it (all lengths),
/// tiles in start order, each list in contract order. A pool spread over the whole observation
/// for non-maximum suppression, without materialising all scores.
pub fn psm_search_tiled(events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
    search_each(
        events,
        specs,
        |n_starts, spec| {
            let n_tiles = n_starts.div_ceil(TILE_STARTS);
            Tiles((0..n_tiles).map(|_| TopK::new(spec.k)).collect())
        },
        |a, b| Tiles(a.0.into_iter().zip(b.0).map(|(x, y)| x.merge(y)).collect()),
        |tiles| tiles.0.into_iter().flat_map(TopK::into_sorted).collect(),
    )
}

/// Per-bin facts for the filter: the best mask and what disagreeing with it costs.
struct Bounds {
    best: f64,
    best_mask: u64,
    cost: Vec<f64>,
    margin: f64,
}

impl Bounds {
    fn new(psm: &Psm) -> Self {
        let ns = psm.states();
        let p = psm.p_event();
        let best_mask = (0..ns).fold(0u64, |m, i| m | (((p[i] > 0.5) as u64) << i));
        let cost: Vec<f64> = p.iter().map(|&p| (p.ln() - (1.0 - p).ln()).abs()).collect();
        let best = psm.score_mask(best_mask);
        // Far above the rounding of a 64-term sum, far below any real difference in cost.
        let margin = 1e-9 * (1.0 + best.abs() + cost.iter().sum::<f64>());
        Bounds {
            best,
            best_mask,
            cost,
            margin,
        }
    }

    /// Bins that must agree with the best mask for a score to reach `floor`.
    fn strong(&self, floor: f64, out: &mut Vec<(usize, bool)>) {
        out.clear();
        if floor == f64::NEG_INFINITY {
            return;
        }
        let slack = self.best - floor + self.margin;
        for (i, &c) in self.cost.iter().enumerate() {
            if c > slack {
                out.push((i, self.best_mask >> i & 1 == 1));
            }
        }
        // Most selective first: the AND chain usually stops after one or two words.
        out.sort_by(|a, b| self.cost[b.0].total_cmp(&self.cost[a.0]));
    }
}

/// Event bitset and its doubling dilations: `levels[j]` has bit k set iff an event lies in
/// [k, k + 2^j). Padded with zero words so shifted reads never leave the array.
struct Dilations {
    levels: Vec<Vec<u64>>,
}

fn shift_down(x: &[u64], s: usize) -> impl Iterator<Item = u64> + '_ {
    (0..x.len()).map(move |j| word_at(x, j * 64 + s))
}

/// 64 bits of `x` starting at bit `p` (bits past the end read as zero).
#[inline]
fn word_at(x: &[u64], p: usize) -> u64 {
    let (q, r) = (p / 64, p % 64);
    let lo = x.get(q).copied().unwrap_or(0);
    if r == 0 {
        lo
    } else {
        (lo >> r) | (x.get(q + 1).copied().unwrap_or(0) << (64 - r))
    }
}

impl Dilations {
    fn new(events: &[bool], max_len: usize) -> Self {
        let words = events.len().div_ceil(64) + max_len.div_ceil(64) + 2;
        let mut base = vec![0u64; words];
        for (k, &e) in events.iter().enumerate() {
            base[k / 64] |= (e as u64) << (k % 64);
        }
        let mut levels = vec![base];
        let mut m = 1;
        while 2 * m <= max_len {
            let prev = &levels[levels.len() - 1];
            let next: Vec<u64> = prev
                .iter()
                .zip(shift_down(prev, m))
                .map(|(a, b)| a | b)
                .collect();
            levels.push(next);
            m *= 2;
        }
        Dilations { levels }
    }

    /// `D_w`: bit k set iff an event lies in [k, k + w), w >= 1.
    fn width(&self, w: usize) -> Vec<u64> {
        let mut out = vec![0u64; self.levels[0].len()];
        let mut shift = 0;
        for (j, level) in self.levels.iter().enumerate().rev() {
            if w >> j & 1 == 1 {
                for (o, v) in out.iter_mut().zip(shift_down(level, shift)) {
                    *o |= v;
                }
                shift += 1 << j;
            }
        }
        out
    }
}

/// Per-thread buffers reused across lengths.
#[derive(Default)]
struct Scratch {
    widths: Vec<(usize, Vec<u64>)>,
    masks: Vec<u32>,
    strong: Vec<(usize, bool)>,
}

impl Scratch {
    /// Make sure every width in `needed` is cached, evicting only widths not needed now.
    fn ensure(&mut self, bits: &Dilations, needed: &[usize]) {
        for &w in needed {
            if self.widths.iter().any(|(x, _)| *x == w) {
                continue;
            }
            if self.widths.len() >= WIDTH_CACHE {
                if let Some(i) = self.widths.iter().position(|(x, _)| !needed.contains(x)) {
                    self.widths.remove(i);
                }
            }
            self.widths.push((w, bits.width(w)));
        }
    }

    /// Position of a cached width (present after `ensure`).
    fn slot(&self, w: usize) -> usize {
        self.widths.iter().position(|(x, _)| *x == w).unwrap_or(0)
    }
}

struct Scan<'a> {
    c: &'a [u32],
    bits: &'a Dilations,
    psm: &'a Psm,
    table: Option<&'a [f64]>,
    bounds: &'a Bounds,
    scratch: &'a mut Scratch,
}

impl Scan<'_> {
    #[inline]
    fn score(&self, mask: u64) -> f64 {
        match self.table {
            Some(t) => t[mask as usize],
            None => self.psm.score_mask(mask),
        }
    }

    /// All starts of one length.
    fn length<S: Sink>(&mut self, len: usize, top: &mut S) {
        let t = self.c.len() - 1;
        let ns = self.psm.states();
        let off = bin_offsets(len, ns);
        let n_starts = t + 1 - len;
        // Which cached width array serves each bin (None: empty bin, never occupied).
        let mut bin_width: Vec<Option<usize>> = Vec::with_capacity(ns);
        for i in 0..ns {
            let w = off[i + 1] - off[i];
            bin_width.push((w > 0).then_some(w));
        }
        let needed: Vec<usize> = bin_width.iter().flatten().copied().collect();
        self.scratch.ensure(self.bits, &needed);
        let slot: Vec<usize> = bin_width
            .iter()
            .map(|w| w.map_or(0, |w| self.scratch.slot(w)))
            .collect();
        let mut floor = top.floor_at(0);
        let mut strong = std::mem::take(&mut self.scratch.strong);
        self.bounds.strong(floor, &mut strong);
        let mut words = [0u64; 64];
        let mut a0 = 0;
        while a0 < n_starts {
            let valid = if n_starts - a0 >= 64 {
                u64::MAX
            } else {
                (1u64 << (n_starts - a0)) - 1
            };
            let word = |i: usize| -> u64 {
                if bin_width[i].is_none() {
                    0
                } else {
                    word_at(&self.scratch.widths[slot[i]].1, a0 + off[i])
                }
            };
            if top.floor_at(a0) != floor {
                floor = top.floor_at(a0);
                self.bounds.strong(floor, &mut strong);
            }
            let mut possible = valid;
            for &(i, expect) in &strong {
                let w = word(i);
                possible &= if expect { w } else { !w };
                if possible == 0 {
                    break;
                }
            }
            if possible != 0 {
                if possible.count_ones() > DENSE {
                    self.dense_block(a0, valid.count_ones() as usize, len, &off, top);
                } else {
                    for (i, slot_word) in words.iter_mut().enumerate().take(ns) {
                        *slot_word = word(i);
                    }
                    let mut p = possible;
                    while p != 0 {
                        let s = p.trailing_zeros() as usize;
                        p &= p - 1;
                        let mut mask = 0u64;
                        for (i, w) in words.iter().enumerate().take(ns) {
                            mask |= (w >> s & 1) << i;
                        }
                        let a = a0 + s;
                        top.offer(a, a + len - 1, self.score(mask));
                    }
                }
                if top.floor_at(a0) != floor {
                    floor = top.floor_at(a0);
                    self.bounds.strong(floor, &mut strong);
                }
            }
            a0 += 64;
        }
        self.scratch.strong = strong;
    }

    /// Score `n` consecutive starts from `a0` by the vectorised prefix-count loop.
    fn dense_block<S: Sink>(
        &mut self,
        a0: usize,
        n: usize,
        len: usize,
        off: &[usize],
        top: &mut S,
    ) {
        let ns = self.psm.states();
        let c = self.c;
        let mut masks = std::mem::take(&mut self.scratch.masks);
        masks.clear();
        masks.resize(n, 0);
        if ns <= 32 {
            for i in 0..ns {
                let lo = &c[a0 + off[i]..a0 + off[i] + n];
                let hi = &c[a0 + off[i + 1]..a0 + off[i + 1] + n];
                for ((mk, &l), &h) in masks.iter_mut().zip(lo).zip(hi) {
                    *mk |= ((h != l) as u32) << i;
                }
            }
            for (k, &mk) in masks.iter().enumerate() {
                let s = self.score(mk as u64);
                if s >= top.floor_at(a0) {
                    top.offer(a0 + k, a0 + k + len - 1, s);
                }
            }
        } else {
            for k in 0..n {
                let a = a0 + k;
                let mask = crate::model::phase::mask_from_prefix(c, a, off);
                top.offer(a, a + len - 1, self.psm.score_mask(mask));
            }
        }
        self.scratch.masks = masks;
    }
}
