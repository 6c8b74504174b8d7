//! Open-world calibration with negatives, on the training recordings only.
//!
//! The training recordings of every task go end to end into one seeded mixed observation
//! (`data::mixed`), and every model gets a pool over all of it that it has not been trained
//! on: inside its own task's recordings, the pool of the cross-validation fold that held the
//! recording out (`calibrate::CvPools`, pooled as extraction pools: PSM, grid, refinement,
//! retention); elsewhere, the final model's pool (it never saw the other tasks' recordings).
//! On that observation, with its `task/action` truth,
//! - each action's background model is fitted on its non-action samples (`background`);
//! - its verifier on its candidates: true occurrences against unlabelled spans, other actions
//!   and other tasks' work (`openworld::fit`), so the acceptance level sees the mix an
//!   observation of all the tasks' work has;
//! - each window's rival (`rivals`): the best other task's model on the same samples; inside a
//!   task's own recordings that task's fold model which held the recording out, as for pools;
//! - the joint decoder's grammar: the successors seen in each task's training recordings, and
//!   the switch cost, jump cost, chain bonus, gap cost and the pool retention it decodes
//!   (windows kept per block, `JOINT_KEEPS`) chosen together from a small grid by the F1 of
//!   joint decoding over the whole observation. The pools are retained once at the widest keep and narrowed
//!   (`pool::narrow`), so the verifier's pools are those of the per-recording keep.

use crate::backend::Backend;
use crate::data::dataset::Task;
use crate::data::mixed;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::background;
use crate::extract::calibrate::CvPools;
use crate::extract::combine::HIT_IOU;
use crate::extract::norm::FeatureNorm;
use crate::extract::openworld::{self, Evidence, Example, GridDecoder, JointDecoder, OpenWorld};
use crate::extract::pool::{self, combined, Features, PoolConfig, KEEP_PER_BLOCK};
use crate::extract::rivals;
use crate::extract::select;
use crate::metrics::{count_hits, Scored};
use crate::model::ActionModel;
use crate::params::{Checked, ParamGuard};
use crate::train::GrammarSearch;
use rayon::prelude::*;

/// One task's training side: its recordings, training split, final models and CV pools.
pub struct TaskTraining<'a> {
    /// The task, with its recordings.
    pub task: &'a Task,
    /// Indices of its training recordings in `task`.
    pub train: &'a [usize],
    /// Its final models, calibrated (`calibrate`).
    pub models: &'a [ActionModel],
    /// Their cross-validation's held-out pools: the positives' candidates.
    pub cv: &'a CvPools,
}

/// Per task and model: the open-world calibration with the background model, and the same
/// verifier fitted without it (for the evaluation's side-by-side).
pub type Fitted = Vec<Vec<[OpenWorld; 2]>>;

/// Task-switch costs tried for joint decoding (in verifier log-odds).
pub(crate) const SWITCH_COSTS: [f64; 7] = [0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0];

/// Extra costs of any other transition tried (None: not allowed), in verifier log-odds.
pub(crate) const JUMP_COSTS: [Option<f64>; 5] = [None, Some(0.0), Some(1.0), Some(2.0), Some(4.0)];

/// Chain bonuses tried, in verifier log-odds per in-task transition.
pub(crate) const CHAIN_BONUSES: [f64; 6] = [0.0, 1.0, 2.0, 3.0, 4.0, 6.0];

/// Gap costs tried, in verifier log-odds per second between an action and the next one of
/// its chain (0 first: gaps free, so it wins ties).
pub(crate) const GAP_COSTS: [f64; 7] = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0];

/// Windows per block retained for joint decoding, tried with every grammar (the per-recording
/// keep first, so it wins ties). Each retained window costs a rival scoring in extraction,
/// so the grid stops at 4 x the per-recording keep.
pub const JOINT_KEEPS: [usize; 5] = [KEEP_PER_BLOCK, 16, 32, 128, 256];

/// Steps [`calibrate`] reports to its progress hook for tasks of `train_sizes` training
/// recordings: the training observation's pool, each held-out recording's pool, each task's
/// rival groups (final models and each fold's), each joint keep of the grammar search, and the
/// confidence fit. Known before training, so a caller can show one bar for all its work.
pub fn steps(train_sizes: &[usize]) -> u64 {
    let per_task: usize = train_sizes
        .iter()
        .map(|&n| n + 1 + crate::extract::calibrate::FOLDS.min(n))
        .sum();
    (1 + per_task + JOINT_KEEPS.len() + 1) as u64
}

/// Fit every model's open-world calibration. `seed` orders the training observation;
/// `grammar_search` is how the joint grammar is searched (`TrainConfig::grammar_search`).
/// `progress` counts [`steps`].
pub fn calibrate(
    backend: &dyn Backend,
    tasks: &[TaskTraining],
    pool_cfg: &Checked<PoolConfig>,
    grammar_search: GrammarSearch,
    seed: u64,
    progress: &crate::progress::Progress,
) -> Result<Fitted> {
    let total = steps(&tasks.iter().map(|t| t.train.len()).collect::<Vec<_>>());
    let done = std::sync::atomic::AtomicU64::new(0);
    let step = || {
        let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        progress.report(d.min(total), total);
    };
    progress.report(0, total);
    let parts: Vec<(&str, usize, &Recording)> = tasks
        .iter()
        .flat_map(|t| {
            t.train
                .iter()
                .map(move |&r| (t.task.name.as_str(), r, t.cv.recording(t.task, r)))
        })
        .collect();
    let (obs, placed) = mixed::build(&parts, 1, seed)?;
    let refs: Vec<&ActionModel> = tasks.iter().flat_map(|t| t.models.iter()).collect();
    let weights: Vec<_> = refs.iter().map(|m| select::weights(m)).collect();
    // Pooled once at the widest keep tried; every other keep is narrowed from it (exact).
    let widest = JOINT_KEEPS
        .into_iter()
        .fold(pool_cfg.keep_per_block, usize::max);
    let wide_cfg = PoolConfig {
        keep_per_block: widest,
        ..(**pool_cfg).clone()
    }
    .check()?;
    // Inside its own task's recordings, each model's pool is the held-out fold's: (task,
    // index in its cross-validation, place in the observation), the parts `assemble` replaces.
    let own: Vec<(usize, usize, (usize, usize))> = tasks
        .iter()
        .enumerate()
        .flat_map(|(ti, t)| {
            let placed = &placed;
            t.cv.recordings
                .iter()
                .enumerate()
                .filter_map(move |(k, &r)| {
                    let part = placed
                        .iter()
                        .find(|p| p.task == t.task.name && p.recording == r)?;
                    Some((ti, k, (part.start, part.end)))
                })
        })
        .collect();
    // A block of starts wholly inside a part of the model's own task holds only windows
    // `assemble` drops (each overlaps the part), so the global pool does not score it.
    let task_of: Vec<usize> = tasks
        .iter()
        .enumerate()
        .flat_map(|(ti, t)| std::iter::repeat_n(ti, t.models.len()))
        .collect();
    let block = wide_cfg.block_starts;
    let replaced = |g: usize, b: usize| {
        let (lo, hi) = (b * block, (b + 1) * block - 1);
        own.iter()
            .any(|&(ti, _, (a, z))| ti == task_of[g] && a <= lo && hi <= z)
    };
    let global = pool::pool_except(backend, &obs, &refs, &weights, &wide_cfg, &replaced)?;
    step();
    let mut held: Vec<Held> = Vec::new();
    let mut first = 0;
    for (ti, t) in tasks.iter().enumerate() {
        let w: Vec<_> = t.models.iter().map(select::weights).collect();
        for &(_, k, part) in own.iter().filter(|o| o.0 == ti) {
            let r = t.cv.recordings[k];
            let fold: Vec<&ActionModel> = t.cv.fold_models[t.cv.folds[k]].iter().collect();
            // The cross-validation pooled this recording coarse with these models.
            let coarse: Vec<Vec<Features>> =
                t.cv.samples.iter().map(|s| s[k].pool.clone()).collect();
            let rec = t.cv.recording(t.task, r);
            let pools = pool::pool_of_coarse(backend, rec, &fold, &w, &wide_cfg, &coarse)?;
            step();
            held.push(Held {
                first,
                part,
                models: fold,
                pools,
            });
        }
        first += t.models.len();
    }
    let at_keep = |keep: usize| assemble(&global, &held, &refs, &wide_cfg, keep);
    let wide_pools = at_keep(widest)?;
    let pools = at_keep(pool_cfg.keep_per_block)?;
    let rivals = rivals_of(backend, &obs, &placed, tasks, &wide_pools, &step)?;
    let mut evidence = Evidence::new(&obs, &wide_pools, &rivals);
    // `TrainConfig::score_norm`: every feature normalised over the model's candidates in the
    // training observation (`norm`), as extraction normalises over the observation's.
    let score_norm = tasks.iter().any(|t| t.cv.score_norm);
    let scorer = evidence.scorer();
    let mut fitted: Vec<[OpenWorld; 2]> = Vec::new();
    for (g, m) in refs.iter().enumerate() {
        let label = mixed::label(&m.task, &m.action);
        let typical = m.duration.log_mean.exp().round() as usize;
        let bg = background::fit(&[(&obs, Some(label.as_str()))], typical.max(m.min_len));
        let w = weights[g];
        let truth = obs.runs_of(&label);
        let cands = openworld::candidates(&pools[g], m);
        let mut examples: Vec<Example> = openworld::label(&cands, &truth, |f| {
            let b = bg
                .as_ref()
                .map(|b| scorer.mean_log_likelihood(b, f.start, f.end));
            openworld::features(m, f, combined(&w, f, m), b, evidence.rival(g, f))
        });
        if score_norm {
            // The candidates' own features: what `openworld::feature_norms` takes.
            let rows: Vec<_> = examples.iter().map(|e| e.x).collect();
            let n = FeatureNorm::of(&rows);
            for e in &mut examples {
                e.x = n
                    .apply(&e.x)
                    .map(|v| v.clamp(-openworld::CLAMP, openworld::CLAMP));
            }
        }
        let mut pair = [
            openworld::fit(&examples, truth.len(), bg.clone(), true),
            openworld::fit(&examples, truth.len(), bg, false),
        ];
        pair.iter_mut().for_each(|o| o.score_norm = score_norm);
        fitted.push(pair);
    }
    if score_norm {
        let open: Vec<&OpenWorld> = fitted.iter().map(|f| &f[0]).collect();
        let norms = openworld::feature_norms(&evidence, &pools, &refs, &open);
        evidence.set_norms(norms);
    }
    // The grammar: the successors seen in training, then the costs and keep of the best
    // joint-decoding F1 over the training observation (`choose_grammar`).
    let sizes: Vec<usize> = tasks.iter().map(|t| t.models.len()).collect();
    let chunk = pool_cfg.block_starts.max(1) * pool_cfg.chunk_blocks.max(1);
    // Models are numbered task after task, as `refs`.
    let mut fits = fitted.iter_mut();
    for t in tasks {
        let actions: Vec<&str> = t.models.iter().map(|m| m.action.as_str()).collect();
        for (m, f) in t.models.iter().zip(fits.by_ref()) {
            let recs = t.train.iter().map(|&r| &t.task.recordings[r].rec);
            let next = successors(recs, &actions, &m.action);
            f.iter_mut().for_each(|o| o.next = next.clone());
        }
    }
    let best = {
        let open: Vec<&OpenWorld> = fitted.iter().map(|f| &f[0]).collect();
        choose_grammar(
            grammar_search,
            &obs,
            &evidence,
            &at_keep,
            &refs,
            &open,
            &sizes,
            chunk,
            &step,
        )?
    };
    for f in fitted.iter_mut() {
        for o in f.iter_mut() {
            (o.switch_cost, o.jump_cost, o.chain_bonus, o.gap_cost) = best.0;
            o.joint_keep = best.1;
        }
        f[0].joint_train_f1 = best.2;
    }
    // The confidence of a decoded window: Platt scaling of its verifier margin against
    // whether it is a true occurrence, over the joint decoding of the training observation
    // with the chosen grammar (one fit for all models: the margins share one scale).
    let platt = {
        let open: Vec<&OpenWorld> = fitted.iter().map(|f| &f[0]).collect();
        let verified = openworld::verify_pools(&evidence, &at_keep(best.1)?, &refs, &open);
        let (switch, jump, bonus, gap) = best.0;
        let grammar = openworld::grammar(
            switch,
            jump,
            bonus,
            gap,
            openworld::seconds_per_sample(&obs),
        );
        let mut d = JointDecoder::new(obs.len(), &refs, &open, &sizes, grammar);
        let dets = openworld::decode_verified(&mut d, &verified, chunk);
        openworld::fit_platt(&labelled(&obs, &refs, &dets))
    };
    for f in fitted.iter_mut() {
        f[0].confidence = Some(platt);
    }
    progress.report(total, total);
    let mut out = Vec::new();
    let mut it = fitted.into_iter();
    for t in tasks {
        out.push(it.by_ref().take(t.models.len()).collect());
    }
    Ok(out)
}

/// A grammar of joint decoding: switch cost, jump cost, chain bonus, gap cost per second.
type Costs = (f64, Option<f64>, f64, f64);

/// A grammar of the grid as indices into `SWITCH_COSTS`, `JUMP_COSTS`, `CHAIN_BONUSES`,
/// `GAP_COSTS` (0 everywhere: the simplest grammar).
type Point = [usize; 4];

/// Each cost grid's size, in `Point`'s order.
const AXES: Point = [
    SWITCH_COSTS.len(),
    JUMP_COSTS.len(),
    CHAIN_BONUSES.len(),
    GAP_COSTS.len(),
];

fn costs(p: Point) -> Costs {
    (
        SWITCH_COSTS[p[0]],
        JUMP_COSTS[p[1]],
        CHAIN_BONUSES[p[2]],
        GAP_COSTS[p[3]],
    )
}

/// The best (point, keep index, F1) of the grid over `keeps` keeps, searched as `how` says;
/// ties go to the earlier keep, then to the earlier point in the full grid's order (gap,
/// bonus, jump, switch, the switch cost fastest). `at_keep(k)` prepares keep k once (the
/// keeps are visited in order, each once); `f1(&prepared, points)` gives each point's F1 there;
/// `step` is called after each keep.
fn search_grid<E>(
    how: GrammarSearch,
    keeps: usize,
    mut at_keep: impl FnMut(usize) -> Result<E>,
    f1: impl Fn(&E, &[Point]) -> Vec<f64>,
    step: &dyn Fn(),
) -> Result<(Point, usize, f64)> {
    let mut best: (Point, usize, f64) = ([0; 4], 0, -1.0);
    let full: Vec<Point> = (0..AXES[3])
        .flat_map(|g| {
            (0..AXES[2]).flat_map(move |b| {
                (0..AXES[1]).flat_map(move |j| (0..AXES[0]).map(move |s| [s, j, b, g]))
            })
        })
        .collect();
    for k in 0..keeps {
        let e = at_keep(k)?;
        let (p, f) = match how {
            GrammarSearch::Full => {
                let mut here = ([0; 4], -1.0);
                for (&p, f) in full.iter().zip(f1(&e, &full)) {
                    if f > here.1 {
                        here = (p, f);
                    }
                }
                here
            }
            GrammarSearch::Ascent => ascend(|ps| f1(&e, ps)),
        };
        if f > best.2 {
            best = (p, k, f);
        }
        step();
    }
    Ok(best)
}

/// The ascent's pair move (`Point` indices changed together): the switch cost and the chain
/// bonus jointly (7 x 6 = 42 grammars). On the training observations a higher switch cost
/// pays only with a higher bonus, so neither alone improves where the single costs stall
/// (docs/performance.md).
const ASCENT_PAIR: [usize; 2] = [0, 2];

/// The points a move over `axes` reaches from `from` (itself included), in the full grid's
/// order (the lowest axis fastest).
fn move_points(from: Point, axes: &[usize]) -> Vec<Point> {
    let n: usize = axes.iter().map(|&a| AXES[a]).product();
    (0..n)
        .map(|mut i| {
            let mut p = from;
            for &a in axes {
                p[a] = i % AXES[a];
                i /= AXES[a];
            }
            p
        })
        .collect()
}

/// A point's place in the full grid's order (gap, bonus, jump, switch, the switch cost
/// fastest): the earlier point wins ties there.
fn grid_order(p: Point) -> usize {
    ((p[3] * AXES[2] + p[2]) * AXES[1] + p[1]) * AXES[0] + p[0]
}

/// Ascent over the grid from the simplest grammar (`GrammarSearch::Ascent`): coordinate
/// ascent (each cost's values with the others fixed: switch, jump, bonus, gap, rounds until
/// one moves nothing), then the (switch, bonus) pair (`ASCENT_PAIR`); where the pair moves,
/// coordinate ascent again, else the end. One call of `f1` per move, each point's F1 asked
/// once; a move only to a strictly better point (the first best in the full grid's order),
/// so F1 rises with every move, it ends, and never below the start's. Of the points asked
/// with the best F1 the earliest in the full grid's order is returned, so where the full
/// grid's best is among them the answer is the full search's.
fn ascend(f1: impl Fn(&[Point]) -> Vec<f64>) -> (Point, f64) {
    let mut seen: std::collections::HashMap<Point, f64> = std::collections::HashMap::new();
    let mut cur: Point = [0; 4];
    let mut cur_f = f1(&[cur])[0];
    seen.insert(cur, cur_f);
    let mut step = |axes: &[usize], cur: &mut Point, cur_f: &mut f64| -> bool {
        let reach = move_points(*cur, axes);
        let new: Vec<Point> = reach
            .iter()
            .copied()
            .filter(|p| !seen.contains_key(p))
            .collect();
        if !new.is_empty() {
            seen.extend(new.iter().copied().zip(f1(&new)));
        }
        let mut moved = false;
        for p in &reach {
            if seen[p] > *cur_f {
                (*cur, *cur_f) = (*p, seen[p]);
                moved = true;
            }
        }
        moved
    };
    loop {
        loop {
            let mut moved = false;
            for axis in 0..4 {
                moved |= step(&[axis], &mut cur, &mut cur_f);
            }
            if !moved {
                break;
            }
        }
        if !step(&ASCENT_PAIR, &mut cur, &mut cur_f) {
            break;
        }
    }
    let first = seen
        .iter()
        .filter(|&(_, &f)| f == cur_f)
        .map(|(&p, _)| p)
        .min_by_key(|&p| grid_order(p))
        .unwrap_or(cur);
    (first, cur_f)
}

/// The grammar and joint keep with the best joint-decoding F1 over the training observation
/// (the simplest grammar and the per-recording keep first, so they win ties), and that F1,
/// searched as `how` says (`search_grid`). `pools_at(keep)` gives every model's pool at a
/// keep; `step` is called after each keep.
#[allow(clippy::too_many_arguments)]
fn choose_grammar(
    how: GrammarSearch,
    obs: &Recording,
    evidence: &Evidence,
    pools_at: &dyn Fn(usize) -> Result<Vec<Vec<Features>>>,
    refs: &[&ActionModel],
    open: &[&OpenWorld],
    sizes: &[usize],
    chunk: usize,
    step: &dyn Fn(),
) -> Result<(Costs, usize, f64)> {
    let dt = openworld::seconds_per_sample(obs);
    let truth: Vec<_> = refs
        .iter()
        .map(|m| crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action)))
        .collect();
    // The verifier does not depend on the grammar: each window verified once per keep and
    // sorted for decoding once, then every grammar decodes the same windows (in parallel,
    // each worker reusing one decoder's memory).
    let at_keep = |k: usize| -> Result<openworld::SortedVerified> {
        let verified = openworld::verify_pools(evidence, &pools_at(JOINT_KEEPS[k])?, refs, open);
        Ok(openworld::sort_verified(obs.len(), &verified, chunk))
    };
    let f1 = |sorted: &openworld::SortedVerified, points: &[Point]| -> Vec<f64> {
        points
            .par_iter()
            .map_init(
                || GridDecoder::new(obs.len(), refs, open, sizes),
                |d, &p| {
                    let (switch, jump, bonus, gap) = costs(p);
                    let grammar = openworld::grammar(switch, jump, bonus, gap, dt);
                    joint_f1(&truth, &d.decode(grammar, sorted))
                },
            )
            .collect()
    };
    let (p, k, f) = search_grid(how, JOINT_KEEPS.len(), at_keep, f1, step)?;
    Ok((costs(p), JOINT_KEEPS[k], f))
}

/// Joint decoding's F1 over the training observation's `task/action` truth (`truth[g]` for
/// model g, IoU >= HIT_IOU).
fn joint_f1(truth: &[Vec<(usize, usize)>], dets: &[openworld::Verified]) -> f64 {
    let (mut h, mut fa, mut mi) = (0, 0, 0);
    for (g, truth) in truth.iter().enumerate() {
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.model == g)
            .map(|d| Scored {
                start: d.features.start,
                end: d.features.end,
                score: d.margin,
            })
            .collect();
        let (a, b, c) = count_hits(&mine, truth, HIT_IOU);
        (h, fa, mi) = (h + a, fa + b, mi + c);
    }
    2.0 * h as f64 / (2 * h + fa + mi).max(1) as f64
}

/// Each detection's margin and whether it is a hit (same model's `task/action` truth, one to
/// one, IoU >= HIT_IOU).
pub fn labelled(
    obs: &Recording,
    refs: &[&ActionModel],
    dets: &[openworld::Verified],
) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for (g, m) in refs.iter().enumerate() {
        let truth = crate::metrics::truth_runs(obs, &mixed::label(&m.task, &m.action));
        let mine: Vec<Scored> = dets
            .iter()
            .filter(|d| d.model == g)
            .map(|d| Scored {
                start: d.features.start,
                end: d.features.end,
                score: d.margin,
            })
            .collect();
        let hits = crate::metrics::hit_flags(&mine, &truth, HIT_IOU);
        out.extend(mine.iter().zip(hits).map(|(d, h)| (d.score, h)));
    }
    out
}

/// One task's recording inside the training observation, pooled with the cross-validation
/// fold that held it out: models `first..` of the observation's numbering.
struct Held<'a> {
    first: usize,
    part: (usize, usize),
    models: Vec<&'a ActionModel>,
    pools: Vec<Vec<Features>>,
}

/// Every model's pool over the training observation at `keep` per block: the final model's
/// pool, but inside its own task's recordings the held-out fold's, each narrowed from the
/// pools retained at `cfg`'s (wider) keep in its own recording's blocks, as they were pooled.
fn assemble(
    global: &[Vec<Features>],
    held: &[Held],
    refs: &[&ActionModel],
    cfg: &Checked<PoolConfig>,
    keep: usize,
) -> Result<Vec<Vec<Features>>> {
    let mut pools: Vec<Vec<Features>> = global
        .iter()
        .zip(refs)
        .map(|(p, m)| pool::narrow(p, &select::weights(m), m, cfg, keep))
        .collect::<Result<_>>()?;
    for h in held {
        let (lo, hi) = h.part;
        for (i, (p, m)) in h.pools.iter().zip(&h.models).enumerate() {
            // The final model's weights: the fold's pools were retained with them.
            let w = select::weights(refs[h.first + i]);
            let g = &mut pools[h.first + i];
            g.retain(|f| f.end < lo || f.start > hi);
            g.extend(
                pool::narrow(p, &w, m, cfg, keep)?
                    .into_iter()
                    .map(|f| Features {
                        start: f.start + lo,
                        end: f.end + lo,
                        ..f
                    }),
            );
        }
    }
    pools
        .iter_mut()
        .for_each(|p| p.sort_by_key(|f| (f.start, f.end)));
    Ok(pools)
}

/// Per pool window, the best rival over the training observation: every other task's models,
/// but inside a task's own recordings that task's fold models which held the recording out
/// (its final models were trained on it, and would make rivals look stronger than they are
/// on new recordings). A window belongs to the recording holding its middle sample. `step`
/// is called after each group of rivals.
fn rivals_of(
    backend: &dyn Backend,
    obs: &Recording,
    placed: &[mixed::Part],
    tasks: &[TaskTraining],
    pools: &[Vec<Features>],
    step: &dyn Fn(),
) -> Result<Vec<Vec<f64>>> {
    let owner: Vec<usize> = tasks
        .iter()
        .enumerate()
        .flat_map(|(ti, t)| std::iter::repeat_n(ti, t.models.len()))
        .collect();
    // (start, end, fold) of each task's recordings in the observation, by start.
    let parts: Vec<Vec<(usize, usize, usize)>> = tasks
        .iter()
        .map(|t| {
            let mut parts: Vec<(usize, usize, usize)> = placed
                .iter()
                .filter(|p| p.task == t.task.name)
                .filter_map(|p| {
                    let k = t.cv.recordings.iter().position(|&r| r == p.recording)?;
                    Some((p.start, p.end, t.cv.folds[k]))
                })
                .collect();
            parts.sort_unstable();
            parts
        })
        .collect();
    let fold_of = |ti: usize, f: &Features| -> Option<usize> {
        let parts = &parts[ti];
        let mid = (f.start + f.end) / 2;
        let k = parts.partition_point(|p| p.0 <= mid).checked_sub(1)?;
        (parts[k].1 >= mid).then_some(parts[k].2)
    };
    // Per task, its final models (None) and then each fold's models (Some(fold)).
    let mut groups: Vec<Vec<&ActionModel>> = Vec::new();
    let mut whose: Vec<(usize, Option<usize>)> = Vec::new();
    for (ti, t) in tasks.iter().enumerate() {
        groups.push(t.models.iter().collect());
        whose.push((ti, None));
        for (fold, models) in t.cv.fold_models.iter().enumerate() {
            groups.push(models.iter().collect());
            whose.push((ti, Some(fold)));
        }
    }
    let prefix = pool::Prefix::new(obs);
    rivals::best_of_groups(
        backend,
        &pool::Held::all(obs, &prefix),
        pools,
        &groups,
        |i, f, g| {
            let (ti, fold) = whose[g];
            owner[i] != ti && fold_of(ti, f) == fold
        },
        step,
    )
}

/// The actions of `actions` seen directly after `action` in `recordings` (the next labelled
/// run in time; `action` itself when it is performed twice in a row), sorted.
fn successors<'r>(
    recordings: impl Iterator<Item = &'r Recording>,
    actions: &[&str],
    action: &str,
) -> Vec<String> {
    let mut next: Vec<String> = Vec::new();
    for rec in recordings {
        let mut runs: Vec<(usize, &str)> = actions
            .iter()
            .flat_map(|&a| rec.runs_of(a).into_iter().map(move |run| (run.start, a)))
            .collect();
        runs.sort_unstable();
        for w in runs.windows(2) {
            if w[0].1 == action && !next.iter().any(|n| n == w[1].1) {
                next.push(w[1].1.to_string());
            }
        }
    }
    next.sort();
    next
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    const GRID: usize =
        SWITCH_COSTS.len() * JUMP_COSTS.len() * CHAIN_BONUSES.len() * GAP_COSTS.len();

    /// A point's place in a table of F1 per keep and grammar.
    fn cell(k: usize, p: Point) -> usize {
        k * GRID + grid_order(p)
    }

    /// `search_grid` over a table of F1 (`cell`); also the (keep, point) pairs asked, in order.
    fn search_table(
        how: GrammarSearch,
        table: &[f64],
    ) -> ((Point, usize, f64), Vec<(usize, Point)>) {
        let asked = std::cell::RefCell::new(Vec::new());
        let keeps = table.len() / GRID;
        let best = search_grid(
            how,
            keeps,
            Ok,
            |&k, ps| {
                asked.borrow_mut().extend(ps.iter().map(|&p| (k, p)));
                ps.iter().map(|&p| table[cell(k, p)]).collect()
            },
            &|| {},
        )
        .unwrap();
        (best, asked.into_inner())
    }

    /// `choose_grammar`'s loop before `GrammarSearch` (the product of the grids built from
    /// their values, keep after keep, the first strictly better point kept), over a table.
    fn full_product_reference(table: &[f64]) -> (Costs, usize, f64) {
        let index = |c: Costs| -> Point {
            [
                SWITCH_COSTS.iter().position(|&v| v == c.0).unwrap(),
                JUMP_COSTS.iter().position(|&v| v == c.1).unwrap(),
                CHAIN_BONUSES.iter().position(|&v| v == c.2).unwrap(),
                GAP_COSTS.iter().position(|&v| v == c.3).unwrap(),
            ]
        };
        let mut best: (Costs, usize, f64) = ((0.0, None, 0.0, 0.0), KEEP_PER_BLOCK, -1.0);
        let grid: Vec<Costs> = GAP_COSTS
            .into_iter()
            .flat_map(|gap| {
                CHAIN_BONUSES.into_iter().flat_map(move |bonus| {
                    JUMP_COSTS
                        .into_iter()
                        .flat_map(move |jump| SWITCH_COSTS.map(|switch| (switch, jump, bonus, gap)))
                })
            })
            .collect();
        for (k, keep) in JOINT_KEEPS.into_iter().enumerate() {
            for &g in &grid {
                let f1 = table[cell(k, index(g))];
                if f1 > best.2 {
                    best = (g, keep, f1);
                }
            }
        }
        best
    }

    /// A table of F1 in steps of 1/levels (few levels: many ties).
    fn random_table(rng: &mut Rng, levels: u64) -> Vec<f64> {
        (0..JOINT_KEEPS.len() * GRID)
            .map(|_| rng.below(levels + 1) as f64 / levels as f64)
            .collect()
    }

    /// The full search is the loop it replaced: the same grammar, keep and F1, ties included
    /// (few F1 levels, a flat table).
    #[test]
    fn full_grammar_search_equals_the_product_loop() {
        let mut rng = Rng::new(11);
        let mut tables: Vec<Vec<f64>> = [2, 3, 10, 1000]
            .into_iter()
            .flat_map(|l| (0..5).map(move |_| l))
            .map(|l| random_table(&mut rng, l))
            .collect();
        tables.push(vec![0.5; JOINT_KEEPS.len() * GRID]);
        for (i, table) in tables.iter().enumerate() {
            let ((p, k, f), asked) = search_table(GrammarSearch::Full, table);
            assert_eq!(asked.len(), JOINT_KEEPS.len() * GRID);
            assert_eq!(
                (costs(p), JOINT_KEEPS[k], f),
                full_product_reference(table),
                "table {i}"
            );
        }
    }

    /// The ascent: the same answer twice; the best of the points it asked, ties going to
    /// the earlier keep and then to the earlier point in the full grid's order (as the full
    /// search breaks them), so never below the simplest grammar's F1 at any keep; a point no
    /// single cost's change nor any (switch, bonus) pair improves at its keep; each point
    /// asked once; and under a fifth of the grid asked. On rugged tables with many ties.
    #[test]
    fn grammar_ascent_is_deterministic_local_and_never_below_its_start() {
        let mut rng = Rng::new(12);
        let mut most = 0;
        for case in 0..40 {
            let table = random_table(&mut rng, [2, 5, 50, 10_000][case % 4]);
            let ((p, k, f), asked) = search_table(GrammarSearch::Ascent, &table);
            assert_eq!(
                search_table(GrammarSearch::Ascent, &table),
                ((p, k, f), asked.clone())
            );
            assert_eq!(f, table[cell(k, p)], "case {case}");
            for kk in 0..JOINT_KEEPS.len() {
                assert!(f >= table[cell(kk, [0; 4])], "case {case}: keep {kk}");
                assert!(asked.contains(&(kk, [0; 4])), "case {case}: keep {kk}");
            }
            for &(kk, q) in &asked {
                let g = table[cell(kk, q)];
                assert!(g <= f, "case {case}: {q:?} at keep {kk} beats {p:?}");
                if g == f {
                    assert!(
                        kk > k || (kk == k && grid_order(q) >= grid_order(p)),
                        "case {case}: {q:?} at keep {kk} ties {p:?} at {k} earlier"
                    );
                }
            }
            let mut once = asked.clone();
            once.sort();
            once.dedup();
            assert_eq!(once.len(), asked.len(), "case {case}");
            for axes in [&[0][..], &[1], &[2], &[3], &ASCENT_PAIR] {
                for q in move_points(p, axes) {
                    assert!(table[cell(k, q)] <= f, "case {case}: {q:?} beats {p:?}");
                }
            }
            assert!(
                asked.len() * 5 < JOINT_KEEPS.len() * GRID,
                "case {case}: {}",
                asked.len()
            );
            most = most.max(asked.len());
        }
        assert!(most > 0);
    }

    /// Where the switch cost and the chain bonus pay only together (every single cost's
    /// change from the simplest grammar scores lower, so an ascent by single costs stalls
    /// there), the ascent takes the pair move and then climbs the other costs to the full
    /// grid's best, at whichever keep holds it.
    #[test]
    fn grammar_ascent_takes_the_pair_move_a_single_cost_misses() {
        let mut rng = Rng::new(14);
        for case in 0..40 {
            let mut table: Vec<f64> = (0..JOINT_KEEPS.len() * GRID)
                .map(|_| rng.range(0.0, 0.45))
                .collect();
            let best: Point = [
                1 + rng.below(AXES[0] as u64 - 1) as usize,
                rng.below(AXES[1] as u64) as usize,
                1 + rng.below(AXES[2] as u64 - 1) as usize,
                rng.below(AXES[3] as u64) as usize,
            ];
            let at = rng.below(JOINT_KEEPS.len() as u64) as usize;
            for k in 0..JOINT_KEEPS.len() {
                table[cell(k, [0; 4])] = 0.5;
            }
            let pair = [best[0], 0, best[2], 0];
            table[cell(at, pair)] = 0.7;
            table[cell(at, [best[0], best[1], best[2], 0])] = table[cell(at, pair)].max(0.8);
            table[cell(at, best)] = 0.9;
            for axis in 0..4 {
                for q in move_points([0; 4], &[axis]) {
                    if q != [0; 4] {
                        assert!(table[cell(at, q)] < 0.5, "case {case}");
                    }
                }
            }
            let full = search_table(GrammarSearch::Full, &table).0;
            assert_eq!(full, (best, at, 0.9), "case {case}");
            let (found, asked) = search_table(GrammarSearch::Ascent, &table);
            assert_eq!(found, full, "case {case}");
            assert!(asked.len() * 5 < JOINT_KEEPS.len() * GRID, "case {case}");
        }
    }

    /// A flat table: every grammar ties, so the simplest grammar at the per-recording keep,
    /// as the full search chooses, after one round of the four costs and the pair per keep.
    #[test]
    fn grammar_ascent_of_a_flat_table_is_the_simplest_grammar_at_the_first_keep() {
        let table = vec![0.5; JOINT_KEEPS.len() * GRID];
        let full = search_table(GrammarSearch::Full, &table).0;
        assert_eq!(full, ([0; 4], 0, 0.5));
        let (found, asked) = search_table(GrammarSearch::Ascent, &table);
        assert_eq!(found, full);
        let round = 1 + AXES.iter().map(|n| n - 1).sum::<usize>() + (AXES[0] - 1) * (AXES[2] - 1);
        assert_eq!(asked.len(), JOINT_KEEPS.len() * round);
    }

    /// Where the F1 surface has one best (a peak per cost and keep, falling away from it on
    /// both sides, with cross-terms too small to move any cost's best), the ascent finds the
    /// full grid's best.
    #[test]
    fn grammar_ascent_finds_the_single_best_of_a_peaked_surface() {
        let mut rng = Rng::new(13);
        for case in 0..50 {
            let peak: Point = std::array::from_fn(|a| rng.below(AXES[a] as u64) as usize);
            let w: [f64; 4] = std::array::from_fn(|_| rng.range(0.01, 0.05));
            let keep_peak = rng.below(JOINT_KEEPS.len() as u64) as usize;
            let keep_w = rng.range(0.01, 0.05);
            let least = w.iter().fold(keep_w, |a, &b| a.min(b));
            let cross: Vec<f64> = (0..JOINT_KEEPS.len() * GRID)
                .map(|_| rng.range(0.0, 0.2 * least))
                .collect();
            let mut table = vec![0.0; JOINT_KEEPS.len() * GRID];
            for k in 0..JOINT_KEEPS.len() {
                for (i, p) in (0..GRID).map(|i| {
                    let mut r = i;
                    let p: Point = std::array::from_fn(|a| {
                        let v = r % AXES[a];
                        r /= AXES[a];
                        v
                    });
                    (i, p)
                }) {
                    let fall: f64 = (0..4).map(|a| w[a] * p[a].abs_diff(peak[a]) as f64).sum();
                    let c = cell(k, p);
                    assert_eq!(c, k * GRID + i);
                    table[c] = 0.8 - fall - keep_w * k.abs_diff(keep_peak) as f64 + cross[c];
                }
            }
            let full = search_table(GrammarSearch::Full, &table).0;
            assert_eq!((full.0, full.1), (peak, keep_peak), "case {case}");
            assert_eq!(
                search_table(GrammarSearch::Ascent, &table).0,
                full,
                "case {case}"
            );
        }
    }

    #[test]
    fn successors_are_the_next_labelled_runs_repeats_included() {
        // KIT's left hand: approach hold retreat approach lift, with gaps of no label.
        let labels = [
            "", "approach", "hold", "", "retreat", "approach", "approach", "", "approach", "lift",
        ];
        let n = labels.len();
        let rec = Recording::new(
            (0..n).map(|k| k as f64).collect(),
            vec![false; n],
            vec![[0.0; 3]; n],
            &labels.map(|l| (!l.is_empty()).then_some(l)),
        )
        .unwrap();
        let acts = ["approach", "hold", "retreat", "lift"];
        let next = |a| successors(std::iter::once(&rec), &acts, a);
        assert_eq!(next("approach"), ["approach", "hold", "lift"]);
        assert_eq!(next("hold"), ["retreat"]);
        assert_eq!(next("retreat"), ["approach"]);
        assert!(next("lift").is_empty());
    }
}
