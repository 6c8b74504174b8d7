//! Per-channel PSMs (issue 11): which object is touched, where the data has event channels
//! (`data::channels`).
//!
//! Training: one PSM per channel seen in the training recordings, Eq. (8)-(10) on that
//! channel's events with the action PSM's bins and epsilon. A training recording without any
//! channel is left out of the counts (it says nothing about objects); one that has channels
//! but lacks this one counts as "never touched" (all 0).
//!
//! Score of a window: the sum over the model's channels of each channel's Eq. (15) score
//! (independent Bernoulli bins). The same absence rule: a recording with no channels scores 0
//! (no evidence, the feature drops out of the combined score); a channel the model has but the
//! recording lacks scores as an empty mask; a channel the recording has but the model has not
//! (never seen in training) is ignored.

use crate::data::recording::{Recording, Run};
use crate::error::Result;
use crate::model::phase::occupancy;
use crate::model::psm::Psm;

/// The channel PSMs of one action, in order of first appearance in training.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelPsms {
    /// The channels' names (`event:<name>` without the prefix).
    pub names: Vec<String>,
    /// One PSM per channel, in the order of `names`.
    pub psms: Vec<Psm>,
}

/// Per model channel, the recording's channel index (None: absent, scores as an empty mask);
/// None overall when the recording has no channels.
pub type Lookup = Option<Vec<Option<usize>>>;

impl ChannelPsms {
    /// Eq. (8)-(10) per channel over the examples `(recording, run)`; None when no example's
    /// recording has channels.
    pub fn train(
        examples: &[(&Recording, Run)],
        states: usize,
        epsilon: f64,
    ) -> Result<Option<ChannelPsms>> {
        let with: Vec<&(&Recording, Run)> = examples
            .iter()
            .filter(|(r, _)| !r.channels().is_empty())
            .collect();
        let mut names: Vec<String> = Vec::new();
        for (r, _) in &with {
            for c in r.channels() {
                if !names.contains(&c.name) {
                    names.push(c.name.clone());
                }
            }
        }
        if names.is_empty() {
            return Ok(None);
        }
        let psms = names
            .iter()
            .map(|name| {
                let events: Vec<Vec<bool>> = with
                    .iter()
                    .map(
                        |(r, run)| match r.channels().iter().find(|c| &c.name == name) {
                            Some(c) => c.bits[run.start..=run.end].to_vec(),
                            None => vec![false; run.len()],
                        },
                    )
                    .collect();
                let refs: Vec<&[bool]> = events.iter().map(Vec::as_slice).collect();
                Psm::train(&refs, states, epsilon)
            })
            .collect::<Result<Vec<Psm>>>()?;
        Ok(Some(ChannelPsms { names, psms }))
    }

    /// Where each model channel is in `rec` (see [`Lookup`]).
    pub fn lookup(&self, rec: &Recording) -> Lookup {
        let chans = rec.channels();
        (!chans.is_empty()).then(|| {
            self.names
                .iter()
                .map(|n| chans.iter().position(|c| &c.name == n))
                .collect()
        })
    }

    /// The channel score from each model channel's occupancy mask (`mask(i)` for the
    /// recording's channel i); 0 when the recording has no channels.
    pub fn score_with(&self, lookup: &Lookup, mut mask: impl FnMut(usize) -> u64) -> f64 {
        let Some(at) = lookup else { return 0.0 };
        let mut s = 0.0;
        for (psm, i) in self.psms.iter().zip(at) {
            s += psm.score_mask(i.map_or(0, &mut mask));
        }
        s
    }

    /// The channel score of window `a..=b` of `rec` (the definition `score_with` implements).
    pub fn score(&self, rec: &Recording, a: usize, b: usize) -> f64 {
        let ns = self.psms[0].states();
        self.score_with(&self.lookup(rec), |i| {
            occupancy(&rec.channels()[i].bits[a..=b], ns)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::channels::Channel;

    fn rec(chans: &[(&str, &[u8])]) -> Recording {
        let n = 6;
        let r = Recording::new(
            (0..n).map(|k| k as f64).collect(),
            vec![false; n],
            vec![[0.0; 3]; n],
            &[],
        )
        .unwrap();
        r.with_channels(
            chans
                .iter()
                .map(|(name, b)| Channel {
                    name: name.to_string(),
                    bits: b.iter().map(|&x| x == 1).collect(),
                })
                .collect(),
        )
        .unwrap()
    }

    /// Eq. (8)-(10) and (15) per channel, by hand: Ns = 2 over 4-sample runs (bins of offsets
    /// 0-1 and 2-3), epsilon 0.1.
    #[test]
    fn per_channel_psm_equals_a_hand_computation() {
        let a = rec(&[("cup", &[1, 0, 0, 0, 0, 0]), ("bowl", &[0, 0, 0, 1, 0, 0])]);
        let b = rec(&[("cup", &[0, 0, 0, 1, 1, 0])]);
        let none = rec(&[]);
        let run = |s| Run {
            start: s,
            end: s + 3,
        };
        let ex = [(&a, run(0)), (&b, run(0)), (&b, run(2)), (&none, run(0))];
        let m = ChannelPsms::train(&ex, 2, 0.1).unwrap().unwrap();
        assert_eq!(m.names, ["cup", "bowl"]);
        // `none` has no channels: 3 examples count. cup: bin 0 in examples 1 and 3 (run 2..=5
        // has events at offsets 1 and 2: bins 0 and 1), bin 1 in examples 2 and 3.
        assert_eq!(m.psms[0].p_event(), &[2.0 / 3.0, 2.0 / 3.0]);
        // bowl: only `a` has it, event at offset 3 (bin 1); `b` lacks it: never touched.
        assert_eq!(m.psms[1].p_event(), &[0.1, 1.0 / 3.0]);
        // Window 0..=3 of `a`: cup mask 0b01, bowl mask 0b10.
        let expect = (2.0f64 / 3.0).ln() + (1.0f64 / 3.0).ln() + 0.9f64.ln() + (1.0f64 / 3.0).ln();
        assert!((m.score(&a, 0, 3) - expect).abs() < 1e-12);
        // `b` lacks bowl: an empty mask for it; `none` has no channels: 0.
        let expect_b = (2.0f64 / 3.0).ln() * 3.0 + 0.9f64.ln();
        assert!((m.score(&b, 2, 5) - expect_b).abs() < 1e-12);
        assert_eq!(m.score(&none, 0, 3), 0.0);
        // A channel the model never saw is ignored.
        let extra = rec(&[("cup", &[1, 0, 0, 0, 0, 0]), ("whisk", &[1, 1, 1, 1, 1, 1])]);
        let expect_x =
            (2.0f64 / 3.0).ln() + (1.0f64 / 3.0).ln() + 0.9f64.ln() + (2.0f64 / 3.0).ln();
        assert!((m.score(&extra, 0, 3) - expect_x).abs() < 1e-12);
        assert_eq!(
            ChannelPsms::train(&[(&none, run(0))], 2, 0.1).unwrap(),
            None
        );
    }
}
