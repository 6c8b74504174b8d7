//! The guess (`provisional`): the grid windows of the blocks not yet scored whose ends are
//! in (and, for the decoders, their refinement windows), scored speculatively and kept apart
//! from the stream's state, so the finals stay offline's.

use super::*;

/// What the guess (`provisional`) scored ahead of the blocks: the grid windows starting at or
/// after `from` (the next block's first start when scored) that end before `upto`, the
/// refinement windows around the best of them (task and joint decoding), and the
/// rival values of those a verifier read. Nothing else reads it: `push` and `finish` score
/// every block afresh, so the finals stay offline's. A window's numbers depend only on its
/// samples, so what starts in a later block stays valid when a block is scored.
#[derive(Default)]
pub(super) struct Guess {
    from: usize,
    upto: usize,
    windows: Vec<Vec<Features>>,
    /// The grid windows of `windows` alone, which refinement reads as a block's reads its
    /// coarse windows (kept apart so a poll does not sort them out again; empty for the
    /// methods that do not refine).
    grid: Vec<Vec<Features>>,
    /// Which of `windows` are refinement windows (`speculate`).
    refined: Vec<std::collections::HashSet<(usize, usize)>>,
    rivals: Vec<std::collections::HashMap<(usize, usize), f64>>,
}

impl Guess {
    /// Nothing scored ahead yet, for `n` models.
    pub(super) fn new(n: usize) -> Guess {
        Guess {
            windows: vec![Vec::new(); n],
            grid: vec![Vec::new(); n],
            refined: vec![Default::default(); n],
            rivals: vec![Default::default(); n],
            ..Guess::default()
        }
    }
}

impl Live {
    /// Score the grid windows that ended since the last guess in the blocks not yet scored
    /// (`Guess`), then for the decoders the refinement windows around the best of them ended
    /// and not scored yet, and forget those of blocks scored since.
    pub(super) fn speculate(&mut self, ex: &Extractor) -> Result<()> {
        let (models, g) = (ex.models(), &mut self.guess);
        if g.from != self.next {
            g.from = self.next;
            g.upto = g.upto.max(self.next);
            for w in g.windows.iter_mut().chain(&mut g.grid) {
                w.retain(|f| f.start >= self.next);
            }
            for r in &mut g.refined {
                r.retain(|&(a, _)| a >= self.next);
            }
            for r in &mut g.rivals {
                r.retain(|&(a, _), _| a >= self.next);
            }
        }
        let t = self.times.len();
        if self.finished || t <= g.upto {
            return Ok(());
        }
        // Task decoding reads its task's models only.
        let scope = match &self.state {
            State::Task { first, decoder, .. } => *first..*first + decoder.actions(),
            _ => 0..models.len(),
        };
        let out_of_scope = |windows: &mut [Vec<(usize, usize)>]| {
            for (i, w) in windows.iter_mut().enumerate() {
                if !scope.contains(&i) {
                    w.clear();
                }
            }
        };
        let mut windows = pool::grid_ended(models, &self.cfg, self.next..t, g.upto..t);
        out_of_scope(&mut windows);
        let held = Held {
            xyz: &self.xyz,
            event: &self.event,
            prefix: &self.prefix,
            rec: None,
        };
        let scored = pool::score_held(ex.backend(), &held, models, &windows)?;
        // The block's refinement, speculatively: the finer grid around the best grid windows
        // of each block not yet scored, those ended by now and not scored before (the best
        // change as windows end, so a later poll may add more). For the decoders only: the
        // greedy methods' guesses were as early without it, at three to four times the cost
        // of their polls (docs/live.md "Measured").
        let refines = !matches!(self.state, State::All(_) | State::Open { .. });
        for ((w, gr), s) in g.windows.iter_mut().zip(&mut g.grid).zip(scored) {
            if refines {
                gr.extend_from_slice(&s);
            }
            w.extend(s);
        }
        g.upto = t;
        if !refines {
            return Ok(());
        }
        let mut extra =
            pool::refinement_windows(&g.grid, models, &self.weights, t, &self.cfg, self.next..t);
        out_of_scope(&mut extra);
        for (e, r) in extra.iter_mut().zip(&g.refined) {
            e.retain(|w| !r.contains(w));
        }
        let scored = pool::score_held(ex.backend(), &held, models, &extra)?;
        for ((w, r), s) in g.windows.iter_mut().zip(&mut g.refined).zip(scored) {
            r.extend(s.iter().map(|f| (f.start, f.end)));
            w.extend(s);
        }
        Ok(())
    }

    /// The guess's windows as a block keeps them (`pool::retain` at `keep` per block).
    pub(super) fn guess_retained(&self, ex: &Extractor, keep: usize) -> Result<Vec<Vec<Features>>> {
        let cfg = PoolConfig {
            keep_per_block: keep,
            ..(*self.cfg).clone()
        }
        .check()?;
        Ok(self
            .guess
            .windows
            .iter()
            .zip(ex.models())
            .zip(&self.weights)
            .map(|((c, m), w)| pool::retain(c.clone(), w, m, &cfg))
            .collect())
    }

    /// Windows of the guess verified (`open`, `joint`): their rival values scored once and
    /// kept in `Guess`, lent to the stream's evidence for the verifier and taken back, so the
    /// evidence is as it was.
    pub(super) fn guess_verified(
        &mut self,
        ex: &Extractor,
        pools: Vec<Vec<Features>>,
    ) -> Result<Vec<Vec<Verified>>> {
        let models = ex.models();
        let g = &mut self.guess;
        let missing: Vec<Vec<Features>> = pools
            .iter()
            .zip(&g.rivals)
            .map(|(p, r)| {
                p.iter()
                    .filter(|f| !r.contains_key(&(f.start, f.end)))
                    .copied()
                    .collect()
            })
            .collect();
        if missing.iter().any(|m| !m.is_empty()) {
            let held = Held {
                xyz: &self.xyz,
                event: &self.event,
                prefix: &self.prefix,
                rec: None,
            };
            let vals = rivals::best_rival_held(ex.backend(), &held, models, &missing)?;
            for ((r, p), v) in g.rivals.iter_mut().zip(&missing).zip(vals) {
                r.extend(p.iter().map(|f| (f.start, f.end)).zip(v));
            }
        }
        let vals: Vec<Vec<f64>> = pools
            .iter()
            .zip(&g.rivals)
            .map(|(p, r)| p.iter().map(|f| r[&(f.start, f.end)]).collect())
            .collect();
        let open = ex.open_worlds()?;
        let from = self.next;
        let (State::Open { evidence, .. } | State::Joint { evidence, .. }) = &mut self.state else {
            unreachable!("only open and joint streams verify");
        };
        evidence.add_rivals(&pools, &vals);
        let verified = openworld::verify_pools(evidence, &pools, models, &open);
        evidence.forget_from(from);
        Ok(verified)
    }

    pub(super) fn provisional(&mut self, ex: &Extractor) -> Result<Vec<Detection>> {
        self.speculate(ex)?;
        let (models, t, from) = (ex.models(), self.times.len(), self.next);
        let verified = match &self.state {
            State::Open { candidates, .. } => {
                // A model's candidates are chosen by score alone, so only the windows of
                // the guess that its greedy selection takes need a verifier (and rival
                // values); the others are ranked with their score and no margin.
                let pools = self.guess_retained(ex, self.cfg.keep_per_block)?;
                let taken: Vec<Vec<Features>> = candidates
                    .iter()
                    .zip(pools)
                    .enumerate()
                    .map(|(i, (g, c))| {
                        let mut g = g.clone();
                        g.pending.extend(c.into_iter().map(|f| Verified {
                            model: i,
                            score: pool::combined(&self.weights[i], &f, models[i]),
                            features: f,
                            p: f64::NAN,
                            margin: f64::NAN,
                        }));
                        g.settle(by_score_v, overlap_v, |_| false, 0)
                            .into_iter()
                            .filter(|d| d.margin.is_nan() && d.features.start >= from)
                            .map(|d| d.features)
                            .collect()
                    })
                    .collect();
                self.guess_verified(ex, taken)?
            }
            State::Joint { keep, .. } => {
                let pools = self.guess_retained(ex, *keep)?;
                self.guess_verified(ex, pools)?
            }
            _ => Vec::new(),
        };
        let times = &self.times;
        Ok(match &self.state {
            State::All(g) => {
                let pools = self.guess_retained(ex, self.cfg.keep_per_block)?;
                g.iter()
                    .zip(pools)
                    .enumerate()
                    .flat_map(|(i, (g, c))| {
                        let (m, w) = (models[i], self.weights[i]);
                        let mut g = g.clone();
                        g.pending.extend(
                            c.into_iter()
                                .map(|f| Pick {
                                    score: pool::combined(&w, &f, m),
                                    features: f,
                                })
                                .filter(|p| p.score >= threshold(m)),
                        );
                        g.settle(by_score, overlap, |_| false, 0)
                            .into_iter()
                            .map(move |p| {
                                times.pick(&p.features, |f, t| {
                                    ex.detection_at(i, f, Some(p.score), t)
                                })
                            })
                    })
                    .collect()
            }
            State::Task {
                first,
                decoder,
                emitted,
            } => {
                let mut d = decoder.clone();
                let r = *first..*first + d.actions();
                select::feed_task(
                    &mut d,
                    models,
                    &self.weights,
                    r,
                    from,
                    &self.guess.windows,
                    |p| p,
                );
                d.advance(t);
                d.so_far()
                    .iter()
                    .skip(*emitted)
                    .map(|(s, p)| task_detection(ex, *first + s.action, p, times))
                    .collect()
            }
            State::Open {
                candidates,
                compete,
                ..
            } => {
                let mut c = compete.clone();
                for (g, v) in candidates.iter().zip(verified) {
                    let mut g = g.clone();
                    g.pending.extend(v);
                    c.pending.extend(
                        g.settle(by_score_v, overlap_v, |_| false, 0)
                            .into_iter()
                            .filter(|d| d.margin >= 0.0),
                    );
                }
                c.settle(by_margin, claims, |_| false, 0)
                    .iter()
                    .map(|d| times.verified(d, |d, t| ex.verified_at(d, t)))
                    .collect()
            }
            State::Joint {
                decoder, emitted, ..
            } => {
                let mut d = decoder.clone();
                let refs: Vec<&[Verified]> = verified.iter().map(Vec::as_slice).collect();
                d.push_chunk(from..t, &refs);
                d.advance(t);
                d.guess()
                    .iter()
                    .skip(*emitted)
                    .map(|v| joint_detection(ex, v, times))
                    .collect()
            }
        })
    }
}
