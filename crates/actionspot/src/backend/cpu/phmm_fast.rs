//! The fast CPU forward pass: the same quantity as `Phmm::forward_to` (the f64 log-space
//! oracle), in log space too (every state keeps its own magnitude, so observations far from the
//! means lose nothing), but restructured so the per-state work vectorises:
//!
//! * **Emission split.** With `L` the inverse Cholesky factor of state j and Eq. (17)'s mean,
//!   `L (x - W theta - b) = L x - c_j(theta)` where `c_j = L W theta + L b` is computed once per
//!   window; per sample and state only `L x - c` and its squared norm remain.
//! * **Branch-free log-sum-exp** over the band with polynomial `exp` and `ln` (no libm calls):
//!   for band 1 (what training produces) `max + ln(1 + exp(min - max))`, one `exp` and one `ln`
//!   per state and sample; double-buffered alpha, so the loop over states has no dependence.
//!
//! A linear-domain scaled forward (one `exp` per update) was measured and rejected: it must
//! flush states below ~1e-300 of the live mass, and on windows moderately far from the means
//! such a state can later dominate (tests/phmm_fast.rs found log-likelihoods off by 20%).
//!
//! The kernel is written once (`forward_impl`) and instantiated twice: portable (the safe
//! fallback, any target) and with AVX2+FMA enabled when the CPU has them (runtime check), where
//! LLVM vectorises the loop over states four wide. `Precision::Mixed` (the default) runs band-1
//! models, what training produces, through `phmm_f32` instead: f32, eight states a vector,
//! relative to a per-sample maximum kept in f64; `Precision::F64` keeps this f64 kernel.

use super::phmm_prep::{emissions, theta_offsets, Fused, Madd, Plain};
use crate::backend::{EndStates, Window};

pub use super::phmm_prep::{Prepared, Scratch};

/// Which arithmetic the forward runs in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// Band-1 models (what training produces) in f32, eight states a vector, relative to a
    /// per-sample maximum kept in f64 (`phmm_f32`, its tolerance there); other bands in f64.
    Mixed,
    /// f64 throughout (the kernel of `forward_impl`): within 1e-9 relative of the oracle.
    F64,
}

/// Which instruction set the kernel is compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// AVX2+FMA when this CPU has them (runtime check), else portable.
    Best,
    /// The target's baseline only: the safe fallback, tested like the other.
    Portable,
}

/// ln P(x | theta) over the chosen end states, as `Phmm::forward_to`, with the kernel the CPU
/// backend runs (`Precision::Mixed`, best ISA). `prep` must be `Prepared::new(model)`.
pub fn forward(
    prep: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    scratch: &mut Scratch,
) -> f64 {
    forward_with(Precision::Mixed, Isa::Best, prep, x, theta, end, scratch)
}

/// `forward` with an explicit precision and instruction set (tests and benches compare them).
pub fn forward_with(
    precision: Precision,
    isa: Isa,
    prep: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    scratch: &mut Scratch,
) -> f64 {
    forward_above(
        precision,
        isa,
        prep,
        x,
        theta,
        end,
        f64::NEG_INFINITY,
        scratch,
    )
}

/// `forward_with`, except that the pass may stop and return -inf once it has proved the
/// log-likelihood below `floor` (`Backend::phmm_forward_above`; the mixed band-1 kernel
/// checks, the f64 kernel runs to the end).
#[allow(clippy::too_many_arguments)]
pub fn forward_above(
    precision: Precision,
    isa: Isa,
    prep: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    floor: f64,
    scratch: &mut Scratch,
) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if isa == Isa::Best && has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked just above), the only requirement of
        // a `target_feature` function; its body is safe Rust.
        return unsafe { forward_avx2(precision, prep, x, theta, end, floor, scratch) };
    }
    kernel::<Plain>(precision, prep, x, theta, end, floor, scratch)
}

/// Whether `forward` runs the AVX2+FMA instantiation on this CPU.
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline(always)]
fn kernel<M: Madd>(
    precision: Precision,
    prep: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    floor: f64,
    scratch: &mut Scratch,
) -> f64 {
    if precision == Precision::Mixed && prep.band == 1 {
        super::phmm_f32::forward::<M>(prep, x, theta, end, floor, scratch)
    } else {
        forward_impl::<M>(prep, x, theta, end, scratch)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_avx2(
    precision: Precision,
    prep: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    floor: f64,
    scratch: &mut Scratch,
) -> f64 {
    kernel::<Fused>(precision, prep, x, theta, end, floor, scratch)
}

/// `exp(x)` for x <= 0, branch-free so loops over it vectorise; below -708 it returns
/// about 3e-308 (negligible beside the 1 it is added to). Relative error below 1e-14 (degree-11 Taylor on
/// |r| <= ln2/2 after Cody-Waite reduction): it only enters through `ln(1 + exp(.))`, where
/// that is below 1e-14 absolute per sample.
#[inline(always)]
fn exp_lin<M: Madd>(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // 1.5 * 2^52: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let x = if x < -708.0 { -708.0 } else { x };
    let k = M::madd(x, LOG2E, SHIFT);
    let n = k - SHIFT;
    let r = M::madd(-n, LN2_LO, M::madd(-n, LN2_HI, x));
    let mut p = 1.0 / 39_916_800.0;
    for c in [
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = M::madd(p, r, c);
    }
    // 2^n from the integer in k's low bits: the high bits shift out.
    let scale = f64::from_bits(k.to_bits().wrapping_add(1023) << 52);
    p * scale
}

/// `ln(y)` for finite y >= 1 (the sum of a log-sum-exp's terms relative to their maximum),
/// branch-free: exponent from the bits, mantissa folded into [sqrt(1/2), sqrt(2)), then the
/// atanh series `2 (s + s^3/3 + ...)`, s = (f-1)/(f+1), |s| <= 0.172 (error below 1e-16).
#[inline(always)]
fn ln_ge1<M: Madd>(y: f64) -> f64 {
    const LN2: f64 = std::f64::consts::LN_2;
    let bits = y.to_bits();
    // The biased exponent as a float, without an int-to-float conversion (2^52 trick).
    let e =
        f64::from_bits((bits >> 52) | 0x4330_0000_0000_0000) - (4_503_599_627_370_496.0 + 1023.0);
    let f = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = f > std::f64::consts::SQRT_2;
    let f = if big { f * 0.5 } else { f };
    let e = if big { e + 1.0 } else { e };
    let s = (f - 1.0) / (f + 1.0);
    let s2 = s * s;
    let mut p = 1.0 / 19.0;
    for c in [
        1.0 / 17.0,
        1.0 / 15.0,
        1.0 / 13.0,
        1.0 / 11.0,
        1.0 / 9.0,
        1.0 / 7.0,
        1.0 / 5.0,
        1.0 / 3.0,
        1.0,
    ] {
        p = M::madd(p, s2, c);
    }
    M::madd(e, LN2, 2.0 * s * p)
}

#[inline(always)]
fn forward_impl<M: Madd>(
    p: &Prepared,
    x: &[[f64; 3]],
    theta: [f64; 3],
    end: EndStates,
    sc: &mut Scratch,
) -> f64 {
    const NEG: f64 = f64::NEG_INFINITY;
    let s = p.states;
    let bw = p.band;
    if x.is_empty() {
        return NEG;
    }
    for v in [&mut sc.a, &mut sc.b] {
        v.clear();
        v.resize(s + bw, NEG);
    }
    sc.mx.resize(s, 0.0);
    sc.em.resize(s, 0.0);
    sc.acc.resize(s, 0.0);
    theta_offsets(p, theta, &mut sc.c);
    let (mut cur, mut prev) = (&mut sc.a, &mut sc.b);
    let mut hi = 0;
    for (t, xt) in x.iter().enumerate() {
        let n = if t == 0 { s } else { (hi + bw).min(s - 1) + 1 };
        emissions::<M>(p, &sc.c, *xt, &mut sc.em[..n]);
        if t == 0 {
            let out = &mut cur[bw..bw + s];
            for ((o, &a), &e) in out.iter_mut().zip(&p.ln_init).zip(&sc.em[..s]) {
                *o = a + e;
            }
            hi = out.iter().rposition(|&v| v > NEG).unwrap_or(0);
            continue;
        }
        std::mem::swap(&mut cur, &mut prev);
        hi = n - 1;
        let out = &mut cur[bw..bw + n];
        let em = &sc.em[..n];
        if bw == 1 {
            // The trained models' band: lse of two terms = max + ln(1 + exp(min - max)).
            let (ls, lm) = (&p.ln_trans[0][..n], &p.ln_trans[1][..n]);
            let (p0, p1) = (&prev[1..1 + n], &prev[..n]);
            for i in 0..n {
                let a = p0[i] + ls[i];
                let b = p1[i] + lm[i];
                let (hi_v, lo_v) = if a > b { (a, b) } else { (b, a) };
                let d = if lo_v > NEG { lo_v - hi_v } else { -800.0 };
                let u = exp_lin::<M>(d);
                out[i] = hi_v + ln_ge1::<M>(1.0 + u) + em[i];
            }
        } else {
            // Any band: max over the band, then the sum relative to it.
            let mx = &mut sc.mx[..n];
            let acc = &mut sc.acc[..n];
            mx.fill(NEG);
            acc.fill(0.0);
            for d in 0..=bw {
                let (lt, pd) = (&p.ln_trans[d][..n], &prev[bw - d..bw - d + n]);
                for i in 0..n {
                    let v = pd[i] + lt[i];
                    mx[i] = if v > mx[i] { v } else { mx[i] };
                }
            }
            for d in 0..=bw {
                let (lt, pd) = (&p.ln_trans[d][..n], &prev[bw - d..bw - d + n]);
                for i in 0..n {
                    let v = pd[i] + lt[i];
                    let e = if v > NEG { v - mx[i] } else { -800.0 };
                    acc[i] += exp_lin::<M>(e);
                }
            }
            for i in 0..n {
                out[i] = if mx[i] > NEG {
                    mx[i] + ln_ge1::<M>(acc[i]) + em[i]
                } else {
                    NEG
                };
            }
        }
    }
    let alpha = &cur[bw..bw + hi + 1];
    match end {
        EndStates::All => lse(alpha),
        EndStates::Tail if hi >= p.tail_start => lse(&alpha[p.tail_start..]),
        EndStates::Tail => NEG,
    }
}

fn lse(v: &[f64]) -> f64 {
    crate::model::phmm::log_sum_exp(v)
}

/// `Window` scoring through the fast path (what the CPU backend runs), with a floor
/// (`forward_above`; -inf: none).
pub fn score_above(
    precision: Precision,
    prepared: &[Prepared],
    xyz: &[[f64; 3]],
    w: &Window,
    floor: f64,
    scratch: &mut Scratch,
) -> f64 {
    forward_above(
        precision,
        Isa::Best,
        &prepared[w.model],
        &xyz[w.start..w.start + w.len],
        w.theta,
        w.end,
        floor,
        scratch,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std() {
        for i in -7080..=6000 {
            let x = i as f64 * 0.1 + 0.0137;
            let (a, b) = (exp_lin::<Plain>(x), x.exp());
            assert!(((a - b) / b).abs() < 1e-14, "{x}: {a} vs {b}");
            let f = exp_lin::<Fused>(x);
            assert!(((f - b) / b).abs() < 1e-14, "{x}: {f} vs {b}");
        }
        assert!(exp_lin::<Plain>(-1e6) < 1e-300);
        assert!(exp_lin::<Plain>(f64::NEG_INFINITY) < 1e-300);
    }

    #[test]
    fn ln_matches_std() {
        for i in 0..20_000 {
            let y = 1.0 + i as f64 * 0.00037 + (i as f64 * 0.1).sin().abs() * 1e-3;
            let (a, b, f) = (ln_ge1::<Plain>(y), y.ln(), ln_ge1::<Fused>(y));
            assert!((a - b).abs() < 1e-15 * (1.0 + b), "{y}: {a} vs {b}");
            assert!((f - b).abs() < 1e-15 * (1.0 + b), "{y}: {f} vs {b}");
        }
        assert_eq!(ln_ge1::<Plain>(1.0), 0.0);
    }
}
