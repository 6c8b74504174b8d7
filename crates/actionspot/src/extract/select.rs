//! Choosing windows from the pools (docs/extraction.md "Modes beyond the paper's"): the calibrated weights
//! and threshold of a model, the streaming pass over an observation (`scan`), each model's
//! best window (`best`), every occurrence (`all`), the NMS-diverse pool and task decoding.

use crate::backend::Backend;
use crate::data::recording::Recording;
use crate::error::Result;
use crate::extract::combine::{self, DEFAULT_WEIGHTS};
use crate::extract::decode::{Decoder, Grammar, Segment};
use crate::extract::norm;
use crate::extract::pool::{self, combined, Features, PoolConfig};
use crate::model::{ActionModel, Weights};
use crate::params::{Checked, ParamGuard};
use crate::progress::Progress;

/// The model's calibrated weights of the combined score, or [`DEFAULT_WEIGHTS`] for a model
/// without calibration.
pub fn weights(m: &ActionModel) -> Weights {
    m.calibration
        .as_ref()
        .map_or(DEFAULT_WEIGHTS, |c| c.weights)
}

/// The model's calibrated threshold on the combined score (0 without calibration): a window
/// scoring at or above it is accepted.
pub fn threshold(m: &ActionModel) -> f64 {
    m.calibration.as_ref().map_or(0.0, |c| c.threshold)
}

/// A window chosen by a mode, with its combined score (what becomes a
/// [`Detection`](crate::extract::Detection)).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Pick {
    /// The window and its features.
    pub features: Features,
    /// The combined score (the model's weights applied to `features`).
    pub score: f64,
}

/// Diverse pool: the NMS-thinned PSM windows, best by the paper's raw PHMM log-likelihood.
pub fn diverse(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    cfg: &Checked<PoolConfig>,
) -> Result<Vec<Option<Features>>> {
    let psm = pool::psm_proposals(backend, rec, models, cfg)?;
    let windows: Vec<Vec<(usize, usize)>> = psm
        .iter()
        .map(|l| l.iter().map(|c| (c.start, c.end)).collect())
        .collect();
    let scored = pool::score_windows(backend, rec, models, &windows)?;
    Ok(scored
        .into_iter()
        .map(|p| {
            p.into_iter()
                .reduce(|a, b| if b.phmm_raw > a.phmm_raw { b } else { a })
        })
        .collect())
}

/// Best window per model by the combined score.
pub fn best(pools: &[Vec<Features>], models: &[&ActionModel]) -> Vec<Option<Pick>> {
    pools
        .iter()
        .zip(models)
        .map(|(p, m)| {
            let w = weights(m);
            combine::best_index(p, &w, m).map(|i| Pick {
                features: p[i],
                score: combined(&w, &p[i], m),
            })
        })
        .collect()
}

/// Every non-overlapping occurrence above the model's threshold, per model (no cap: being
/// disjoint, there are at most T / min_len of them).
pub fn all(pools: &[Vec<Features>], models: &[&ActionModel]) -> Vec<Vec<Pick>> {
    all_margins(pools, models)
        .into_iter()
        .map(|v| v.into_iter().map(|(p, _)| p).collect())
        .collect()
}

/// `all`, each occurrence with its margin over the threshold: `score - threshold`, or for a
/// model with a normalised threshold (`Calibration::norm_threshold`) the score normalised
/// over the pool's candidates (`norm::score_norm`) minus that threshold.
pub fn all_margins(pools: &[Vec<Features>], models: &[&ActionModel]) -> Vec<Vec<(Pick, f64)>> {
    pools
        .iter()
        .zip(models)
        .map(|(p, m)| {
            let w = weights(m);
            let normed = m.calibration.as_ref().and_then(|c| c.norm_threshold);
            let mut v: Vec<(Pick, f64)> = match normed {
                None => {
                    let tau = threshold(m);
                    combine::occurrences(p, &w, m, tau, usize::MAX)
                        .into_iter()
                        .map(|(features, score)| (Pick { features, score }, score - tau))
                        .collect()
                }
                // The candidates are the occurrences at any score; those above the threshold
                // are a prefix of them (the normalisation is increasing).
                Some(tau) => {
                    let n = norm::score_norm(p, &w, m);
                    combine::occurrences(p, &w, m, f64::NEG_INFINITY, usize::MAX)
                        .into_iter()
                        .map(|(features, score)| (Pick { features, score }, n.apply(score) - tau))
                        .filter(|(pick, margin)| *margin >= 0.0 && norm::explained(&pick.features))
                        .collect()
                }
            };
            v.sort_by_key(|d| d.0.features.start);
            v
        })
        .collect()
}

/// What one pass of the combined extraction over an observation yields.
pub struct Scan {
    /// Every model's retained pool (`best`, `all`).
    pub pools: Vec<Vec<Features>>,
    /// Every model's pool retained at `scan_keeping`'s wider keep (empty when none was asked
    /// for): what joint decoding reads when its calibration keeps more (`Scan::pools_at`).
    pub wide: Vec<Vec<Features>>,
    /// The keep of `wide` (None: no wide pools).
    pub wide_keep: Option<usize>,
    /// Per requested task, the decoded chain: (model index, detection) in time order.
    pub chains: Vec<Vec<(usize, Pick)>>,
    /// Where the pool's time and work went.
    pub times: pool::PoolTimes,
    /// Time spent in the decoders (inside the pass).
    pub decoding_s: f64,
}

/// One streaming pass (`pool::stream`): every model's retained pool and, for each task in
/// `tasks` (a range of model indices holding one task's actions in task order), the best
/// ordered segmentation of the observation over **every** scored window of those models,
/// not only the retained ones (`decode::Decoder`, fed chunk by chunk).
pub fn scan(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    tasks: &[std::ops::Range<usize>],
    cfg: &Checked<PoolConfig>,
) -> Result<Scan> {
    scan_keeping(backend, rec, models, tasks, cfg, None, &Progress::default())
}

/// `scan`, also keeping each block's pool at `wide_keep` windows when that is more than
/// `cfg.keep_per_block` (`Scan::wide`); the usual pools are narrowed from it, so they are
/// the same as without it (`pool::narrow`). `progress` hears (samples of starts done,
/// samples) after every chunk.
pub fn scan_keeping(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    tasks: &[std::ops::Range<usize>],
    cfg: &Checked<PoolConfig>,
    wide_keep: Option<usize>,
    progress: &Progress,
) -> Result<Scan> {
    let wide_cfg = wide_keep
        .filter(|&k| k > cfg.keep_per_block)
        .map(|k| {
            PoolConfig {
                keep_per_block: k,
                ..(**cfg).clone()
            }
            .check()
        })
        .transpose()?;
    let mut wide: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
    let w: Vec<Weights> = models.iter().map(|m| weights(m)).collect();
    let t = rec.len();
    let mut decoders: Vec<Decoder<Pick>> = tasks
        .iter()
        .map(|r| Decoder::new(t, r.len(), grammar(&models[r.clone()])))
        .collect();
    let mut pools: Vec<Vec<Features>> = vec![Vec::new(); models.len()];
    let mut times = pool::PoolTimes::default();
    let mut decoding_s = 0.0;
    pool::stream(
        backend,
        rec,
        models,
        &w,
        cfg,
        &mut times,
        &mut |starts, chunk| {
            let clock = std::time::Instant::now();
            for (d, r) in decoders.iter_mut().zip(tasks) {
                feed_task(d, models, &w, r.clone(), starts.start, &chunk, |p| p);
            }
            decoding_s += clock.elapsed().as_secs_f64();
            for (i, c) in chunk.into_iter().enumerate() {
                match &wide_cfg {
                    Some(wc) => {
                        let kept = pool::retain(c, &w[i], models[i], wc);
                        pools[i].extend(pool::retain(kept.clone(), &w[i], models[i], cfg));
                        wide[i].extend(kept);
                    }
                    None => pools[i].extend(pool::retain(c, &w[i], models[i], cfg)),
                }
            }
            progress.report(starts.end as u64, t as u64);
            Ok(())
        },
    )?;
    times.windows_retained += pools.iter().map(Vec::len).sum::<usize>();
    let clock = std::time::Instant::now();
    let chains = decoders
        .into_iter()
        .zip(tasks)
        .map(|(d, r)| {
            d.finish()
                .0
                .into_iter()
                .map(|(s, det)| (r.start + s.action, det))
                .collect()
        })
        .collect();
    decoding_s += clock.elapsed().as_secs_f64();
    Ok(Scan {
        pools,
        wide,
        wide_keep: wide_cfg.as_ref().map(|c| c.keep_per_block),
        chains,
        times,
        decoding_s,
    })
}

/// Task decoding's step per chunk (`scan`) or block (`extract::live`): make the positions
/// before `from` final, then push every window of task `r`'s models starting at `from` or
/// later (`chunk[i]` for model i), each worth its calibrated value, with `payload(pick)`.
pub fn feed_task<P: Copy>(
    d: &mut Decoder<P>,
    models: &[&ActionModel],
    w: &[Weights],
    r: std::ops::Range<usize>,
    from: usize,
    chunk: &[Vec<Features>],
    payload: impl Fn(Pick) -> P,
) {
    d.advance(from);
    d.forget_before(from);
    for i in r.clone() {
        let m = models[i];
        let [a, b] = decode_value(m);
        for f in &chunk[i] {
            let score = combined(&w[i], f, m);
            let seg = Segment {
                action: i - r.start,
                start: f.start,
                end: f.end,
                value: a * score + b,
            };
            d.push(
                seg,
                payload(Pick {
                    features: *f,
                    score,
                }),
            );
        }
    }
}

impl Scan {
    /// Every model's pool as retention at `keep` per block leaves it: the usual pools, the
    /// wide ones narrowed (a larger `keep` needs a wide keep at least as large), or the
    /// usual ones narrowed.
    pub fn pools_at(
        &self,
        keep: usize,
        models: &[&ActionModel],
        cfg: &Checked<PoolConfig>,
    ) -> Result<std::borrow::Cow<'_, [Vec<Features>]>> {
        if keep == cfg.keep_per_block {
            return Ok(std::borrow::Cow::Borrowed(&self.pools));
        }
        let src = match self.wide_keep {
            Some(w) if keep > cfg.keep_per_block && keep <= w => &self.wide,
            _ if keep < cfg.keep_per_block => &self.pools,
            _ => {
                return Err(crate::error::Error::invalid(
                    "keep_per_block",
                    format!("{keep} asked of a scan kept at {}", cfg.keep_per_block),
                ))
            }
        };
        // Narrowing at the wide keep itself changes nothing (`pool::narrow`).
        narrow_all(src, models, cfg, keep).map(std::borrow::Cow::Owned)
    }

    /// The widest pools scanned: the ones every `pools_at` is drawn from.
    pub fn widest(&self) -> &[Vec<Features>] {
        if self.wide_keep.is_some() {
            &self.wide
        } else {
            &self.pools
        }
    }
}

fn narrow_all(
    pools: &[Vec<Features>],
    models: &[&ActionModel],
    cfg: &Checked<PoolConfig>,
    keep: usize,
) -> Result<Vec<Vec<Features>>> {
    pools
        .iter()
        .zip(models)
        .map(|(p, m)| pool::narrow(p, &weights(m), m, cfg, keep))
        .collect()
}

/// A segment's value: the calibrated margin over "no action"; uncalibrated models use
/// score - threshold.
fn decode_value(m: &ActionModel) -> [f64; 2] {
    m.calibration
        .as_ref()
        .map_or([1.0, -threshold(m)], |c| c.decode_value)
}

/// The task's grammar: no repeats, the largest calibrated restart cost of its actions.
pub fn grammar(models: &[&ActionModel]) -> Grammar {
    Grammar {
        restart_cost: models
            .iter()
            .filter_map(|m| m.calibration.as_ref().map(|c| c.restart_cost))
            .fold(0.0, f64::max),
        ..Grammar::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::Cpu;
    use crate::extract::pool::tests::{long_recording, model, small_blocks};

    /// A scan that also keeps wider pools leaves its usual pools and task decoding as they
    /// were, and `pools_at` gives what a scan at that keep would have retained.
    #[test]
    fn wide_scans_keep_the_usual_pools_and_serve_every_keep() {
        let m = model();
        let rec = long_recording(2050);
        let at = |keep: usize| small_blocks(keep, 2);
        let one_task: Vec<_> = std::iter::once(0..1).collect();
        let plain = scan(&Cpu, &rec, &[&m], &one_task, &at(12)).unwrap();
        let wide = scan_keeping(
            &Cpu,
            &rec,
            &[&m],
            &one_task,
            &at(12),
            Some(40),
            &Progress::default(),
        )
        .unwrap();
        assert_eq!(wide.pools, plain.pools);
        assert_eq!(wide.chains, plain.chains);
        assert!(plain.wide.iter().all(Vec::is_empty) && plain.wide_keep.is_none());
        for keep in [5, 12, 30, 40] {
            let direct = scan(&Cpu, &rec, &[&m], &one_task, &at(keep)).unwrap();
            let mine = wide.pools_at(keep, &[&m], &at(12)).unwrap();
            assert_eq!(&mine[..], &direct.pools[..], "keep {keep}");
        }
        assert_eq!(wide.widest(), &wide.wide[..]);
        assert!(wide.wide[0].len() > wide.pools[0].len(), "a weak test");
        // A narrow scan cannot serve a wider keep: refused, not silently narrower.
        let err = plain.pools_at(40, &[&m], &at(12)).unwrap_err();
        assert!(err.to_string().contains("keep_per_block"), "{err}");
        assert!(wide.pools_at(41, &[&m], &at(12)).is_err());
    }
}
