//! Parametric hidden Markov model (Section 2.4; Wilson & Bobick 1999).
//!
//! Left-to-right HMM with one full-covariance 3-D Gaussian per state whose mean is linear in the
//! parameter theta (Eq. 17): `mu_i(theta) = W_i theta + b_i`, with theta = the mean x, y, z of
//! the scored samples. Scoring is the forward algorithm (Rabiner 1989) in log space, summed over
//! all end states; only the transitions inside the left-to-right band are visited, so a step
//! costs O(states * (band + 1)), not O(states^2).
//!
//! Training is the parametric Baum-Welch: the E-step is forward-backward in log space, the
//! M-step solves a weighted least-squares problem for `[W_i b_i]` with `Omega = [theta; 1]`,
//! re-estimates full covariances (plus a ridge) and the banded transitions.

use crate::error::{Error, Result};
use crate::model::regularise::{regularise, states_from_lengths, Regularisation};
use nalgebra::{Matrix3, Matrix3x4, Matrix4, Vector3, Vector4};

/// Covariance ridge in squared data units (1 mm^2 for metre data): keeps every state's
/// covariance positive definite even when a state sees few, or collinear, samples.
pub const COV_RIDGE: f64 = 1e-6;
/// Ridge on W in the weighted least squares, relative to the state's total weight: acts like
/// a 1 cm spread of theta, so W stays finite when all training examples share one theta.
pub const W_RIDGE: f64 = 1e-4;
/// Default transition band of the trainer: stay or move one state on.
pub const TRAIN_BAND: usize = 1;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// A validated PHMM. Fields are private: [`Phmm::new`] checks shapes, finiteness, stochastic
/// rows, left-to-right structure and positive-definite covariances, so an invalid model cannot
/// exist and scoring never meets a NaN parameter.
/// End states of a forward pass. The paper sums over all of them; the combined extraction
/// requires the window to reach the model's last fifth, so a window cannot score well by
/// matching only the first states (a hand at rest matches the start of every reach).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EndStates {
    /// Every state (the paper's sum).
    #[default]
    All,
    /// States `>= Phmm::tail_start()`.
    Tail,
}

/// A left-to-right Gaussian HMM whose state means are linear in theta (Eq. 17), validated on
/// construction; the caches of the forward pass (log parameters, Cholesky factors) are built
/// once here.
#[derive(Clone, Debug, PartialEq)]
pub struct Phmm {
    initial: Vec<f64>,
    transition: Vec<Vec<f64>>,
    w: Vec<[[f64; 3]; 3]>,
    b: Vec<[f64; 3]>,
    cov: Vec<[[f64; 3]; 3]>,
    // Derived, cached for scoring.
    band: usize,
    ln_init: Vec<f64>,
    /// `ln_trans[i * (band + 1) + d] = ln a_{i, i+d}` (-inf outside the matrix).
    ln_trans: Vec<f64>,
    /// Inverse of the lower Cholesky factor, row-major lower triangle: Sigma^-1 = L^-T L^-1.
    chol_inv: Vec<[f64; 6]>,
    /// `-0.5 * (3 ln 2pi + ln det Sigma)`.
    ln_norm: Vec<f64>,
}

/// Per-window state means `mu_i(theta)`, computed once per scored window.
pub type Means = Vec<[f64; 3]>;

impl Phmm {
    /// Check and build a PHMM from its parameters; a refusal is [`Error::Usage`] saying which
    /// one is wrong.
    pub fn new(
        initial: Vec<f64>,
        transition: Vec<Vec<f64>>,
        w: Vec<[[f64; 3]; 3]>,
        b: Vec<[f64; 3]>,
        cov: Vec<[[f64; 3]; 3]>,
    ) -> Result<Phmm> {
        Phmm::build(initial, transition, w, b, cov).map_err(Error::usage)
    }

    /// `new`, its refusal as the message alone.
    fn build(
        initial: Vec<f64>,
        transition: Vec<Vec<f64>>,
        w: Vec<[[f64; 3]; 3]>,
        b: Vec<[f64; 3]>,
        cov: Vec<[[f64; 3]; 3]>,
    ) -> std::result::Result<Phmm, String> {
        let s = initial.len();
        if s == 0 {
            return Err("states must be at least 1".into());
        }
        for (name, len) in [
            ("transition", transition.len()),
            ("w", w.len()),
            ("b", b.len()),
            ("cov", cov.len()),
        ] {
            if len != s {
                return Err(format!(
                    "{name} has {len} rows, expected {s} (one per state)"
                ));
            }
        }
        check_distribution("initial", &initial)?;
        let mut band = 0;
        for (i, row) in transition.iter().enumerate() {
            if row.len() != s {
                return Err(format!(
                    "transition[{i}] has {} entries, expected {s}",
                    row.len()
                ));
            }
            check_distribution(&format!("transition[{i}]"), row)?;
            for (j, &a) in row.iter().enumerate() {
                if a > 0.0 {
                    if j < i {
                        return Err(format!(
                            "transition[{i}][{j}] = {a}: the PHMM must be left-to-right (no move to an earlier state)"
                        ));
                    }
                    band = band.max(j - i);
                }
            }
        }
        let finite3 = |name: &str, i: usize, v: &[f64]| -> std::result::Result<(), String> {
            match v.iter().position(|x| !x.is_finite()) {
                Some(k) => Err(format!("{name}[{i}] has a non-finite value at {k}")),
                None => Ok(()),
            }
        };
        let mut chol_inv = Vec::with_capacity(s);
        let mut ln_norm = Vec::with_capacity(s);
        for i in 0..s {
            finite3("w", i, w[i].as_flattened())?;
            finite3("b", i, &b[i])?;
            finite3("cov", i, cov[i].as_flattened())?;
            let c = cov[i];
            for r in 0..3 {
                for k in 0..3 {
                    let (x, y) = (c[r][k], c[k][r]);
                    if (x - y).abs() > 1e-9 * (x.abs() + y.abs()).max(1e-300) {
                        return Err(format!("cov[{i}] is not symmetric ({x} vs {y})"));
                    }
                }
            }
            let m = Matrix3::from_fn(|r, k| c[r][k]);
            let chol = m
                .cholesky()
                .ok_or_else(|| format!("cov[{i}] is not positive definite"))?;
            let l = chol.l();
            let ln_det = 2.0 * (0..3).map(|k| l[(k, k)].ln()).sum::<f64>();
            let li = l
                .try_inverse()
                .ok_or_else(|| format!("cov[{i}] is numerically singular"))?;
            if !ln_det.is_finite() || li.iter().any(|x| !x.is_finite()) {
                return Err(format!("cov[{i}] is numerically singular"));
            }
            chol_inv.push([
                li[(0, 0)],
                li[(1, 0)],
                li[(1, 1)],
                li[(2, 0)],
                li[(2, 1)],
                li[(2, 2)],
            ]);
            ln_norm.push(-0.5 * (3.0 * LN_2PI + ln_det));
        }
        let ln_init = initial.iter().map(|p| p.ln()).collect();
        let mut ln_trans = vec![f64::NEG_INFINITY; s * (band + 1)];
        for i in 0..s {
            for d in 0..=band {
                if i + d < s {
                    ln_trans[i * (band + 1) + d] = transition[i][i + d].ln();
                }
            }
        }
        Ok(Phmm {
            initial,
            transition,
            w,
            b,
            cov,
            band,
            ln_init,
            ln_trans,
            chol_inv,
            ln_norm,
        })
    }

    /// Number of states.
    pub fn states(&self) -> usize {
        self.initial.len()
    }
    /// Largest forward jump of the transition matrix (1: stay or move one state on).
    pub fn band(&self) -> usize {
        self.band
    }
    /// Initial state distribution.
    pub fn initial(&self) -> &[f64] {
        &self.initial
    }
    /// Transition matrix, row-stochastic and upper triangular.
    pub fn transition(&self) -> &[Vec<f64>] {
        &self.transition
    }
    /// `W` of each state: mean per unit of theta.
    pub fn w(&self) -> &[[[f64; 3]; 3]] {
        &self.w
    }
    /// `b` of each state: mean at theta = 0.
    pub fn b(&self) -> &[[f64; 3]] {
        &self.b
    }
    /// Covariance of each state.
    pub fn cov(&self) -> &[[[f64; 3]; 3]] {
        &self.cov
    }
    /// ln a_{i,i+d} for d in 0..=band.
    pub fn ln_trans(&self, i: usize, d: usize) -> f64 {
        self.ln_trans[i * (self.band + 1) + d]
    }
    /// ln of the initial probability of state `i`.
    pub fn ln_init(&self, i: usize) -> f64 {
        self.ln_init[i]
    }
    /// Row-major lower triangle of L^-1 and the Gaussian's log normaliser, per state.
    pub fn chol_inv(&self, i: usize) -> [f64; 6] {
        self.chol_inv[i]
    }
    /// Normalising constant of state `i`'s Gaussian, in log space.
    pub fn ln_norm(&self, i: usize) -> f64 {
        self.ln_norm[i]
    }

    /// Eq. (17) for every state.
    pub fn means(&self, theta: [f64; 3]) -> Means {
        (0..self.states())
            .map(|i| {
                let (w, b) = (&self.w[i], &self.b[i]);
                [0, 1, 2]
                    .map(|r| w[r][0] * theta[0] + w[r][1] * theta[1] + w[r][2] * theta[2] + b[r])
            })
            .collect()
    }

    /// ln N(x; mu_i, Sigma_i).
    #[inline]
    pub fn ln_emission(&self, i: usize, mu: &[f64; 3], x: &[f64; 3]) -> f64 {
        let l = &self.chol_inv[i];
        let d0 = x[0] - mu[0];
        let d1 = x[1] - mu[1];
        let d2 = x[2] - mu[2];
        let z0 = l[0] * d0;
        let z1 = l[1] * d0 + l[2] * d1;
        let z2 = l[3] * d0 + l[4] * d1 + l[5] * d2;
        self.ln_norm[i] - 0.5 * (z0 * z0 + z1 * z1 + z2 * z2)
    }

    /// Forward log-likelihood of `x` with theta = mean of `x` (the paper's scoring).
    pub fn log_likelihood(&self, x: &[[f64; 3]]) -> f64 {
        self.forward(x, theta_of(x))
    }

    /// First state of the "tail" (the last fifth of the states) that `EndStates::Tail` ends in.
    pub fn tail_start(&self) -> usize {
        (4 * (self.states() - 1)) / 5
    }

    /// Forward algorithm in log space: ln P(x | theta), summed over all end states.
    /// Returns -inf for an empty window.
    pub fn forward(&self, x: &[[f64; 3]], theta: [f64; 3]) -> f64 {
        self.forward_to(x, theta, EndStates::All)
    }

    /// The forward algorithm, summed over the chosen end states.
    pub fn forward_to(&self, x: &[[f64; 3]], theta: [f64; 3], end: EndStates) -> f64 {
        let mu = self.means(theta);
        let s = self.states();
        let bw = self.band;
        let Some(x0) = x.first() else {
            return f64::NEG_INFINITY;
        };
        let mut alpha: Vec<f64> = (0..s)
            .map(|j| self.ln_init[j] + self.ln_emission(j, &mu[j], x0))
            .collect();
        // States above `hi` are unreachable so far (alpha = -inf); skip them.
        let mut hi = (0..s)
            .rev()
            .find(|&j| alpha[j] > f64::NEG_INFINITY)
            .unwrap_or(0);
        for xt in &x[1..] {
            hi = (hi + bw).min(s - 1);
            // In place, high to low: alpha[j] needs the previous alpha[j - d] only.
            for j in (0..=hi).rev() {
                let mut m = f64::NEG_INFINITY;
                let mut acc = 0.0;
                for d in 0..=bw.min(j) {
                    let v = alpha[j - d] + self.ln_trans(j - d, d);
                    if v == f64::NEG_INFINITY {
                        continue;
                    }
                    // Streaming log-sum-exp: acc = sum exp(v - m).
                    if m == f64::NEG_INFINITY {
                        m = v;
                        acc = 1.0;
                    } else if v > m {
                        acc = acc * (m - v).exp() + 1.0;
                        m = v;
                    } else {
                        acc += (v - m).exp();
                    }
                }
                alpha[j] = if m == f64::NEG_INFINITY {
                    m
                } else {
                    m + acc.ln() + self.ln_emission(j, &mu[j], xt)
                };
            }
        }
        match end {
            EndStates::All => log_sum_exp(&alpha[..=hi]),
            EndStates::Tail if hi >= self.tail_start() => {
                log_sum_exp(&alpha[self.tail_start()..=hi])
            }
            EndStates::Tail => f64::NEG_INFINITY,
        }
    }
}

fn check_distribution(name: &str, p: &[f64]) -> std::result::Result<(), String> {
    if let Some(k) = p.iter().position(|x| !x.is_finite() || *x < 0.0) {
        return Err(format!("{name}[{k}] = {} is not a probability", p[k]));
    }
    let sum: f64 = p.iter().sum();
    if (sum - 1.0).abs() > 1e-6 {
        return Err(format!("{name} sums to {sum}, expected 1 (row-stochastic)"));
    }
    Ok(())
}

/// theta of the paper: the mean x, y, z of the samples.
pub fn theta_of(x: &[[f64; 3]]) -> [f64; 3] {
    let n = x.len().max(1) as f64;
    let mut s = [0.0; 3];
    for p in x {
        for k in 0..3 {
            s[k] += p[k];
        }
    }
    s.map(|v| v / n)
}

/// ln sum exp, stable for any mix of finite values and -inf (all -inf gives -inf).
///
/// The term at the maximum is exp(0) = 1 and a -inf term exp(-inf) = 0, exactly, so neither
/// calls `exp`: the same bits, and in Baum-Welch's two-term sums (band 1) half the calls
/// (`tests::log_sum_exp_skips_only_exact_terms`).
pub fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + v.iter().map(|&x| exp_exact(x - m)).sum::<f64>().ln()
}

/// `d.exp()`, bit for bit, without the call where the answer is exact: 1 at 0, and 0 below
/// `UNDERFLOW` (where libm's underflow path, errno included, is most of the cost).
#[inline]
fn exp_exact(d: f64) -> f64 {
    if d == 0.0 {
        1.0
    } else if d < UNDERFLOW {
        0.0
    } else {
        d.exp()
    }
}

/// Below this `exp` rounds to +0: e^-745.14 is under half the smallest subnormal, 2^-1075.
const UNDERFLOW: f64 = -745.2;

/// Options of the parametric Baum-Welch.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// PHMM states wanted (reduced for short examples).
    pub states: usize,
    /// Most Baum-Welch iterations.
    pub max_iter: usize,
    /// Stop when the total log-likelihood improves by less than this fraction.
    pub tol: f64,
    /// Regularisation for few examples (none by default: the paper's training).
    pub regularisation: Regularisation,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            states: 50,
            max_iter: 30,
            tol: 1e-5,
            regularisation: Regularisation::default(),
        }
    }
}

/// What training did, for the user.
#[derive(Clone, Debug)]
pub struct TrainReport {
    /// States the model has (fewer than asked where examples are short).
    pub states_used: usize,
    /// Baum-Welch iterations run.
    pub iterations: usize,
    /// Total log-likelihood of the examples at the end.
    pub log_likelihood: f64,
    /// Why states were reduced, and similar notes for the user.
    pub warnings: Vec<String>,
}

/// The number of states training will use: `requested`, reduced to half the shortest example
/// (at least 2) when examples are shorter than the state count.
pub fn states_for(requested: usize, shortest: usize) -> usize {
    if shortest >= requested {
        requested
    } else {
        (shortest / 2).max(2).min(requested)
    }
}

/// Parametric Baum-Welch. Needs at least two examples of at least two samples each.
pub fn train(examples: &[&[[f64; 3]]], opts: &TrainOptions) -> Result<(Phmm, TrainReport)> {
    if examples.len() < 2 {
        return Err(Error::usage(format!(
            "PHMM training needs at least 2 examples, found {}",
            examples.len()
        )));
    }
    let shortest = examples.iter().map(|e| e.len()).min().unwrap_or(0);
    if shortest < 2 {
        return Err(Error::usage(
            "PHMM training needs examples of at least 2 samples",
        ));
    }
    if opts.states == 0 {
        return Err(Error::usage("PHMM states must be at least 1"));
    }
    crate::params::ParamGuard::check_ref(&opts.regularisation)?;
    let reg = &opts.regularisation;
    let mut warnings = Vec::new();
    let requested = match reg.samples_per_state {
        Some(k) => states_from_lengths(opts.states, examples, k),
        None => opts.states,
    };
    let s = states_for(requested, shortest);
    if s != requested {
        warnings.push(format!(
            "shortest training example has {shortest} samples, fewer than {requested} PHMM states: using {s} states"
        ));
    }
    let thetas: Vec<[f64; 3]> = examples.iter().map(|e| theta_of(e)).collect();

    // Uniform split: sample t of an example of length n belongs to state floor(t s / n).
    let hard: Vec<Vec<Vec<f64>>> = examples
        .iter()
        .map(|e| {
            let n = e.len();
            (0..n)
                .map(|t| {
                    let mut g = vec![0.0; s];
                    g[t * s / n] = 1.0;
                    g
                })
                .collect()
        })
        .collect();
    let (w, b, cov) = m_step_emissions(examples, &thetas, &hard, s, None, reg);
    let transition = initial_transitions(examples, s);
    let mut initial = vec![0.0; s];
    initial[0] = 1.0;
    let mut model = Phmm::new(initial, transition, w, b, cov)
        .map_err(|e| Error::usage(format!("PHMM initialisation failed: {e}")))?;

    let mut prev_ll = f64::NEG_INFINITY;
    let mut iterations = 0;
    let mut ll = f64::NEG_INFINITY;
    for _ in 0..opts.max_iter {
        let mut stats: Vec<Posteriors> = examples
            .iter()
            .zip(&thetas)
            .map(|(x, th)| posteriors(&model, x, *th))
            .collect();
        ll = stats.iter().map(|p| p.log_likelihood).sum();
        if !ll.is_finite() {
            break;
        }
        iterations += 1;
        // Moved out: the transitions' M-step reads only `xi`.
        let gammas: Vec<Vec<Vec<f64>>> = stats
            .iter_mut()
            .map(|p| std::mem::take(&mut p.gamma))
            .collect();
        let (w, b, cov) = m_step_emissions(examples, &thetas, &gammas, s, Some(&model), reg);
        let transition = m_step_transitions(&stats, &model);
        match Phmm::new(model.initial.clone(), transition, w, b, cov) {
            Ok(m) => model = m,
            Err(_) => break, // keep the last valid model
        }
        if ll - prev_ll < opts.tol * ll.abs() {
            break;
        }
        prev_ll = ll;
    }
    if !ll.is_finite() {
        warnings.push("training data has zero likelihood under the initial model".into());
    }
    Ok((
        model,
        TrainReport {
            states_used: s,
            iterations,
            log_likelihood: ll,
            warnings,
        },
    ))
}

fn initial_transitions(examples: &[&[[f64; 3]]], s: usize) -> Vec<Vec<f64>> {
    // Mean samples per state under the uniform split sets the self-transition probability.
    let mean_len = examples.iter().map(|e| e.len()).sum::<usize>() as f64 / examples.len() as f64;
    let stay = (1.0 - s as f64 / mean_len).clamp(0.05, 0.98);
    (0..s)
        .map(|i| {
            let mut row = vec![0.0; s];
            if i + 1 < s {
                row[i] = stay;
                row[i + 1] = 1.0 - stay;
            } else {
                row[i] = 1.0;
            }
            row
        })
        .collect()
}

struct Posteriors {
    gamma: Vec<Vec<f64>>,
    /// Expected transition counts per (state, band offset), summed over time.
    xi: Vec<Vec<f64>>,
    log_likelihood: f64,
}

/// E-step for one example: forward-backward in log space.
fn posteriors(model: &Phmm, x: &[[f64; 3]], theta: [f64; 3]) -> Posteriors {
    let s = model.states();
    let bw = model.band();
    let n = x.len();
    let mu = model.means(theta);
    let ln_b: Vec<Vec<f64>> = x
        .iter()
        .map(|xt| (0..s).map(|j| model.ln_emission(j, &mu[j], xt)).collect())
        .collect();
    let neg = f64::NEG_INFINITY;
    let mut alpha = vec![vec![neg; s]; n];
    for j in 0..s {
        alpha[0][j] = model.ln_init(j) + ln_b[0][j];
    }
    let mut terms = Vec::with_capacity(bw + 1);
    for t in 1..n {
        for j in 0..s {
            terms.clear();
            for d in 0..=bw.min(j) {
                terms.push(alpha[t - 1][j - d] + model.ln_trans(j - d, d));
            }
            alpha[t][j] = log_sum_exp(&terms) + ln_b[t][j];
        }
    }
    let mut beta = vec![vec![0.0; s]; n];
    for t in (0..n - 1).rev() {
        for i in 0..s {
            terms.clear();
            for d in 0..=bw {
                if i + d < s {
                    terms.push(model.ln_trans(i, d) + ln_b[t + 1][i + d] + beta[t + 1][i + d]);
                }
            }
            beta[t][i] = log_sum_exp(&terms);
        }
    }
    let ll = log_sum_exp(&alpha[n - 1]);
    let gamma = (0..n)
        .map(|t| {
            (0..s)
                .map(|j| {
                    let v = alpha[t][j] + beta[t][j] - ll;
                    if v.is_finite() {
                        exp_exact(v)
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let mut xi = vec![vec![0.0; bw + 1]; s];
    for t in 0..n - 1 {
        for (i, row) in xi.iter_mut().enumerate() {
            for (d, slot) in row.iter_mut().enumerate() {
                if i + d < s {
                    let v = alpha[t][i]
                        + model.ln_trans(i, d)
                        + ln_b[t + 1][i + d]
                        + beta[t + 1][i + d]
                        - ll;
                    if v.is_finite() {
                        *slot += exp_exact(v);
                    }
                }
            }
        }
    }
    Posteriors {
        gamma,
        xi,
        log_likelihood: ll,
    }
}

type Emissions = (Vec<[[f64; 3]; 3]>, Vec<[f64; 3]>, Vec<[[f64; 3]; 3]>);

/// M-step for the output densities: weighted least squares for `[W_i b_i]` against
/// `Omega = [theta; 1]`, then the weighted covariance of the residuals plus a ridge. A state with
/// (almost) no weight keeps its previous parameters (or, at initialisation, a unit-ish default).
fn m_step_emissions(
    examples: &[&[[f64; 3]]],
    thetas: &[[f64; 3]],
    gamma: &[Vec<Vec<f64>>],
    s: usize,
    prev: Option<&Phmm>,
    reg: &Regularisation,
) -> Emissions {
    let mut w = Vec::with_capacity(s);
    let mut b = Vec::with_capacity(s);
    let mut cov = Vec::with_capacity(s);
    // Per state: its weight when re-estimated (None: kept or defaulted, not regularised).
    let mut fitted: Vec<Option<f64>> = Vec::with_capacity(s);
    for j in 0..s {
        let mut sxo = Matrix3x4::<f64>::zeros();
        let mut soo = Matrix4::<f64>::zeros();
        let mut total = 0.0;
        for (n, x) in examples.iter().enumerate() {
            let th = thetas[n];
            let omega = Vector4::new(th[0], th[1], th[2], 1.0);
            let mut g_sum = 0.0;
            let mut gx = Vector3::zeros();
            for (t, xt) in x.iter().enumerate() {
                let g = gamma[n][t][j];
                g_sum += g;
                gx += Vector3::new(xt[0], xt[1], xt[2]) * g;
            }
            sxo += gx * omega.transpose();
            soo += omega * omega.transpose() * g_sum;
            total += g_sum;
        }
        if total < 1e-8 {
            match prev {
                Some(p) => {
                    w.push(p.w[j]);
                    b.push(p.b[j]);
                    cov.push(p.cov[j]);
                }
                None => {
                    w.push([[0.0; 3]; 3]);
                    b.push(thetas[0]);
                    cov.push([[1e-2, 0.0, 0.0], [0.0, 1e-2, 0.0], [0.0, 0.0, 1e-2]]);
                }
            }
            fitted.push(None);
            continue;
        }
        for k in 0..3 {
            soo[(k, k)] += W_RIDGE * total;
        }
        let z = match soo.try_inverse() {
            Some(inv) => sxo * inv,
            None => {
                // Degenerate: fall back to a constant mean.
                let mut m = Matrix3x4::zeros();
                let mean = sxo.column(3) / total;
                m.set_column(3, &mean);
                m
            }
        };
        let wj = [0, 1, 2].map(|r| [z[(r, 0)], z[(r, 1)], z[(r, 2)]]);
        let bj = [z[(0, 3)], z[(1, 3)], z[(2, 3)]];
        let mut c = Matrix3::<f64>::zeros();
        for (n, x) in examples.iter().enumerate() {
            let th = thetas[n];
            let mu = Vector3::from_fn(|r, _| {
                wj[r][0] * th[0] + wj[r][1] * th[1] + wj[r][2] * th[2] + bj[r]
            });
            for (t, xt) in x.iter().enumerate() {
                let g = gamma[n][t][j];
                if g > 0.0 {
                    let d = Vector3::new(xt[0], xt[1], xt[2]) - mu;
                    c += d * d.transpose() * g;
                }
            }
        }
        c /= total;
        let c = (c + c.transpose()) * 0.5 + Matrix3::identity() * COV_RIDGE;
        w.push(wj);
        b.push(bj);
        cov.push([0, 1, 2].map(|r| [c[(r, 0)], c[(r, 1)], c[(r, 2)]]));
        fitted.push(Some(total));
    }
    if !reg.is_none() {
        regularise(&mut cov, &fitted, reg);
    }
    (w, b, cov)
}

/// M-step for the transitions, within the model's band; rows with no weight are kept.
fn m_step_transitions(stats: &[Posteriors], model: &Phmm) -> Vec<Vec<f64>> {
    let s = model.states();
    let bw = model.band();
    (0..s)
        .map(|i| {
            let counts: Vec<f64> = (0..=bw)
                .map(|d| stats.iter().map(|p| p.xi[i][d]).sum::<f64>())
                .collect();
            let total: f64 = counts.iter().sum();
            if total < 1e-10 || i + 1 == s {
                return model.transition[i].clone();
            }
            let mut row = vec![0.0; s];
            for d in 0..=bw {
                if i + d < s {
                    row[i + d] = counts[d] / total;
                }
            }
            // Renormalise exactly (floating sums) so validation's tolerance is never at stake.
            let sum: f64 = row.iter().sum();
            row.iter_mut().for_each(|v| *v /= sum);
            row
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The shortcut of `log_sum_exp` changes no bit: against the plain formula on random
    /// mixes of finite values, repeats of the maximum, -0.0 and -inf, of 1 to 5 terms.
    #[test]
    fn log_sum_exp_skips_only_exact_terms() {
        let plain = |v: &[f64]| {
            let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if m == f64::NEG_INFINITY {
                return m;
            }
            m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
        };
        let mut rng = Rng::new(11);
        for case in 0..20_000 {
            let n = 1 + rng.below(5) as usize;
            let mut v: Vec<f64> = (0..n)
                .map(|_| match rng.below(6) {
                    0 => f64::NEG_INFINITY,
                    1 => -0.0,
                    2 => 1e300 * (rng.uniform() - 0.5),
                    _ => 800.0 * (rng.uniform() - 0.5),
                })
                .collect();
            if n > 1 && rng.below(3) == 0 {
                v[n - 1] = v[0];
            }
            let (a, b) = (log_sum_exp(&v), plain(&v));
            assert!(a.to_bits() == b.to_bits(), "case {case}: {v:?}: {a} vs {b}");
        }
        for k in 0..200_000 {
            let d = -800.0 + k as f64 * 0.004_000_7;
            assert_eq!(exp_exact(d).to_bits(), d.exp().to_bits(), "{d}");
        }
        for d in [
            0.0,
            -0.0,
            UNDERFLOW,
            f64::NEG_INFINITY,
            f64::NAN,
            -745.13,
            -745.14,
            3.0,
        ] {
            assert_eq!(exp_exact(d).to_bits(), d.exp().to_bits(), "{d}");
        }
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
    }

    fn diag(v: f64) -> [[f64; 3]; 3] {
        [[v, 0.0, 0.0], [0.0, v, 0.0], [0.0, 0.0, v]]
    }

    fn tiny() -> Phmm {
        Phmm::new(
            vec![0.7, 0.3, 0.0],
            vec![
                vec![0.6, 0.3, 0.1],
                vec![0.0, 0.8, 0.2],
                vec![0.0, 0.0, 1.0],
            ],
            vec![
                [[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]],
                [[0.0; 3]; 3],
                [[0.2, 0.1, 0.0], [0.0, 1.0, 0.0], [0.3, 0.0, 1.0]],
            ],
            vec![[0.0, 0.1, 0.2], [1.0, 1.0, 0.0], [-0.5, 0.0, 0.5]],
            vec![
                [[0.5, 0.1, 0.0], [0.1, 0.4, 0.05], [0.0, 0.05, 0.3]],
                diag(0.2),
                [[1.0, -0.2, 0.1], [-0.2, 0.6, 0.0], [0.1, 0.0, 0.8]],
            ],
        )
        .unwrap()
    }

    /// ln N(x; mu, Sigma) the slow way, with nalgebra's inverse and determinant.
    fn gauss_direct(x: [f64; 3], mu: [f64; 3], c: [[f64; 3]; 3]) -> f64 {
        let m = Matrix3::from_fn(|r, k| c[r][k]);
        let d = Vector3::new(x[0] - mu[0], x[1] - mu[1], x[2] - mu[2]);
        let q = (d.transpose() * m.try_inverse().unwrap() * d)[(0, 0)];
        -0.5 * (3.0 * LN_2PI + m.determinant().ln() + q)
    }

    #[test]
    fn forward_equals_sum_over_all_paths() {
        let m = tiny();
        let x = [
            [0.1, 0.2, 0.3],
            [0.9, 1.1, -0.1],
            [0.4, 0.0, 0.2],
            [-0.3, 0.1, 0.6],
        ];
        let theta = [0.3, -0.2, 0.5];
        let mu = m.means(theta);
        let s = m.states();
        let mut total = 0.0;
        for path in 0..s.pow(x.len() as u32) {
            let st: Vec<usize> = (0..x.len()).map(|t| path / s.pow(t as u32) % s).collect();
            let mut p = m.initial()[st[0]] * gauss_direct(x[0], mu[st[0]], m.cov()[st[0]]).exp();
            for t in 1..x.len() {
                p *= m.transition()[st[t - 1]][st[t]]
                    * gauss_direct(x[t], mu[st[t]], m.cov()[st[t]]).exp();
            }
            total += p;
        }
        let f = m.forward(&x, theta);
        assert!((f - total.ln()).abs() < 1e-10, "{f} vs {}", total.ln());
        assert_eq!(m.band(), 2);
        // A single sample: initial times emission, summed.
        let one = m.forward(&x[..1], theta);
        let direct: f64 = (0..s)
            .map(|j| m.initial()[j] * gauss_direct(x[0], mu[j], m.cov()[j]).exp())
            .sum();
        assert!((one - direct.ln()).abs() < 1e-12);
        assert_eq!(m.forward(&[], theta), f64::NEG_INFINITY);
    }

    #[test]
    fn forward_stays_finite_far_from_the_means() {
        let m = tiny();
        let x = vec![[100.0, -50.0, 30.0]; 2000];
        let v = m.forward(&x, [0.0; 3]);
        assert!(v.is_finite() && v < -1e6, "{v}");
    }

    #[test]
    fn validation_rejects_bad_models() {
        let t = tiny();
        let mk = |init: Vec<f64>, tr: Vec<Vec<f64>>, cov: Vec<[[f64; 3]; 3]>| {
            Phmm::new(init, tr, t.w().to_vec(), t.b().to_vec(), cov)
        };
        let tr = t.transition().to_vec();
        let cov = t.cov().to_vec();
        assert!(mk(vec![0.5, 0.3, 0.0], tr.clone(), cov.clone())
            .unwrap_err()
            .to_string()
            .contains("sums to"));
        let mut back = tr.clone();
        back[1] = vec![0.1, 0.7, 0.2];
        assert!(mk(t.initial().to_vec(), back, cov.clone())
            .unwrap_err()
            .to_string()
            .contains("left-to-right"));
        let mut bad = cov.clone();
        bad[1] = diag(-1.0);
        assert!(mk(t.initial().to_vec(), tr.clone(), bad)
            .unwrap_err()
            .to_string()
            .contains("positive definite"));
        let mut nan = cov.clone();
        nan[0][0][0] = f64::NAN;
        assert!(mk(t.initial().to_vec(), tr.clone(), nan).is_err());
        assert!(mk(t.initial().to_vec(), tr[..2].to_vec(), cov).is_err());
    }

    /// Sample from a known left-to-right PHMM, retrain, compare parameters.
    #[test]
    fn training_recovers_known_parameters() {
        let s = 3;
        // Offsets sum to zero, so the sample mean is an unbiased estimate of theta.
        let b_true = [[-0.06, -0.02, 0.02], [0.0, 0.04, 0.0], [0.06, -0.02, -0.02]];
        let sd = 0.002;
        let stay = 0.95;
        let mut rng = Rng::new(5);
        let mut data = Vec::new();
        let mut n_ex = 0;
        while n_ex < 100 {
            let theta = [
                rng.range(-0.2, 0.2),
                rng.range(-0.2, 0.2),
                rng.range(0.7, 0.9),
            ];
            let mut x = Vec::new();
            let mut state = 0;
            loop {
                // mu = I * theta + b
                x.push([0, 1, 2].map(|k| theta[k] + b_true[state][k] + rng.gauss(0.0, sd)));
                if !rng.bernoulli(stay) {
                    state += 1;
                    if state == s {
                        break;
                    }
                }
            }
            if x.len() >= 6 {
                data.push(x);
                n_ex += 1;
            }
        }
        let refs: Vec<&[[f64; 3]]> = data.iter().map(|v| v.as_slice()).collect();
        let opts = TrainOptions {
            states: s,
            ..Default::default()
        };
        let (m, report) = train(&refs, &opts).unwrap();
        assert_eq!(report.states_used, 3);
        // theta = the sample mean differs from the generating theta by the duration-weighted
        // mean of b (about a centimetre), so W and b are recovered only approximately.
        for j in 0..s {
            for r in 0..3 {
                for c in 0..3 {
                    let expect = if r == c { 1.0 } else { 0.0 };
                    assert!(
                        (m.w()[j][r][c] - expect).abs() < 0.2,
                        "W[{j}] = {:?}",
                        m.w()[j]
                    );
                }
            }
            // mu at the mean theta of a centred example vs truth
            let mu = m.means([0.0, 0.0, 0.8]);
            for k in 0..3 {
                let truth = [0.0, 0.0, 0.8][k] + b_true[j][k];
                assert!((mu[j][k] - truth).abs() < 0.02, "state {j} mu {:?}", mu[j]);
            }
            let a = m.transition()[j][j];
            if j + 1 < s {
                assert!((a - stay).abs() < 0.03, "a[{j}][{j}] = {a}");
            }
        }
    }

    #[test]
    fn short_examples_reduce_states_and_single_example_is_an_error() {
        let ex: Vec<Vec<[f64; 3]>> = (0..4)
            .map(|n| {
                (0..12)
                    .map(|t| [t as f64 * 0.01, n as f64 * 0.1, 0.8])
                    .collect()
            })
            .collect();
        let refs: Vec<&[[f64; 3]]> = ex.iter().map(|v| v.as_slice()).collect();
        let (m, rep) = train(&refs, &TrainOptions::default()).unwrap();
        assert_eq!(m.states(), 6);
        assert_eq!(rep.states_used, 6);
        assert_eq!(rep.warnings.len(), 1);
        assert!(m.log_likelihood(&ex[0]).is_finite());
        assert!(train(&refs[..1], &TrainOptions::default()).is_err());
        // Identical examples (zero spread of theta, zero variance) still give a valid model.
        let same = vec![refs[0]; 3];
        let (m, _) = train(&same, &TrainOptions::default()).unwrap();
        assert!(m.log_likelihood(&ex[0]).is_finite());
    }
}
