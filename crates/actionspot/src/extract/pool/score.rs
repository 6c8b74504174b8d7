//! Scoring windows: prefix sums of the samples held, and one batched PHMM pass.

use super::Features;
use crate::backend::{Backend, EndStates, Window};
use crate::data::recording::Recording;
use crate::error::Result;
use crate::model::phase::{bin_offsets, mask_from_prefix, prefix_counts};
use crate::model::ActionModel;

/// Prefix sums of an observation, counted from its first sample: every window's PSM mask (of
/// `event` and of each channel) and theta in O(1). Held from sample `origin` on (entry
/// `k - origin` is the sum before sample k): a stream appends samples and drops the ones no
/// window can reach any more, and every window still gets the same numbers as offline.
pub struct Prefix {
    origin: usize,
    counts: Vec<u32>,
    channels: Vec<Vec<u32>>,
    pos: Vec<[f64; 3]>,
}

impl Prefix {
    /// The sums of every sample of `rec` (origin 0), channels included: the offline prefix.
    pub fn new(rec: &Recording) -> Prefix {
        let mut p = Prefix::empty();
        p.pos.reserve(rec.len());
        p.counts = prefix_counts(&rec.event);
        for x in &rec.xyz {
            p.push_pos(*x);
        }
        p.channels = rec
            .channels()
            .iter()
            .map(|c| prefix_counts(&c.bits))
            .collect();
        p
    }

    /// Before the first sample (no channels).
    pub fn empty() -> Prefix {
        Prefix {
            origin: 0,
            counts: vec![0],
            channels: Vec::new(),
            pos: vec![[0.0; 3]],
        }
    }

    fn push_pos(&mut self, p: [f64; 3]) {
        let q = *self.pos.last().expect("never empty");
        self.pos.push([q[0] + p[0], q[1] + p[1], q[2] + p[2]]);
    }

    /// Append the next sample.
    pub fn push(&mut self, event: bool, p: [f64; 3]) {
        let c = *self.counts.last().expect("never empty");
        self.counts.push(c + event as u32);
        self.push_pos(p);
    }

    /// Drop the sums before sample `origin` (windows starting there still score).
    pub fn forget_before(&mut self, origin: usize) {
        if origin > self.origin {
            let cut = origin - self.origin;
            self.counts.drain(..cut);
            self.pos.drain(..cut);
            self.origin = origin;
        }
    }

    /// Theta of Eq. (17): the mean position over window [a, b].
    pub fn theta(&self, a: usize, b: usize) -> [f64; 3] {
        let n = (b - a + 1) as f64;
        let (a, b) = (a - self.origin, b - self.origin);
        [0, 1, 2].map(|k| (self.pos[b + 1][k] - self.pos[a][k]) / n)
    }
}

/// Samples `prefix.origin..` of an observation as held in memory (all of a recording, or a
/// stream's recent samples), with their prefix sums.
pub struct Held<'a> {
    /// Positions of the held samples, from `prefix`'s origin on.
    pub xyz: &'a [[f64; 3]],
    /// Semantic events of the held samples.
    pub event: &'a [bool],
    /// Their prefix sums (PSM masks and theta in O(1)).
    pub prefix: &'a Prefix,
    /// The recording, for its event channels (a stream has none).
    pub rec: Option<&'a Recording>,
}

impl<'a> Held<'a> {
    /// All of `rec`.
    pub fn all(rec: &'a Recording, prefix: &'a Prefix) -> Held<'a> {
        Held {
            xyz: &rec.xyz,
            event: &rec.event,
            prefix,
            rec: Some(rec),
        }
    }

    /// The first sample held.
    pub fn origin(&self) -> usize {
        self.prefix.origin
    }
}

/// Score windows `(start, end)` of each model: one batched forward pass for all of them.
pub fn score_windows(
    backend: &dyn Backend,
    rec: &Recording,
    models: &[&ActionModel],
    windows: &[Vec<(usize, usize)>],
) -> Result<Vec<Vec<Features>>> {
    score_held(backend, &Held::all(rec, &Prefix::new(rec)), models, windows)
}

/// `score_windows` over the samples held (windows index the observation).
pub fn score_held(
    backend: &dyn Backend,
    held: &Held,
    models: &[&ActionModel],
    windows: &[Vec<(usize, usize)>],
) -> Result<Vec<Vec<Features>>> {
    let (prefix, origin) = (held.prefix, held.origin());
    let mut batch = Vec::with_capacity(windows.iter().map(Vec::len).sum());
    for (m, ws) in windows.iter().enumerate() {
        for &(a, b) in ws {
            batch.push(Window {
                end: EndStates::Tail,
                model: m,
                start: a - origin,
                len: b - a + 1,
                theta: prefix.theta(a, b),
            });
        }
    }
    let phmms: Vec<_> = models.iter().map(|m| &m.phmm).collect();
    let ll = backend.phmm_forward(held.xyz, &phmms, &batch)?;
    drop(batch);
    let mut at = 0;
    Ok(windows
        .iter()
        .enumerate()
        .map(|(m, ws)| {
            let model = models[m];
            let ns = model.psm.states();
            let lookup = model
                .channels
                .as_ref()
                .zip(held.rec)
                .map(|(c, rec)| (c, c.lookup(rec)));
            ws.iter()
                .map(|&(a, b)| {
                    let len = b - a + 1;
                    let offsets = bin_offsets(len, ns);
                    let psm = model.psm.score_mask(mask_from_prefix(
                        &prefix.counts,
                        a - origin,
                        &offsets,
                    ));
                    let channels = lookup.as_ref().map_or(0.0, |(c, at)| {
                        c.score_with(at, |i| {
                            mask_from_prefix(&prefix.channels[i], a - origin, &offsets)
                        })
                    });
                    let raw = ll[at];
                    at += 1;
                    Features {
                        start: a,
                        end: b,
                        psm,
                        phmm_raw: raw,
                        phmm_mean: raw / len as f64,
                        log_prior: model.duration.log_prior(len),
                        channels,
                    }
                })
                .collect()
        })
        .collect())
}
