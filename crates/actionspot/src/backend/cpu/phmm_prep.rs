//! What the two fast forward kernels share: the model prepared once per batch in
//! structure-of-arrays form, the per-thread scratch buffers, the multiply-add of each
//! instantiation and the emission split (`phmm_fast`'s module doc). `phmm_fast` (f64, and the
//! dispatch) and `phmm_f32` (the mixed-precision kernel) both build on this module, so neither
//! needs the other's internals.

use crate::model::phmm::Phmm;

/// One model in structure-of-arrays form, built once per batch. The per-state arrays of the
/// emission are padded to `padded` (a multiple of 8) so the f32 kernel (`phmm_f32`) runs whole
/// vectors: L rows 0, `ln_norm` -inf (a padding state emits nothing).
#[derive(Clone, Debug)]
pub struct Prepared {
    pub(super) states: usize,
    pub(super) padded: usize,
    pub(super) band: usize,
    pub(super) tail_start: usize,
    pub(super) ln_init: Vec<f64>,
    /// Rows of L^-1 (lower triangle, row-major), one array per entry.
    pub(super) l: [Vec<f64>; 6],
    pub(super) ln_norm: Vec<f64>,
    /// `ln_trans[d][j] = ln a_{j-d, j}` (-inf where j < d or the transition is 0).
    pub(super) ln_trans: Vec<Vec<f64>>,
    /// `ln_trans[0]` and `ln_trans[1]` in f32, padded with -inf (band 1 only, else empty).
    pub(super) ln_stay32: Vec<f32>,
    pub(super) ln_move32: Vec<f32>,
    /// `l` and `ln_norm` in f32, padded like them (band 1 only, else empty): the f32
    /// kernel's emission (`emissions32`).
    pub(super) l32: [Vec<f32>; 6],
    pub(super) ln_norm32: Vec<f32>,
    /// The largest `ln_norm`: no emission exceeds it, so no sample adds more to ln alpha's
    /// mass (`phmm_f32::forward`'s floor).
    pub(super) ln_norm_max: f64,
    /// `L W` and `L b`, entry by entry over the states: `c_j(theta) = lw_j theta + lb_j`
    /// (`lw[3 r + k][j]`, `lb[r][j]`), so the offsets of a window vectorise.
    lw: [Vec<f64>; 9],
    lb: [Vec<f64>; 3],
    /// `L (W - I)`, entry by entry like `lw`: the centred offsets (`centred_offsets32`).
    lwi: [Vec<f64>; 9],
}

impl Prepared {
    /// `m` in the kernels' layout (padded per-state arrays, L W and L b per state).
    pub fn new(m: &Phmm) -> Prepared {
        let s = m.states();
        let band = m.band();
        let mut l: [Vec<f64>; 6] = Default::default();
        let mut lw: [Vec<f64>; 9] = Default::default();
        let mut lb: [Vec<f64>; 3] = Default::default();
        let mut lwi: [Vec<f64>; 9] = Default::default();
        for j in 0..s {
            let c = m.chol_inv(j);
            for (k, v) in c.iter().enumerate() {
                l[k].push(*v);
            }
            // Lower-triangular L as a full 3x3.
            let lm = [[c[0], 0.0, 0.0], [c[1], c[2], 0.0], [c[3], c[4], c[5]]];
            let (w, b) = (&m.w()[j], &m.b()[j]);
            for r in 0..3 {
                for k in 0..3 {
                    lw[3 * r + k].push((0..3).map(|q| lm[r][q] * w[q][k]).sum::<f64>());
                    let wi = |q: usize| w[q][k] - if q == k { 1.0 } else { 0.0 };
                    lwi[3 * r + k].push((0..3).map(|q| lm[r][q] * wi(q)).sum::<f64>());
                }
                lb[r].push((0..3).map(|q| lm[r][q] * b[q]).sum::<f64>());
            }
        }
        let ln_trans = (0..=band)
            .map(|d| {
                (0..s)
                    .map(|j| {
                        if j >= d {
                            m.ln_trans(j - d, d)
                        } else {
                            f64::NEG_INFINITY
                        }
                    })
                    .collect()
            })
            .collect::<Vec<Vec<f64>>>();
        let padded = s.div_ceil(8).max(1) * 8;
        for v in &mut l {
            v.resize(padded, 0.0);
        }
        let mut ln_norm: Vec<f64> = (0..s).map(|j| m.ln_norm(j)).collect();
        let ln_norm_max = ln_norm.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        ln_norm.resize(padded, f64::NEG_INFINITY);
        let to32 = |d: usize| -> Vec<f32> {
            let mut v: Vec<f32> = ln_trans[d].iter().map(|&x| x as f32).collect();
            v.resize(padded, f32::NEG_INFINITY);
            v
        };
        let (ln_stay32, ln_move32) = if band == 1 {
            (to32(0), to32(1))
        } else {
            (Vec::new(), Vec::new())
        };
        let (l32, ln_norm32) = if band == 1 {
            (
                l.clone().map(|v| v.iter().map(|&x| x as f32).collect()),
                ln_norm.iter().map(|&x| x as f32).collect(),
            )
        } else {
            Default::default()
        };
        Prepared {
            states: s,
            padded,
            band,
            tail_start: m.tail_start(),
            ln_init: (0..s).map(|j| m.ln_init(j)).collect(),
            l,
            ln_norm,
            ln_trans,
            ln_stay32,
            ln_move32,
            l32,
            ln_norm32,
            ln_norm_max,
            lw,
            lb,
            lwi,
        }
    }
}

/// Per-thread buffers, reused across windows.
#[derive(Default)]
pub struct Scratch {
    /// Two alpha buffers, each padded with `band` leading -inf.
    pub(super) a: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) mx: Vec<f64>,
    pub(super) acc: Vec<f64>,
    pub(super) em: Vec<f64>,
    pub(super) c: [Vec<f64>; 3],
    /// The f32 kernel's alpha buffers (one leading -inf, then `padded` states).
    pub(super) a32: Vec<f32>,
    pub(super) b32: Vec<f32>,
    pub(super) em32: Vec<f32>,
    /// The f32 kernel's centred offsets (`centred_offsets32`).
    pub(super) c32: [Vec<f32>; 3],
}

/// `a * b + c`, fused where the instantiation has FMA (a libm call otherwise, so not there).
pub(super) trait Madd {
    fn madd(a: f64, b: f64, c: f64) -> f64;
    fn madd32(a: f32, b: f32, c: f32) -> f32;
}
pub(super) struct Plain;
pub(super) struct Fused;
impl Madd for Plain {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
    #[inline(always)]
    fn madd32(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}
impl Madd for Fused {
    #[inline(always)]
    fn madd(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn madd32(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Emission of the first `em.len()` states at one sample, split form (module doc):
/// `ln_norm - |L x - c(theta)|^2 / 2`.
#[inline(always)]
pub(super) fn emissions<M: Madd>(p: &Prepared, c: &[Vec<f64>; 3], x: [f64; 3], em: &mut [f64]) {
    let n = em.len();
    let [x0, x1, x2] = x;
    let (l0, l1, l2) = (&p.l[0][..n], &p.l[1][..n], &p.l[2][..n]);
    let (l3, l4, l5) = (&p.l[3][..n], &p.l[4][..n], &p.l[5][..n]);
    let (c0, c1, c2) = (&c[0][..n], &c[1][..n], &c[2][..n]);
    let k = &p.ln_norm[..n];
    for i in 0..n {
        let z0 = M::madd(l0[i], x0, -c0[i]);
        let z1 = M::madd(l2[i], x1, M::madd(l1[i], x0, -c1[i]));
        let z2 = M::madd(l5[i], x2, M::madd(l4[i], x1, M::madd(l3[i], x0, -c2[i])));
        let q = M::madd(z2, z2, M::madd(z1, z1, z0 * z0));
        em[i] = M::madd(-0.5, q, k[i]);
    }
}

/// `c_j(theta) = L W theta + L b` of every state, once per window (module doc); 0 for the
/// padding states.
pub(super) fn theta_offsets(p: &Prepared, theta: [f64; 3], c: &mut [Vec<f64>; 3]) {
    let s = p.states;
    for (r, v) in c.iter_mut().enumerate() {
        v.clear();
        v.resize(p.padded, 0.0);
        let (w0, w1, w2) = (
            &p.lw[3 * r][..s],
            &p.lw[3 * r + 1][..s],
            &p.lw[3 * r + 2][..s],
        );
        for (j, (o, &b)) in v[..s].iter_mut().zip(&p.lb[r][..s]).enumerate() {
            *o = w0[j] * theta[0] + w1[j] * theta[1] + w2[j] * theta[2] + b;
        }
    }
}

/// The f32 kernel's offsets, centred on theta: `c'_j = L (W - I) theta + L b`, so that
/// `L x - c_j(theta) = L (x - theta) - c'_j` (`emissions32`). Computed in f64 and rounded
/// once; 0 for the padding states.
pub(super) fn centred_offsets32(p: &Prepared, theta: [f64; 3], out: &mut [Vec<f32>; 3]) {
    let s = p.states;
    for (r, v) in out.iter_mut().enumerate() {
        v.clear();
        v.resize(p.padded, 0.0);
        let (w0, w1, w2) = (
            &p.lwi[3 * r][..s],
            &p.lwi[3 * r + 1][..s],
            &p.lwi[3 * r + 2][..s],
        );
        for (j, (o, &b)) in v[..s].iter_mut().zip(&p.lb[r][..s]).enumerate() {
            *o = (w0[j] * theta[0] + w1[j] * theta[1] + w2[j] * theta[2] + b) as f32;
        }
    }
}

/// `emissions` in f32 for the sample `d = x - theta` (f64 difference, rounded once) with the
/// centred offsets of `centred_offsets32`: `ln_norm - |L d - c'|^2 / 2`. Centring is what
/// makes f32 enough: `L x` and `c` are both of the size of the position over the state's
/// spread (tens to thousands) and cancel, while `L d` and `c'` are of the size of the
/// window's excursion, so the rounding of `z` is relative to `z` itself.
#[inline(always)]
pub(super) fn emissions32<M: Madd>(p: &Prepared, c: &[Vec<f32>; 3], d: [f32; 3], em: &mut [f32]) {
    let n = em.len();
    let [x0, x1, x2] = d;
    let (l0, l1, l2) = (&p.l32[0][..n], &p.l32[1][..n], &p.l32[2][..n]);
    let (l3, l4, l5) = (&p.l32[3][..n], &p.l32[4][..n], &p.l32[5][..n]);
    let (c0, c1, c2) = (&c[0][..n], &c[1][..n], &c[2][..n]);
    let k = &p.ln_norm32[..n];
    for i in 0..n {
        let z0 = M::madd32(l0[i], x0, -c0[i]);
        let z1 = M::madd32(l2[i], x1, M::madd32(l1[i], x0, -c1[i]));
        let z2 = M::madd32(
            l5[i],
            x2,
            M::madd32(l4[i], x1, M::madd32(l3[i], x0, -c2[i])),
        );
        let q = M::madd32(z2, z2, M::madd32(z1, z1, z0 * z0));
        em[i] = M::madd32(-0.5, q, k[i]);
    }
}
