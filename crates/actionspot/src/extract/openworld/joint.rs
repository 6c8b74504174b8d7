//! Joint decoding: the best sequence of any task's action chains and background.

use super::{margin_bound, Evidence, Verified, Verifier};
use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::background::BackgroundScorer;
use crate::extract::decode::{Decoder, Grammar, Segment, Sorted};
use crate::extract::pool::{self, Features, PoolConfig, PoolTimes, KEEP_PER_BLOCK};
use crate::extract::{rivals, select};
use crate::model::open::OpenWorld;
use crate::model::{ActionModel, Weights};
use crate::params::{Checked, ParamGuard};
use crate::progress::Progress;

/// Joint decoding of an observation with every model (`extract --decode` with all models): the
/// best sequence of any task's action chains and background, exact over the windows pushed
/// (`decode::Decoder::joint`), a window worth its verifier margin. Models must be grouped by
/// task, each task's actions in task order; `task_sizes` gives the group sizes.
#[derive(Clone)]
pub struct JointDecoder {
    t: usize,
    decoder: Decoder<Verified>,
}

impl JointDecoder {
    /// A decoder of an observation of `t` samples over `models` (grouped by task, `task_sizes`
    /// per group) with their open-world calibrations and `grammar`'s costs.
    pub fn new(
        t: usize,
        models: &[&ActionModel],
        open: &[&OpenWorld],
        task_sizes: &[usize],
        grammar: Grammar,
    ) -> Self {
        let mut decoder = joint_decoder(t, models, open, task_sizes, grammar);
        // A window is worth its margin: bounded per model, so a stream decides before its end.
        decoder.bound_segments(
            models
                .iter()
                .zip(open)
                .map(|(m, o)| margin_bound(m, o))
                .collect(),
        );
        JointDecoder { t, decoder }
    }

    /// Feed one chunk of verified windows (every window starting in `starts`, per model), in
    /// increasing order of chunks.
    pub fn push_chunk(&mut self, starts: std::ops::Range<usize>, chunk: &[&[Verified]]) {
        self.decoder.advance(starts.start);
        self.decoder.forget_before(starts.start);
        for d in chunk.iter().flat_map(|c| c.iter()) {
            let seg = Segment {
                action: d.model,
                start: d.features.start,
                end: d.features.end,
                value: d.margin,
            };
            self.decoder.push(seg, *d);
        }
    }

    /// The decoded chain, in time order.
    pub fn finish(mut self) -> Vec<Verified> {
        self.best_chain()
    }

    /// Make every position before `upto` final: every window ending there has been pushed.
    pub fn advance(&mut self, upto: usize) {
        self.decoder.advance(upto);
    }

    /// The observation ends at `t` samples (a stream's decoder is made before it knows).
    pub fn set_len(&mut self, t: usize) {
        self.t = t;
        self.decoder.set_len(t);
    }

    /// The start of the decoded chain that no later window can change
    /// (`decode::Decoder::settled`).
    pub fn settled(&self) -> Vec<Verified> {
        self.decoder.settled().into_iter().map(|(_, d)| d).collect()
    }

    /// The earliest start of a segment the final chain can still hold after its first
    /// `depth` (`decode::Decoder::earliest_after`).
    pub fn earliest_after(&self, depth: usize) -> Option<usize> {
        self.decoder.earliest_after(depth)
    }

    /// Segments the decoder holds (a stream's open hypotheses).
    pub fn pending(&self) -> usize {
        self.decoder.pending()
    }

    /// A stream's guess: the chain as decoded so far, if the observation ended at the
    /// samples pushed, then the chain in progress (`decode::Decoder::guess`).
    pub fn guess(&self) -> Vec<Verified> {
        self.decoder.guess().into_iter().map(|(_, d)| d).collect()
    }

    /// The guess's credit for a chain in progress (`decode::Decoder::set_guess_credit`).
    pub fn set_guess_credit(&mut self, credit: f64) {
        self.decoder.set_guess_credit(credit);
    }

    /// The best chain over everything pushed (`finish`, keeping the decoder).
    pub fn best_chain(&mut self) -> Vec<Verified> {
        let (chain, _) = self.decoder.best_chain();
        chain.into_iter().map(|(_, d)| d).collect()
    }
}

/// `JointDecoder`'s DP, its payloads of type `P`.
fn joint_decoder<P: Copy>(
    t: usize,
    models: &[&ActionModel],
    open: &[&OpenWorld],
    task_sizes: &[usize],
    grammar: Grammar,
) -> Decoder<P> {
    // Learned successors (`OpenWorld::next`) where calibration stored them.
    if open.iter().any(|o| !o.next.is_empty()) {
        let succ = models
            .iter()
            .zip(open)
            .map(|(a, o)| {
                models
                    .iter()
                    .map(|b| b.task == a.task && o.next.contains(&b.action))
                    .collect()
            })
            .collect();
        Decoder::joint_learned(t, task_sizes, grammar, succ)
    } else {
        Decoder::joint(t, task_sizes, grammar)
    }
}

/// Verified windows of one observation sorted once for joint decoding (`sort_verified`):
/// the decoder reads the segments, and each window's index into `verified`.
pub struct SortedVerified {
    sorted: Sorted<u32>,
    verified: Vec<Verified>,
}

/// Joint decoding of windows sorted once (`SortedVerified`) under grammar after grammar (the
/// calibration grid): `JointDecoder`'s chain (tested), a decoder's memory allocated once, and
/// the DP carrying window indices rather than whole windows.
pub struct GridDecoder {
    decoder: Decoder<u32>,
}

impl GridDecoder {
    /// As `JointDecoder::new`; the grammar is given to each `decode`.
    pub fn new(
        t: usize,
        models: &[&ActionModel],
        open: &[&OpenWorld],
        task_sizes: &[usize],
    ) -> Self {
        GridDecoder {
            decoder: joint_decoder(t, models, open, task_sizes, Grammar::default()),
        }
    }

    /// The chain `decode_verified` decodes with `grammar` over the windows of `sorted`.
    pub fn decode(&mut self, grammar: Grammar, sorted: &SortedVerified) -> Vec<Verified> {
        let (chain, _) = self.decoder.decode_sorted(grammar, &sorted.sorted);
        chain
            .into_iter()
            .map(|(_, i)| sorted.verified[i as usize])
            .collect()
    }
}

/// Every window of every model's pool verified (`verified[i][k]` for `pools[i][k]`): what
/// joint decoding reads, the same for every grammar.
pub fn verify_pools<P: AsRef<[Features]>>(
    evidence: &Evidence,
    pools: &[P],
    models: &[&ActionModel],
    open: &[&OpenWorld],
) -> Vec<Vec<Verified>> {
    pools
        .iter()
        .zip(models)
        .enumerate()
        .map(|(i, (p, m))| {
            let v = Verifier::new(i, m, open[i], evidence);
            p.as_ref().iter().map(|f| v.verify(f)).collect()
        })
        .collect()
}

/// The joint decoder's grammar from the models' calibration (fitted together, so equal; the
/// largest costs when models from different fits are mixed), for an observation sampled every
/// `dt` seconds (`seconds_per_sample`).
pub fn joint_grammar(open: &[&OpenWorld], dt: f64) -> Grammar {
    let most = |f: fn(&OpenWorld) -> f64| open.iter().map(|o| f(o)).fold(0.0, f64::max);
    grammar(
        most(|o| o.switch_cost),
        Some(most(|o| o.jump_cost.unwrap_or(f64::INFINITY))).filter(|c| c.is_finite()),
        open.iter()
            .map(|o| o.chain_bonus)
            .fold(f64::INFINITY, f64::min),
        most(|o| o.gap_cost),
        dt,
    )
}

/// Joint decoding's grammar from what `OpenWorld` stores: switch cost, jump cost (None: never),
/// chain bonus, gap cost per second, for an observation sampled every `dt` seconds.
pub fn grammar(switch: f64, jump: Option<f64>, bonus: f64, gap: f64, dt: f64) -> Grammar {
    Grammar {
        repeat: false,
        restart_cost: switch,
        jump_cost: jump.unwrap_or(f64::INFINITY),
        chain_bonus: bonus,
        gap_cost: gap * dt,
    }
}

/// The mean sample period of a recording in seconds (1 with fewer than two samples): what
/// turns a per-second cost into a per-sample one.
pub fn seconds_per_sample(rec: &Recording) -> f64 {
    match (rec.t.first(), rec.t.last()) {
        (Some(a), Some(b)) if rec.len() > 1 && b > a => (b - a) / (rec.len() - 1) as f64,
        _ => 1.0,
    }
}

/// Windows per block joint decoding retains (fitted together, so equal; the largest when
/// models from different fits are mixed).
pub fn joint_keep(open: &[&OpenWorld]) -> usize {
    open.iter()
        .map(|o| o.joint_keep)
        .max()
        .unwrap_or(KEEP_PER_BLOCK)
}

/// Joint decoding over already-retained pools (sorted by start) of an observation of `t`
/// samples every `dt` seconds (`seconds_per_sample`), fed chunk by chunk as the streaming
/// pass would, each chunk verified as it is fed (memory: the pools).
#[allow(clippy::too_many_arguments)]
pub fn decode_pools(
    t: usize,
    dt: f64,
    evidence: &Evidence,
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    open: &[&OpenWorld],
    task_sizes: &[usize],
    chunk: usize,
) -> Vec<Verified> {
    let grammar = joint_grammar(open, dt);
    let mut d = JointDecoder::new(t, models, open, task_sizes, grammar);
    by_chunk(
        t,
        chunk,
        pools,
        |f| f.start,
        |starts, part| {
            let verified = verify_pools(evidence, &part, models, open);
            let refs: Vec<&[Verified]> = verified.iter().map(Vec::as_slice).collect();
            d.push_chunk(starts, &refs);
        },
    );
    d.finish()
}

/// Joint decoding of a whole observation in one streaming pool pass (`pool::stream`, windows
/// from `cfg`), each chunk of windows retained at `keep` per block, given its rivals,
/// verified and pushed, then dropped: memory follows a chunk, not the observation, as the
/// planned path (`select::scan_keeping`, `Evidence::score`, `decode_pools`) holds every
/// window, rival and margin of it at once. The same windows (retention is per block), rival
/// values (each window's own forward passes), margins and pushes in the same order: the same
/// chain, bit for bit (tests/live.rs). Not for normalised verifiers (`OpenWorld::score_norm`):
/// their features read every candidate of the observation.
#[allow(clippy::too_many_arguments)]
pub fn decode_stream(
    backend: &dyn Backend,
    rec: &Recording,
    dt: f64,
    models: &[&ActionModel],
    open: &[&OpenWorld],
    task_sizes: &[usize],
    cfg: &Checked<PoolConfig>,
    keep: usize,
    progress: &Progress,
) -> Result<Vec<Verified>> {
    debug_assert!(open.iter().all(|o| !o.score_norm));
    let at = |k: usize| {
        PoolConfig {
            keep_per_block: k,
            ..(**cfg).clone()
        }
        .check()
    };
    // As the planned path: retained at the wider of the two keeps, then narrowed to `keep`.
    let (wide, narrow) = (at(keep.max(cfg.keep_per_block))?, at(keep)?);
    let w: Vec<Weights> = models.iter().map(|m| select::weights(m)).collect();
    let prefix = pool::Prefix::new(rec);
    let held = pool::Held::all(rec, &prefix);
    // The background's sums as far as the chunk's windows reach, dropped behind them: the
    // same sums `BackgroundScorer::new` holds for the whole observation.
    let mut evidence = Evidence::streaming(BackgroundScorer::empty(), models.len());
    let mut summed = 0;
    let grammar = joint_grammar(open, dt);
    let mut d = JointDecoder::new(rec.len(), models, open, task_sizes, grammar);
    let mut times = PoolTimes::default();
    pool::stream(
        backend,
        rec,
        models,
        &w,
        cfg,
        &mut times,
        &mut |starts, chunk| {
            let kept: Vec<Vec<Features>> = chunk
                .into_iter()
                .zip(models.iter().zip(&w))
                .map(|(c, (m, w))| {
                    let c = pool::retain(c, w, m, &wide);
                    if keep < wide.keep_per_block {
                        pool::retain(c, w, m, &narrow)
                    } else {
                        c
                    }
                })
                .collect();
            let reach = kept.iter().flatten().map(|f| f.end + 1).max().unwrap_or(0);
            for x in rec.xyz.get(summed..reach).unwrap_or_default() {
                evidence.scorer_mut().push(*x);
            }
            summed = summed.max(reach);
            let r = rivals::best_rival_held(backend, &held, models, &kept)?;
            evidence.add_rivals(&kept, &r);
            let verified = verify_pools(&evidence, &kept, models, open);
            let refs: Vec<&[Verified]> = verified.iter().map(Vec::as_slice).collect();
            d.push_chunk(starts.clone(), &refs);
            // Every window starting before `starts.end` is verified.
            evidence.forget_before(starts.end.min(summed));
            progress.report(starts.end as u64, rec.len() as u64);
            Ok(())
        },
    )?;
    Ok(d.finish())
}

/// `decode_pools` over windows already verified (`verify_pools`), by a decoder made for their
/// observation (`JointDecoder::new`): windows verified once serve several decodings.
pub fn decode_verified(
    d: &mut JointDecoder,
    verified: &[Vec<Verified>],
    chunk: usize,
) -> Vec<Verified> {
    by_chunk(
        d.t,
        chunk,
        verified,
        |v| v.features.start,
        |starts, part| d.push_chunk(starts, &part),
    );
    d.best_chain()
}

/// Windows already verified (`verify_pools`) of an observation of `t` samples, in the order
/// `decode_verified` pushes them chunk by chunk, sorted once for `GridDecoder::decode`.
pub fn sort_verified(t: usize, verified: &[Vec<Verified>], chunk: usize) -> SortedVerified {
    let mut pushed = Vec::with_capacity(verified.iter().map(Vec::len).sum());
    by_chunk(
        t,
        chunk,
        verified,
        |v| v.features.start,
        |_, part| pushed.extend(part.iter().flat_map(|c| c.iter()).copied()),
    );
    let segments = pushed.iter().zip(0u32..).map(|(d, i)| {
        let seg = Segment {
            action: d.model,
            start: d.features.start,
            end: d.features.end,
            value: d.margin,
        };
        (seg, i)
    });
    SortedVerified {
        sorted: Sorted::new(t, verified.len(), segments),
        verified: pushed,
    }
}

/// Per chunk of `chunk` starts, in order, each model's items starting in it (`pools` sorted
/// by start).
fn by_chunk<T>(
    t: usize,
    chunk: usize,
    pools: &[Vec<T>],
    start: impl Fn(&T) -> usize,
    mut visit: impl FnMut(std::ops::Range<usize>, Vec<&[T]>),
) {
    let chunk = chunk.max(1);
    for lo in (0..t).step_by(chunk) {
        let hi = (lo + chunk).min(t);
        let part = pools
            .iter()
            .map(|p| {
                let a = p.partition_point(|x| start(x) < lo);
                let b = p.partition_point(|x| start(x) < hi);
                &p[a..b]
            })
            .collect();
        visit(lo..hi, part);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::openworld::fit;
    use crate::extract::openworld::tests::v;

    /// The grammar grid's path (windows sorted once, `decode_sorted`) decodes what
    /// `decode_verified` decodes chunk by chunk, on random verified pools of two tasks with
    /// learned successors, for random grammars and chunk sizes.
    #[test]
    fn sorted_decoding_equals_decoding_chunk_by_chunk() {
        let model = |task: &str, action: &str| -> ActionModel {
            let json = serde_json::json!({
                "format": "actionspot.model.v1", "task": task, "action": action,
                "length": {"min": 2, "max": 40},
                "psm": {"states": 2, "epsilon": 0.01, "p_event": [0.5, 0.5]},
                "phmm": {"states": 1, "dim": 3, "param_dim": 3, "theta": "mean_xyz",
                         "initial": [1.0], "transition": [[1.0]],
                         "w": [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
                         "b": [[0.0, 0.0, 0.0]],
                         "cov": [[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]]}
            });
            let file: crate::model::ModelFile = serde_json::from_value(json).unwrap();
            file.check().unwrap()
        };
        let models = [
            model("x", "a"),
            model("x", "b"),
            model("y", "c"),
            model("y", "d"),
            model("y", "e"),
        ];
        let refs: Vec<&ActionModel> = models.iter().collect();
        let sizes = [2, 3];
        let mut rng = crate::rng::Rng::new(5);
        for case in 0..60 {
            let opens: Vec<OpenWorld> = models
                .iter()
                .map(|m| {
                    let mut o = fit(&[], 0, None, false);
                    o.next = ["a", "b", "c", "d", "e"]
                        .iter()
                        .filter(|_| rng.bernoulli(0.5))
                        .map(|a| a.to_string())
                        .filter(|a| m.task == "y" || a.as_str() < "c")
                        .collect();
                    o
                })
                .collect();
            let open: Vec<&OpenWorld> = opens.iter().collect();
            let t = 50 + rng.below(400) as usize;
            let verified: Vec<Vec<Verified>> = (0..models.len())
                .map(|i| {
                    let mut p: Vec<Verified> = (0..rng.below(300))
                        .map(|_| {
                            let a = rng.below(t as u64) as usize;
                            let b = (a + 1 + rng.below(39) as usize).min(t - 1);
                            v(i, a, b, (rng.range(-4.0, 3.0) * 8.0).round() / 8.0)
                        })
                        .collect();
                    p.sort_by_key(|d| (d.features.start, d.features.end));
                    p.dedup_by_key(|d| (d.features.start, d.features.end));
                    p
                })
                .collect();
            let chunk = 1 + rng.below(120) as usize;
            let sorted = sort_verified(t, &verified, chunk);
            let jump = rng.bernoulli(0.5).then(|| rng.range(0.0, 2.0));
            let g = grammar(
                rng.range(0.0, 3.0),
                jump,
                rng.range(0.0, 4.0),
                rng.range(0.0, 2.0),
                0.05,
            );
            let mut d = JointDecoder::new(t, &refs, &open, &sizes, g);
            let chunked = decode_verified(&mut d, &verified, chunk);
            let mut e = GridDecoder::new(t, &refs, &open, &sizes);
            e.decode(Grammar::default(), &sorted);
            assert_eq!(e.decode(g, &sorted), chunked, "case {case}");
        }
    }
}
