//! Rival likelihood ratio: a window is scored by the other tasks' models on the same samples.
//!
//! In mixed work most false alarms of an action lie inside other tasks' recordings (a milk pour
//! looks like a cereal pour to the cereal model's own threshold). The background model asks
//! "is this more the action than generic motion?"; the rival asks "is this more *this* action
//! than the best action of any other task?". Every PHMM is a density of the same samples given
//! the same theta (the window's mean position, Eq. 17), so `phmm_mean - rival_mean` is a
//! per-sample log-likelihood ratio between two explanations of the window, and the verifier
//! (`openworld`) weighs it as one feature.
//!
//! Cost: each distinct window of a pool is scored by every model of every other task (one
//! batched forward pass per model and piece of `PIECE` windows, so memory stays bounded), each
//! pass with a floor below which its value changes nothing (`best_of_groups`), the model
//! likeliest to be a window's best first, so the others meet a high floor
//! (docs/performance.md "Rivals where the verifier reads them").

use crate::backend::{Backend, EndStates, Window};
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::pool::{self, Features};
use crate::model::open::CLAMP;
use crate::model::ActionModel;

/// Distinct windows scored per batched forward pass.
const PIECE: usize = 1 << 14;

/// Per pool window (`pools[i]` of the caller's model i), the best PHMM mean log-likelihood on
/// the same samples of any model of the groups it asks (`asks(i, window, g)`, of `groups[g]`),
/// wherever that changes the verifier's feature; NaN for a window that asks none. `step` is
/// called after each group.
///
/// The verifier reads a rival only as `phmm_mean - rival`, clamped at `CLAMP`
/// (`openworld::features`), so a best at or below the window's level `phmm_mean - CLAMP`
/// gives the same feature as any other: it comes back -inf. Above its level a window's value
/// is the exact best. Each pass of a span has a floor, the lowest over the windows asking for
/// it of their level or their best so far, whichever is higher, and the CPU kernel stops a
/// pass once it has proved the pass cannot end above its floor
/// (`Backend::phmm_forward_above`): a model below the floor changes no window's value, so the
/// values do not depend on which passes stopped, nor where, nor on the order of the passes.
/// The order only decides how many stop: every model first on one span in `PILOT` (by start),
/// then on each other span its last pilot's best model, then the rest against floors that
/// are mostly already the span's best.
pub fn best_of_groups(
    backend: &dyn Backend,
    held: &pool::Held,
    pools: &[Vec<Features>],
    groups: &[Vec<&ActionModel>],
    asks: impl Fn(usize, &Features, usize) -> bool,
    step: &dyn Fn(),
) -> Result<Vec<Vec<f64>>> {
    // Every pool window, by span: (start, end, pool, index); a run of one span is a "run".
    let mut by_span: Vec<(usize, usize, usize, usize)> = pools
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            p.iter()
                .enumerate()
                .map(move |(k, f)| (f.start, f.end, i, k))
        })
        .collect();
    by_span.sort_unstable();
    let runs: Vec<&[(usize, usize, usize, usize)]> =
        by_span.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)).collect();
    // The runs `which` selects that group `g` is asked for, with the windows asking; built
    // per round and group, so one group's lists exist at a time.
    let asked = |g: usize, which: &dyn Fn(usize) -> bool| {
        let mut a = Asked {
            runs: Vec::new(),
            askers: Vec::new(),
            bounds: vec![0],
        };
        for (r, run) in runs.iter().enumerate().filter(|(r, _)| which(*r)) {
            let before = a.askers.len();
            a.askers.extend(
                run.iter()
                    .filter(|&&(_, _, i, k)| asks(i, &pools[i][k], g))
                    .map(|&(_, _, i, k)| (i, k)),
            );
            if a.askers.len() > before {
                a.runs.push(r);
                a.bounds.push(a.askers.len());
            }
        }
        a
    };
    let mut best: Vec<Vec<f64>> = pools.iter().map(|p| vec![f64::NAN; p.len()]).collect();
    // A window that asks is -inf until a pass beats that (NaN: it asks none).
    let asking = |a: &Asked, best: &mut Vec<Vec<f64>>| {
        for &(i, k) in &a.askers {
            best[i][k] = best[i][k].max(f64::NEG_INFINITY);
        }
    };
    // Per run, the model (group, index) with the best value so far: the pilot runs' winners
    // predict their neighbours'.
    let mut winner: Vec<Option<(f64, usize, usize)>> = vec![None; runs.len()];
    let (prefix, origin) = (held.prefix, held.origin());
    let pass = |a: &Asked,
                g: usize,
                m: usize,
                positions: &[usize],
                best: &mut Vec<Vec<f64>>,
                winner: &mut Vec<Option<(f64, usize, usize)>>|
     -> Result<()> {
        for piece in positions.chunks(PIECE) {
            let windows: Vec<Window> = piece
                .iter()
                .map(|&p| {
                    let (s, e) = (runs[a.runs[p]][0].0, runs[a.runs[p]][0].1);
                    Window {
                        end: EndStates::Tail,
                        model: 0,
                        start: s - origin,
                        len: e - s + 1,
                        theta: prefix.theta(s, e),
                    }
                })
                .collect();
            // Raw log-likelihood floors: the lowest of the askers' means, times the length.
            let floors: Vec<f64> = piece
                .iter()
                .zip(&windows)
                .map(|(&p, w)| {
                    let lowest = a.askers[a.bounds[p]..a.bounds[p + 1]]
                        .iter()
                        .map(|&(i, k)| level(&pools[i][k]).max(best[i][k]))
                        .fold(f64::INFINITY, f64::min);
                    lowest * w.len as f64
                })
                .collect();
            let ll =
                backend.phmm_forward_above(held.xyz, &[&groups[g][m].phmm], &windows, &floors)?;
            for ((&p, v), w) in piece.iter().zip(ll).zip(&windows) {
                let v = v / w.len as f64;
                for &(i, k) in &a.askers[a.bounds[p]..a.bounds[p + 1]] {
                    let b = &mut best[i][k];
                    *b = b.max(v);
                }
                let win = &mut winner[a.runs[p]];
                if v > f64::NEG_INFINITY && win.is_none_or(|(u, _, _)| v > u) {
                    *win = Some((v, g, m));
                }
            }
        }
        Ok(())
    };
    // The order of the passes changes no value (a pass stopped below its floor changes
    // nothing), only how many stop: first every model on the pilot runs (one in `PILOT`),
    // then each other run's predicted best (its last pilot's winner), so the remaining
    // passes meet floors near their best.
    let pilot = |r: usize| r.is_multiple_of(PILOT);
    for (g, group) in groups.iter().enumerate() {
        let a = asked(g, &pilot);
        asking(&a, &mut best);
        let all: Vec<usize> = (0..a.runs.len()).collect();
        for m in 0..group.len() {
            pass(&a, g, m, &all, &mut best, &mut winner)?;
        }
    }
    let mut predicted: Vec<Option<(usize, usize)>> = vec![None; runs.len()];
    let mut last = None;
    for (r, pred) in predicted.iter_mut().enumerate() {
        if pilot(r) {
            last = winner[r].map(|(_, g, m)| (g, m));
        } else {
            *pred = last;
        }
    }
    for (g, group) in groups.iter().enumerate() {
        let a = asked(g, &|r| predicted[r].is_some_and(|(h, _)| h == g));
        for m in 0..group.len() {
            let positions: Vec<usize> = (0..a.runs.len())
                .filter(|&p| predicted[a.runs[p]] == Some((g, m)))
                .collect();
            pass(&a, g, m, &positions, &mut best, &mut winner)?;
        }
    }
    for (g, group) in groups.iter().enumerate() {
        let a = asked(g, &|r| !pilot(r));
        asking(&a, &mut best);
        for m in 0..group.len() {
            let positions: Vec<usize> = (0..a.runs.len())
                .filter(|&p| predicted[a.runs[p]] != Some((g, m)))
                .collect();
            pass(&a, g, m, &positions, &mut best, &mut winner)?;
        }
        step();
    }
    for (p, b) in pools.iter().zip(&mut best) {
        for (f, v) in p.iter().zip(b.iter_mut()) {
            if *v <= level(f) {
                *v = f64::NEG_INFINITY;
            }
        }
    }
    Ok(best)
}

/// One run in `PILOT` (of the distinct spans, by start) is scored by every model first.
const PILOT: usize = 8;

/// The runs (distinct spans) one group is asked for, and the windows asking each:
/// `askers[bounds[p]..bounds[p + 1]]` ask for `runs[p]`.
struct Asked {
    runs: Vec<usize>,
    askers: Vec<(usize, usize)>,
    bounds: Vec<usize>,
}

/// The rival level at or below which window `f`'s verifier feature is the same
/// (`phmm_mean - rival >= CLAMP`); -inf where there is none (a -inf or NaN mean).
fn level(f: &Features) -> f64 {
    let v = f.phmm_mean - CLAMP;
    if v.is_nan() {
        f64::NEG_INFINITY
    } else {
        v
    }
}

/// The task names of `models`, in first-seen order.
pub fn tasks(models: &[&ActionModel]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for m in models {
        if !out.contains(&m.task) {
            out.push(m.task.clone());
        }
    }
    out
}

/// Per pool window of `models[i]`: the best mean log-likelihood of any loaded model of another
/// task on the same samples (NaN when only one task is loaded).
pub fn best_rival(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    pools: &[Vec<Features>],
) -> Result<Vec<Vec<f64>>> {
    let prefix = pool::Prefix::new(rec);
    best_rival_held(backend, &pool::Held::all(rec, &prefix), models, pools)
}

/// `best_rival` over the samples an observation holds (`pool::Held`: a stream's).
pub fn best_rival_held(
    backend: &dyn Backend,
    held: &pool::Held,
    models: &[&ActionModel],
    pools: &[Vec<Features>],
) -> Result<Vec<Vec<f64>>> {
    let names = tasks(models);
    let groups: Vec<Vec<&ActionModel>> = names
        .iter()
        .map(|t| models.iter().copied().filter(|m| &m.task == t).collect())
        .collect();
    best_of_groups(
        backend,
        held,
        pools,
        &groups,
        |i, _, g| models[i].task != names[g],
        &|| {},
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::data::dataset::{NamedRecording, Task};

    fn task(name: &str) -> Task {
        let recordings = crate::data::synth::generate(5)
            .into_iter()
            .filter(|r| r.task == name)
            .take(4)
            .map(|r| NamedRecording {
                name: r.name,
                path: "x".into(),
                rec: r.rec,
            })
            .collect();
        Task {
            name: name.into(),
            recordings,
        }
    }

    fn train(t: &Task, action: &str) -> ActionModel {
        let cfg = crate::train::TrainConfig {
            phmm_states: 6,
            ..Default::default()
        };
        crate::train::train_action(t, action, &[0, 1, 2, 3], &cfg)
            .unwrap()
            .0
    }

    /// Every window's rival against brute force (each other task's model scored on the
    /// window alone): the exact best where it is above the window's level, -inf at or below
    /// it, NaN with no other task; so the verifier's rival feature is brute force's, exactly.
    /// Random spans, some shared between models, over three tasks, a third of the windows
    /// with their own means raised; both cases occur.
    #[test]
    fn the_rival_is_the_best_other_task_model_wherever_the_verifier_reads_it() {
        use crate::extract::openworld::features;
        use crate::rng::Rng;
        let (milk, cereal, peg) = (
            task("milk_pouring"),
            task("cereal_pouring"),
            task("peg_in_hole"),
        );
        let models = [
            train(&milk, "grasp"),
            train(&milk, "pour"),
            train(&cereal, "grasp"),
            train(&peg, "grasp"),
        ];
        let refs: Vec<&ActionModel> = models.iter().collect();
        let rec = milk.recordings[0].rec.clone();
        let mut rng = Rng::new(3);
        let t = rec.len();
        let mut shared = Vec::new();
        let wins: Vec<Vec<(usize, usize)>> = (0..refs.len())
            .map(|_| {
                (0..60)
                    .map(|k| {
                        if k % 5 == 0 && !shared.is_empty() {
                            return shared[rng.below(shared.len() as u64) as usize];
                        }
                        let len = 5 + rng.below(120) as usize;
                        let a = rng.below((t - len) as u64) as usize;
                        shared.push((a, a + len - 1));
                        (a, a + len - 1)
                    })
                    .collect()
            })
            .collect();
        let mut pools = pool::score_windows(&Cpu, &rec, &refs, &wins).unwrap();
        // Raise a third of the windows' own means, as a window its model explains far better
        // than any rival: their levels rise above every rival (and differ between the models
        // sharing a span).
        for p in &mut pools {
            for f in p.iter_mut().step_by(3) {
                f.phmm_mean += 100.0;
            }
        }
        let r = best_rival(&Cpu, &rec, &refs, &pools).unwrap();
        let (mut exact, mut below) = (0, 0);
        for (i, p) in pools.iter().enumerate() {
            for (k, f) in p.iter().enumerate() {
                let mut want = f64::NAN;
                for m in refs.iter().filter(|m| m.task != refs[i].task) {
                    let s = pool::score_windows(&Cpu, &rec, &[m], &[vec![(f.start, f.end)]])
                        .unwrap()[0][0]
                        .phmm_mean;
                    if want.is_nan() || s > want {
                        want = s;
                    }
                }
                let got = r[i][k];
                if want > level(f) {
                    assert_eq!(got.to_bits(), want.to_bits(), "model {i} window {k}");
                    exact += 1;
                } else {
                    assert_eq!(got, f64::NEG_INFINITY, "model {i} window {k}: {want}");
                    below += 1;
                }
                let (a, b) = (
                    features(refs[i], f, 0.0, None, got),
                    features(refs[i], f, 0.0, None, want),
                );
                assert_eq!(a, b, "model {i} window {k}: the verifier's features differ");
            }
        }
        assert!(
            exact > 20 && below > 20,
            "{exact} exact, {below} below: a weak test"
        );
        let one = best_rival(&Cpu, &rec, &refs[..2], &pools[..2]).unwrap();
        assert!(
            one.iter().flatten().all(|v| v.is_nan()),
            "one task: no rival"
        );
    }
}
