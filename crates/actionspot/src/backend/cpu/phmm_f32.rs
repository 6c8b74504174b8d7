//! The band-1 forward in f32, eight states a vector (what `Precision::Mixed` runs for the
//! trained models): twice the lanes of f64 and shorter polynomials.
//!
//! f32 cannot hold ln alpha itself (it grows like -3 per sample, so at 5,000 samples an ulp is
//! 1e-3), so the recursion keeps `ln alpha_t(j) = O_t + r_t(j)`: the offset `O_t` in f64, `r_t`
//! in f32 and small. Per sample, with `e_t(j)` the emission and
//! `K_t = max_j (r_{t-1}(j) + e_t(j))`:
//!
//! ```text
//! r_t(j) = lse(r_{t-1}(j) + ln a_jj, r_{t-1}(j-1) + ln a_{j-1,j}) + (e_t(j) - K_t)
//! O_t    = O_{t-1} + K_t
//! ```
//!
//! the forward recursion (paper Eq. 5) with the per-sample maximum moved into `O`, so the
//! states that dominate have `r` and `e - K` near 0 and f32 rounds them to ~1e-7
//! absolute per sample; a state far below keeps its own magnitude (log space: nothing is
//! flushed, unlike a linear-domain scaled forward), with f32's ulp at that magnitude. That is
//! the error that shows: `EndStates::Tail` of a window that ends before the model's last
//! states reads states hundreds below the maximum (ulp ~3e-5, accumulated over the window).
//! The emission (the emission split, `phmm_prep::emissions32`) is f32 as well, computed
//! `BLOCK` samples ahead of the recursion, on the sample centred on theta: `L x` and `c`
//! cancel (both of the size of the position over the state's spread), `L (x - theta)` and the
//! centred offset do not, so f32 rounds `z` relative to itself. f32 emissions made the
//! kernel 1.25-1.35x faster at the same error (docs/performance.md "PHMM forward on the CPU").
//! Two-term log-sum-exp as `max + ln(1 + exp(min - max))`, `min - max` clamped at `MIN_GAP`
//! so no intermediate is a denormal, with f32 polynomials, no division
//! (`exp` degree 6, `ln(1 + u)` degree 8), evaluated by Estrin's scheme (a shallower
//! dependency chain than Horner's).
//!
//! Error against the f64 oracle: `|mixed - oracle| <= 1e-4 (len + |oracle|)`, asserted by
//! tests/phmm_fast.rs (random models, windows of 1-5,000 samples, observations far from the
//! means, both end-state sets, a trained model); docs/performance.md "PHMM forward on the CPU" has the
//! measured figures and what it does to detections.

use super::phmm_prep::{centred_offsets32, emissions32, Madd, Prepared, Scratch};
use crate::backend::EndStates;

const NEG: f32 = f32::NEG_INFINITY;
/// Samples whose emissions are computed ahead of the recursion.
const BLOCK: usize = 16;
/// Smallest `min - max` the two-term log-sum-exp evaluates. exp(-21) = 7.6e-10, and its
/// fourth power (`ln1p32`'s Estrin scheme squares twice) is still a normal f32: a denormal
/// intermediate costs a microcode assist, and unreachable states, padding and states far
/// below their neighbour (a gap under -87) hit one at every update. Clamping made the kernel
/// 1.6-1.8x faster (docs/performance.md "PHMM forward on the CPU"); the error is below 7.6e-10 per state
/// and sample, beside f32's 6e-8 rounding.
const MIN_GAP: f32 = -21.0;

/// `exp(x)` for x <= 0, branch-free; below -87 it returns about 1.6e-38 (nothing beside the 1
/// it is added to). Range reduction `x = n ln2 + r`, |r| <= ln2/2, with one ln2 constant: its
/// error grows with |n| but scales 2^n, so the absolute error (what `ln(1 + u)` sees) stays
/// below 2e-8; degree-6 polynomial fitted at Chebyshev nodes (relative error 2.2e-9).
#[inline(always)]
fn exp32<M: Madd>(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2: f32 = std::f32::consts::LN_2;
    // 1.5 * 2^23 + 127: adding it rounds x log2(e) to an integer n held in the low mantissa
    // bits as n + 127, the biased exponent of 2^n.
    const SHIFT: f32 = 12_583_039.0;
    const C: [f32; 6] = [
        1.000_000_036,
        0.499_999_95,
        0.166_664_21,
        0.041_667_724,
        0.008_374_764,
        0.001_385_929_1,
    ];
    // Written so NaN (-inf minus -inf: two unreachable predecessors) also becomes -87.
    let x = if x >= -87.0 { x } else { -87.0 };
    let k = M::madd32(x, LOG2E, SHIFT);
    let n = k - SHIFT;
    let r = M::madd32(-n, LN2, x);
    // Estrin's scheme: the loop is latency-bound (one sample waits for the last), so a
    // shallower dependency chain than Horner's pays.
    let (r2, m) = (r * r, M::madd32);
    let r4 = r2 * r2;
    let lo = m(r2, m(r, C[2], C[1]), m(r, C[0], 1.0));
    let hi = m(r2, C[5], m(r, C[4], C[3]));
    let p = m(r4, hi, lo);
    // 2^n from the low bits of k: everything above them shifts out.
    p * f32::from_bits(k.to_bits() << 23)
}

/// `ln(1 + u)` for u in [0, 1] as `u q(u)`, q of degree 7 fitted at Chebyshev nodes
/// (absolute error below 4e-8 before rounding, what matters beside the maximum it is added
/// to); no division, and Estrin's scheme, as in `exp32`.
#[inline(always)]
fn ln1p32<M: Madd>(u: f32) -> f32 {
    const C: [f32; 8] = [
        0.999_995_9,
        -0.499_861_3,
        0.331_691_7,
        -0.240_303_05,
        0.166_724_5,
        -0.094_223_15,
        0.035_404_633,
        -0.006_282_040_5,
    ];
    let (u2, m) = (u * u, M::madd32);
    let u4 = u2 * u2;
    let lo = m(u2, m(u, C[3], C[2]), m(u, C[1], C[0]));
    let hi = m(u2, m(u, C[7], C[6]), m(u, C[5], C[4]));
    u * m(u4, hi, lo)
}

/// Largest of `v` (-inf when empty or all -inf); four lanes so it vectorises.
#[inline(always)]
fn max_of(v: &[f64]) -> f64 {
    let mut acc = [f64::NEG_INFINITY; 4];
    let mut it = v.chunks_exact(4);
    for ch in &mut it {
        for k in 0..4 {
            acc[k] = if ch[k] > acc[k] { ch[k] } else { acc[k] };
        }
    }
    acc.iter()
        .chain(it.remainder())
        .fold(f64::NEG_INFINITY, |m, &x| if x > m { x } else { m })
}

/// `max_j (r(j) + e(j))` over whole vectors of eight (-inf when every term is).
#[inline(always)]
fn max_sum(r: &[f32], e: &[f32]) -> f32 {
    let mut acc = [NEG; 8];
    for (ch, pr) in e.chunks_exact(8).zip(r.chunks_exact(8)) {
        for q in 0..8 {
            let v = pr[q] + ch[q];
            acc[q] = if v > acc[q] { v } else { acc[q] };
        }
    }
    acc.iter().fold(NEG, |a, &v| if v > a { v } else { a })
}

/// Relative and absolute slack of `forward`'s floor test: ten times the error the kernel is
/// held to against the f64 oracle (`1e-4 (len + |oracle|)`, tests/phmm_fast.rs), plus one nat,
/// so a window the test stops would have come out below its floor here as well.
const FLOOR_SLACK: (f64, f64) = (1e-3, 1.0);

/// ln P(x | theta) over the chosen end states of a band-1 model (module doc); -inf as soon as
/// it is proved below `floor` (-inf: never).
///
/// The floor test, after each block of samples: the mass of alpha_t over all states is at
/// most `O_t + max_j r_t(j) + ln(live states)`, and each later sample multiplies it by at
/// most the largest emission times a transition row's sum (1, to `Phmm::new`'s 1e-6), so
/// ln P over any end states is at most that plus `(len - t) (ln_norm_max + 1e-6)`.
#[inline(always)]
pub(super) fn forward<M: Madd>(
    p: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    floor: f64,
    sc: &mut Scratch,
) -> f64 {
    debug_assert_eq!(p.band, 1);
    let (s, sp) = (p.states, p.padded);
    if x.is_empty() {
        return f64::NEG_INFINITY;
    }
    centred_offsets32(p, theta, &mut sc.c32);
    sc.em32.resize(BLOCK * sp, 0.0);
    for v in [&mut sc.a32, &mut sc.b32] {
        v.clear();
        v.resize(sp + 1, NEG);
    }
    let centred = |xt: &[f64; 3]| [0, 1, 2].map(|a| (xt[a] - theta[a]) as f32);
    // t = 0: r_0(j) = ln pi_j + e_0(j) - O_0, O_0 their maximum (in f64: it is the offset).
    emissions32::<M>(p, &sc.c32, centred(&x[0]), &mut sc.em32[..sp]);
    sc.em.clear();
    sc.em.extend(
        sc.em32[..s]
            .iter()
            .zip(&p.ln_init)
            .map(|(&e, &a)| e as f64 + a),
    );
    let mut off = max_of(&sc.em);
    if off == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    let (mut cur, mut prev) = (&mut sc.a32, &mut sc.b32);
    for (r, &e) in cur[1..1 + s].iter_mut().zip(&sc.em) {
        *r = (e - off) as f32;
    }
    let mut hi = cur[1..1 + s].iter().rposition(|&v| v > NEG).unwrap_or(0);
    let mut t = 1;
    while t < x.len() {
        // Emissions of a block of samples first: they do not depend on the recursion.
        let nb = (x.len() - t).min(BLOCK);
        let w = ((hi + nb).min(s - 1) + 1).div_ceil(8) * 8;
        for (k, xt) in x[t..t + nb].iter().enumerate() {
            emissions32::<M>(p, &sc.c32, centred(xt), &mut sc.em32[k * sp..k * sp + w]);
        }
        for k in 0..nb {
            std::mem::swap(&mut cur, &mut prev);
            let n = (hi + 1).min(s - 1) + 1;
            // Whole vectors: the extra states are unreachable (-inf predecessors) or padding.
            let n8 = n.div_ceil(8) * 8;
            let em = &sc.em32[k * sp..k * sp + n8];
            // The offset K_t (module doc): not the largest emission, which may belong to a
            // state with no mass and would leave the dominant states' f32 values large.
            let kt = max_sum(&prev[1..1 + n8], em);
            if kt == NEG {
                return f64::NEG_INFINITY;
            }
            off += kt as f64;
            let (ls, lm) = (&p.ln_stay32[..n8], &p.ln_move32[..n8]);
            let (p0, p1) = (&prev[1..1 + n8], &prev[..n8]);
            let out = &mut cur[1..1 + n8];
            for i in 0..n8 {
                let a = p0[i] + ls[i];
                let b = p1[i] + lm[i];
                let (h, l) = if a > b { (a, b) } else { (b, a) };
                // Clamped at MIN_GAP, also where l - h is NaN (two -inf predecessors: h +
                // ... stays -inf then).
                let d = l - h;
                let d = if d >= MIN_GAP { d } else { MIN_GAP };
                out[i] = h + ln1p32::<M>(exp32::<M>(d)) + (em[i] - kt);
            }
            hi = n - 1;
        }
        t += nb;
        if floor > f64::NEG_INFINITY && t < x.len() {
            let live = &cur[1..2 + hi];
            let top = live.iter().fold(NEG, |a, &v| if v > a { v } else { a }) as f64;
            let bound = off
                + top
                + (live.len() as f64).ln()
                + (x.len() - t) as f64 * (p.ln_norm_max + 1e-6);
            let slack = FLOOR_SLACK.0 * (x.len() as f64 + bound.abs()) + FLOOR_SLACK.1;
            if bound + slack < floor {
                return f64::NEG_INFINITY;
            }
        }
    }
    let r = match end {
        EndStates::All => &cur[1..2 + hi],
        EndStates::Tail if hi >= p.tail_start => &cur[1 + p.tail_start..2 + hi],
        EndStates::Tail => return f64::NEG_INFINITY,
    };
    // ln sum exp in f64, without a buffer.
    let top = r.iter().fold(NEG, |a, &v| if v > a { v } else { a }) as f64;
    if top == f64::NEG_INFINITY {
        return top;
    }
    off + top + r.iter().map(|&v| (v as f64 - top).exp()).sum::<f64>().ln()
}

#[cfg(test)]
mod tests {
    use super::super::phmm_prep::{Fused, Plain};
    use super::*;

    #[test]
    fn exp32_matches_std() {
        for i in -8700..=0 {
            let x = i as f32 * 0.01 + 0.003;
            let x = x.min(0.0);
            let b = (x as f64).exp();
            for a in [exp32::<Plain>(x), exp32::<Fused>(x)] {
                assert!((a as f64 - b).abs() < 3e-7 * b.max(1e-3), "{x}: {a} vs {b}");
            }
        }
        assert!(exp32::<Plain>(-1e6) < 1e-37);
        assert!(exp32::<Plain>(NEG) < 1e-37);
    }

    #[test]
    fn ln1p32_matches_std() {
        for i in 0..=10_000 {
            let u = i as f32 * 1e-4;
            let b = (u as f64).ln_1p();
            for a in [ln1p32::<Plain>(u), ln1p32::<Fused>(u)] {
                assert!((a as f64 - b).abs() <= 2.5e-7, "{u}: {a} vs {b}");
            }
        }
        assert_eq!(ln1p32::<Plain>(0.0), 0.0);
    }
}
