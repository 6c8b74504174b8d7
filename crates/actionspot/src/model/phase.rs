//! Phase mapping (Eq. 2-4, 6-7), index based.
//!
//! Within a subsequence [a, b] (inclusive, b > a) sample k lies in bin
//! `i = min(floor(Ns * (k - a) / (b - a)), Ns - 1)`: Eq. (6) gives half-open intervals and
//! Eq. (7) closes the last one, which is why phase 1 (k = b) falls in the last bin.
//!
//! For a fixed length the bin boundaries are the same offsets from `a` for every start, which
//! is what makes the search fast (see `backend::cpu::psm_search`).

/// Largest number of PSM bins: occupancy masks are `u64`.
pub const MAX_BINS: usize = 64;

/// Bin of sample `k` in [a, b]; integer arithmetic, no rounding questions.
pub fn bin_of(k: usize, a: usize, b: usize, ns: usize) -> usize {
    debug_assert!(b > a && (a..=b).contains(&k) && ns >= 1);
    let i = (ns as u128 * (k - a) as u128 / (b - a) as u128) as usize;
    i.min(ns - 1)
}

/// Bin boundaries as offsets from the start for a subsequence of `len = b - a + 1` samples:
/// bin i covers offsets `off[i] .. off[i+1]` (half-open; empty when equal, which happens when
/// `len - 1 < ns`). `off[0] = 0`, `off[ns] = len`. With `L = len - 1`, `off[i] = ceil(i L / ns)`
/// for i < ns: the smallest offset d with floor(ns d / L) >= i.
pub fn bin_offsets(len: usize, ns: usize) -> Vec<usize> {
    debug_assert!(len >= 2 && ns >= 1);
    let l = (len - 1) as u128;
    let n = ns as u128;
    let mut off: Vec<usize> = (0..ns)
        .map(|i| (i as u128 * l).div_ceil(n) as usize)
        .collect();
    off.push(len);
    off
}

/// Occupancy mask of a window (Eq. 8 / Eq. 14): bit i set iff bin i holds at least one event.
/// `events` is the window itself (its first sample is phase 0, its last phase 1).
pub fn occupancy(events: &[bool], ns: usize) -> u64 {
    let len = events.len();
    if len < 2 {
        // A single sample has no phase extent; put it in bin 0 (only used by `score` on a
        // one-sample range, never by the search, which requires b > a).
        return events.first().map_or(0, |&e| e as u64);
    }
    let mut mask = 0u64;
    for (k, &e) in events.iter().enumerate() {
        if e {
            mask |= 1 << bin_of(k, 0, len - 1, ns);
        }
    }
    mask
}

/// Prefix counts of events: `c[k]` = events in samples 0..k; `c.len() == T + 1`. A bin
/// [lo, hi) is occupied iff `c[hi] != c[lo]`.
pub fn prefix_counts(events: &[bool]) -> Vec<u32> {
    let mut c = Vec::with_capacity(events.len() + 1);
    let mut acc = 0u32;
    c.push(0);
    for &e in events {
        acc += e as u32;
        c.push(acc);
    }
    c
}

/// Occupancy mask of window [a, a+len) from prefix counts and precomputed offsets.
#[inline]
pub fn mask_from_prefix(c: &[u32], a: usize, off: &[usize]) -> u64 {
    let mut mask = 0u64;
    for i in 0..off.len() - 1 {
        mask |= ((c[a + off[i + 1]] != c[a + off[i]]) as u64) << i;
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_agree_with_the_bin_formula() {
        for ns in 1..=13 {
            for len in 2..=60 {
                let off = bin_offsets(len, ns);
                assert_eq!(off.len(), ns + 1);
                for d in 0..len {
                    let i = bin_of(d, 0, len - 1, ns);
                    assert!(
                        off[i] <= d && d < off[i + 1],
                        "ns {ns} len {len} d {d} bin {i} {off:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn hand_computed_bins() {
        // [a, b] = [0, 4], Ns = 2: offsets 0,1 -> bin 0 (floor(2*1/4)=0); 2,3,4 -> bin 1.
        assert_eq!(bin_offsets(5, 2), vec![0, 2, 5]);
        // Two samples, Ns = 10: first in bin 0, last (phase 1) in bin 9, bins 1..8 empty.
        assert_eq!(bin_offsets(2, 10), vec![0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 2]);
        assert_eq!(occupancy(&[true, true], 10), 1 | (1 << 9));
        // Eq. (7): phase exactly 1 belongs to the last bin.
        assert_eq!(bin_of(10, 0, 10, 10), 9);
        assert_eq!(bin_of(9, 0, 10, 10), 9);
        assert_eq!(bin_of(5, 0, 10, 10), 5);
    }

    #[test]
    fn prefix_masks_equal_direct_masks() {
        let ev: Vec<bool> = (0..97).map(|k| (k * 7 + k / 3) % 5 == 0).collect();
        let c = prefix_counts(&ev);
        for ns in [1, 3, 10, 17] {
            for len in 2..40 {
                let off = bin_offsets(len, ns);
                for a in 0..=ev.len() - len {
                    assert_eq!(
                        mask_from_prefix(&c, a, &off),
                        occupancy(&ev[a..a + len], ns)
                    );
                }
            }
        }
    }
}
