//! Phase mapping by dynamic time warping (Section 3.3, Figs. 21-22).
//!
//! The paper warps demonstrations with generalised time warping and copies the warped time
//! profile onto the event sequence. We use plain DTW against one reference per action:
//! - trajectories are compared **mean-centred** (each example minus its own mean position), so
//!   the alignment follows the shape of the motion, not where on the table it happened;
//! - local cost is the Euclidean distance; steps (1,0), (0,1), (1,1); a Sakoe-Chiba band of
//!   relative half-width `band` around the scaled diagonal `j = i (Lr - 1) / (Lx - 1)` (radius
//!   at least 1 sample and at least the diagonal's slope, so a path always exists);
//! - the reference of an action is the **medoid** of its examples: the one with the smallest
//!   sum of length-normalised DTW costs to the others;
//! - each event sample i of an example maps to the reference index of its first aligned pair
//!   (i, j), and so to the reference phase `bin_of(j, 0, Lr - 1, Ns)` (the phase convention of
//!   `phase.rs`). A test segment is aligned to the same reference the same way.

use crate::model::phase::bin_of;

/// Default Sakoe-Chiba half-width, as a fraction of the reference length.
pub const DEFAULT_BAND: f64 = 0.1;

/// An optimal alignment: total cost, cost / path length, and the path from (0, 0) to
/// (Lx - 1, Lr - 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// Sum of the local (Euclidean) costs along the path.
    pub cost: f64,
    /// `cost` divided by the path length: comparable across lengths (the medoid's criterion).
    pub normalised_cost: f64,
    /// Aligned (example, reference) sample pairs from (0, 0) to (Lx - 1, Lr - 1).
    pub path: Vec<(usize, usize)>,
}

/// Each sample minus the mean of all samples.
pub fn centred(x: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let m = crate::model::phmm::theta_of(x);
    x.iter()
        .map(|p| [p[0] - m[0], p[1] - m[1], p[2] - m[2]])
        .collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Band radius in reference samples for sequences of lengths `lx`, `lr`.
fn radius(lx: usize, lr: usize, band: f64) -> usize {
    let slope = if lx > 1 {
        (lr.saturating_sub(1)) as f64 / (lx - 1) as f64
    } else {
        lr as f64
    };
    ((band * lr as f64).ceil() as usize)
        .max(slope.ceil() as usize)
        .max(1)
}

/// Most cells of one banded alignment (one byte each: 256 MiB). Longer examples are refused
/// by [`check_lengths`] before any alignment starts.
pub const MAX_DTW_CELLS: usize = 1 << 28;

/// Cells of the banded table for lengths `lx`, `lr` (exact: the sum of the band's widths).
pub fn cells(lx: usize, lr: usize, band: f64) -> usize {
    let rad = radius(lx, lr, band);
    (0..lx)
        .map(|i| {
            let c = centre(i, lx, lr);
            (c + rad).min(lr - 1) - c.saturating_sub(rad) + 1
        })
        .fold(0usize, usize::saturating_add)
}

/// Refuse example lengths whose pairwise alignment would need more than `MAX_DTW_CELLS`
/// cells. Every pair of examples of a class is aligned; the two longest are the largest pair
/// (a short example against a long one needs about twice the long length).
pub fn check_lengths(lengths: &[usize], band: f64) -> crate::Result<()> {
    let Some(&longest) = lengths.iter().max() else {
        return Ok(());
    };
    let n = cells(longest, longest, band);
    if n > MAX_DTW_CELLS {
        return Err(crate::Error::usage(format!(
            "DTW phase: examples of {longest} samples need {n} alignment cells with band {band}, above the {MAX_DTW_CELLS} allowed (use a smaller --band or shorter examples)"
        )));
    }
    Ok(())
}

fn centre(i: usize, lx: usize, lr: usize) -> usize {
    if lx > 1 {
        (i as f64 * (lr - 1) as f64 / (lx - 1) as f64).round() as usize
    } else {
        0
    }
}

/// Predecessor of a cell in the optimal path.
const DIAG: u8 = 0;
const UP: u8 = 1;
const LEFT: u8 = 2;

/// DTW of `x` onto the reference `r` (both non-empty) within the band. Ties in backtracking
/// prefer the diagonal, then a step in x, so results are deterministic.
///
/// Memory is the band only: two rows of costs and one predecessor byte per band cell (a full
/// `lx * lr` table of 40,000-sample examples would be 12.8 GB).
pub fn align(x: &[[f64; 3]], r: &[[f64; 3]], band: f64) -> Alignment {
    let (lx, lr) = (x.len(), r.len());
    assert!(lx > 0 && lr > 0, "DTW needs non-empty sequences");
    let rad = radius(lx, lr, band);
    let inf = f64::INFINITY;
    let span = |i: usize| {
        let c = centre(i, lx, lr);
        (c.saturating_sub(rad), (c + rad).min(lr - 1))
    };
    // Row i covers columns lo[i]..=hi[i]; its predecessors start at offset[i] in `from`.
    let mut lo = Vec::with_capacity(lx);
    let mut offset = Vec::with_capacity(lx + 1);
    offset.push(0usize);
    for i in 0..lx {
        let (a, b) = span(i);
        lo.push(a);
        offset.push(offset[i] + (b - a + 1));
    }
    let mut from = vec![DIAG; offset[lx]];
    let (mut prev, mut cur): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut prev_lo = 0;
    for i in 0..lx {
        let (a, b) = span(i);
        cur.clear();
        cur.resize(b - a + 1, inf);
        let at_prev = |prev: &Vec<f64>, j: usize| -> f64 {
            if i == 0 || j < prev_lo || j - prev_lo >= prev.len() {
                inf
            } else {
                prev[j - prev_lo]
            }
        };
        for j in a..=b {
            let cost = dist(&x[i], &r[j]);
            let (best, dir) = if i == 0 && j == 0 {
                (0.0, DIAG)
            } else {
                let diag = if j > 0 { at_prev(&prev, j - 1) } else { inf };
                let up = at_prev(&prev, j);
                let left = if j > a { cur[j - 1 - a] } else { inf };
                // The same choice as backtracking over a full table would make.
                if diag <= up && diag <= left {
                    (diag, DIAG)
                } else if up <= left {
                    (up, UP)
                } else {
                    (left, LEFT)
                }
            };
            cur[j - a] = best + cost;
            from[offset[i] + j - a] = dir;
        }
        std::mem::swap(&mut prev, &mut cur);
        prev_lo = a;
    }
    let cost = prev[lr - 1 - prev_lo];
    // Backtrack from the end.
    let (mut i, mut j) = (lx - 1, lr - 1);
    let mut path = vec![(i, j)];
    while i > 0 || j > 0 {
        match from[offset[i] + j - lo[i]] {
            DIAG => {
                i -= 1;
                j -= 1;
            }
            UP => i -= 1,
            _ => j -= 1,
        }
        path.push((i, j));
    }
    path.reverse();
    Alignment {
        cost,
        normalised_cost: cost / path.len() as f64,
        path,
    }
}

/// Reference index of every sample of x: the first j aligned with it.
pub fn reference_index(path: &[(usize, usize)], lx: usize) -> Vec<usize> {
    let mut out = vec![usize::MAX; lx];
    for &(i, j) in path {
        if out[i] == usize::MAX {
            out[i] = j;
        }
    }
    out
}

/// Occupancy mask (Eq. 14) of an example's events on the reference phase: event sample i
/// lands in the bin of its aligned reference index.
pub fn warped_mask(events: &[bool], path: &[(usize, usize)], ref_len: usize, ns: usize) -> u64 {
    if ref_len < 2 {
        return crate::model::phase::occupancy(events, ns);
    }
    let idx = reference_index(path, events.len());
    let mut mask = 0u64;
    for (i, &e) in events.iter().enumerate() {
        if e {
            mask |= 1 << bin_of(idx[i], 0, ref_len - 1, ns);
        }
    }
    mask
}

/// The medoid of `candidates` under a symmetric cost matrix: smallest sum of costs to the
/// other candidates (ties: the first).
pub fn medoid(cost: &[Vec<f64>], candidates: &[usize]) -> usize {
    let mut best = (f64::INFINITY, candidates[0]);
    for &a in candidates {
        let s: f64 = candidates.iter().map(|&b| cost[a][b]).sum();
        if s < best.0 {
            best = (s, a);
        }
    }
    best.1
}

/// A PSM of one action trained on DTW-warped phases (for `train --phase dtw`): the examples in
/// `recordings` are aligned to their medoid and Eq. (8)-(10) count the warped occupancy.
pub fn warped_psm(
    task: &crate::data::dataset::Task,
    action: &str,
    recordings: &[usize],
    ns: usize,
    eps: f64,
    band: f64,
) -> crate::Result<crate::model::psm::Psm> {
    use rayon::prelude::*;
    let exs = task.examples(action, recordings);
    if exs.is_empty() {
        return Err(crate::Error::usage(format!(
            "task {:?}, action {action:?}: no training examples",
            task.name
        )));
    }
    let rec = |e: &crate::data::dataset::Example| &task.recordings[e.recording].rec;
    let cen: Vec<Vec<[f64; 3]>> = exs
        .iter()
        .map(|e| centred(&rec(e).xyz[e.run.start..=e.run.end]))
        .collect();
    check_lengths(&cen.iter().map(Vec::len).collect::<Vec<_>>(), band)?;
    let n = cen.len();
    let rows: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|a| {
            (0..n)
                .map(|b| {
                    if a == b {
                        0.0
                    } else {
                        align(&cen[a], &cen[b], band).normalised_cost
                    }
                })
                .collect()
        })
        .collect();
    let all: Vec<usize> = (0..n).collect();
    let r = medoid(&rows, &all);
    let masks: Vec<u64> = (0..n)
        .into_par_iter()
        .map(|a| {
            let e = &exs[a];
            let al = align(&cen[a], &cen[r], band);
            warped_mask(
                &rec(e).event[e.run.start..=e.run.end],
                &al.path,
                cen[r].len(),
                ns,
            )
        })
        .collect();
    let p: Vec<f64> = crate::model::psm::bin_counts(&masks, ns)
        .iter()
        .map(|&k| (k as f64 / n as f64).clamp(eps, 1.0 - eps))
        .collect();
    crate::model::psm::Psm::new(eps, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The full-table DTW that `align` replaced: the oracle for the banded one.
    fn align_full(x: &[[f64; 3]], r: &[[f64; 3]], band: f64) -> Alignment {
        let (lx, lr) = (x.len(), r.len());
        let rad = radius(lx, lr, band);
        let inf = f64::INFINITY;
        let mut d = vec![inf; lx * lr];
        for i in 0..lx {
            let c = centre(i, lx, lr);
            for j in c.saturating_sub(rad)..=(c + rad).min(lr - 1) {
                let prev = if i == 0 && j == 0 {
                    0.0
                } else {
                    let diag = if i > 0 && j > 0 {
                        d[(i - 1) * lr + j - 1]
                    } else {
                        inf
                    };
                    let up = if i > 0 { d[(i - 1) * lr + j] } else { inf };
                    let left = if j > 0 { d[i * lr + j - 1] } else { inf };
                    diag.min(up).min(left)
                };
                d[i * lr + j] = prev + dist(&x[i], &r[j]);
            }
        }
        let (mut i, mut j) = (lx - 1, lr - 1);
        let mut path = vec![(i, j)];
        while i > 0 || j > 0 {
            let diag = if i > 0 && j > 0 {
                d[(i - 1) * lr + j - 1]
            } else {
                inf
            };
            let up = if i > 0 { d[(i - 1) * lr + j] } else { inf };
            let left = if j > 0 { d[i * lr + j - 1] } else { inf };
            if diag <= up && diag <= left {
                i -= 1;
                j -= 1;
            } else if up <= left {
                i -= 1;
            } else {
                j -= 1;
            }
            path.push((i, j));
        }
        path.reverse();
        let cost = d[lx * lr - 1];
        Alignment {
            cost,
            normalised_cost: cost / path.len() as f64,
            path,
        }
    }

    #[test]
    fn banded_alignment_equals_the_full_table() {
        let mut rng = crate::rng::Rng::new(14);
        for case in 0..200 {
            let lx = 1 + case % 37;
            let lr = 1 + (case * 7) % 41;
            let band = [0.01, 0.1, 0.3, 1.0][case % 4];
            let mut seq = |n: usize| -> Vec<[f64; 3]> {
                (0..n)
                    .map(|_| [rng.uniform(), rng.uniform(), (rng.uniform() * 4.0).round()])
                    .collect()
            };
            let (x, r) = (seq(lx), seq(lr));
            assert_eq!(align(&x, &r, band), align_full(&x, &r, band), "case {case}");
            let used: usize = cells(lx, lr, band);
            assert!(used <= lx * lr);
        }
    }

    #[test]
    fn long_examples_are_refused_before_aligning() {
        assert!(check_lengths(&[300, 400], 0.1).is_ok());
        let e = check_lengths(&[40_000, 100], 0.1).unwrap_err().to_string();
        assert!(e.contains("40000 samples") && e.contains("--band"), "{e}");
        assert!(check_lengths(&[], 0.1).is_ok());
    }

    fn line(v: &[f64]) -> Vec<[f64; 3]> {
        v.iter().map(|&x| [x, 0.0, 0.0]).collect()
    }

    #[test]
    fn identical_sequences_align_on_the_diagonal() {
        let x = line(&[0.0, 1.0, 2.0, 3.0]);
        let a = align(&x, &x, 0.1);
        assert_eq!(a.cost, 0.0);
        assert_eq!(a.path, vec![(0, 0), (1, 1), (2, 2), (3, 3)]);
    }

    #[test]
    fn a_repeated_sample_is_absorbed_by_the_warp() {
        // x dwells at 1 for an extra sample; r does not. Optimal: (1,1) and (2,1) both match 1.
        let x = line(&[0.0, 1.0, 1.0, 2.0, 3.0]);
        let r = line(&[0.0, 1.0, 2.0, 3.0]);
        let a = align(&x, &r, 0.5);
        assert_eq!(a.cost, 0.0);
        assert_eq!(a.path, vec![(0, 0), (1, 1), (2, 1), (3, 2), (4, 3)]);
        assert_eq!(reference_index(&a.path, 5), vec![0, 1, 1, 2, 3]);
        // Event at x's sample 3 maps to reference index 2 of 0..=3: Ns = 3 bin floor(3*2/3)=2.
        let ev = [false, false, false, true, false];
        assert_eq!(warped_mask(&ev, &a.path, 4, 3), 1 << 2);
        // Sample 1 differs: uniform phase puts it in bin floor(3*1/4) = 0, the warp maps it
        // to reference index 1 of 0..=3, bin floor(3*1/3) = 1.
        let ev2 = [false, true, false, false, false];
        assert_eq!(crate::model::phase::occupancy(&ev2, 3), 1);
        assert_eq!(warped_mask(&ev2, &a.path, 4, 3), 1 << 1);
    }

    #[test]
    fn hand_computed_cost_and_band() {
        let x = line(&[0.0, 2.0]);
        let r = line(&[1.0, 1.0, 1.0]);
        // Every path from (0,0) to (1,2) costs at least 1 + 1 + 1 = 3 here: each step costs 1.
        let a = align(&x, &r, 0.1);
        assert!((a.cost - 3.0).abs() < 1e-12, "{a:?}");
        assert_eq!(a.path.first(), Some(&(0, 0)));
        assert_eq!(a.path.last(), Some(&(1, 2)));
        // Very different lengths still give a connected path with a tiny band.
        let long = line(&(0..50).map(|k| k as f64).collect::<Vec<_>>());
        let short = line(&[0.0, 25.0, 49.0]);
        let b = align(&short, &long, 0.01);
        assert!(b.cost.is_finite());
        assert_eq!(b.path.last(), Some(&(2, 49)));
    }

    #[test]
    fn medoid_minimises_the_sum_and_centring_removes_offsets() {
        let c = vec![
            vec![0.0, 1.0, 5.0],
            vec![1.0, 0.0, 2.0],
            vec![5.0, 2.0, 0.0],
        ];
        assert_eq!(medoid(&c, &[0, 1, 2]), 1);
        assert_eq!(medoid(&c, &[0, 2]), 0);
        let x = line(&[10.0, 11.0, 12.0]);
        let y = line(&[0.0, 1.0, 2.0]);
        assert_eq!(align(&centred(&x), &centred(&y), 0.1).cost, 0.0);
    }
}
