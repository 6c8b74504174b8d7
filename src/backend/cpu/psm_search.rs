//! CPU twin of `shaders/psm_search.wgsl`: score every subsequence with the PSM, keep the best K.
//!
//! For a fixed length the bin boundaries are the same offsets from every start, so the masks of
//! a block of consecutive starts come from shifted reads of one prefix-count array:
//! `bit i of mask[a] = c[a + off[i+1]] != c[a + off[i]]`. That inner loop is branch-free and
//! vectorises; the score is then one table lookup (`psm::score_table`, exactly
//! `Psm::score_mask`), and the top-K rejects almost every candidate with one comparison.
//! Work is split over lengths with rayon; each thread keeps its own O(K) top list and one
//! block of masks, so memory is O(T + K * threads).

use crate::error::{Error, Result};
use crate::phase::{bin_offsets, mask_from_prefix, prefix_counts};
use crate::psm::{score_table, Psm};
use crate::search::{resolve_bounds, Candidate, SearchSpec, TopK};
use rayon::prelude::*;

/// Starts processed per block: the masks fit in L1.
const BLOCK: usize = 2048;

pub fn psm_search(events: &[bool], specs: &[SearchSpec]) -> Result<Vec<Vec<Candidate>>> {
    if events.len() > u32::MAX as usize - 1 {
        return Err(Error::usage("observations longer than 2^32 - 2 samples are not supported"));
    }
    let c = prefix_counts(events);
    specs.iter().map(|spec| search_one(&c, spec)).collect()
}

fn search_one(c: &[u32], spec: &SearchSpec) -> Result<Vec<Candidate>> {
    let t = c.len() - 1;
    let (min_len, max_len) = resolve_bounds(spec.min_len, spec.max_len, t)?;
    let table = score_table(spec.psm);
    let top = (min_len..=max_len)
        .into_par_iter()
        .fold(
            || (TopK::new(spec.k), Vec::<u32>::new()),
            |(mut top, mut masks), len| {
                scan_length(c, len, spec.psm, table.as_deref(), &mut masks, &mut top);
                (top, masks)
            },
        )
        .map(|(top, _)| top)
        .reduce(|| TopK::new(spec.k), TopK::merge);
    Ok(top.into_sorted())
}

/// All starts of one length.
fn scan_length(
    c: &[u32],
    len: usize,
    psm: &Psm,
    table: Option<&[f64]>,
    masks: &mut Vec<u32>,
    top: &mut TopK,
) {
    let t = c.len() - 1;
    let ns = psm.states();
    let off = bin_offsets(len, ns);
    let n_starts = t + 1 - len;
    if ns > 32 {
        for a in 0..n_starts {
            let s = psm.score_mask(mask_from_prefix(c, a, &off));
            top.offer(a, a + len - 1, s);
        }
        return;
    }
    masks.resize(BLOCK, 0);
    let mut a0 = 0;
    while a0 < n_starts {
        let bl = BLOCK.min(n_starts - a0);
        let m = &mut masks[..bl];
        m.fill(0);
        for i in 0..ns {
            let lo = &c[a0 + off[i]..a0 + off[i] + bl];
            let hi = &c[a0 + off[i + 1]..a0 + off[i + 1] + bl];
            for ((mk, &l), &h) in m.iter_mut().zip(lo).zip(hi) {
                *mk |= ((h != l) as u32) << i;
            }
        }
        match table {
            Some(tab) => {
                let floor = top.floor();
                for (k, &mk) in m.iter().enumerate() {
                    let s = tab[mk as usize];
                    if s >= floor {
                        top.offer(a0 + k, a0 + k + len - 1, s);
                    }
                }
            }
            None => {
                for (k, &mk) in m.iter().enumerate() {
                    let s = psm.score_mask(mk as u64);
                    top.offer(a0 + k, a0 + k + len - 1, s);
                }
            }
        }
        a0 += bl;
    }
}
